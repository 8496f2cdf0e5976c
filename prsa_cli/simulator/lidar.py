"""2-D LiDAR: configuration, beam layout, noise, and three interchangeable scanners.

The paper's simulated sensor (section 4.2.1) has a 190 deg field of view at 1 deg
resolution (190 beams) and an 8 m range; the real robot's SLAMTEC S1 has 190 deg at
0.26 deg (``LidarConfig(n_beams=730)``).

Scanners, all with the same semantics (pymunk's ``segment_query_first``):

* ``numba`` (default, :mod:`prsa_cli.simulator._kernels`): one compiled call per step
  with range and angular culling;
* ``numpy`` (:class:`NumpyScanner`): vectorised over beams x candidate edges, with range
  culling; the fallback when numba is unavailable;
* ``pymunk`` (:func:`scan_pymunk`): one ``segment_query_first`` per beam, the oracle
  and the naive reference of ``prsa bench sim``.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from prsa_cli.simulator.geometry import Pose
from prsa_cli.simulator.scene import (
    INFO_BEARING,
    INFO_D,
    INFO_D_STATIC,
    INFO_INSIDE,
    INFO_QX,
    INFO_QY,
    DynamicArrays,
    StaticArrays,
)

F64 = NDArray[np.float64]

__all__ = ["LidarConfig", "NumpyScanner", "apply_noise", "beam_angles", "scan_pymunk"]


class LidarConfig(BaseModel):
    """A planar scanning range finder mounted at the robot centre, facing forward."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_beams: int = Field(190, ge=1, le=100_000, description="number of beams")
    fov_deg: float = Field(190.0, gt=0.0, le=360.0, description="field of view [deg]")
    range_min: float = Field(0.15, ge=0.0, description="L_min [m]: closer returns read range_min")
    range_max: float = Field(8.0, gt=0.0, description="L_max [m]: no return reads range_max")
    noise_std: float = Field(0.0, ge=0.0, description="std of Gaussian range noise [m]")
    dropout: float = Field(0.0, ge=0.0, le=1.0, description="probability a beam returns nothing")

    @model_validator(mode="after")
    def _check(self) -> LidarConfig:
        if self.range_min >= self.range_max:
            raise ValueError(f"range_min ({self.range_min}) must be below range_max ({self.range_max})")
        return self

    @property
    def fov(self) -> float:
        """Field of view [rad]."""
        return math.radians(self.fov_deg)

    @property
    def spacing(self) -> float:
        """Angle between neighbouring beams [rad]."""
        return self.fov / self.n_beams


def beam_angles(cfg: LidarConfig) -> F64:
    """Beam angles [rad] in the robot frame: index 0 rightmost, increasing CCW.

    Beam i sits at -fov/2 + (i + 0.5) * fov / n.
    """
    fov = cfg.fov
    return -0.5 * fov + (np.arange(cfg.n_beams, dtype=np.float64) + 0.5) * (fov / cfg.n_beams)


def apply_noise(ranges: F64, cfg: LidarConfig, rng: np.random.Generator) -> None:
    """Add seeded sensor noise to ``ranges`` in place.

    Gaussian noise (``noise_std``) perturbs beams that hit something and the result
    is clipped to [range_min, range_max]; a beam that hits nothing stays at range_max.
    Each beam then drops out with probability ``dropout`` and reads range_max, as a
    real scanner reports a lost return. The number of draws is fixed (n or 2n per
    scan), so the random stream never depends on the scene.
    """
    if cfg.noise_std > 0.0:
        noise = rng.normal(0.0, cfg.noise_std, ranges.shape[0])
        hit = ranges < cfg.range_max
        np.add(ranges, noise, out=ranges, where=hit)
        np.clip(ranges, cfg.range_min, cfg.range_max, out=ranges)
    if cfg.dropout > 0.0:
        ranges[rng.random(ranges.shape[0]) < cfg.dropout] = cfg.range_max


# --------------------------------------------------------------------------- numpy


