"""Navigation tasks: start pose and goal, sampled in free, reachable space.

Reachability is a grid search: the world is rasterised at :data:`GRID_RESOLUTION`,
obstacles are inflated by :data:`PATH_CLEARANCE` (the collision distance plus a
margin, so the robot centre can follow a path without triggering a collision), and
start and goal must lie in the same 8-connected free component.

Starts and goals also keep ``clearance`` from static obstacles (checked exactly) and
from the lanes that dynamic obstacles sweep (so a robot that waits at its start is
never run over, and the task list is the same whatever the obstacles' speed).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from prsa_cli.errors import input_error
from prsa_cli.simulator.geometry import Box, Circle, Polygon, Pose, Region, Task, Vec2, WorldSpec
from prsa_cli.simulator.occupancy import OccupancyGrid, rasterize, rasterize_into
from prsa_cli.simulator.simulator import D_COLL, static_arrays

__all__ = [
    "DEFAULT_CLEARANCE",
    "GRID_RESOLUTION",
    "MIN_GOAL_DISTANCE",
    "PATH_CLEARANCE",
    "Task",
    "TaskSampler",
    "check_fixed_tasks",
    "dynamic_lanes",
    "evaluation_tasks",
    "static_distance",
]

GRID_RESOLUTION = 0.05  # [m] grid of the reachability search
PATH_CLEARANCE = D_COLL + 0.05  # [m] obstacle inflation for reachability
DEFAULT_CLEARANCE = 0.5  # [m] default distance of starts and goals from obstacles
MIN_GOAL_DISTANCE = 2.0  # [m] default minimum start-goal distance (relaxed in small rooms)

_MAX_START_TRIES = 2000
_MAX_GOAL_TRIES = 400


def static_distance(world: WorldSpec, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Exact signed distance [m] from each point (N, 2) to the nearest static surface (< 0 inside)."""
    s = static_arrays(world)
    pts = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    out = np.empty(pts.shape[0])
    try:
        from prsa_cli.simulator._kernels import nearest_static_many
    except ImportError:  # pragma: no cover - numba missing
        from prsa_cli.simulator.lidar import LidarConfig, NumpyScanner
        from prsa_cli.simulator.scene import empty_dynamic

        scanner = NumpyScanner(s, empty_dynamic(), np.zeros(0), LidarConfig())
        for i, (x, y) in enumerate(pts):
            out[i] = scanner.static_distance(float(x), float(y))
        return out
    nearest_static_many(pts, s.seg, s.pe, s.poff, s.pbc, s.circ, out)
    return out


