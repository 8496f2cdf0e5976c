"""Immutable shape and world descriptions.

All lengths are in metres, all angles in radians, the world frame is x right, y up.
These classes are plain data: they check their own invariants (raising ``ValueError``,
which the file loaders turn into an :class:`~prsa_cli.errors.InputError` that names the
field) and know their own geometry, but hold no simulation state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

Vec2 = tuple[float, float]


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _vec(name: str, v: Vec2) -> Vec2:
    if len(v) != 2:
        raise ValueError(f"{name} must have 2 coordinates, got {len(v)}")
    x, y = float(v[0]), float(v[1])
    if not _finite(x, y):
        raise ValueError(f"{name} must be finite, got ({x}, {y})")
    return (x, y)


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


@dataclass(frozen=True, slots=True)
class Segment:
    """A wall of zero thickness from ``a`` to ``b`` [m]. The LiDAR sees both sides."""

    a: Vec2
    b: Vec2

    def __post_init__(self) -> None:
        _set(self, "a", _vec("a", self.a))
        _set(self, "b", _vec("b", self.b))
        if math.dist(self.a, self.b) <= 1e-9:
            raise ValueError("segment end points coincide (zero length)")


@dataclass(frozen=True, slots=True)
class Box:
    """A rectangle: ``center`` [m], ``size`` = (width, height) [m], rotated by ``angle`` [rad] CCW."""

    center: Vec2
    size: Vec2
    angle: float = 0.0

    def __post_init__(self) -> None:
        _set(self, "center", _vec("center", self.center))
        _set(self, "size", _vec("size", self.size))
        _set(self, "angle", float(self.angle))
        if not _finite(self.angle):
            raise ValueError(f"angle must be finite, got {self.angle}")
        if self.size[0] <= 0.0 or self.size[1] <= 0.0:
            raise ValueError(f"size must be positive, got {self.size}")

    def vertices(self) -> tuple[Vec2, ...]:
        """The four corners, counter-clockwise [m]."""
        return box_corners(self.center, self.size, self.angle)


@dataclass(frozen=True, slots=True)
class Polygon:
    """A convex polygon. Vertices are stored counter-clockwise whatever order they are given in."""

    vertices: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        verts = tuple(_vec(f"vertices[{i}]", v) for i, v in enumerate(self.vertices))
        if len(verts) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(verts)}")
        area2 = _signed_area2(verts)
        if abs(area2) <= 1e-12:
            raise ValueError("polygon has zero area (its vertices are collinear)")
        if area2 < 0.0:
            verts = verts[::-1]
        n = len(verts)
        for i in range(n):
            (ax, ay), (bx, by), (cx, cy) = verts[i], verts[(i + 1) % n], verts[(i + 2) % n]
            if (bx - ax) * (cy - by) - (by - ay) * (cx - bx) < -1e-12:
                raise ValueError(
                    f"polygon is not convex at vertex {(i + 1) % n}; split it into convex polygons"
                )
        _set(self, "vertices", verts)


@dataclass(frozen=True, slots=True)
class Circle:
    """A disc of ``radius`` [m] around ``center`` [m]."""

    center: Vec2
    radius: float

    def __post_init__(self) -> None:
        _set(self, "center", _vec("center", self.center))
        _set(self, "radius", float(self.radius))
        if not _finite(self.radius) or self.radius <= 0.0:
            raise ValueError(f"radius must be positive and finite, got {self.radius}")


StaticShape = Segment | Box | Polygon | Circle


@dataclass(frozen=True, slots=True)
class DynamicObstacle:
    """A kinematic obstacle that shuttles back and forth at ``speed`` [m/s].

    Exactly one of ``direction`` (a unit vector: the obstacle moves along it from
    its start and reverses on contact with a wall, a static obstacle or the world
    bounds) and ``waypoints`` (the centre moves from ``shape.center`` through the
    waypoints and back, ping-pong) is given. The shape keeps its orientation.
    """

    shape: Box | Circle
    speed: float
    direction: Vec2 | None = None
    waypoints: tuple[Vec2, ...] | None = None

    def __post_init__(self) -> None:
        _set(self, "speed", float(self.speed))
        if not _finite(self.speed) or self.speed < 0.0:
            raise ValueError(f"speed must be finite and >= 0, got {self.speed}")
        if (self.direction is None) == (self.waypoints is None):
            raise ValueError("give exactly one of 'direction' and 'waypoints'")
        if self.direction is not None:
            dx, dy = _vec("direction", self.direction)
            norm = math.hypot(dx, dy)
            if norm <= 1e-12:
                raise ValueError("direction must be a non-zero vector")
            _set(self, "direction", (dx / norm, dy / norm))
        if self.waypoints is not None:
            wps = tuple(_vec(f"waypoints[{i}]", w) for i, w in enumerate(self.waypoints))
            if not wps:
                raise ValueError("waypoints must hold at least one point")
            _set(self, "waypoints", wps)

    @property
    def center(self) -> Vec2:
        return self.shape.center


@dataclass(frozen=True, slots=True)
class Region:
    """An axis-aligned rectangle [m] in which starts or goals are drawn."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float

    def __post_init__(self) -> None:
        for name in ("xmin", "ymin", "xmax", "ymax"):
            _set(self, name, float(getattr(self, name)))
        if not _finite(self.xmin, self.ymin, self.xmax, self.ymax):
            raise ValueError("region corners must be finite")
        if not (self.xmin < self.xmax and self.ymin < self.ymax):
            raise ValueError(
                "region needs xmin < xmax and ymin < ymax, "
                f"got ({self.xmin}, {self.ymin}, {self.xmax}, {self.ymax})"
            )

    @property
    def area(self) -> float:
        return (self.xmax - self.xmin) * (self.ymax - self.ymin)

    def contains(self, x: float, y: float) -> bool:
        return self.xmin <= x <= self.xmax and self.ymin <= y <= self.ymax


