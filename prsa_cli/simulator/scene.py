"""Flat float64 arrays of a world's geometry: what the ray-casting kernels read.

Every shape is decomposed once, when a simulator is built:

* two-sided segments (``Segment`` obstacles and walls): ``seg`` rows ``[ax, ay, bx, by]``;
* convex polygons (``Box`` and ``Polygon``): their edges counter-clockwise in ``pe``,
  polygon ``q`` owning rows ``poff[q]:poff[q+1]``, with a bounding circle
  ``pbc[q] = [cx, cy, r]`` for range culling. Polygon edges are one-sided, as in
  pymunk: a ray only hits an edge whose outer side it starts on;
* circles: ``circ`` rows ``[cx, cy, r]``.

Dynamic obstacles have the same layout in body coordinates (centre at the origin)
plus an owner index; the kernels move them to the obstacle's current position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from prsa_cli.simulator.geometry import Box, Circle, DynamicObstacle, Polygon, Segment, StaticShape, Vec2

if TYPE_CHECKING:
    from prsa_cli.simulator.robot import RobotConfig

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

# layout of the ``info`` array the scanners write
INFO_D = 0  # signed distance robot centre -> nearest obstacle surface [m] (< 0 inside)
INFO_BEARING = 1  # bearing of the nearest surface point in the robot frame [rad]
INFO_D_STATIC = 2  # same distance, static obstacles and walls only [m]
INFO_QX = 3  # nearest surface point, world frame [m]
INFO_QY = 4
INFO_INSIDE = 5  # 1.0 when the centre is inside a polygon or circle
INFO_SIZE = 6

# ---- packed buffers of the one-call kernels (few arguments: numba's dispatch cost grows with each)
# float sections of ``fbuf``, in this order; int sections of ``ibuf`` after its offset header
F_SECTIONS = (
    "seg",
    "pe",
    "pbc",
    "circ",
    "dpe",
    "dpbr",
    "dcirc",
    "speed",
    "path_pts",
    "path_cum",
    "path_len",
    "s0",
    "ux",
    "uy",
    "params",
)
I_SECTIONS = ("poff", "dpoff", "dpowner", "dcowner", "path_off")
# params section
P_RANGE_MIN = 0  # [m]
P_RANGE_MAX = 1  # [m]
P_A0 = 2  # angle of beam 0 in the robot frame [rad]
P_DA = 3  # beam spacing [rad]
P_DT = 4  # control period [s]
P_RADIUS = 5  # robot footprint radius [m]
P_VMIN = 6  # [m/s]
P_VMAX = 7  # [m/s]
P_WMAX = 8  # [rad/s]
P_ACC_LIN = 9  # [m/s^2], inf when unlimited
P_ACC_ANG = 10  # [rad/s^2], inf when unlimited
N_PARAMS = 11
# state vector shared by Python and the kernels (in/out)
S_X = 0  # [m]
S_Y = 1  # [m]
S_TH = 2  # [rad]
S_T = 3  # [s]
S_V = 4  # applied linear velocity [m/s]
S_W = 5  # applied angular velocity [rad/s]
S_VCMD = 6  # commanded linear velocity [m/s]
S_WCMD = 7  # commanded angular velocity [rad/s]
S_BLOCKED = 8  # 1.0 when the last step stopped at contact
STATE_SIZE = 9


@dataclass(frozen=True)
class StaticArrays:
    """Static geometry, world coordinates [m]."""

    seg: F64  # (S, 4) two-sided segments
    pe: F64  # (E, 4) polygon edges, CCW
    poff: I64  # (P + 1,) edge offsets per polygon
    pbc: F64  # (P, 3) bounding circle per polygon
    circ: F64  # (C, 3) circles

    @property
    def n_edges(self) -> int:
        return int(self.seg.shape[0] + self.pe.shape[0])


@dataclass(frozen=True)
class DynamicArrays:
    """Dynamic obstacle shapes in body coordinates [m] and their paths."""

    pe: F64  # (E, 4) polygon edges relative to the owner's centre
    poff: I64  # (Q + 1,)
    pbr: F64  # (Q,) bounding radius
    powner: I64  # (Q,) obstacle index of each polygon
    circ: F64  # (K, 3) [0, 0, r] relative circles
    cowner: I64  # (K,) obstacle index of each circle
    path_pts: F64  # (M, 2) path polyline points of all obstacles
    path_cum: F64  # (M,) arc length at each point, 0 at each path's first point
    path_off: I64  # (D + 1,) point offsets per obstacle
    path_len: F64  # (D,) path length [m]
    s0: F64  # (D,) start arc length [m]

    @property
    def count(self) -> int:
        return int(self.path_len.shape[0])


def _arr(rows: list[list[float]], width: int) -> F64:
    return np.ascontiguousarray(np.array(rows, dtype=np.float64).reshape(-1, width))


def _poly_edges(verts: tuple[Vec2, ...]) -> list[list[float]]:
    n = len(verts)
    return [[*verts[i], *verts[(i + 1) % n]] for i in range(n)]


def _bounding_circle(verts: tuple[Vec2, ...]) -> tuple[float, float, float]:
    cx = sum(v[0] for v in verts) / len(verts)
    cy = sum(v[1] for v in verts) / len(verts)
    # pad so that rounding never culls a polygon that matters
    r = max(math.hypot(v[0] - cx, v[1] - cy) for v in verts) * (1.0 + 1e-9) + 1e-9
    return cx, cy, r


def compile_static(shapes: tuple[StaticShape, ...]) -> StaticArrays:
    """Decompose static shapes into the kernels' arrays."""
    seg: list[list[float]] = []
    pe: list[list[float]] = []
    poff = [0]
    pbc: list[list[float]] = []
    circ: list[list[float]] = []
    for s in shapes:
        if isinstance(s, Segment):
            seg.append([*s.a, *s.b])
        elif isinstance(s, Circle):
            circ.append([*s.center, s.radius])
        elif isinstance(s, Box | Polygon):
            verts = s.vertices() if isinstance(s, Box) else s.vertices
            pe.extend(_poly_edges(verts))
            poff.append(len(pe))
            pbc.append(list(_bounding_circle(verts)))
        else:  # pragma: no cover
            raise TypeError(f"unknown shape {s!r}")
    return StaticArrays(
        seg=_arr(seg, 4),
        pe=_arr(pe, 4),
        poff=np.array(poff, dtype=np.int64),
        pbc=_arr(pbc, 3),
        circ=_arr(circ, 3),
    )


