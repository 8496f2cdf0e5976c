"""Cost of the safety shield per control step: ``SafetyShield.filter`` on scans recorded in a
world while a policy drives full speed ahead (so the shield has to intervene often).
Reports the median and 99th percentile in microseconds, apart for the steps where the
command passed and where it was replaced."""

from __future__ import annotations

import time

import numpy as np
from pydantic import BaseModel


class ShieldBench(BaseModel):
    world: str
    steps: int
    intervened_share: float
    pass_median_us: float
    pass_p99_us: float
    replace_median_us: float
    replace_p99_us: float
    all_median_us: float


def bench_shield(world: str = "senv2", steps: int = 2000, seed: int = 0) -> ShieldBench:
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.safety import shield_for

    env = MaplessNavEnv(world, max_episode_steps=300, seed=seed)
    shield = shield_for(env)
    rng = np.random.default_rng(seed)
    scans: list[np.ndarray] = []
    commands: list[tuple[float, float]] = []
    env.reset(seed=seed)
    while len(scans) < steps:
        v, w = 0.5, float(rng.uniform(-0.3, 0.3))  # near full speed ahead
        scans.append(env.sim.ranges.copy())
        commands.append((v, w))
        decision = shield.filter(scans[-1], v, w)
        a_v = 2.0 * decision.v / 0.5 - 1.0
        _, _, terminated, truncated, _ = env.step(np.array([a_v, decision.w / 0.8], dtype=np.float32))
        if terminated or truncated:
            env.reset()
    passed: list[float] = []
    replaced: list[float] = []
    for scan, (v, w) in zip(scans, commands, strict=True):
        t0 = time.perf_counter_ns()
        decision = shield.filter(scan, v, w)
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        (replaced if decision.intervened else passed).append(elapsed)
    every = np.asarray(passed + replaced)

    def stat(xs: list[float], q: float) -> float:
        return float(np.percentile(xs, q)) if xs else float("nan")

    return ShieldBench(
        world=world, steps=steps, intervened_share=len(replaced) / steps,
        pass_median_us=stat(passed, 50), pass_p99_us=stat(passed, 99),
        replace_median_us=stat(replaced, 50), replace_p99_us=stat(replaced, 99),
        all_median_us=float(np.median(every)),
    )  # fmt: skip