class Pose(NamedTuple):
    """Robot pose in the world frame: position [m] and heading ``theta`` [rad] in (-pi, pi]."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True, slots=True)
class Task:
    """A navigation task: start pose and goal position [m]."""

    start: Pose
    goal: Vec2


Bounds = tuple[float, float, float, float]


@dataclass(frozen=True)
class WorldSpec:
    """A complete world description.

    ``bounds`` = (xmin, ymin, xmax, ymax) [m] is the world's extent: walls are built
    on it when ``walls`` is true, dynamic obstacles never leave it, and it is the
    area that occupancy grids cover. ``tasks`` are fixed evaluation tasks given by
    the world file (may be empty); ``source`` says where the spec came from.
    """

    name: str
    bounds: Bounds
    walls: bool
    obstacles: tuple[StaticShape, ...] = ()
    dynamic: tuple[DynamicObstacle, ...] = ()
    spawn_regions: tuple[Region, ...] = ()
    goal_regions: tuple[Region, ...] = ()
    source: str = "<memory>"
    tasks: tuple[Task, ...] = ()
    description: str = ""
    # cached derived data, not part of equality/hash
    _cache: dict[str, object] = field(default_factory=dict, init=False, compare=False, hash=False, repr=False)

    def __post_init__(self) -> None:
        xmin, ymin, xmax, ymax = (float(v) for v in self.bounds)
        if not _finite(xmin, ymin, xmax, ymax):
            raise ValueError("bounds must be finite")
        if not (xmin < xmax and ymin < ymax):
            raise ValueError(f"bounds need xmin < xmax and ymin < ymax, got {self.bounds}")
        object.__setattr__(self, "bounds", (xmin, ymin, xmax, ymax))
        full = Region(xmin, ymin, xmax, ymax)
        if not self.spawn_regions:
            object.__setattr__(self, "spawn_regions", (full,))
        if not self.goal_regions:
            object.__setattr__(self, "goal_regions", (full,))

    @property
    def width(self) -> float:
        """Extent along x [m]."""
        return self.bounds[2] - self.bounds[0]

    @property
    def height(self) -> float:
        """Extent along y [m]."""
        return self.bounds[3] - self.bounds[1]

    def wall_segments(self) -> tuple[Segment, ...]:
        """The four boundary walls (empty when ``walls`` is false)."""
        if not self.walls:
            return ()
        x0, y0, x1, y1 = self.bounds
        return (
            Segment((x0, y0), (x1, y0)),
            Segment((x1, y0), (x1, y1)),
            Segment((x1, y1), (x0, y1)),
            Segment((x0, y1), (x0, y0)),
        )

    def static_shapes(self) -> tuple[StaticShape, ...]:
        """Obstacles plus boundary walls: everything that never moves."""
        return (*self.obstacles, *self.wall_segments())


# ---------------------------------------------------------------------------- helpers


def _signed_area2(verts: tuple[Vec2, ...]) -> float:
    s = 0.0
    n = len(verts)
    for i in range(n):
        x0, y0 = verts[i]
        x1, y1 = verts[(i + 1) % n]
        s += x0 * y1 - x1 * y0
    return s


def box_corners(center: Vec2, size: Vec2, angle: float) -> tuple[Vec2, ...]:
    """Corners of a rotated rectangle, counter-clockwise [m]."""
    cx, cy = center
    hw, hh = 0.5 * size[0], 0.5 * size[1]
    c, s = math.cos(angle), math.sin(angle)
    out = []
    for lx, ly in ((-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)):
        out.append((cx + c * lx - s * ly, cy + s * lx + c * ly))
    return tuple(out)


def shape_vertices(shape: StaticShape) -> tuple[Vec2, ...]:
    """Polygon-like vertices of a shape (segment: its two ends; circle: none)."""
    if isinstance(shape, Segment):
        return (shape.a, shape.b)
    if isinstance(shape, Box):
        return shape.vertices()
    if isinstance(shape, Polygon):
        return shape.vertices
    return ()


def shape_bbox(shape: StaticShape) -> Bounds:
    """Axis-aligned bounding box (xmin, ymin, xmax, ymax) [m]."""
    if isinstance(shape, Circle):
        cx, cy = shape.center
        r = shape.radius
        return (cx - r, cy - r, cx + r, cy + r)
    verts = shape_vertices(shape)
    xs = [v[0] for v in verts]
    ys = [v[1] for v in verts]
    return (min(xs), min(ys), max(xs), max(ys))


def translate(shape: Box | Circle, center: Vec2) -> Box | Circle:
    """The same shape moved so that its centre is ``center``."""
    if isinstance(shape, Circle):
        return Circle(center, shape.radius)
    return Box(center, shape.size, shape.angle)


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    r = (a + math.pi) % (2.0 * math.pi)
    if r <= 0.0:
        r += 2.0 * math.pi
    return r - math.pi


def shape_kind(shape: StaticShape) -> str:
    """The world-file ``type`` name of a shape."""
    return type(shape).__name__.lower()
