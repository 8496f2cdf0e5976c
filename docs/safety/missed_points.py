"""Why the tracker leaves points of closing obstacles out of what it hands the shield: the drive
of ``velocity_error.py`` (denv0 at 0.4 m/s, the robot at 0.25 m/s with random turns, shielded,
4 episodes of 400 steps), each scan point within 2 cm of a moving obstacle's outline that closes
in at ``min_speed`` or more counted once per step, by what became of it. docs/safety.md quotes it.

    python docs/safety/missed_points.py                     # the tracker's defaults
    python docs/safety/missed_points.py match_residual=0    # no outline matching (the last stop)
"""

from __future__ import annotations

import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    from velocity_error import closing_obstacle_points, drive, handed_over

    from prsa_cli.safety.obstacle_tracking import TrackerConfig, _closing_mask
    from prsa_cli.safety.scan_clusters import partial_views

    pairs = [a.split("=", 1) for a in sys.argv[1:]]
    config = replace(TrackerConfig(), **{k: float(v) for k, v in pairs})
    why: Counter[str] = Counter()
    for s in drive(config):
        tracker, sim = s.tracker, s.sim
        clusters = [(int(a), int(b)) for a, b in tracker._clusters]
        cut = partial_views(np.asarray(sim.ranges, dtype=np.float64), clusters)
        closing = _closing_mask(tracker._centroids, tracker._velocities, tuple(sim.pose[:2]), config)
        handed = handed_over(s)
        for i, (lx, ly) in closing_obstacle_points(s, config):
            if (round(lx, 9), round(ly, 9)) in handed:
                why["handed over"] += 1
                continue
            k = next((q for q, (a, b) in enumerate(clusters) if a <= i < b), None)
            if k is None:
                why["in no trackable cluster (out of reach or wall-wide)"] += 1
            elif not tracker._measured[k]:
                new = (
                    s.dt is None
                    or not len(s.before)
                    or np.hypot(*(s.before - tracker._centroids[k]).T).min() > config.max_speed * s.dt
                )
                view = "cut-off view" if cut[k] else "whole view"
                why[f"no velocity yet: {view}, {'new track' if new else 'matched'}"] += 1
            elif np.hypot(*tracker._velocities[k]) < config.min_speed:
                why["measured slower than min_speed"] += 1
            elif not closing[k]:
                why["measured as moving away"] += 1
            else:
                why["other"] += 1
    total = sum(why.values())
    print(f"{dict(pairs) or 'defaults'}: {total} points of closing obstacles")
    for reason, count in why.most_common():
        print(f"  {reason}: {count} ({100.0 * count / total:.1f} %)")


if __name__ == "__main__":
    main()
