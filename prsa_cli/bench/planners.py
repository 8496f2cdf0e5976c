"""``prsa bench planners``: decision time per step of the classical planners.

Each planner drives the env through a world's fixed evaluation tasks (one
process). Timed per step:

* APF: the whole ``act(obs, env)`` call;
* MoveBase: the whole ``act`` call, and apart from it the global replan (global
  costmap + Dijkstra/A*, only on the steps that replan), the rolling local
  costmap, and the DWA step itself (``vx_samples`` x ``vth_samples`` samples,
  forward simulation, critics). "local step" is local costmap + DWA.

A short warm-up episode first compiles the numba kernels, so no compile time is
counted. The env's own step is not timed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from prsa_cli.planners.config import APFConfig, MoveBaseConfig


class Timing(BaseModel):
    """Median and 99th percentile of one timed part [ms]."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    count: int
    median_ms: float
    p99_ms: float

    @classmethod
    def of(cls, seconds: list[float]) -> Timing:
        if not seconds:
            return cls(count=0, median_ms=float("nan"), p99_ms=float("nan"))
        ms = np.asarray(seconds) * 1e3
        return cls(count=len(ms), median_ms=float(np.median(ms)), p99_ms=float(np.percentile(ms, 99)))


class PlannerBenchResult(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    world: str
    episodes: int
    dwa_samples: str  # "vx_samples x vth_samples"
    apf_decision: Timing
    movebase_decision: Timing
    movebase_global_replan: Timing
    movebase_local_costmap: Timing
    movebase_dwa: Timing
    movebase_local_step: Timing
    apf_outcomes: dict[str, int]
    movebase_outcomes: dict[str, int]


def _run(env: Any, policy: Any, tasks: list[Any], on_step: Callable[[float], None]) -> dict[str, int]:
    from prsa_cli.planners.rollout import rollout

    outcomes: dict[str, int] = {}
    for k, task in enumerate(tasks):
        episode = rollout(env, policy, task, k, on_step)
        outcome = "no_path" if episode.gave_up else episode.outcome
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    return outcomes


def bench_planners(
    world: str = "senv2",
    episodes: int = 5,
    max_episode_steps: int = 500,
    seed: int = 0,
    dynamic_speed: float | None = None,
) -> PlannerBenchResult:
    """Time APF and MoveBase (default configs) on ``episodes`` evaluation tasks of ``world``."""
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.planners.planner_policy import APFPolicy, MoveBasePolicy
    from prsa_cli.simulator.tasks import evaluation_tasks

    env = MaplessNavEnv(world, max_episode_steps=max_episode_steps, dynamic_speed=dynamic_speed, seed=seed)
    tasks = evaluation_tasks(env.world, n=episodes, seed=seed)
    apf, movebase = APFPolicy(APFConfig()), MoveBasePolicy(MoveBaseConfig())

    warm_env = MaplessNavEnv(world, max_episode_steps=20, dynamic_speed=dynamic_speed, seed=seed)
    for policy in (apf, movebase):  # compile the numba kernels outside the timing
        _run(warm_env, policy, tasks[:1], lambda _dt: None)

    apf_times: list[float] = []
    apf_outcomes = _run(env, apf, tasks, apf_times.append)

    decision: list[float] = []
    replan: list[float] = []
    local_costmap: list[float] = []
    dwa: list[float] = []
    local: list[float] = []

    def record(dt: float) -> None:
        decision.append(dt)
        assert movebase.stack is not None
        times = movebase.stack.times
        if times.replan is not None:
            replan.append(times.replan)
        if times.local_costmap is not None and times.dwa is not None:
            local_costmap.append(times.local_costmap)
            dwa.append(times.dwa)
            local.append(times.local_costmap + times.dwa)

    movebase_outcomes = _run(env, movebase, tasks, record)
    cfg = movebase.cfg.dwa
    return PlannerBenchResult(
        world=world,
        episodes=len(tasks),
        dwa_samples=f"{cfg.vx_samples} x {cfg.vth_samples}",
        apf_decision=Timing.of(apf_times),
        movebase_decision=Timing.of(decision),
        movebase_global_replan=Timing.of(replan),
        movebase_local_costmap=Timing.of(local_costmap),
        movebase_dwa=Timing.of(dwa),
        movebase_local_step=Timing.of(local),
        apf_outcomes=apf_outcomes,
        movebase_outcomes=movebase_outcomes,
    )
