"""How far the shield tracker's velocities are from the simulator's, in a drive: denv0 with
obstacles at 0.4 m/s, the robot driving at 0.25 m/s with random turns (shielded), 4 episodes
of 400 steps. Per point handed to the shield, the distance between its tracked velocity and
its obstacle's true one, left out for 0.5 s after the obstacle turned (the smoothed estimate
lags, as designed). docs/safety.md quotes it.

    python docs/safety/velocity_error.py                                  # the tracker's defaults
    python docs/safety/velocity_error.py fit_residual=0 line_width=0      # centroids only
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np


@dataclass
class Step:
    """One control step of the drive, after the tracker has seen its scan."""

    sim: Any
    tracker: Any
    seen: Any  # the MovingPoints handed to the shield
    step: int  # 1-based, within the episode
    before: np.ndarray  # the tracker's centroids before this scan
    dt: float | None  # [s] since the tracker's last scan (None: the episode's first)


def drive(config: Any) -> Iterator[Step]:
    """The drive: 4 episodes of 400 control steps, shielded, with ``config`` for the tracker."""
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.safety import shield_for

    for episode in range(4):
        env = MaplessNavEnv("denv0", dynamic_speed=0.4, seed=0)
        env.reset(seed=3 + episode)
        shield = shield_for(env, None, config)
        tracker = shield.tracker
        assert tracker is not None
        rng = np.random.default_rng(episode)
        step = 0
        for _ in range(400):
            sim = env.sim
            step += 1
            before = tracker._centroids.copy()
            dt = None if tracker._time is None else sim.time - tracker._time
            seen = tracker.update(sim.ranges, tuple(sim.pose), sim.time)
            yield Step(sim, tracker, seen, step, before, dt)
            decision = shield.filter(sim.ranges, 0.25, float(rng.uniform(-0.5, 0.5)))
            action = np.array([2.0 * decision.v / 0.5 - 1.0, decision.w / 0.8], dtype=np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset(seed=step + 100 * episode)
                shield.reset()
                step = 0


def closing_obstacle_points(s: Step, config: Any) -> Iterator[tuple[int, tuple[float, float]]]:
    """Beam index and robot-frame point of each scan point within 2 cm of a moving obstacle's
    outline that closes in at ``min_speed`` or more (from the episode's 6th step on)."""
    if s.step < 6:
        return
    sim = s.sim
    x, y, yaw = sim.pose
    c, sn = math.cos(yaw), math.sin(yaw)
    reach = [_outline_reach(o.shape) for o in sim.world.dynamic]
    for i, r in enumerate(sim.ranges):
        if not r < config.reach:
            continue
        lx, ly = r * s.tracker.cos[i], r * s.tracker.sin[i]
        world = np.array([x + c * lx - sn * ly, y + sn * lx + c * ly])
        gaps = np.hypot(*(sim.dynamic_positions - world).T)
        j = int(np.argmin(gaps))
        truth = sim.dynamic_velocities[j]
        closing = float(truth @ (np.array([x, y]) - sim.dynamic_positions[j])) >= 0.0
        if gaps[j] <= reach[j] and closing and np.hypot(*truth) >= config.min_speed:
            yield i, (float(lx), float(ly))


def handed_over(s: Step) -> set[tuple[float, float]]:
    """The points handed to the shield, rounded to compare with scan points."""
    return {(round(float(p[0]), 9), round(float(p[1]), 9)) for p in s.seen.points}


def main() -> None:
    from prsa_cli.safety.obstacle_tracking import TrackerConfig

    pairs = [a.split("=", 1) for a in sys.argv[1:]]
    config = replace(TrackerConfig(), **{k: float(v) for k, v in pairs})
    errors: list[float] = []
    missed = due = 0  # points of closing moving obstacles in the scan, and those not handed over
    history: list[np.ndarray] = []  # the obstacles' true velocities, step by step
    for s in drive(config):
        sim = s.sim
        if s.step == 1:
            history.clear()
        history.append(sim.dynamic_velocities.copy())
        x, y, yaw = sim.pose
        c, sn = math.cos(yaw), math.sin(yaw)
        handed = handed_over(s)
        for _, (lx, ly) in closing_obstacle_points(s, config):
            due += 1
            missed += (round(lx, 9), round(ly, 9)) not in handed
        for p, v in zip(s.seen.points, s.seen.velocities, strict=True):
            world = (x + c * p[0] - sn * p[1], y + sn * p[0] + c * p[1])
            j = int(np.argmin(np.hypot(*(sim.dynamic_positions - world).T)))
            truth = sim.dynamic_velocities[j]
            if len(history) < 6 or any(not np.allclose(h[j], truth) for h in history[-6:]):
                continue
            errors.append(math.dist(v, (c * truth[0] + sn * truth[1], -sn * truth[0] + c * truth[1])))
    e = np.asarray(errors)
    print(
        f"{dict(pairs) or 'defaults'}: {len(e)} points, error median {np.median(e):.3f}, "
        f"90th percentile {np.quantile(e, 0.9):.3f}, mean {e.mean():.3f} m/s; of {due} points of closing "
        f"obstacles in the scans, {missed} not handed over ({100.0 * missed / max(due, 1):.1f} %)"
    )


def _outline_reach(shape: object) -> float:
    """[m] how far from its centre a point of a moving obstacle's outline can lie, plus 2 cm."""
    from prsa_cli.simulator.geometry import Circle

    if isinstance(shape, Circle):
        return shape.radius + 0.02
    w, h = shape.size  # type: ignore[attr-defined]
    return 0.5 * math.hypot(w, h) + 0.02


if __name__ == "__main__":
    main()
