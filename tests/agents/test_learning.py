"""SAC and TD3 learn a standard gymnasium continuous-control task (generic Box interface).

Task and budget (documented in docs/agents.md): Pendulum-v1, SAC with two 64-unit
layers, lr 1e-3, 1000 random warm-up steps, 7000 env steps in all (one update per step,
batch 256), one torch thread: about 35-45 s on this 2-core machine. Pass: the median of
the deterministic evaluations at 5000, 6000 and 7000 steps (5 fixed episodes each) is
≥ -300 for at least 2 of the seeds 0, 1, 2 (a random policy scores about -1200; the
optimum is about -150).
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping

import gymnasium as gym
import numpy as np
import pytest

from prsa_cli.agents.config import SACConfig, TD3Config
from prsa_cli.agents.trainer import AgentPolicy, Callback, Trainer


class _Metrics(Callback):
    def __init__(self) -> None:
        self.metrics: list[Mapping[str, float]] = []

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        self.metrics.append(metrics)


def _mean_return(trainer: Trainer, env: gym.Env, episodes: int = 5) -> float:
    """Deterministic-policy episodes reset with seeds 1e6, 1e6 + 1, ... (the same every time)."""
    policy = AgentPolicy(trainer.agent, env.action_space)  # type: ignore[arg-type]
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=1_000_000 + i)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy.act(np.asarray(obs, np.float32)))
            ret, done = ret + float(r), bool(term or trunc)
        returns.append(ret)
    return float(np.mean(returns))


def _learning_curve(seed: int) -> tuple[dict[int, float], float, int]:
    """(mean evaluation return every 1000 steps, the final α, the updates done) of one seed."""
    cfg = SACConfig(
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
        lr_actor=1e-3,
        lr_critic=1e-3,
        lr_alpha=1e-3,
        batch_size=256,
        learning_starts=1000,
        train_every=1,  # Pendulum's usual one update per env step (SB3 / CleanRL)
        threads=1,
        log_every=500,
    )
    log = _Metrics()
    trainer = Trainer(lambda: gym.make("Pendulum-v1"), cfg, seed=seed, total_steps=7000, callbacks=[log])
    curve, n_updates = _evaluated_every_1000_steps(trainer)
    return curve, log.metrics[-1]["charts/alpha"], n_updates


def _evaluated_every_1000_steps(trainer: Trainer) -> tuple[dict[int, float], int]:
    """Train to 7000 steps, with the mean evaluation return every 1000; and the updates done."""
    eval_env = gym.make("Pendulum-v1")
    curve: dict[int, float] = {}
    for step in range(1000, 7001, 1000):
        result = trainer.run(until=step)
        curve[step] = _mean_return(trainer, eval_env)
    assert result.status == "completed"
    return curve, result.n_updates


@pytest.mark.slow
def test_sac_learns_pendulum() -> None:
    """2 of 3 seeds must learn: one seed is a coin toss for a 7000-step budget (seed 0 ended
    at -554 when the actor-gradient path changed float rounding only, seeds 1 and 2 passed)."""
    learnt = []
    for seed in (0, 1, 2):
        curve, alpha, n_updates = _learning_curve(seed)
        assert n_updates == 6001
        assert curve[1000] < -700, (seed, curve)  # the untrained policy is bad ...
        assert alpha < 1.0  # α was tuned down
        learnt.append(statistics.median([curve[5000], curve[6000], curve[7000]]) >= -300)  # ... and it learns
    assert sum(learnt) >= 2, learnt


def _td3_curve(seed: int) -> dict[int, float]:
    """TD3 with ITD3-CLN's replay options (3-step returns, prioritized replay) and the SAC
    test's budget: mean evaluation return every 1000 steps."""
    cfg = TD3Config(
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
        lr_actor=1e-3,
        lr_critic=1e-3,
        batch_size=256,
        learning_starts=1000,
        train_every=1,
        threads=1,
        log_every=500,
        n_step=3,
        prioritized=True,
    )
    trainer = Trainer(lambda: gym.make("Pendulum-v1"), cfg, seed=seed, total_steps=7000)
    return _evaluated_every_1000_steps(trainer)[0]


@pytest.mark.slow
def test_td3_learns_pendulum() -> None:
    """The same rule as SAC's: 2 of 3 seeds at a median ≥ -300 over 5000-7000 steps. In
    development plain TD3 (1-step, uniform replay) gave medians -160 / -210 / -609 for seeds
    0 / 1 / 2, and this configuration -149 for seed 0. It backs docs/tuning/itd3-cln.md: TD3
    learns a standard task, so ITD3-CLN's failure on the raw scan is not a broken TD3."""
    learnt = []
    for seed in (0, 1, 2):
        curve = _td3_curve(seed)
        assert curve[1000] < -700, (seed, curve)
        learnt.append(statistics.median([curve[5000], curve[6000], curve[7000]]) >= -300)
    assert sum(learnt) >= 2, learnt