class NumpyScanner:
    """Vectorised scanner with the kernels' semantics (the fallback and the bench's middle ground).

    Range culling only: beams x candidate edges are intersected as dense matrices,
    which is what numpy does well; angular culling per edge would be a Python loop.
    Constant arrays are prepared once per world so that a call is ~40 numpy calls.
    """

    def __init__(self, static: StaticArrays, dyn: DynamicArrays, speed: F64, cfg: LidarConfig) -> None:
        self.cfg = cfg
        angles = beam_angles(cfg)
        self._cu, self._su = np.cos(angles), np.sin(angles)
        self._n_seg = static.seg.shape[0]
        self._static_edges = np.vstack([static.seg, static.pe])  # two-sided first, then polygon edges
        self._n_static_poly = static.poff.shape[0] - 1
        self._poff = np.concatenate([static.poff, static.poff[-1] + dyn.poff[1:]])
        self._starts = self._poff[:-1]
        self._static_circ = static.circ
        self._dyn = dyn
        self._speed = speed
        self._edge_owner = np.repeat(dyn.powner, np.diff(dyn.poff))
        # vectorised path lookup: every path's arc lengths shifted onto one increasing axis
        d = dyn.count
        self._base = np.zeros(d)
        if d:
            lengths = np.maximum(dyn.path_len, 0.0)
            self._base[1:] = np.cumsum(lengths[:-1] + 1.0)
            counts = np.diff(dyn.path_off)
            self._gcum = dyn.path_cum + np.repeat(self._base, counts)
            self._lo = dyn.path_off[:-1]
            self._hi = np.maximum(dyn.path_off[1:] - 2, self._lo)
            self._single = counts == 1

    def positions(self, t: float) -> tuple[F64, F64]:
        """Centres (D, 2) [m] and velocities (D, 2) [m/s] of the dynamic obstacles at time ``t`` [s]."""
        dyn = self._dyn
        if dyn.count == 0:
            return np.zeros((0, 2)), np.zeros((0, 2))
        length = dyn.path_len
        period = np.where(length > 0.0, 2.0 * length, 1.0)
        q = np.mod(dyn.s0 + self._speed * t, period)
        back = q > length
        sarc = np.where(back, 2.0 * length - q, q)
        j = np.searchsorted(self._gcum, sarc + self._base, side="left") - 1
        j = np.minimum(np.maximum(j, self._lo), self._hi)
        pts, cum = dyn.path_pts, dyn.path_cum
        j1 = np.where(self._single, j, j + 1)
        seg_len = cum[j1] - cum[j]
        f = np.where(seg_len > 0.0, (sarc - cum[j]) / np.where(seg_len > 0.0, seg_len, 1.0), 0.0)
        delta = pts[j1] - pts[j]
        pos = pts[j] + f[:, None] * delta
        moving = (self._speed > 0.0) & (seg_len > 0.0) & ~self._single
        scale = np.where(
            moving, np.where(back, -1.0, 1.0) * self._speed / np.where(moving, seg_len, 1.0), 0.0
        )
        return pos, delta * scale[:, None]

    def static_distance(self, x: float, y: float) -> float:
        """Signed distance [m] from (x, y) to the nearest static surface."""
        return self._nearest(x, y, self._static_edges, self._static_circ, static_only=True)[0]

    def _nearest(
        self, px: float, py: float, edges: F64, circ: F64, static_only: bool = False
    ) -> tuple[float, float, float, float, bool, F64, F64]:
        """(best, d_static, qx, qy, inside, candidate edges, candidate circles) for the given shapes."""
        rmax = self.cfg.range_max
        ax, ay, bx, by = edges[:, 0], edges[:, 1], edges[:, 2], edges[:, 3]
        ex, ey = bx - ax, by - ay
        wx, wy = px - ax, py - ay
        u = np.minimum(np.maximum((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        qx, qy = ax + u * ex, ay + u * ey
        d = np.hypot(px - qx, py - qy)
        n_seg = self._n_seg
        signed = d.copy()
        front = np.ones(d.shape[0], dtype=bool)
        inside_any = False
        n_poly = self._n_static_poly if static_only else self._starts.shape[0]
        if n_poly:
            pd = d[n_seg:]
            cross = ex[n_seg:] * wy[n_seg:] - ey[n_seg:] * wx[n_seg:]
            starts = self._starts[:n_poly]
            inside = np.logical_and.reduceat(cross > 0.0, starts)
            if inside.any():  # rare: the centre is inside a polygon
                inside_any = True
                for q in np.flatnonzero(inside).tolist():
                    lo, hi = int(self._poff[q]), int(self._poff[q + 1])
                    e = lo + int(np.argmin(pd[lo:hi]))
                    signed[n_seg + lo : n_seg + hi] = math.inf
                    signed[n_seg + e] = -pd[e]  # minus the distance to its boundary
            front[n_seg:] = cross <= 0.0  # one-sided polygon edges
        k = int(np.argmin(signed)) if signed.size else -1
        best, bqx, bqy = (float(signed[k]), float(qx[k]), float(qy[k])) if k >= 0 else (math.inf, px, py)
        n_static = self._static_edges.shape[0]
        d_static = float(signed[:n_static].min()) if n_static else math.inf
        cand = edges[front & (d < rmax)]
        cand_circ = np.zeros((0, 3))
        if circ.shape[0]:
            ox, oy = circ[:, 0] - px, circ[:, 1] - py
            dc = np.hypot(ox, oy)
            dd = dc - circ[:, 2]
            inside_any = inside_any or bool((dd <= 0.0).any())
            kc = int(np.argmin(dd))
            n_sc = self._static_circ.shape[0]
            if n_sc:
                d_static = min(d_static, float(dd[:n_sc].min()))
            if dd[kc] < best:
                sc = circ[kc, 2] / dc[kc] if dc[kc] > 0.0 else 0.0
                best, bqx, bqy = (
                    float(dd[kc]),
                    float(circ[kc, 0] - ox[kc] * sc),
                    float(circ[kc, 1] - oy[kc] * sc),
                )
            cand_circ = circ[(dd > 0.0) & (dd < rmax)]
        return best, d_static, bqx, bqy, inside_any, cand, cand_circ

    def scan(self, pose: Pose, t: float, ranges: F64, info: F64) -> tuple[F64, F64]:
        """Scan at ``pose`` with obstacles at time ``t`` into ``ranges``/``info``; returns (pos, vel)."""
        px, py, th = pose
        cfg = self.cfg
        pos, vel = self.positions(t)
        edges, circ = self._static_edges, self._static_circ
        dyn = self._dyn
        if dyn.count:
            off = pos[self._edge_owner]
            edges = np.vstack([edges, dyn.pe + np.hstack([off, off])])
            if dyn.circ.shape[0]:
                dc = dyn.circ.copy()
                dc[:, :2] += pos[dyn.cowner]
                circ = np.vstack([circ, dc])
        best, d_static, qx, qy, inside, segs, circs = self._nearest(px, py, edges, circ)
        c, s = math.cos(th), math.sin(th)
        dx = c * self._cu - s * self._su
        dy = s * self._cu + c * self._su
        out = np.full(cfg.n_beams, cfg.range_max)
        if segs.shape[0]:
            ex, ey = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
            wx, wy = segs[:, 0] - px, segs[:, 1] - py
            den = np.multiply.outer(dx, ey) - np.multiply.outer(dy, ex)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / den
                tt = (wx * ey - wy * ex) * inv
                ss = (np.multiply.outer(dy, wx) - np.multiply.outer(dx, wy)) * inv
            ok = (tt >= 0.0) & (ss >= 0.0) & (ss <= 1.0)
            np.minimum(out, np.where(ok, tt, np.inf).min(axis=1), out=out)
        if circs.shape[0]:
            ox, oy = circs[:, 0] - px, circs[:, 1] - py
            b = np.multiply.outer(dx, ox) + np.multiply.outer(dy, oy)
            disc = b * b - (ox * ox + oy * oy - circs[:, 2] ** 2)
            tt = b - np.sqrt(np.maximum(disc, 0.0))
            np.minimum(
                out, np.where((disc >= 0.0) & (b > 0.0) & (tt >= 0.0), tt, np.inf).min(axis=1), out=out
            )
        if inside:  # pymunk: a query that starts inside a shape hits it at distance 0
            out[:] = 0.0
        np.maximum(out, cfg.range_min, out=ranges)
        info[INFO_D] = best
        info[INFO_D_STATIC] = d_static
        info[INFO_QX] = qx
        info[INFO_QY] = qy
        info[INFO_INSIDE] = 1.0 if inside else 0.0
        info[INFO_BEARING] = 0.0
        if math.isfinite(best):
            bearing = math.atan2(qy - py, qx - px) - th
            info[INFO_BEARING] = (bearing + math.pi) % (2.0 * math.pi) - math.pi
        return pos, vel


# --------------------------------------------------------------------------- pymunk


def scan_pymunk(
    space: pymunk.Space,
    pose: Pose,
    cfg: LidarConfig,
    shape_filter: pymunk.ShapeFilter,
    angles: F64 | None = None,
) -> F64:
    """Naive reference scan: one ``space.segment_query_first`` per beam, clipped like the kernels."""
    px, py, th = pose
    ang = (beam_angles(cfg) if angles is None else angles) + th
    rmax = cfg.range_max
    out = np.empty(cfg.n_beams)
    query = space.segment_query_first
    for i, a in enumerate(ang.tolist()):
        hit = query((px, py), (px + rmax * math.cos(a), py + rmax * math.sin(a)), 0.0, shape_filter)
        out[i] = rmax if hit is None else hit.alpha * rmax
    return np.clip(out, cfg.range_min, rmax)
