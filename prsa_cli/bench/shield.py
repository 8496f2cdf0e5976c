"""Cost of the safety shield per control step: ``SafetyShield.filter`` on scans (and odometry
poses) recorded in a world while a policy drives full speed ahead, so the shield has to
intervene often. The default world, denv0, has moving obstacles, so the tracking of
moving points (:mod:`prsa_cli.safety.obstacle_tracking`) is part of the cost. Reports the median
and 99th percentile in microseconds, apart for the steps where the command passed and
where it was replaced; the replay runs the recorded steps in order, each episode from a
reset shield, as in closed loop. The same steps are then replayed through the numpy
reference (``compiled=False``, the same decisions), so that the speed-up is a ratio
measured in one run."""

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
    moving_share: float  # steps on which some scan points were tracked as closing in
    reference_median_us: float  # all steps, the numpy reference
    speedup: float  # reference median / compiled median, same steps, same run


def bench_shield(world: str = "denv0", steps: int = 2000, seed: int = 0) -> ShieldBench:
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.safety import shield_for

    env = MaplessNavEnv(world, max_episode_steps=300, seed=seed)
    shield = shield_for(env)
    rng = np.random.default_rng(seed)
    recorded: list[tuple[np.ndarray, tuple[float, float, float], float, float, float, bool]] = []
    env.reset(seed=seed)
    first = True
    while len(recorded) < steps:
        v, w = 0.5, float(rng.uniform(-0.3, 0.3))  # near full speed ahead
        sim = env.sim
        pose = (float(sim.pose[0]), float(sim.pose[1]), float(sim.pose[2]))
        recorded.append((sim.ranges.copy(), pose, sim.time, v, w, first))
        if first:
            shield.reset()
        decision = shield.filter(recorded[-1][0], v, w, pose=pose, time=sim.time)
        a_v = 2.0 * decision.v / 0.5 - 1.0
        _, _, terminated, truncated, _ = env.step(np.array([a_v, decision.w / 0.8], dtype=np.float32))
        first = terminated or truncated
        if first:
            env.reset()
    passed: list[float] = []
    replaced: list[float] = []
    moving = 0
    for scan, pose, t, v, w, new_episode in recorded:
        if new_episode:
            shield.reset()
        t0 = time.perf_counter_ns()
        decision = shield.filter(scan, v, w, pose=pose, time=t)
        elapsed = (time.perf_counter_ns() - t0) / 1e3
        (replaced if decision.intervened else passed).append(elapsed)
        moving += decision.moving_points > 0
    every = np.asarray(passed + replaced)
    reference = shield_for(env)
    reference.compiled = False
    if reference.tracker is not None:
        reference.tracker.compiled = False
    slow: list[float] = []
    for scan, pose, t, v, w, new_episode in recorded:
        if new_episode:
            reference.reset()
        t0 = time.perf_counter_ns()
        reference.filter(scan, v, w, pose=pose, time=t)
        slow.append((time.perf_counter_ns() - t0) / 1e3)

    def stat(xs: list[float], q: float) -> float:
        return float(np.percentile(xs, q)) if xs else float("nan")

    return ShieldBench(
        world=world, steps=steps, intervened_share=len(replaced) / steps,
        pass_median_us=stat(passed, 50), pass_p99_us=stat(passed, 99),
        replace_median_us=stat(replaced, 50), replace_p99_us=stat(replaced, 99),
        all_median_us=float(np.median(every)), moving_share=moving / steps,
        reference_median_us=float(np.median(slow)), speedup=float(np.median(slow) / np.median(every)),
    )  # fmt: skip
