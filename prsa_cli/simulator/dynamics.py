"""Paths of dynamic obstacles, precomputed once per world.

A dynamic obstacle moves at a constant speed along a polyline and reverses at its
ends (ping-pong), so its position is a closed-form function of time: deterministic,
cheap, and never outside the free space the path was swept through.

* ``direction`` mode: the shape is swept along +direction and -direction with exact
  exact continuous collision queries against walls and static obstacles, and
  clipped to the world bounds. The free interval, less :data:`CONTACT_MARGIN`, is
  the path; the obstacle starts at its given centre moving along +direction.
* ``waypoints`` mode: the path is ``shape.center -> waypoints...``; every leg is
  swept, and a leg that would cross a static obstacle is an error.

Exact sweep of a convex shape A translating along u against convex obstacles B:
first contact is the earliest of (vertex of A hits B along +u) and (vertex of B hits
A along -u); a disc is a ray against the other shape grown by its radius. (pymunk's
swept ``segment_query`` with a radius was tried first and found to report contact
centimetres late for motion nearly parallel to a segment, so it is not used.)
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from prsa_cli.simulator.geometry import (
    Box,
    Circle,
    DynamicObstacle,
    StaticShape,
    Vec2,
    WorldSpec,
    shape_bbox,
    shape_vertices,
)
from prsa_cli.simulator.physics import STATIC_FILTER, overlaps, static_space
from prsa_cli.simulator.scene import DynamicArrays, PathArrays

CONTACT_MARGIN = 0.02  # [m] gap kept between a dynamic obstacle and what it reverses at


class PathError(ValueError):
    """A dynamic obstacle whose path is invalid; ``index`` is its position in ``world.dynamic``."""

    def __init__(self, index: int, field: str, message: str) -> None:
        super().__init__(message)
        self.index = index
        self.field = field


def _local_vertices(shape: Box | Circle, center: Vec2) -> list[Vec2]:
    if isinstance(shape, Circle):
        return []
    return list(Box(center, shape.size, shape.angle).vertices())


def _bounds_limit(
    shape: Box | Circle, center: Vec2, u: Vec2, bounds: tuple[float, float, float, float]
) -> float:
    """How far [m] the shape can translate along unit ``u`` and stay inside ``bounds``."""
    if isinstance(shape, Circle):
        r = shape.radius
        x0, y0, x1, y1 = center[0] - r, center[1] - r, center[0] + r, center[1] + r
    else:
        vs = _local_vertices(shape, center)
        x0, y0 = min(v[0] for v in vs), min(v[1] for v in vs)
        x1, y1 = max(v[0] for v in vs), max(v[1] for v in vs)
    bx0, by0, bx1, by1 = bounds
    limit = math.inf
    if u[0] > 1e-12:
        limit = min(limit, (bx1 - x1) / u[0])
    elif u[0] < -1e-12:
        limit = min(limit, (x0 - bx0) / -u[0])
    if u[1] > 1e-12:
        limit = min(limit, (by1 - y1) / u[1])
    elif u[1] < -1e-12:
        limit = min(limit, (y0 - by0) / -u[1])
    return max(0.0, limit)


def _ray_segment(ox: float, oy: float, dx: float, dy: float, a: Vec2, b: Vec2) -> float:
    """Distance along unit (dx, dy) from (ox, oy) to segment ab (either side); inf if missed."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    den = dx * ey - dy * ex
    if den == 0.0:
        return math.inf
    wx, wy = a[0] - ox, a[1] - oy
    t = (wx * ey - wy * ex) / den
    u = (wx * dy - wy * dx) / den
    return t if t >= 0.0 and 0.0 <= u <= 1.0 else math.inf


def _ray_circle(ox: float, oy: float, dx: float, dy: float, c: Vec2, r: float) -> float:
    """Distance along unit (dx, dy) from (ox, oy) to where it enters the disc (c, r); inf if missed."""
    px, py = c[0] - ox, c[1] - oy
    b = px * dx + py * dy
    q = px * px + py * py - r * r
    if q <= 0.0:
        return 0.0  # starts touching / inside
    disc = b * b - q
    if b <= 0.0 or disc < 0.0:
        return math.inf
    return b - math.sqrt(disc)


def _edges(verts: list[Vec2] | tuple[Vec2, ...]) -> list[tuple[Vec2, Vec2]]:
    if len(verts) == 2:
        return [(verts[0], verts[1])]
    return [(verts[i], verts[(i + 1) % len(verts)]) for i in range(len(verts))]


