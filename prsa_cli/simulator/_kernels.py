"""numba kernels of the simulator's hot path: dynamic obstacles, LiDAR scan, nearest obstacle.

One call of :func:`step_kernel` moves the dynamic obstacles to time ``t``, casts all
beams against static and dynamic geometry and measures the exact signed distance
from the robot centre to the nearest obstacle surface. Culling keeps it cheap:

* range culling: a shape (or a polygon's bounding circle) farther than ``range_max``
  casts no beams, and is skipped entirely once it is also farther than the nearest
  obstacle found so far;
* angular culling: a segment or circle only tests the beams inside the angular
  interval it subtends as seen from the robot.

Semantics follow pymunk's ``segment_query_first`` (the oracle in the tests): polygon
edges are one-sided (a ray only hits an edge whose outer side it starts on), walls of
type ``Segment`` are two-sided, circles are hit on entry, and a ray that starts inside
a polygon or circle hits at distance 0.

``info`` layout written by the kernels: see the ``INFO_*`` indices.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from prsa_cli.simulator.scene import (
    INFO_BEARING,
    INFO_D,
    INFO_D_STATIC,
    INFO_INSIDE,
    INFO_QX,
    INFO_QY,
    P_A0,
    P_ACC_ANG,
    P_ACC_LIN,
    P_DA,
    P_DT,
    P_RADIUS,
    P_RANGE_MAX,
    P_RANGE_MIN,
    P_VMAX,
    P_VMIN,
    P_WMAX,
    S_BLOCKED,
    S_T,
    S_TH,
    S_V,
    S_VCMD,
    S_W,
    S_WCMD,
    S_X,
    S_Y,
)

F = TypeVar("F", bound=Callable[..., Any])

TWO_PI = 2.0 * math.pi
# slack of the angular beam window [beam spacings]: the window only selects candidate
# beams, the exact ray test decides, so a wider window is always correct
_WIN_EPS = 1e-4


def _jit(fn: F) -> F:
    """``numba.njit(cache=True)``; without a writable cache directory, compile in memory."""
    import numba

    try:
        return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        warnings.warn(f"numba cache unavailable ({exc}); compiling in memory", RuntimeWarning, stacklevel=2)
        return numba.njit(cache=False, nogil=True)(fn)  # type: ignore[return-value]


@_jit
def _closest(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> tuple[float, float, float]:
    ex = bx - ax
    ey = by - ay
    l2 = ex * ex + ey * ey
    u = 0.0
    if l2 > 0.0:
        u = ((px - ax) * ex + (py - ay) * ey) / l2
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
    qx = ax + u * ex
    qy = ay + u * ey
    dx = px - qx
    dy = py - qy
    return math.sqrt(dx * dx + dy * dy), qx, qy


@_jit
def _window(lo: float, width: float, a0: float, da: float, n: int) -> tuple[int, int, int, int]:
    """Beam index ranges [i0, i1] and [j0, j1] whose angles fall in [lo, lo + width] (mod 2 pi)."""
    rel = (lo - a0) % TWO_PI
    i0 = math.ceil(rel / da - _WIN_EPS)
    i1 = math.floor((rel + width) / da + _WIN_EPS)
    if i0 < 0:
        i0 = 0
    if i1 > n - 1:
        i1 = n - 1
    rel2 = rel - TWO_PI
    j0 = math.ceil(rel2 / da - _WIN_EPS)
    j1 = math.floor((rel2 + width) / da + _WIN_EPS)
    if j0 < 0:
        j0 = 0
    if j1 > n - 1:
        j1 = n - 1
    return i0, i1, j0, j1


@_jit
def _cast_seg_range(
    px: float,
    py: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    cb: np.ndarray,
    sb: np.ndarray,
    i0: int,
    i1: int,
    ranges: np.ndarray,
) -> None:
    ex = bx - ax
    ey = by - ay
    wx = ax - px
    wy = ay - py
    for i in range(i0, i1 + 1):
        dx = cb[i]
        dy = sb[i]
        den = dx * ey - dy * ex
        if den == 0.0:
            continue
        t = (wx * ey - wy * ex) / den
        if t < 0.0 or t >= ranges[i]:
            continue
        s = (wx * dy - wy * dx) / den
        if s < 0.0 or s > 1.0:
            continue
        ranges[i] = t


@_jit
def _cast_seg(
    px: float,
    py: float,
    th: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
    dist: float,
    cb: np.ndarray,
    sb: np.ndarray,
    a0: float,
    da: float,
    ranges: np.ndarray,
) -> None:
    n = ranges.shape[0]
    if dist < 1e-12:
        _cast_seg_range(px, py, ax, ay, bx, by, cb, sb, 0, n - 1, ranges)
        return
    pa = math.atan2(ay - py, ax - px) - th
    pb = math.atan2(by - py, bx - px) - th
    span = (pb - pa + math.pi) % TWO_PI - math.pi
    if span >= 0.0:
        lo = pa
        width = span
    else:
        lo = pb
        width = -span
    if width > math.pi - 1e-9:  # robot (nearly) on the segment's line: no reliable window
        _cast_seg_range(px, py, ax, ay, bx, by, cb, sb, 0, n - 1, ranges)
        return
    i0, i1, j0, j1 = _window(lo, width, a0, da, n)
    if i0 <= i1:
        _cast_seg_range(px, py, ax, ay, bx, by, cb, sb, i0, i1, ranges)
    if j0 <= j1:
        _cast_seg_range(px, py, ax, ay, bx, by, cb, sb, j0, j1, ranges)


@_jit
def _circle_nearest(
    px: float, py: float, cx: float, cy: float, r: float
) -> tuple[float, float, float, float]:
    """Centre distance, signed surface distance and nearest surface point of a circle [m]."""
    dx = cx - px
    dy = cy - py
    dc = math.sqrt(dx * dx + dy * dy)
    if dc > 0.0:
        return dc, dc - r, cx - dx / dc * r, cy - dy / dc * r
    return dc, dc - r, cx + r, cy  # at the centre every surface point is nearest: pick one


@_jit
def _cast_circle(
    px: float,
    py: float,
    th: float,
    cx: float,
    cy: float,
    r: float,
    dc: float,
    cb: np.ndarray,
    sb: np.ndarray,
    a0: float,
    da: float,
    ranges: np.ndarray,
) -> None:
    """Entry hits of the beams on a circle; the robot centre is outside it (dc > r)."""
    n = ranges.shape[0]
    ox = cx - px
    oy = cy - py
    c = ox * ox + oy * oy - r * r
    half = math.asin(min(1.0, r / dc))
    lo = math.atan2(oy, ox) - th - half
    i0, i1, j0, j1 = _window(lo, 2.0 * half, a0, da, n)
    for k in range(2):
        lo_i = i0 if k == 0 else j0
        hi_i = i1 if k == 0 else j1
        for i in range(lo_i, hi_i + 1):
            b = ox * cb[i] + oy * sb[i]
            if b <= 0.0:
                continue
            disc = b * b - c
            if disc < 0.0:
                continue
            t = b - math.sqrt(disc)
            if 0.0 <= t < ranges[i]:
                ranges[i] = t


@_jit
def _polygon(
    px: float,
    py: float,
    th: float,
    pe: np.ndarray,
    lo: int,
    hi: int,
    ox: float,
    oy: float,
    bcx: float,
    bcy: float,
    bcr: float,
    best: float,
    range_max: float,
    cb: np.ndarray,
    sb: np.ndarray,
    a0: float,
    da: float,
    ranges: np.ndarray,
) -> tuple[float, float, float, bool]:
    """Scan one convex polygon (edges ``pe[lo:hi]`` shifted by (ox, oy)).

    Returns its signed distance (negative inside), the nearest point, and whether the
    robot centre is inside; returns ``(inf, 0, 0, False)`` when the polygon is culled.
    """
    dcx = bcx - px
    dcy = bcy - py
    dc = math.sqrt(dcx * dcx + dcy * dcy)
    lower = dc - bcr
    scan = lower < range_max
    if not scan and lower >= best:
        return math.inf, 0.0, 0.0, False
    could_be_inside = dc <= bcr
    inside = could_be_inside
    dmin = math.inf
    qx_best = 0.0
    qy_best = 0.0
    for j in range(lo, hi):
        ax = pe[j, 0] + ox
        ay = pe[j, 1] + oy
        bx = pe[j, 2] + ox
        by = pe[j, 3] + oy
        d, qx, qy = _closest(px, py, ax, ay, bx, by)
        if d < dmin:
            dmin = d
            qx_best = qx
            qy_best = qy
        cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
        if cross > 0.0:
            continue  # robot on the inner side of this edge: one-sided, no hit
        inside = False
        if scan and d < range_max:
            _cast_seg(px, py, th, ax, ay, bx, by, d, cb, sb, a0, da, ranges)
    if inside:
        return -dmin, qx_best, qy_best, True
    return dmin, qx_best, qy_best, False


@_jit
def _place_dynamic(
    t: float,
    speed: np.ndarray,
    path_pts: np.ndarray,
    path_cum: np.ndarray,
    path_off: np.ndarray,
    path_len: np.ndarray,
    s0: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
) -> None:
    """Closed-form ping-pong positions [m] and velocities [m/s] at time ``t`` [s]."""
    for k in range(path_len.shape[0]):
        lo = path_off[k]
        hi = path_off[k + 1]
        length = path_len[k]
        v = speed[k]
        vel[k, 0] = 0.0
        vel[k, 1] = 0.0
        if hi - lo == 1 or length <= 0.0:
            pos[k, 0] = path_pts[lo, 0]
            pos[k, 1] = path_pts[lo, 1]
            continue
        q = (s0[k] + v * t) % (2.0 * length)
        sign = 1.0
        s = q
        if q > length:
            s = 2.0 * length - q
            sign = -1.0
        j = lo
        while j < hi - 2 and path_cum[j + 1] < s:
            j += 1
        seg_len = path_cum[j + 1] - path_cum[j]
        f = 0.0
        if seg_len > 0.0:
            f = (s - path_cum[j]) / seg_len
        dx = path_pts[j + 1, 0] - path_pts[j, 0]
        dy = path_pts[j + 1, 1] - path_pts[j, 1]
        pos[k, 0] = path_pts[j, 0] + f * dx
        pos[k, 1] = path_pts[j, 1] + f * dy
        if v > 0.0 and seg_len > 0.0:
            vel[k, 0] = sign * v * dx / seg_len
            vel[k, 1] = sign * v * dy / seg_len


@_jit
def scan_kernel(
    px: float,
    py: float,
    th: float,
    ux: np.ndarray,
    uy: np.ndarray,
    a0: float,
    da: float,
    range_min: float,
    range_max: float,
    seg: np.ndarray,
    pe: np.ndarray,
    poff: np.ndarray,
    pbc: np.ndarray,
    circ: np.ndarray,
    dpe: np.ndarray,
    dpoff: np.ndarray,
    dpbr: np.ndarray,
    dpowner: np.ndarray,
    dcirc: np.ndarray,
    dcowner: np.ndarray,
    pos: np.ndarray,
    ranges: np.ndarray,
    info: np.ndarray,
) -> None:
    """Scan and nearest obstacle at pose (px, py, th), dynamic obstacles at ``pos``.

    ``ux, uy``: beam directions in the robot frame; ``a0``: angle of beam 0 [rad];
    ``da``: beam spacing [rad]. Writes ``ranges`` (clipped to [range_min, range_max])
    and ``info``.
    """
    n = ranges.shape[0]
    c = math.cos(th)
    s = math.sin(th)
    cb = np.empty(n)
    sb = np.empty(n)
    for i in range(n):
        cb[i] = c * ux[i] - s * uy[i]
        sb[i] = s * ux[i] + c * uy[i]
        ranges[i] = range_max
    best = math.inf
    bqx = px
    bqy = py
    inside_any = False
    # two-sided segments (walls)
    for k in range(seg.shape[0]):
        ax = seg[k, 0]
        ay = seg[k, 1]
        bx = seg[k, 2]
        by = seg[k, 3]
        d, qx, qy = _closest(px, py, ax, ay, bx, by)
        if d < best:
            best = d
            bqx = qx
            bqy = qy
        if d < range_max:
            _cast_seg(px, py, th, ax, ay, bx, by, d, cb, sb, a0, da, ranges)
    # static polygons
    for q in range(pbc.shape[0]):
        d, qx, qy, inside = _polygon(
            px,
            py,
            th,
            pe,
            poff[q],
            poff[q + 1],
            0.0,
            0.0,
            pbc[q, 0],
            pbc[q, 1],
            pbc[q, 2],
            best,
            range_max,
            cb,
            sb,
            a0,
            da,
            ranges,
        )
        inside_any = inside_any or inside
        if d < best:
            best = d
            bqx = qx
            bqy = qy
    # static circles
    for k in range(circ.shape[0]):
        cx = circ[k, 0]
        cy = circ[k, 1]
        r = circ[k, 2]
        dc, d, qx, qy = _circle_nearest(px, py, cx, cy, r)
        if d < best:
            best = d
            bqx = qx
            bqy = qy
        if d <= 0.0:
            inside_any = True
        elif d < range_max:
            _cast_circle(px, py, th, cx, cy, r, dc, cb, sb, a0, da, ranges)
    info[INFO_D_STATIC] = best
    # dynamic polygons
    for q in range(dpbr.shape[0]):
        o = dpowner[q]
        ox = pos[o, 0]
        oy = pos[o, 1]
        d, qx, qy, inside = _polygon(
            px,
            py,
            th,
            dpe,
            dpoff[q],
            dpoff[q + 1],
            ox,
            oy,
            ox,
            oy,
            dpbr[q],
            best,
            range_max,
            cb,
            sb,
            a0,
            da,
            ranges,
        )
        inside_any = inside_any or inside
        if d < best:
            best = d
            bqx = qx
            bqy = qy
    # dynamic circles
    for k in range(dcirc.shape[0]):
        o = dcowner[k]
        cx = pos[o, 0] + dcirc[k, 0]
        cy = pos[o, 1] + dcirc[k, 1]
        r = dcirc[k, 2]
        dc, d, qx, qy = _circle_nearest(px, py, cx, cy, r)
        if d < best:
            best = d
            bqx = qx
            bqy = qy
        if d <= 0.0:
            inside_any = True
        elif d < range_max:
            _cast_circle(px, py, th, cx, cy, r, dc, cb, sb, a0, da, ranges)
    if inside_any:  # pymunk: a query that starts inside a shape hits it at distance 0
        for i in range(n):
            ranges[i] = 0.0
    for i in range(n):
        if ranges[i] < range_min:
            ranges[i] = range_min
    info[INFO_D] = best
    if best < math.inf:
        b = math.atan2(bqy - py, bqx - px) - th
        info[INFO_BEARING] = (b + math.pi) % TWO_PI - math.pi
    else:
        info[INFO_BEARING] = 0.0
    info[INFO_QX] = bqx
    info[INFO_QY] = bqy
    info[INFO_INSIDE] = 1.0 if inside_any else 0.0


@_jit
def _rows(buf: np.ndarray, lo: int, hi: int, width: int) -> np.ndarray:
    return buf[lo:hi].reshape(((hi - lo) // width, width))


@_jit
def _unpack(fbuf: np.ndarray, ibuf: np.ndarray) -> tuple:  # type: ignore[type-arg]
    """Views of the sections of the packed buffers (layout: ``scene.F_SECTIONS``, ``scene.I_SECTIONS``)."""
    nf = 15
    fo = ibuf[0 : nf + 1]
    io = ibuf[nf + 1 : nf + 7]
    return (
        _rows(fbuf, fo[0], fo[1], 4),  # seg
        _rows(fbuf, fo[1], fo[2], 4),  # pe
        _rows(fbuf, fo[2], fo[3], 3),  # pbc
        _rows(fbuf, fo[3], fo[4], 3),  # circ
        _rows(fbuf, fo[4], fo[5], 4),  # dpe
        fbuf[fo[5] : fo[6]],  # dpbr
        _rows(fbuf, fo[6], fo[7], 3),  # dcirc
        fbuf[fo[7] : fo[8]],  # speed
        _rows(fbuf, fo[8], fo[9], 2),  # path_pts
        fbuf[fo[9] : fo[10]],  # path_cum
        fbuf[fo[10] : fo[11]],  # path_len
        fbuf[fo[11] : fo[12]],  # s0
        fbuf[fo[12] : fo[13]],  # ux
        fbuf[fo[13] : fo[14]],  # uy
        fbuf[fo[14] : fo[15]],  # params
        ibuf[io[0] : io[1]],  # poff
        ibuf[io[1] : io[2]],  # dpoff
        ibuf[io[2] : io[3]],  # dpowner
        ibuf[io[3] : io[4]],  # dcowner
        ibuf[io[4] : io[5]],  # path_off
    )


@_jit
def wrap(a: float) -> float:
    """Angle wrapped to (-pi, pi] [rad] (same as ``geometry.wrap_angle``)."""
    r = (a + math.pi) % TWO_PI
    if r <= 0.0:
        r += TWO_PI
    return r - math.pi


@_jit
def integrate(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle step (same closed form as ``robot.integrate_unicycle``)."""
    half = 0.5 * w * dt
    sinc = math.sin(half) / half if abs(half) > 1e-6 else 1.0 - half * half / 6.0
    chord = v * dt * sinc
    thm = th + half
    return x + chord * math.cos(thm), y + chord * math.sin(thm), wrap(th + 2.0 * half)


