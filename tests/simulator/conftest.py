"""Shared helpers of the simulator tests: random worlds and the pymunk oracle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from prsa_cli.simulator.dynamics import PathError, compute_paths
from prsa_cli.simulator.geometry import Box, Circle, DynamicObstacle, Polygon, Segment, StaticShape, WorldSpec

# A copy of ../shared/maps (CC0 / Apache-2.0, licences alongside) is vendored, so the map
# tests run on a clean clone too and never skip.
SHARED_MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"


def random_convex(rng: np.random.Generator, cx: float, cy: float, r: float) -> Polygon:
    k = int(rng.integers(3, 8))
    angles = np.sort(rng.uniform(0, 2 * math.pi, k))
    radii = rng.uniform(0.4 * r, r, k)
    pts = [
        (cx + float(a) * math.cos(t), cy + float(a) * math.sin(t)) for a, t in zip(radii, angles, strict=True)
    ]
    from prsa_cli.simulator.tasks import _hull

    hull = _hull(pts)
    if len(hull) < 3:
        return Polygon(((cx, cy), (cx + r, cy), (cx, cy + r)))
    return Polygon(hull)


def random_world(
    seed: int, n_static: int | None = None, n_dynamic: int | None = None, walls: bool | None = None
) -> WorldSpec:
    """A random world of every shape type; dynamic obstacles only where their start is free."""
    rng = np.random.default_rng(seed)
    w, h = rng.uniform(4.0, 14.0, 2)
    bounds = (-w / 2, -h / 2, w / 2, h / 2)
    walls = bool(rng.random() < 0.8) if walls is None else walls
    shapes: list[StaticShape] = []
    for _ in range(int(rng.integers(2, 14)) if n_static is None else n_static):
        cx, cy = rng.uniform(bounds[0], bounds[2]), rng.uniform(bounds[1], bounds[3])
        kind = rng.integers(4)
        if kind == 0:
            shapes.append(
                Box((cx, cy), tuple(rng.uniform(0.1, 2.0, 2)), float(rng.uniform(-math.pi, math.pi)))
            )
        elif kind == 1:
            shapes.append(Circle((cx, cy), float(rng.uniform(0.1, 1.0))))
        elif kind == 2:
            shapes.append(random_convex(rng, cx, cy, float(rng.uniform(0.2, 1.2))))
        else:
            a = float(rng.uniform(-math.pi, math.pi))
            length = float(rng.uniform(0.3, 4.0))
            shapes.append(Segment((cx, cy), (cx + length * math.cos(a), cy + length * math.sin(a))))
    dyn: list[DynamicObstacle] = []
    for _ in range(int(rng.integers(0, 4)) if n_dynamic is None else n_dynamic):
        for _try in range(20):
            cx, cy = (
                rng.uniform(bounds[0] + 0.6, bounds[2] - 0.6),
                rng.uniform(bounds[1] + 0.6, bounds[3] - 0.6),
            )
            shape: Box | Circle
            if rng.random() < 0.5:
                shape = Circle((cx, cy), float(rng.uniform(0.15, 0.5)))
            else:
                shape = Box((cx, cy), tuple(rng.uniform(0.2, 0.8, 2)), float(rng.uniform(-math.pi, math.pi)))
            speed = float(rng.uniform(0.1, 0.6))
            if rng.random() < 0.6:
                a = float(rng.uniform(-math.pi, math.pi))
                cand = DynamicObstacle(shape, speed, direction=(math.cos(a), math.sin(a)))
            else:
                wps = tuple(
                    (cx + float(dx), cy + float(dy))
                    for dx, dy in rng.uniform(-1.5, 1.5, (int(rng.integers(1, 4)), 2))
                )
                cand = DynamicObstacle(shape, speed, waypoints=wps)
            trial = WorldSpec("trial", bounds, walls, tuple(shapes), (*dyn, cand))
            try:
                compute_paths(trial)
            except PathError:
                continue
            dyn.append(cand)
            break
    return WorldSpec(f"random{seed}", bounds, walls, tuple(shapes), tuple(dyn))


@pytest.fixture(scope="session")
def shared_maps() -> list[Path]:
    maps = sorted(SHARED_MAPS.glob("*/*.yaml"))
    assert len(maps) == 5, f"expected the 5 vendored maps under {SHARED_MAPS}, found {maps}"
    return maps


def follow_path(
    sim: object,
    path: list[tuple[float, float]],
    goal_tol: float = 0.25,
    max_steps: int = 3000,
    check: object = None,
) -> bool:
    """Scripted robot: pure pursuit along ``path`` (lookahead 0.5 m); True when the goal is reached.

    ``check(sim)`` is called after every step.
    """
    from prsa_cli.simulator.simulator import Simulator

    assert isinstance(sim, Simulator)
    pts = np.array(path)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    for _ in range(max_steps):
        x, y, th = sim.pose
        if math.dist((x, y), path[-1]) < goal_tol:
            return True
        i = int(np.argmin(np.hypot(pts[:, 0] - x, pts[:, 1] - y)))
        j = int(np.searchsorted(cum, cum[i] + 0.5))
        tx, ty = pts[min(j, len(pts) - 1)]
        err = (math.atan2(ty - y, tx - x) - th + math.pi) % (2 * math.pi) - math.pi
        v = 0.4 * max(0.0, math.cos(err)) ** 4
        sim.step(v, 2.0 * err)
        if callable(check):
            check(sim)
    return False
