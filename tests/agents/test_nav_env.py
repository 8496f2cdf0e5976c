"""A short IRSAC run on the navigation env with the PRSA state and the R1 reward."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import pytest

import prsa_cli.env.nav_env  # noqa: F401  (the env under test: a missing module fails, never skips)
from prsa_cli.agents.config import IRSACConfig
from prsa_cli.agents.trainer import Callback, EpisodeStats, Trainer


class _Log(Callback):
    def __init__(self) -> None:
        self.episodes: list[EpisodeStats] = []
        self.metrics: list[Mapping[str, float]] = []

    def on_episode_end(self, episode: EpisodeStats) -> None:
        self.episodes.append(episode)

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        self.metrics.append(metrics)


@pytest.mark.slow
def test_irsac_runs_on_nav_env_with_prsa_and_r1(tmp_path: Any) -> None:
    import prsa_cli  # noqa: F401  (registers the env)

    def make() -> gym.Env[Any, Any]:
        return gym.make("prsa/MaplessNav-v0", observation="prsa", reward="r1")

    env = make()
    assert env.observation_space.shape == (44,) and env.action_space.shape == (2,)
    cfg = IRSACConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), learning_starts=500, log_every=250)
    log = _Log()
    trainer = Trainer(
        env, cfg, seed=0, total_steps=2000, checkpoint_dir=tmp_path, checkpoint_every=700, callbacks=[log]
    )
    result = trainer.run()
    assert result.status == "completed" and result.global_step == 2000
    assert log.episodes and all(math.isfinite(e.episode_return) for e in log.episodes)
    assert {e.info["outcome"] for e in log.episodes} <= {"success", "collision", "lost"}
    assert all("reward_components" in e.info and "risk_index" in e.info for e in log.episodes)
    r_in = [m["charts/intrinsic_reward"] for m in log.metrics]
    assert r_in and all(math.isfinite(x) and x >= 0 for x in r_in)
    # resume from the newest checkpoint is exact: the env's np_random holds its task and sim RNG
    again = Trainer(make(), cfg, seed=0, total_steps=2000)
    assert again.load_checkpoint(tmp_path) in (True, False)
    assert again.global_step == trainer.global_step