@_jit
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@_jit
def limit(
    v_cmd: float, w_cmd: float, v_prev: float, w_prev: float, params: np.ndarray
) -> tuple[float, float]:
    """Command limits (same rules as ``robot.limit_command``)."""
    if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
        v_cmd = 0.0
        w_cmd = 0.0
    dt = params[P_DT]
    v = _clip(v_cmd, params[P_VMIN], params[P_VMAX])
    w = _clip(w_cmd, -params[P_WMAX], params[P_WMAX])
    if math.isfinite(params[P_ACC_LIN]):
        dv = params[P_ACC_LIN] * dt
        v = _clip(v, v_prev - dv, v_prev + dv)
    if math.isfinite(params[P_ACC_ANG]):
        dw = params[P_ACC_ANG] * dt
        w = _clip(w, w_prev - dw, w_prev + dw)
    return v, w


@_jit
def _observe(
    x: float,
    y: float,
    th: float,
    t: float,
    fbuf: np.ndarray,
    ibuf: np.ndarray,
    ranges: np.ndarray,
    info: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
) -> None:
    (
        seg,
        pe,
        pbc,
        circ,
        dpe,
        dpbr,
        dcirc,
        speed,
        path_pts,
        path_cum,
        path_len,
        s0,
        ux,
        uy,
        params,
        poff,
        dpoff,
        dpowner,
        dcowner,
        path_off,
    ) = _unpack(fbuf, ibuf)
    _place_dynamic(t, speed, path_pts, path_cum, path_off, path_len, s0, pos, vel)
    scan_kernel(
        x,
        y,
        th,
        ux,
        uy,
        params[P_A0],
        params[P_DA],
        params[P_RANGE_MIN],
        params[P_RANGE_MAX],
        seg,
        pe,
        poff,
        pbc,
        circ,
        dpe,
        dpoff,
        dpbr,
        dpowner,
        dcirc,
        dcowner,
        pos,
        ranges,
        info,
    )


