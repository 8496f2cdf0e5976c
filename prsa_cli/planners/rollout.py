"""Drive a policy through one episode of the env (shared by the bench, the tuning sweep and the tests).

The env reports ``success``, ``collision`` or ``lost``; a policy that gives up
(``policy.gave_up``, MoveBase's "no path") ends the episode at once with outcome
``lost`` and its ``give_up_reason`` -- nothing could change after it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Episode:
    outcome: str  # "success" | "collision" | "lost"
    steps: int
    path_length: float  # [m]
    gave_up: bool  # the policy gave up ("no path"); the outcome is then "lost"
    reason: str | None  # the policy's give-up reason


def rollout(
    env: Any,
    policy: Any,
    task: Any,
    task_id: int | None = None,
    on_step: Callable[[float], None] | None = None,
) -> Episode:
    """Run ``policy`` on ``task`` until the episode ends; ``on_step`` gets each ``act`` call's time [s]."""
    obs, info = env.reset(options={"task": task, "task_id": task_id})
    policy.reset(env)
    while True:
        t0 = time.perf_counter()
        action = policy.act(obs, env)
        if on_step is not None:
            on_step(time.perf_counter() - t0)
        obs, _, terminated, truncated, info = env.step(action)
        gave_up = bool(getattr(policy, "gave_up", False))
        if terminated or truncated or gave_up:
            outcome = info["outcome"] if terminated or truncated else "lost"
            return Episode(
                outcome=outcome,
                steps=int(info["steps"]),
                path_length=float(info["path_length"]),
                gave_up=gave_up and not terminated,
                reason=getattr(policy, "give_up_reason", None) if gave_up else None,
            )
