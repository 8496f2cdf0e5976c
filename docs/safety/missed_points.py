"""Why the tracker leaves points of closing obstacles out of what it hands the shield: the drive
of ``velocity_error.py`` (denv0 at 0.4 m/s, the robot at 0.25 m/s with random turns, shielded,
4 episodes of 400 steps), each scan point within 2 cm of a moving obstacle's outline that closes
in at ``min_speed`` or more counted once per step, by what became of it. docs/safety.md quotes it.

    python docs/safety/missed_points.py                     # the tracker's defaults
    python docs/safety/missed_points.py match_residual=0    # no outline matching (the last stop)
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    from velocity_error import _outline_reach

    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.safety import shield_for
    from prsa_cli.safety.tracking import TrackerConfig, _closing_mask, _partial

    pairs = [a.split("=", 1) for a in sys.argv[1:]]
    config = replace(TrackerConfig(), **{k: float(v) for k, v in pairs})
    why: Counter[str] = Counter()
    for episode in range(4):
        env = MaplessNavEnv("denv0", dynamic_speed=0.4, seed=0)
        env.reset(seed=3 + episode)
        shield = shield_for(env, None, config)
        tracker = shield.tracker
        assert tracker is not None
        rng = np.random.default_rng(episode)
        steps = 0
        for _ in range(400):
            sim = env.sim
            steps += 1
            before = tracker._centroids.copy()
            dt = None if tracker._time is None else sim.time - tracker._time
            seen = tracker.update(sim.ranges, tuple(sim.pose), sim.time)
            x, y, yaw = sim.pose
            c, s = math.cos(yaw), math.sin(yaw)
            clusters = [(int(a), int(b)) for a, b in tracker._clusters]
            cut = _partial(np.asarray(sim.ranges, dtype=np.float64), clusters)
            closing = _closing_mask(tracker._centroids, tracker._velocities, (x, y), config)
            handed = {(round(float(p[0]), 9), round(float(p[1]), 9)) for p in seen.points}
            reach = [_outline_reach(o.shape) for o in sim.world.dynamic]
            for i, r in enumerate(sim.ranges):
                if not r < config.reach or steps < 6:
                    continue
                lx, ly = r * tracker.cos[i], r * tracker.sin[i]
                world = np.array([x + c * lx - s * ly, y + s * lx + c * ly])
                gaps = np.hypot(*(sim.dynamic_positions - world).T)
                j = int(np.argmin(gaps))
                truth = sim.dynamic_velocities[j]
                towards = float(truth @ (np.array([x, y]) - sim.dynamic_positions[j]))
                if gaps[j] > reach[j] or towards < 0.0 or np.hypot(*truth) < config.min_speed:
                    continue
                if (round(float(lx), 9), round(float(ly), 9)) in handed:
                    why["handed over"] += 1
                    continue
                k = next((q for q, (a, b) in enumerate(clusters) if a <= i < b), None)
                if k is None:
                    why["in no trackable cluster (out of reach or wall-wide)"] += 1
                elif not tracker._measured[k]:
                    new = (
                        dt is None
                        or not len(before)
                        or (np.hypot(*(before - tracker._centroids[k]).T).min() > config.max_speed * dt)
                    )
                    view = "cut-off view" if cut[k] else "whole view"
                    why[f"no velocity yet: {view}, {'new track' if new else 'matched'}"] += 1
                elif np.hypot(*tracker._velocities[k]) < config.min_speed:
                    why["measured slower than min_speed"] += 1
                elif not closing[k]:
                    why["measured as moving away"] += 1
                else:
                    why["other"] += 1
            decision = shield.filter(sim.ranges, 0.25, float(rng.uniform(-0.5, 0.5)))
            action = np.array([2.0 * decision.v / 0.5 - 1.0, decision.w / 0.8], dtype=np.float32)
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset(seed=steps + 100 * episode)
                shield.reset()
                steps = 0
    total = sum(why.values())
    print(f"{dict(pairs) or 'defaults'}: {total} points of closing obstacles")
    for reason, count in why.most_common():
        print(f"  {reason}: {count} ({100.0 * count / total:.1f} %)")


if __name__ == "__main__":
    main()