@_jit
def observe_kernel(
    state: np.ndarray,
    fbuf: np.ndarray,
    ibuf: np.ndarray,
    ranges: np.ndarray,
    info: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
) -> None:
    """Dynamic obstacles at ``state[S_T]``, scan and nearest obstacle at the pose in ``state``."""
    _observe(state[S_X], state[S_Y], state[S_TH], state[S_T], fbuf, ibuf, ranges, info, pos, vel)


@_jit
def _static_distance(x: float, y: float, fbuf: np.ndarray, ibuf: np.ndarray) -> float:
    u = _unpack(fbuf, ibuf)
    return nearest_static_kernel(x, y, u[0], u[1], u[15], u[2], u[3])


@_jit
def contact_fraction(
    x: float, y: float, th: float, v: float, w: float, step_len: float, fbuf: np.ndarray, ibuf: np.ndarray
) -> float:
    """Largest fraction of a step's motion that keeps the footprint out of static obstacles.

    The arc is checked at sub-steps no longer than half the radius (no tunnelling
    through thin walls), then the first contact is bisected to 2^-24 of the step.
    A robot already in contact may move only where the distance does not shrink.
    """
    params = _unpack(fbuf, ibuf)[14]
    radius = params[P_RADIUS]
    dt = params[P_DT]
    n_sub = max(1, math.ceil(step_len / (0.5 * radius)))
    lo = 0.0
    d_lo = _static_distance(x, y, fbuf, ibuf)
    for i in range(1, n_sub + 1):
        f = i / n_sub
        xi, yi, _ = integrate(x, y, th, v, w, dt * f)
        d = _static_distance(xi, yi, fbuf, ibuf)
        if d < radius and d < d_lo:
            if d_lo < radius:
                return lo
            hi = f
            for _ in range(24):
                mid = 0.5 * (lo + hi)
                xm, ym, _ = integrate(x, y, th, v, w, dt * mid)
                if _static_distance(xm, ym, fbuf, ibuf) >= radius:
                    lo = mid
                else:
                    hi = mid
            return lo
        lo = f
        d_lo = d
    return 1.0


