"""How much of the shield's collision rate in a dynamic world is perception: the shield run with
its scan tracker replaced by an oracle that reads the simulator's true obstacles. docs/safety.md
quotes it for denv0 D2.

    python docs/safety/oracle_shield.py prsa-s0 denv0@0.4 20 --oracle seen
    python docs/safety/oracle_shield.py prsa-s0 denv0@0.4 20 --oracle all

``--oracle seen``: a perfect tracker of what the LiDAR's field has shown. Each moving obstacle
any part of which is inside the field (190°, within the tracker's reach) is handed to the shield
as points on its true outline, with its true velocity; once it has left the field, it is
extrapolated at the velocity it had when last seen, for the tracker's ``memory``. ``--oracle
all``: every moving obstacle's true outline and velocity, all round the robot, all the time.
Both keep the tracker's rule for what is handed over (at least ``min_speed``, not moving away),
and the static scan is the shield's as always. Episodes are the scenario's fixed tasks (task
seed 0, or ``--task-seed``), run as ``prsa eval --model`` runs them.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from typing import Any

import numpy as np

OUTLINE_SPACING = 0.05  # [m] between the points put on an obstacle's outline


def outline(shape: Any) -> np.ndarray:
    """(k, 2) [m] points on a Box's or Circle's outline, relative to its centre."""
    from prsa_cli.simulator.geometry import Circle

    if isinstance(shape, Circle):
        n = max(8, math.ceil(2.0 * math.pi * shape.radius / OUTLINE_SPACING))
        a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        return np.stack([shape.radius * np.cos(a), shape.radius * np.sin(a)], axis=1)
    w, h = shape.size
    corners = np.array([(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)])
    points = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = max(2, math.ceil(float(np.hypot(*(b - a))) / OUTLINE_SPACING))
        points.append(a + (b - a) * np.linspace(0.0, 1.0, n, endpoint=False)[:, None])
    local = np.concatenate(points)
    c, s = math.cos(shape.angle), math.sin(shape.angle)
    return local @ np.array([[c, s], [-s, c]])


class OracleTracker:
    """Stands in for :class:`~prsa_cli.safety.obstacle_tracking.MovingObstacleTracker` (same ``update``)."""

    def __init__(self, env: Any, mode: str, half_fov: float) -> None:
        from prsa_cli.safety.obstacle_tracking import TrackerConfig

        self.env, self.mode, self.half_fov = env, mode, half_fov
        self.config = TrackerConfig()
        self.outlines = [outline(o.shape) for o in env.sim.world.dynamic]
        self.reset()

    def reset(self) -> None:
        self._last: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}  # centre, velocity, time seen

    def update(self, ranges: np.ndarray, pose: tuple[float, float, float], time: float) -> Any:
        from prsa_cli.safety.obstacle_tracking import MovingPoints

        sim, cfg = self.env.sim, self.config
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        to_robot = np.array([[c, -s], [s, c]])  # world -> robot frame, applied on the right
        points, vels = [], []
        for i, (centre, vel) in enumerate(zip(sim.dynamic_positions, sim.dynamic_velocities, strict=True)):
            local = (centre + self.outlines[i] - (x, y)) @ to_robot
            bearing = np.arctan2(local[:, 1], local[:, 0])
            in_view = bool(((np.abs(bearing) <= self.half_fov) & (np.hypot(*local.T) < cfg.reach)).any())
            if self.mode == "all" or in_view:
                self._last[i] = (centre.copy(), vel.copy(), time)
                where, v = centre, vel
            elif i in self._last and time - self._last[i][2] <= cfg.memory:
                seen_at, v, t0 = self._last[i]
                where = seen_at + v * (time - t0)
            else:
                continue
            towards = np.array([x, y]) - where
            distance = max(float(np.hypot(*towards)), 1e-9)
            if float(np.hypot(*v)) < cfg.min_speed or float(v @ towards) / distance < cfg.min_closing_speed:
                continue
            pts = (where + self.outlines[i] - (x, y)) @ to_robot
            points.append(pts)
            vels.append(np.broadcast_to(v @ to_robot, pts.shape))
        if not points:
            return MovingPoints.none()
        return MovingPoints(np.concatenate(points), np.ascontiguousarray(np.concatenate(vels)))


def velocity_oracle(env: Any, which: str = "all") -> Any:
    """The scan tracker itself (its clusters, phantoms and ghosts), with each cluster's velocity
    replaced by the true velocity of the moving obstacle it belongs to (zero for static ones).
    ``which``: "partial" or "whole" views only; "static": the tracker's own velocities, zeroed for
    the clusters that belong to no moving obstacle (a perfect static/moving split)."""
    from prsa_cli.safety.obstacle_tracking import MovingObstacleTracker

    sim = env.sim
    reach = [float(np.hypot(*outline(o.shape).T).max()) + 0.05 for o in sim.world.dynamic]

    class Tracker(MovingObstacleTracker):
        def _closing(
            self, clusters: Any, ranges: Any, centroids: Any, velocities: Any, robot: Any, rotation: Any
        ) -> Any:
            from prsa_cli.safety.scan_clusters import partial_views

            centres, true = sim.dynamic_positions, sim.dynamic_velocities
            partial = partial_views(ranges, clusters)
            if which == "all":
                velocities[:] = 0.0
            for k, (a, b) in enumerate(clusters):
                if which == "static":  # a perfect static/moving split, the tracker's own velocities
                    if not self._belongs(k, clusters, ranges, robot, rotation, centres, reach):
                        velocities[k] = 0.0
                    continue
                if (which == "partial" and not partial[k]) or (which == "whole" and partial[k]):
                    continue
                c, s = rotation
                lx, ly = ranges[a:b] * self.cos[a:b], ranges[a:b] * self.sin[a:b]
                world = np.stack([robot[0] + c * lx - s * ly, robot[1] + s * lx + c * ly], axis=1)
                for i, centre in enumerate(centres):
                    if float(np.hypot(*(world - centre).T).min()) <= reach[i]:
                        velocities[k] = true[i]
                        break
            return super()._closing(clusters, ranges, centroids, velocities, robot, rotation)

        def _belongs(
            self, k: int, clusters: Any, ranges: Any, robot: Any, rotation: Any, centres: Any, reach: Any
        ) -> bool:
            a, b = clusters[k]
            c, s = rotation
            lx, ly = ranges[a:b] * self.cos[a:b], ranges[a:b] * self.sin[a:b]
            world = np.stack([robot[0] + c * lx - s * ly, robot[1] + s * lx + c * ly], axis=1)
            return any(
                float(np.hypot(*(world - centre).T).min()) <= reach[i] for i, centre in enumerate(centres)
            )

    return Tracker(np.cos(env.sim.beam_angles), np.sin(env.sim.beam_angles), compiled=False)


def main() -> None:
    from prsa_cli.agents.policy_file import load_policy_file
    from prsa_cli.evaluation.episodes import fixed_tasks, load_scenario_world, make_env, parse_envs, run_tasks
    from prsa_cli.experiments.spec import RunSpec
    from prsa_cli.policies import resolve
    from prsa_cli.safety import ShieldedPolicy, shield_for

    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("policy")
    parser.add_argument("envs", help="comma list of dynamic scenarios, as prsa eval --envs")
    parser.add_argument("episodes", type=int)
    parser.add_argument(
        "--oracle",
        choices=["seen", "all", "velocities", "velocities-partial", "velocities-whole", "velocities-static"],
        required=True,
    )
    parser.add_argument("--task-seed", type=int, default=0)
    args = parser.parse_args()
    policy = resolve(args.policy)
    spec = RunSpec.model_validate(policy.run_spec)
    for scenario in parse_envs(args.envs, spec.configuration, None):
        world = load_scenario_world(scenario)
        env = make_env(spec.configuration, world, seed=0, scenario=scenario)
        shield = shield_for(env)
        if args.oracle.startswith("velocities"):
            shield.tracker = velocity_oracle(env, args.oracle.partition("-")[2] or "all")
        else:
            shield.tracker = OracleTracker(env, args.oracle, math.radians(env.lidar.fov_deg / 2.0))  # type: ignore[assignment]
        agent = ShieldedPolicy(load_policy_file(policy, env), shield)
        episodes = run_tasks(
            env, agent, fixed_tasks(world, args.episodes, args.task_seed), seed=args.task_seed
        )
        counts = Counter(e.record.outcome for e in episodes)
        print(f"{args.policy} {scenario.label} oracle {args.oracle}: {dict(counts)}", flush=True)


if __name__ == "__main__":
    main()
