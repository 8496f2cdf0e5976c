"""Driving one waypoint after another: the legs of a mission, one env episode each.

Shared by ``prsa mission`` (:mod:`.mission`) and the mission scenarios of ``prsa eval``
(:func:`prsa_cli.evaluation.episodes.run_scenario`). A leg that fails (collision, or out
of time) is followed by a manual intervention: the robot is placed at the leg's waypoint,
facing the next one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from prsa_cli.errors import InputError
from prsa_cli.evaluation.outcomes import with_failure

if TYPE_CHECKING:
    from prsa_cli.env.metrics import EpisodeRecord
    from prsa_cli.env.nav_env import MaplessNavEnv
    from prsa_cli.simulator.geometry import WorldSpec

WAYPOINT_CLEARANCE = 0.4  # [m] free space a waypoint needs around it: > D_COLL (0.35 m)


@dataclass(frozen=True)
class Leg:
    index: int
    start: tuple[float, float, float]  # [m, m, rad]
    goal: tuple[float, float]  # [m]
    record: EpisodeRecord
    xy: list[tuple[float, float]]
    intervention: bool  # the robot was placed at the goal afterwards (the leg failed)
    shield_interventions: int = 0  # steps of the leg whose action the safety shield replaced


def drive_legs(
    env: MaplessNavEnv, policy: Any, waypoints: Sequence[tuple[float, float]], *, seed: int = 0
) -> list[Leg]:
    """The legs of a mission in ``env`` (one episode each); see the module docstring."""
    from prsa_cli.simulator.geometry import Pose, Task

    legs: list[Leg] = []
    pose = (*waypoints[0], heading(waypoints[0], waypoints[1]))
    for i, goal in enumerate(waypoints[1:], start=1):
        obs, _ = env.reset(seed=seed + i, options={"task": Task(start=Pose(*pose), goal=goal), "task_id": i})
        policy.reset(env)
        xy = [(float(pose[0]), float(pose[1]))]
        while True:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, env))
            x, y, theta = env.sim.pose
            xy.append((float(x), float(y)))
            if terminated or truncated:
                break
        record = with_failure(info["episode_record"], policy)  # read before the next leg resets it
        failed = record.outcome != "success"
        start = (float(pose[0]), float(pose[1]), float(pose[2]))
        legs.append(Leg(i, start, goal, record, xy, failed, int(getattr(policy, "interventions", 0))))
        if failed:  # manual intervention: placed at the waypoint, facing the next one
            after = waypoints[i + 1] if i + 1 < len(waypoints) else goal
            pose = (*goal, heading(goal, after) if after != goal else float(theta))
        else:
            pose = (float(x), float(y), float(theta))
    return legs


def heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def check_waypoints(world: WorldSpec, points: Sequence[tuple[float, float]], source: str) -> None:
    """Every waypoint inside the map and at least WAYPOINT_CLEARANCE from every obstacle;
    ``source`` (e.g. ``"--waypoints on senv1"``) leads the error."""
    from prsa_cli.simulator.tasks import static_distance

    x0, y0, x1, y1 = world.bounds
    problems = []
    clearance = static_distance(world, np.asarray(points, dtype=np.float64))
    for i, ((x, y), free) in enumerate(zip(points, clearance.tolist(), strict=True)):
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            limits = f"x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}]"
            problems.append(f"waypoint {i + 1} ({x:g}, {y:g}) is off the map ({limits})")
        elif free < WAYPOINT_CLEARANCE:
            where = "inside an obstacle" if free < 0 else f"{free:.2f} m from an obstacle"
            problems.append(
                f"waypoint {i + 1} ({x:g}, {y:g}) is {where}; it needs {WAYPOINT_CLEARANCE} m of free space"
            )
    if problems:
        raise InputError(
            f"{source}: " + "; ".join(problems) + ". Fix: move them into free space; the map spans "
            f"x in [{x0:g}, {x1:g}] m and y in [{y0:g}, {y1:g}] m, and prsa worlds show WORLD_OR_MAP "
            "--out map.png draws it."
        )