@_jit
def step_kernel(
    state: np.ndarray,
    fbuf: np.ndarray,
    ibuf: np.ndarray,
    ranges: np.ndarray,
    info: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
) -> None:
    """One full simulator step, in place on ``state``: limits, kinematics, obstacles, scan, contact."""
    params = _unpack(fbuf, ibuf)[14]
    x0 = state[S_X]
    y0 = state[S_Y]
    th0 = state[S_TH]
    dt = params[P_DT]
    radius = params[P_RADIUS]
    v, w = limit(state[S_VCMD], state[S_WCMD], state[S_V], state[S_W], params)
    x, y, th = integrate(x0, y0, th0, v, w, dt)
    t = state[S_T] + dt
    _observe(x, y, th, t, fbuf, ibuf, ranges, info, pos, vel)
    blocked = 0.0
    step_len = abs(v) * dt
    if info[INFO_D_STATIC] < radius or step_len > 0.5 * radius:
        f = contact_fraction(x0, y0, th0, v, w, step_len, fbuf, ibuf)
        if f < 1.0:
            x, y, th = integrate(x0, y0, th0, v, w, dt * f)
            v = 0.0
            w = 0.0
            blocked = 1.0
            _observe(x, y, th, t, fbuf, ibuf, ranges, info, pos, vel)
    state[S_X] = x
    state[S_Y] = y
    state[S_TH] = th
    state[S_T] = t
    state[S_V] = v
    state[S_W] = w
    state[S_BLOCKED] = blocked