def _hull(points: list[Vec2]) -> tuple[Vec2, ...]:
    """Convex hull (Andrew's monotone chain), counter-clockwise."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return tuple(pts)

    def cross(o: Vec2, a: Vec2, b: Vec2) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Vec2] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Vec2] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return tuple(lower[:-1] + upper[:-1])


def _outline(shape: Box | Circle, center: Vec2) -> list[Vec2]:
    if isinstance(shape, Box):
        return list(Box(center, shape.size, shape.angle).vertices())
    n = 16
    r = shape.radius / math.cos(math.pi / n)  # circumscribed: contains the disc
    return [
        (center[0] + r * math.cos(2 * math.pi * k / n), center[1] + r * math.sin(2 * math.pi * k / n))
        for k in range(n)
    ]


def dynamic_lanes(world: WorldSpec) -> list[Polygon]:
    """Convex polygons covering everything the dynamic obstacles ever sweep."""
    from prsa_cli.simulator.dynamics import compute_paths

    lanes: list[Polygon] = []
    for obs, path in zip(world.dynamic, compute_paths(world), strict=True):
        pts = path.points
        legs = list(itertools.pairwise(pts)) if len(pts) > 1 else [(pts[0], pts[0])]
        for a, b in legs:
            lanes.append(Polygon(_hull(_outline(obs.shape, a) + _outline(obs.shape, b))))
    return lanes


def _region_mask(grid: OccupancyGrid, regions: tuple[Region, ...]) -> NDArray[np.bool_]:
    xs = grid.origin[0] + (np.arange(grid.cols) + 0.5) * grid.resolution
    ys = grid.origin[1] + (np.arange(grid.rows) + 0.5) * grid.resolution
    mask = np.zeros(grid.data.shape, dtype=bool)
    for reg in regions:
        mx = (xs >= reg.xmin) & (xs <= reg.xmax)
        my = (ys >= reg.ymin) & (ys <= reg.ymax)
        mask |= my[:, None] & mx[None, :]
    return mask


@dataclass(frozen=True)
class Reachability:
    """Free components of a world at the path clearance (cached per world)."""

    grid: OccupancyGrid  # static obstacles
    path_free: NDArray[np.bool_]  # free cells at PATH_CLEARANCE
    labels: NDArray[np.int32]  # components of path_free
    lanes: NDArray[np.bool_]  # cells swept by dynamic obstacles

    def label_at(self, x: float, y: float, search: int = 3) -> int:
        """Component of the free cell nearest to (x, y) within ``search`` cells (0: none)."""
        r0, c0 = self.grid.cell_of(x, y)
        best, best_d = 0, math.inf
        for dr in range(-search, search + 1):
            for dc in range(-search, search + 1):
                r, c = r0 + dr, c0 + dc
                if self.grid.inside(r, c) and self.labels[r, c] > 0 and dr * dr + dc * dc < best_d:
                    best, best_d = int(self.labels[r, c]), dr * dr + dc * dc
        return best


def reachability(world: WorldSpec, resolution: float = GRID_RESOLUTION) -> Reachability:
    """Rasterise, inflate by :data:`PATH_CLEARANCE` and label the free components of ``world``."""
    key = f"reach:{resolution!r}"
    cached = world._cache.get(key)
    if isinstance(cached, Reachability):
        return cached
    grid = rasterize(world, resolution)
    inflated = grid.inflate(PATH_CLEARANCE)
    labels = inflated.components()
    lanes = np.zeros(grid.data.shape, dtype=bool)
    if world.dynamic:
        rasterize_into(lanes, dynamic_lanes(world), resolution, grid.origin)
    reach = Reachability(grid, ~inflated.data, labels, lanes)
    world._cache[key] = reach
    return reach


class TaskSampler:
    """Draws training tasks: start and goal in the world's regions, clear and mutually reachable.

    Args:
        world: the world.
        clearance: minimum distance [m] of start and goal from static obstacles and
            dynamic lanes (must exceed ``D_COLL``).
        min_distance: wanted start-goal distance [m]; halved after repeated failures,
            so small free areas still yield tasks.
    """

    def __init__(
        self,
        world: WorldSpec,
        clearance: float = DEFAULT_CLEARANCE,
        min_distance: float = MIN_GOAL_DISTANCE,
        resolution: float = GRID_RESOLUTION,
    ) -> None:
        if not clearance > D_COLL:
            raise ValueError(f"clearance must exceed D_COLL = {D_COLL} m, got {clearance}")
        self.world = world
        self.clearance = float(clearance)
        self.min_distance = float(min_distance)
        reach = reachability(world, resolution)
        self._reach = reach
        key = f"sampler:{clearance!r}:{resolution!r}"
        cached = world._cache.get(key)
        if not isinstance(cached, tuple):
            cached = self._candidates(world, reach, clearance)
            world._cache[key] = cached
        spawn, goal, goal_lo, goal_hi = cached
        self._spawn: NDArray[np.int64] = spawn
        self._goal: NDArray[np.int64] = goal
        self._goal_lo: NDArray[np.int64] = goal_lo
        self._goal_hi: NDArray[np.int64] = goal_hi

    @staticmethod
    def _candidates(
        world: WorldSpec, reach: Reachability, clearance: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Flat indices of spawn cells, goal cells grouped by component, and each component's slice."""
        grid = reach.grid
        clear = ~grid.inflate(max(clearance, PATH_CLEARANCE)).data
        if world.dynamic:
            clear &= ~OccupancyGrid(reach.lanes, grid.resolution, grid.origin).inflate(clearance, False).data
        ok = clear & (reach.labels > 0)
        spawn = ok & _region_mask(grid, world.spawn_regions)
        goal = ok & _region_mask(grid, world.goal_regions)
        labels = reach.labels
        n_lab = int(labels.max()) + 1
        has_goal = np.bincount(labels[goal], minlength=n_lab) > 0
        spawn &= has_goal[labels]
        if not spawn.any():
            raise input_error(
                world.source,
                "spawn_regions/goal_regions",
                f"no reachable start/goal pair: no free cell of a spawn region (clearance {clearance:g} m) "
                f"connects to a goal region with paths keeping {PATH_CLEARANCE:g} m from obstacles",
                "widen the passages, move obstacles apart, or enlarge the spawn and goal regions",
            )
        gidx = np.flatnonzero(goal)
        glab = labels.ravel()[gidx]
        order = np.argsort(glab, kind="stable")
        bounds = np.searchsorted(glab[order], np.arange(n_lab + 1))
        return np.flatnonzero(spawn), gidx[order], bounds[:-1], bounds[1:]

    def _point(self, flat: int, rng: np.random.Generator) -> Vec2:
        g = self._reach.grid
        r, c = divmod(int(flat), g.cols)
        jx, jy = rng.random(2)
        return (g.origin[0] + (c + jx) * g.resolution, g.origin[1] + (r + jy) * g.resolution)

    def sample(self, rng: np.random.Generator) -> Task:
        """One task; heading uniform in [-pi, pi)."""
        labels = self._reach.labels.ravel()
        for _ in range(_MAX_START_TRIES):
            cell = int(self._spawn[rng.integers(self._spawn.size)])
            start = self._point(cell, rng)
            if static_distance(self.world, np.array(start))[0] < self.clearance:
                continue
            lab = int(labels[cell])
            lo, hi = int(self._goal_lo[lab]), int(self._goal_hi[lab])
            want = self.min_distance
            for k in range(_MAX_GOAL_TRIES):
                if k and k % 100 == 0:
                    want *= 0.5
                goal = self._point(self._goal[lo + rng.integers(hi - lo)], rng)
                if math.dist(start, goal) < want:
                    continue
                if static_distance(self.world, np.array(goal))[0] < self.clearance:
                    continue
                heading = float(rng.uniform(-math.pi, math.pi))
                return Task(Pose(start[0], start[1], heading), goal)
        raise input_error(
            self.world.source,
            "spawn_regions/goal_regions",
            "could not draw a start/goal pair with the required clearance",
            "enlarge the free space of the spawn and goal regions or lower the clearance",
        )


