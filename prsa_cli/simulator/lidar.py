"""2-D LiDAR: configuration, beam layout, noise, and three interchangeable scanners.

The paper's simulated sensor (section 4.2.1) has a 190 deg field of view at 1 deg
resolution (190 beams) and an 8 m range; the real robot's SLAMTEC S1 has 190 deg at
0.26 deg (``LidarConfig(n_beams=730)``).

Scanners, all with the same semantics (pymunk's ``segment_query_first``):

* ``numba`` (default, :mod:`prsa_cli.simulator._kernels`): one compiled call per step
  with range and angular culling;
* ``numpy`` (:func:`scan_numpy`): vectorised over beams x candidate edges, with range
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

from prsa_cli.simulator.scene import (
    INFO_BEARING,
    INFO_D,
    INFO_D_STATIC,
    INFO_INSIDE,
    INFO_QX,
    INFO_QY,
    INFO_SIZE,
)
from prsa_cli.simulator.geometry import Pose
from prsa_cli.simulator.scene import DynamicArrays, StaticArrays  # noqa: I001

F64 = NDArray[np.float64]

__all__ = ["LidarConfig", "apply_noise", "beam_angles", "scan_numpy", "scan_pymunk"]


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


def place_dynamic_numpy(dyn: DynamicArrays, pos: F64) -> tuple[F64, F64, F64]:
    """World-frame dynamic polygon edges, bounding circles and circles for positions ``pos``."""
    off = pos[dyn.powner]  # (Q, 2)
    counts = np.diff(dyn.poff)
    edge_off = np.repeat(off, counts, axis=0)
    pe = dyn.pe + np.hstack([edge_off, edge_off])
    pbc = np.column_stack([off, dyn.pbr]) if dyn.pbr.size else np.zeros((0, 3))
    circ = dyn.circ.copy()
    if circ.size:
        circ[:, :2] += pos[dyn.cowner]
    return pe, pbc, circ


def _seg_dist(px: float, py: float, s: F64) -> tuple[F64, F64, F64]:
    ax, ay, bx, by = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
    ex, ey = bx - ax, by - ay
    l2 = ex * ex + ey * ey
    u = np.clip(((px - ax) * ex + (py - ay) * ey) / np.where(l2 > 0.0, l2, 1.0), 0.0, 1.0)
    qx, qy = ax + u * ex, ay + u * ey
    return np.hypot(px - qx, py - qy), qx, qy


def _group(
    px: float, py: float, rmax: float, seg: F64, pe: F64, poff: NDArray[np.int64], circ: F64
) -> tuple[float, tuple[float, float], bool, F64, F64]:
    """Nearest surface of one group of shapes, and its beam candidates (range-culled)."""
    best = math.inf
    q = (px, py)
    inside_any = False
    cand = [np.zeros((0, 4))]
    cand_circ = np.zeros((0, 3))
    if seg.shape[0]:
        d, qx, qy = _seg_dist(px, py, seg)
        k = int(np.argmin(d))
        best, q = float(d[k]), (float(qx[k]), float(qy[k]))
        cand.append(seg[d < rmax])
    if pe.shape[0]:
        d, qx, qy = _seg_dist(px, py, pe)
        cross = (pe[:, 2] - pe[:, 0]) * (py - pe[:, 1]) - (pe[:, 3] - pe[:, 1]) * (px - pe[:, 0])
        starts = poff[:-1]
        dmin = np.minimum.reduceat(d, starts)
        inside = np.logical_and.reduceat(cross > 0.0, starts)
        signed = np.where(inside, -dmin, dmin)
        inside_any = bool(inside.any())
        k = int(np.argmin(signed))
        if signed[k] < best:
            e = int(starts[k] + np.argmin(d[starts[k] : poff[k + 1]]))
            best, q = float(signed[k]), (float(qx[e]), float(qy[e]))
        cand.append(pe[(cross <= 0.0) & (d < rmax)])  # one-sided edges
    if circ.shape[0]:
        ox, oy = circ[:, 0] - px, circ[:, 1] - py
        dc = np.hypot(ox, oy)
        d = dc - circ[:, 2]
        inside_any = inside_any or bool((d <= 0.0).any())
        k = int(np.argmin(d))
        if d[k] < best:
            s = circ[k, 2] / dc[k] if dc[k] > 0.0 else 0.0
            best, q = float(d[k]), (float(circ[k, 0] - ox[k] * s), float(circ[k, 1] - oy[k] * s))
        cand_circ = circ[(d > 0.0) & (d < rmax)]
    return best, q, inside_any, np.vstack(cand), cand_circ


def scan_numpy(
    pose: Pose,
    cfg: LidarConfig,
    static: StaticArrays,
    dyn_pe: F64,
    dyn_poff: NDArray[np.int64],
    dyn_pbc: F64,
    dyn_circ: F64,
    angles: F64 | None = None,
) -> tuple[F64, F64]:
    """Vectorised scan: returns (ranges (n,), info (INFO_SIZE,)) with the kernels' semantics.

    ``dyn_*`` are world-frame dynamic shapes (see :func:`place_dynamic_numpy`);
    ``dyn_pbc`` is accepted for symmetry with the kernel and not needed here.
    """
    px, py, th = pose
    ang = (beam_angles(cfg) if angles is None else angles) + th
    dx, dy = np.cos(ang), np.sin(ang)
    rmax = cfg.range_max
    s_best, s_q, s_in, s_seg, s_circ = _group(px, py, rmax, static.seg, static.pe, static.poff, static.circ)
    d_best, d_q, d_in, d_seg, d_circ = _group(px, py, rmax, np.zeros((0, 4)), dyn_pe, dyn_poff, dyn_circ)
    best, qbest = (s_best, s_q) if s_best <= d_best else (d_best, d_q)
    segs = np.vstack([s_seg, d_seg])
    circs = np.vstack([s_circ, d_circ])
    ranges = np.full(cfg.n_beams, rmax)
    if segs.shape[0]:
        ex, ey = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
        wx, wy = segs[:, 0] - px, segs[:, 1] - py
        den = dx[:, None] * ey[None, :] - dy[:, None] * ex[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex)[None, :] / den
            s = (wx[None, :] * dy[:, None] - wy[None, :] * dx[:, None]) / den
        ok = (den != 0.0) & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
        ranges = np.minimum(ranges, np.where(ok, t, np.inf).min(axis=1))
    if circs.shape[0]:
        ox, oy = circs[:, 0] - px, circs[:, 1] - py
        b = dx[:, None] * ox[None, :] + dy[:, None] * oy[None, :]
        c = ox * ox + oy * oy - circs[:, 2] ** 2
        disc = b * b - c[None, :]
        t = b - np.sqrt(np.maximum(disc, 0.0))
        t = np.where((disc >= 0.0) & (b > 0.0) & (t >= 0.0), t, np.inf)
        ranges = np.minimum(ranges, t.min(axis=1))
    if s_in or d_in:  # pymunk: a query that starts inside a shape hits it at distance 0
        ranges[:] = 0.0
    np.maximum(ranges, cfg.range_min, out=ranges)
    info = np.zeros(INFO_SIZE)
    info[INFO_D] = best
    info[INFO_D_STATIC] = s_best
    info[INFO_QX], info[INFO_QY] = qbest
    info[INFO_INSIDE] = 1.0 if (s_in or d_in) else 0.0
    if math.isfinite(best):
        bearing = math.atan2(qbest[1] - py, qbest[0] - px) - th
        info[INFO_BEARING] = (bearing + math.pi) % (2.0 * math.pi) - math.pi
    return ranges, info


# --------------------------------------------------------------------------- pymunk


def scan_pymunk(
    space: pymunk.Space, pose: Pose, cfg: LidarConfig, shape_filter: pymunk.ShapeFilter, angles: F64 | None = None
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
