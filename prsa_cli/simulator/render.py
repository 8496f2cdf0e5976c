"""Top-down RGB rendering of a world and the robot (Pillow; no matplotlib import).

Used for gymnasium's ``rgb_array`` mode (via :meth:`Simulator.render`) and for
``prsa worlds show``. The static layer of a world is drawn once per scale and
cached on the world, so a frame costs only the moving parts.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw

from prsa_cli.simulator.geometry import Box, Circle, Polygon, Segment, Task, Vec2, WorldSpec

MARGIN = 0.4  # [m] drawn around the bounds
DEFAULT_MAX_SIZE = 800  # [px] longest image side by default

BACKGROUND = (255, 255, 255)
OUTSIDE = (232, 232, 232)
OBSTACLE = (96, 96, 104)
OBSTACLE_EDGE = (40, 40, 48)
WALL = (20, 20, 20)
DYNAMIC = (235, 140, 30)
DYNAMIC_EDGE = (150, 80, 10)
DYNAMIC_PATH = (245, 195, 130)
SPAWN = (200, 220, 255)
GOAL_REGION = (210, 245, 210)
ROBOT = (40, 100, 220)
ROBOT_EDGE = (15, 45, 120)
COLLISION_RING = (220, 60, 60)
BEAM = (255, 120, 120)
BEAM_HIT = (210, 30, 30)
TRAJECTORY = (30, 70, 200)
GOAL = (20, 160, 60)
TASK_START = (40, 100, 220)


class _Frame:
    def __init__(self, world: WorldSpec, px_per_m: float) -> None:
        self.x0 = world.bounds[0] - MARGIN
        self.y1 = world.bounds[3] + MARGIN
        self.s = px_per_m
        self.w = max(1, round((world.width + 2 * MARGIN) * px_per_m))
        self.h = max(1, round((world.height + 2 * MARGIN) * px_per_m))

    def p(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.x0) * self.s, (self.y1 - y) * self.s)

    def ps(self, pts: Sequence[Vec2]) -> list[tuple[float, float]]:
        return [self.p(x, y) for x, y in pts]


def default_scale(world: WorldSpec, max_size: int = DEFAULT_MAX_SIZE) -> float:
    """Pixels per metre so that the longest side is about ``max_size`` px."""
    return max_size / (max(world.width, world.height) + 2 * MARGIN)


def _disc(d: ImageDraw.ImageDraw, f: _Frame, c: Vec2, r: float, **kw: object) -> None:
    x, y = f.p(*c)
    rp = r * f.s
    d.ellipse((x - rp, y - rp, x + rp, y + rp), **kw)  # type: ignore[arg-type]


def _background(world: WorldSpec, f: _Frame, regions: bool, paths: bool) -> Image.Image:
    key = f"render:{f.s!r}:{regions}:{paths}"
    cached = world._cache.get(key)
    if isinstance(cached, Image.Image):
        return cached.copy()
    img = Image.new("RGB", (f.w, f.h), OUTSIDE)
    d = ImageDraw.Draw(img, "RGBA")
    x0, y0, x1, y1 = world.bounds
    d.rectangle((*f.p(x0, y1), *f.p(x1, y0)), fill=BACKGROUND)
    if regions:
        for reg, color in [(r, GOAL_REGION) for r in world.goal_regions] + [
            (r, SPAWN) for r in world.spawn_regions
        ]:
            d.rectangle((*f.p(reg.xmin, reg.ymax), *f.p(reg.xmax, reg.ymin)), fill=(*color, 110))
    line = max(1, round(0.04 * f.s))
    for shape in world.obstacles:
        if isinstance(shape, Segment):
            d.line(f.ps([shape.a, shape.b]), fill=WALL, width=max(2, line))
        elif isinstance(shape, Circle):
            _disc(d, f, shape.center, shape.radius, fill=OBSTACLE, outline=OBSTACLE_EDGE)
        elif isinstance(shape, Box | Polygon):
            verts = shape.vertices() if isinstance(shape, Box) else shape.vertices
            d.polygon(
                f.ps(verts), fill=OBSTACLE, outline=OBSTACLE_EDGE if len(world.obstacles) <= 60 else None
            )
    if world.walls:
        for w in world.wall_segments():
            d.line(f.ps([w.a, w.b]), fill=WALL, width=max(3, 2 * line))
    else:  # open world: dashed outline of the bounds
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
        for a, b in itertools.pairwise(corners):
            n = max(2, int(math.dist(a, b) / 0.4))
            for k in range(0, n, 2):
                p = (a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)
                q = (a[0] + (b[0] - a[0]) * (k + 1) / n, a[1] + (b[1] - a[1]) * (k + 1) / n)
                d.line(f.ps([p, q]), fill=(150, 150, 150), width=max(1, line))
    if paths and world.dynamic:
        from prsa_cli.simulator.dynamics import compute_paths

        for path in compute_paths(world):
            if len(path.points) > 1:
                d.line(f.ps(path.points), fill=DYNAMIC_PATH, width=max(2, 2 * line))
    world._cache[key] = img.copy()
    return img


def render(
    world: WorldSpec,
    *,
    pose: Sequence[float] | None = None,
    ranges: NDArray[np.float64] | None = None,
    beam_angles: NDArray[np.float64] | None = None,
    range_max: float = 8.0,
    robot_radius: float = 0.3,
    collision_distance: float | None = 0.35,
    dynamic_positions: NDArray[np.float64] | None = None,
    goal: Vec2 | None = None,
    trajectory: NDArray[np.float64] | Sequence[Vec2] | None = None,
    tasks: Sequence[Task] = (),
    show_regions: bool = False,
    show_paths: bool = False,
    px_per_m: float | None = None,
) -> NDArray[np.uint8]:
    """Draw ``world`` and, where given, the robot, its scan, goal, trajectory and tasks.

    Returns an (H, W, 3) uint8 RGB array; y points up in the world and down in the image.
    ``dynamic_positions`` (n_dynamic, 2) places the dynamic obstacles (default: their
    start positions); ``ranges`` with ``beam_angles`` (robot frame) draws the beams.
    """
    s = px_per_m if px_per_m is not None else default_scale(world)
    f = _Frame(world, s)
    img = _background(world, f, show_regions, show_paths)
    d = ImageDraw.Draw(img, "RGBA")
    line = max(1, round(0.03 * s))
    _draw_dynamic(d, f, world, dynamic_positions)
    for task in tasks:
        _draw_task(d, f, task, line)
    if trajectory is not None:
        pts = [(float(p[0]), float(p[1])) for p in trajectory]
        if len(pts) > 1:
            d.line(f.ps(pts), fill=TRAJECTORY, width=max(2, line), joint="curve")
    if goal is not None:
        _disc(d, f, goal, 0.25, fill=(*GOAL, 90), outline=GOAL, width=max(2, line))
        gx, gy = goal
        d.line(f.ps([(gx - 0.15, gy), (gx + 0.15, gy)]), fill=GOAL, width=max(2, line))
        d.line(f.ps([(gx, gy - 0.15), (gx, gy + 0.15)]), fill=GOAL, width=max(2, line))
    if pose is not None:
        x, y, th = (float(v) for v in pose)
        if ranges is not None and beam_angles is not None:
            _draw_scan(d, f, (x, y, th), ranges, beam_angles, range_max)
        if collision_distance is not None:
            _disc(d, f, (x, y), collision_distance, outline=(*COLLISION_RING, 160), width=1)
        _disc(d, f, (x, y), robot_radius, fill=ROBOT, outline=ROBOT_EDGE, width=max(1, line))
        d.line(
            f.ps([(x, y), (x + robot_radius * math.cos(th), y + robot_radius * math.sin(th))]),
            fill=(255, 255, 255),
            width=max(2, 2 * line),
        )
    return np.asarray(img, dtype=np.uint8).copy()


def _draw_dynamic(
    d: ImageDraw.ImageDraw, f: _Frame, world: WorldSpec, positions: NDArray[np.float64] | None
) -> None:
    """The dynamic obstacles at ``positions`` (n, 2), or at their start positions."""
    for k, obs in enumerate(world.dynamic):
        c = obs.shape.center if positions is None else (float(positions[k, 0]), float(positions[k, 1]))
        if isinstance(obs.shape, Circle):
            _disc(d, f, c, obs.shape.radius, fill=DYNAMIC, outline=DYNAMIC_EDGE)
        else:
            d.polygon(
                f.ps(Box(c, obs.shape.size, obs.shape.angle).vertices()), fill=DYNAMIC, outline=DYNAMIC_EDGE
            )


def _draw_task(d: ImageDraw.ImageDraw, f: _Frame, task: Task, line: int) -> None:
    """A task's start (disc and heading) and goal (a cross)."""
    sx, sy, sth = task.start
    _disc(d, f, (sx, sy), 0.12, fill=(*TASK_START, 200))
    d.line(
        f.ps([(sx, sy), (sx + 0.3 * math.cos(sth), sy + 0.3 * math.sin(sth))]), fill=TASK_START, width=line
    )
    gx, gy = task.goal
    r = 0.12
    d.line(f.ps([(gx - r, gy - r), (gx + r, gy + r)]), fill=GOAL, width=max(2, line))
    d.line(f.ps([(gx - r, gy + r), (gx + r, gy - r)]), fill=GOAL, width=max(2, line))


def _draw_scan(
    d: ImageDraw.ImageDraw,
    f: _Frame,
    pose: tuple[float, float, float],
    ranges: NDArray[np.float64],
    beam_angles: NDArray[np.float64],
    range_max: float,
) -> None:
    """The beams (faint where they reach range_max) and their hit points."""
    x, y, th = pose
    ends = [
        (x + r * math.cos(th + a), y + r * math.sin(th + a))
        for r, a in zip(ranges.tolist(), beam_angles.tolist(), strict=True)
    ]
    hit = [r < range_max for r in ranges.tolist()]
    origin = f.p(x, y)
    for e, h in zip(ends, hit, strict=True):
        d.line([origin, f.p(*e)], fill=(*BEAM, 90 if h else 35), width=1)
    for e, h in zip(ends, hit, strict=True):
        if h:
            ex, ey = f.p(*e)
            d.rectangle((ex - 1, ey - 1, ex + 1, ey + 1), fill=BEAM_HIT)


def save_png(image: NDArray[np.uint8], path: str) -> None:
    """Write an (H, W, 3) uint8 image as PNG."""
    Image.fromarray(image, mode="RGB").save(path, format="PNG", optimize=True)