def _offset_edges(verts: list[Vec2] | tuple[Vec2, ...], r: float) -> list[tuple[Vec2, Vec2]]:
    """Edges moved outward by r (both sides for a segment): the flat part of a Minkowski sum with a disc."""
    out = []
    for a, b in _edges(verts):
        ex, ey = b[0] - a[0], b[1] - a[1]
        n = math.hypot(ex, ey)
        nx, ny = ey / n * r, -ex / n * r
        out.append(((a[0] + nx, a[1] + ny), (b[0] + nx, b[1] + ny)))
        if len(verts) == 2:
            out.append(((a[0] - nx, a[1] - ny), (b[0] - nx, b[1] - ny)))
    return out


def _moving_disc_vs(c: Vec2, r: float, u: Vec2, obstacle: StaticShape) -> float:
    """First contact distance of the disc (c, r) translating along u with a static shape."""
    ux, uy = u
    if isinstance(obstacle, Circle):
        return _ray_circle(c[0], c[1], ux, uy, obstacle.center, obstacle.radius + r)
    verts = shape_vertices(obstacle)
    best = min(_ray_circle(c[0], c[1], ux, uy, v, r) for v in verts)
    for a, b in _offset_edges(verts, r):
        best = min(best, _ray_segment(c[0], c[1], ux, uy, a, b))
    return best


def _moving_polygon_vs(verts: list[Vec2], u: Vec2, obstacle: StaticShape) -> float:
    """First contact distance of a convex polygon translating along u with a static shape."""
    ux, uy = u
    if isinstance(obstacle, Circle):  # the disc's centre moves along -u against the polygon + disc
        cx, cy = obstacle.center
        r = obstacle.radius
        best = min(_ray_circle(cx, cy, -ux, -uy, v, r) for v in verts)
        for a, b in _offset_edges(verts, r):
            best = min(best, _ray_segment(cx, cy, -ux, -uy, a, b))
        return best
    other = shape_vertices(obstacle)
    best = math.inf
    for vx, vy in verts:  # our vertices hit their edges
        for a, b in _edges(other):
            best = min(best, _ray_segment(vx, vy, ux, uy, a, b))
    for wx, wy in other:  # their vertices hit our edges
        for a, b in _edges(verts):
            best = min(best, _ray_segment(wx, wy, -ux, -uy, a, b))
    return best


def sweep_distance(
    statics: tuple[StaticShape, ...], shape: Box | Circle, center: Vec2, u: Vec2, max_dist: float
) -> float:
    """Exact distance [m] the shape at ``center`` can move along unit ``u`` before touching a static shape.

    Continuous collision by ray casts against Minkowski sums: for convex shapes the
    first contact is a vertex of one meeting an edge of the other (discs: a ray
    against the other shape grown by the radius). Returns ``max_dist`` when
    nothing is hit within it.
    """
    if max_dist <= 0.0:
        return 0.0
    if isinstance(shape, Circle):
        r = shape.radius
        reach = (
            min(center[0], center[0] + u[0] * max_dist) - r,
            min(center[1], center[1] + u[1] * max_dist) - r,
            max(center[0], center[0] + u[0] * max_dist) + r,
            max(center[1], center[1] + u[1] * max_dist) + r,
        )
    else:
        verts0 = _local_vertices(shape, center)
        xs = [v[0] for v in verts0] + [v[0] + u[0] * max_dist for v in verts0]
        ys = [v[1] for v in verts0] + [v[1] + u[1] * max_dist for v in verts0]
        reach = (min(xs), min(ys), max(xs), max(ys))
    best = max_dist
    verts = _local_vertices(shape, center)
    for s in statics:
        x0, y0, x1, y1 = shape_bbox(s)
        if x1 < reach[0] or x0 > reach[2] or y1 < reach[1] or y0 > reach[3]:
            continue  # outside the swept bounding box
        if isinstance(shape, Circle):
            d = _moving_disc_vs(center, shape.radius, u, s)
        else:
            d = _moving_polygon_vs(verts, u, s)
        best = min(best, d)
    return best


def compute_paths(world: WorldSpec) -> list[PathArrays]:
    """The ping-pong path of every dynamic obstacle of ``world`` (cached on the world).

    Raises :class:`PathError` for an obstacle that starts overlapping a static
    shape or the outside of the bounds, or whose waypoint leg crosses a static shape.
    """
    cached = world._cache.get("paths")
    if cached is not None:
        return cached  # type: ignore[return-value]
    statics = world.static_shapes()
    space = static_space(statics)
    paths: list[PathArrays] = []
    for k, obs in enumerate(world.dynamic):
        paths.append(_path_for(k, obs, world, space, statics))
    world._cache["paths"] = paths
    return paths