@_jit
def nearest_static_kernel(
    px: float,
    py: float,
    seg: np.ndarray,
    pe: np.ndarray,
    poff: np.ndarray,
    pbc: np.ndarray,
    circ: np.ndarray,
) -> float:
    """Signed distance [m] from (px, py) to the nearest static surface (negative inside)."""
    best = math.inf
    for k in range(seg.shape[0]):
        d, _, _ = _closest(px, py, seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3])
        if d < best:
            best = d
    for q in range(pbc.shape[0]):
        dx = pbc[q, 0] - px
        dy = pbc[q, 1] - py
        dc = math.sqrt(dx * dx + dy * dy)
        if dc - pbc[q, 2] >= best:
            continue
        inside = dc <= pbc[q, 2]
        dmin = math.inf
        for j in range(poff[q], poff[q + 1]):
            ax = pe[j, 0]
            ay = pe[j, 1]
            bx = pe[j, 2]
            by = pe[j, 3]
            d, _, _ = _closest(px, py, ax, ay, bx, by)
            if d < dmin:
                dmin = d
            if (bx - ax) * (py - ay) - (by - ay) * (px - ax) <= 0.0:
                inside = False
        if inside:
            dmin = -dmin
        if dmin < best:
            best = dmin
    for k in range(circ.shape[0]):
        dx = circ[k, 0] - px
        dy = circ[k, 1] - py
        d = math.sqrt(dx * dx + dy * dy) - circ[k, 2]
        if d < best:
            best = d
    return best


@_jit
def nearest_static_many(
    xy: np.ndarray,
    seg: np.ndarray,
    pe: np.ndarray,
    poff: np.ndarray,
    pbc: np.ndarray,
    circ: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`nearest_static_kernel` for every row of ``xy`` (N, 2)."""
    for i in range(xy.shape[0]):
        out[i] = nearest_static_kernel(xy[i, 0], xy[i, 1], seg, pe, poff, pbc, circ)