@dataclass(frozen=True)
class PathArrays:
    """One obstacle's ping-pong path: polyline points [m], start arc length s0 [m]."""

    points: tuple[Vec2, ...]
    s0: float


def compile_dynamic(obstacles: tuple[DynamicObstacle, ...], paths: list[PathArrays]) -> DynamicArrays:
    """Decompose dynamic obstacles (body frame) and their precomputed paths."""
    pe: list[list[float]] = []
    poff = [0]
    pbr: list[float] = []
    powner: list[int] = []
    circ: list[list[float]] = []
    cowner: list[int] = []
    pts: list[list[float]] = []
    cum: list[float] = []
    path_off = [0]
    path_len: list[float] = []
    s0: list[float] = []
    for k, (obs, path) in enumerate(zip(obstacles, paths, strict=True)):
        shape = obs.shape
        if isinstance(shape, Circle):
            circ.append([0.0, 0.0, shape.radius])
            cowner.append(k)
        else:
            verts = Box((0.0, 0.0), shape.size, shape.angle).vertices()
            pe.extend(_poly_edges(verts))
            poff.append(len(pe))
            pbr.append(max(math.hypot(*v) for v in verts) * (1.0 + 1e-9) + 1e-9)
            powner.append(k)
        acc = 0.0
        for i, p in enumerate(path.points):
            if i > 0:
                acc += math.dist(path.points[i - 1], p)
            pts.append([p[0], p[1]])
            cum.append(acc)
        path_off.append(len(pts))
        path_len.append(acc)
        s0.append(path.s0)
    return DynamicArrays(
        pe=_arr(pe, 4),
        poff=np.array(poff, dtype=np.int64),
        pbr=np.array(pbr, dtype=np.float64),
        powner=np.array(powner, dtype=np.int64),
        circ=_arr(circ, 3),
        cowner=np.array(cowner, dtype=np.int64),
        path_pts=_arr(pts, 2),
        path_cum=np.array(cum, dtype=np.float64),
        path_off=np.array(path_off, dtype=np.int64),
        path_len=np.array(path_len, dtype=np.float64),
        s0=np.array(s0, dtype=np.float64),
    )


def kernel_params(
    robot: RobotConfig, dt: float, range_min: float, range_max: float, a0: float, da: float
) -> F64:
    """The kernels' scalar parameters (the ``P_*`` layout above): the LiDAR's range limits [m],
    its first beam and spacing [rad], ``dt`` [s], the robot's footprint [m], velocity limits
    and acceleration limits (``inf``: none)."""
    params = np.zeros(N_PARAMS)
    params[P_RANGE_MIN] = range_min
    params[P_RANGE_MAX] = range_max
    params[P_A0] = a0
    params[P_DA] = da
    params[P_DT] = dt
    params[P_RADIUS] = robot.radius
    params[P_VMIN] = robot.v_min
    params[P_VMAX] = robot.v_max
    params[P_WMAX] = robot.w_max
    params[P_ACC_LIN] = math.inf if robot.accel_lin is None else robot.accel_lin
    params[P_ACC_ANG] = math.inf if robot.accel_ang is None else robot.accel_ang
    return params


def pack(
    static: StaticArrays, dyn: DynamicArrays, speed: F64, ux: F64, uy: F64, params: F64
) -> tuple[F64, I64]:
    """Concatenate everything a kernel reads into one float64 and one int64 buffer."""
    floats = {
        "seg": static.seg,
        "pe": static.pe,
        "pbc": static.pbc,
        "circ": static.circ,
        "dpe": dyn.pe,
        "dpbr": dyn.pbr,
        "dcirc": dyn.circ,
        "speed": speed,
        "path_pts": dyn.path_pts,
        "path_cum": dyn.path_cum,
        "path_len": dyn.path_len,
        "s0": dyn.s0,
        "ux": ux,
        "uy": uy,
        "params": params,
    }
    ints = {
        "poff": static.poff,
        "dpoff": dyn.poff,
        "dpowner": dyn.powner,
        "dcowner": dyn.cowner,
        "path_off": dyn.path_off,
    }
    assert params.shape == (N_PARAMS,)
    fparts = [np.ascontiguousarray(floats[k], dtype=np.float64).ravel() for k in F_SECTIONS]
    iparts = [np.ascontiguousarray(ints[k], dtype=np.int64).ravel() for k in I_SECTIONS]
    foff = np.concatenate([[0], np.cumsum([p.size for p in fparts])])
    header = len(F_SECTIONS) + 1 + len(I_SECTIONS) + 1
    ioff = header + np.concatenate([[0], np.cumsum([p.size for p in iparts])])
    fbuf = np.concatenate(fparts) if fparts else np.zeros(0)
    ibuf = np.concatenate([foff, ioff, *iparts]).astype(np.int64)
    return np.ascontiguousarray(fbuf), np.ascontiguousarray(ibuf)


def empty_dynamic() -> DynamicArrays:
    """No dynamic obstacles."""
    return compile_dynamic((), [])