def _sampler(world: WorldSpec) -> TaskSampler:
    cached = world._cache.get("sampler")
    if not isinstance(cached, TaskSampler):
        cached = TaskSampler(world)
        world._cache["sampler"] = cached
    return cached


def evaluation_tasks(world: WorldSpec, n: int = 100, seed: int = 0) -> list[Task]:
    """The world's fixed evaluation tasks: its own ``tasks`` first, then seeded samples up to ``n``.

    Deterministic in (world, n, seed): every model faces the same tasks.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    tasks = list(world.tasks[:n])
    if len(tasks) < n:
        rng = np.random.default_rng(seed)
        sampler = _sampler(world)
        tasks.extend(sampler.sample(rng) for _ in range(n - len(tasks)))
    return tasks


def check_fixed_tasks(world: WorldSpec) -> None:
    """Raise :class:`InputError` for a fixed task whose start or goal is blocked or unreachable."""
    reach = reachability(world)
    x0, y0, x1, y1 = world.bounds
    for i, task in enumerate(world.tasks):
        for end, (x, y) in (("start", task.start[:2]), ("goal", task.goal)):
            field = f"tasks[{i}].{end}"
            if not (x0 <= x <= x1 and y0 <= y <= y1):
                raise input_error(
                    world.source,
                    field,
                    f"({x:g}, {y:g}) lies outside the world bounds",
                    "move it inside 'bounds'",
                )
            d = float(static_distance(world, np.array([x, y]))[0])
            if d <= 0.0:
                raise input_error(
                    world.source,
                    field,
                    f"({x:g}, {y:g}) lies inside an obstacle",
                    f"move it into free space at least {D_COLL} m (D_COLL) from obstacles",
                )
            if d <= D_COLL:
                raise input_error(
                    world.source,
                    field,
                    f"({x:g}, {y:g}) is only {d:.3f} m from an obstacle: "
                    "the robot would be in collision there",
                    f"move it at least {D_COLL} m (D_COLL) from obstacles",
                )
        ls = reach.label_at(task.start[0], task.start[1])
        lg = reach.label_at(*task.goal)
        if ls == 0 or ls != lg:
            raise input_error(
                world.source,
                f"tasks[{i}].goal",
                f"the goal ({task.goal[0]:g}, {task.goal[1]:g}) is not reachable from the start "
                f"({task.start[0]:g}, {task.start[1]:g}) with {PATH_CLEARANCE:g} m clearance",
                "move the goal into the start's free area or widen the passage between them",
            )