def _check_inside(k: int, obs: DynamicObstacle, center: Vec2, world: WorldSpec, field: str) -> None:
    x0, y0, x1, y1 = world.bounds
    if isinstance(obs.shape, Circle):
        r = obs.shape.radius
        pts = [(center[0] - r, center[1] - r), (center[0] + r, center[1] + r)]
    else:
        pts = _local_vertices(obs.shape, center)
    if any(not (x0 <= px <= x1 and y0 <= py <= y1) for px, py in pts):
        raise PathError(
            k, field, f"the obstacle at ({center[0]:g}, {center[1]:g}) sticks out of the world bounds"
        )


def _path_for(
    k: int, obs: DynamicObstacle, world: WorldSpec, space: pymunk.Space, statics: tuple[StaticShape, ...]
) -> PathArrays:
    c = obs.shape.center
    _check_inside(k, obs, c, world, "center")
    if overlaps(space, obs.shape, c, STATIC_FILTER):
        raise PathError(
            k, "center", f"the obstacle at ({c[0]:g}, {c[1]:g}) overlaps a wall or static obstacle"
        )
    if obs.direction is not None:
        u = obs.direction
        back = (-u[0], -u[1])
        fwd_lim = _bounds_limit(obs.shape, c, u, world.bounds)
        back_lim = _bounds_limit(obs.shape, c, back, world.bounds)
        fwd = sweep_distance(statics, obs.shape, c, u, fwd_lim + CONTACT_MARGIN)
        bwd = sweep_distance(statics, obs.shape, c, back, back_lim + CONTACT_MARGIN)
        fwd = max(0.0, fwd - CONTACT_MARGIN)
        bwd = max(0.0, bwd - CONTACT_MARGIN)
        p0 = (c[0] - bwd * u[0], c[1] - bwd * u[1])
        p1 = (c[0] + fwd * u[0], c[1] + fwd * u[1])
        if fwd + bwd <= 0.0:
            return PathArrays(points=(c,), s0=0.0)
        return PathArrays(points=(p0, p1), s0=bwd)
    assert obs.waypoints is not None
    pts: list[Vec2] = [c]
    for i, w in enumerate(obs.waypoints):
        field = f"waypoints[{i}]"
        _check_inside(k, obs, w, world, field)
        a = pts[-1]
        leg = math.dist(a, w)
        if leg <= 1e-12:
            continue
        u = ((w[0] - a[0]) / leg, (w[1] - a[1]) / leg)
        free = sweep_distance(statics, obs.shape, a, u, leg)
        if free < leg - 1e-9:
            raise PathError(
                k,
                field,
                f"the leg from ({a[0]:g}, {a[1]:g}) to ({w[0]:g}, {w[1]:g}) runs into a wall or static "
                f"obstacle after {free:.3f} m",
            )
        pts.append(w)
    return PathArrays(points=tuple(pts), s0=0.0)


def positions_at(dyn: DynamicArrays, speed: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference (pure numpy/Python) positions [m] and velocities [m/s] of all obstacles at time ``t`` [s].

    The kernels compute the same closed form; this version is for tests, rendering and planners.
    """
    d = dyn.count
    pos = np.zeros((d, 2))
    vel = np.zeros((d, 2))
    for k in range(d):
        lo, hi = int(dyn.path_off[k]), int(dyn.path_off[k + 1])
        length = float(dyn.path_len[k])
        pts = dyn.path_pts[lo:hi]
        cum = dyn.path_cum[lo:hi]
        v = float(speed[k])
        if hi - lo == 1 or length <= 0.0:
            pos[k] = pts[0]
            continue
        q = (float(dyn.s0[k]) + v * t) % (2.0 * length)
        sign = 1.0
        s = q
        if q > length:
            s = 2.0 * length - q
            sign = -1.0
        j = int(np.searchsorted(cum, s, side="left")) - 1
        j = min(max(j, 0), hi - lo - 2)
        seg_len = cum[j + 1] - cum[j]
        f = (s - cum[j]) / seg_len if seg_len > 0.0 else 0.0
        pos[k] = pts[j] + f * (pts[j + 1] - pts[j])
        if v > 0.0 and seg_len > 0.0:
            vel[k] = sign * v * (pts[j + 1] - pts[j]) / seg_len
    return pos, vel
