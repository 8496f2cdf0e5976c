"""SAC learns a standard gymnasium continuous-control task (generic Box interface).

Task and budget (documented in docs/agents.md): Pendulum-v1, SAC with two 64-unit
layers, lr 1e-3, 1000 random warm-up steps, 7000 env steps in all (one update per step,
batch 256), one torch thread: about 35-45 s on this 2-core machine. Pass: the median of
the deterministic evaluations at 5000, 6000 and 7000 steps (5 fixed episodes each) is
≥ -300 (a random policy scores about -1200; the optimum is about -150).
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping

import gymnasium as gym
import pytest

from prsa_cli.agents.config import SACConfig
from prsa_cli.agents.trainer import Callback, EvalResult, Trainer


class _Evals(Callback):
    def __init__(self) -> None:
        self.results: list[EvalResult] = []
        self.metrics: list[Mapping[str, float]] = []

    def on_evaluation(self, result: EvalResult) -> None:
        self.results.append(result)

    def on_metrics(self, global_step: int, metrics: Mapping[str, float]) -> None:
        self.metrics.append(metrics)


@pytest.mark.slow
def test_sac_learns_pendulum() -> None:
    cfg = SACConfig(
        actor_hidden=(64, 64),
        critic_hidden=(64, 64),
        lr_actor=1e-3,
        lr_critic=1e-3,
        lr_alpha=1e-3,
        learning_starts=1000,
        train_every=1,  # Pendulum's usual one update per env step (SB3 / CleanRL)
        threads=1,
        log_every=500,
    )
    evals = _Evals()
    trainer = Trainer(
        lambda: gym.make("Pendulum-v1"),
        cfg,
        seed=0,
        total_steps=7000,
        eval_env=lambda: gym.make("Pendulum-v1"),
        eval_every=1000,
        eval_episodes=5,
        callbacks=[evals],
    )
    result = trainer.run()
    assert result.status == "completed" and result.n_updates == 6001
    curve = {r.global_step: r.mean_return for r in evals.results}
    assert curve[1000] < -700, curve  # the untrained policy is bad ...
    assert statistics.median([curve[5000], curve[6000], curve[7000]]) >= -300, curve  # ... and it learns
    assert evals.metrics[-1]["charts/alpha"] < 1.0  # α was tuned down
