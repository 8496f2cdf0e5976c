"""A tiny independent world for closed-loop planner tests: axis-aligned boxes, exact ray casts.

It shares no code with the simulator or the planners, so a planner that reaches its
goal here does so against an independent model of the robot and the LiDAR.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

D_COLL = 0.35  # [m] collision distance, as the simulator's


@dataclass
class ToyWorld:
    boxes: np.ndarray  # (m, 4) xmin, ymin, xmax, ymax [m]
    bounds: tuple[float, float, float, float]
    n_beams: int = 190
    fov: float = math.radians(190.0)  # [rad]
    range_max: float = 8.0  # [m]
    dt: float = 0.1  # [s]
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v: float = 0.0
    w: float = 0.0
    trajectory: list[tuple[float, float]] = field(default_factory=list)

    @property
    def beam_angles(self) -> np.ndarray:
        return -self.fov / 2 + (np.arange(self.n_beams) + 0.5) * self.fov / self.n_beams

    def scan(self) -> np.ndarray:
        x, y, th = self.pose
        ang = th + self.beam_angles
        dx, dy = np.cos(ang)[:, None], np.sin(ang)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            tx1 = (self.boxes[None, :, 0] - x) / dx
            tx2 = (self.boxes[None, :, 2] - x) / dx
            ty1 = (self.boxes[None, :, 1] - y) / dy
            ty2 = (self.boxes[None, :, 3] - y) / dy
        tmin = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
        tmax = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
        hit = (tmax >= np.maximum(tmin, 0.0)) & np.isfinite(tmin)
        t: NDArray[np.float64] = np.where(hit, np.maximum(tmin, 0.0), np.inf).min(axis=1)
        return np.clip(t, 0.15, self.range_max)

    def clearance(self) -> float:
        x, y, _ = self.pose
        b = self.boxes
        dx = np.maximum(np.maximum(b[:, 0] - x, 0.0), x - b[:, 2])
        dy = np.maximum(np.maximum(b[:, 1] - y, 0.0), y - b[:, 3])
        return float(np.hypot(dx, dy).min())

    def step(self, v: float, w: float) -> None:
        x, y, th = self.pose
        if abs(w) < 1e-9:
            x, y = x + v * self.dt * math.cos(th), y + v * self.dt * math.sin(th)
        else:
            th1 = th + w * self.dt
            x += v / w * (math.sin(th1) - math.sin(th))
            y -= v / w * (math.cos(th1) - math.cos(th))
        self.pose = (x, y, math.remainder(th + w * self.dt, math.tau))
        self.v, self.w = v, w
        self.trajectory.append((x, y))

    def occupancy(self, resolution: float) -> tuple[np.ndarray, tuple[float, float]]:
        """Cells whose centre lies in a box, on a grid over the bounds: (data[row=y, col=x], origin)."""
        xmin, ymin, xmax, ymax = self.bounds
        cols = round((xmax - xmin) / resolution)
        rows = round((ymax - ymin) / resolution)
        xs = xmin + (np.arange(cols) + 0.5) * resolution
        ys = ymin + (np.arange(rows) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)
        occ = np.zeros((rows, cols), dtype=bool)
        for b in self.boxes:
            occ |= (gx >= b[0]) & (gx <= b[2]) & (gy >= b[1]) & (gy <= b[3])
        return occ, (xmin, ymin)


def room(width: float, height: float, inner: Sequence[tuple[float, float, float, float]] = ()) -> ToyWorld:
    """A walled room [0, width] x [0, height] with 0.1 m walls and extra boxes."""
    t = 0.1
    walls = [
        (0, 0, width, t),
        (0, height - t, width, height),
        (0, 0, t, height),
        (width - t, 0, width, height),
    ]
    return ToyWorld(boxes=np.array(walls + list(inner), dtype=float), bounds=(0.0, 0.0, width, height))


def u_trap_room() -> ToyWorld:
    """10 x 10 m room with a U open towards the start (x < 4): the goal lies behind its bottom."""
    t = 0.2
    u = [(4.0, 3.0, 4.0 + 3.0, 3.0 + t), (4.0, 7.0 - t, 7.0, 7.0), (7.0 - t, 3.0, 7.0, 7.0)]
    return room(10.0, 10.0, u)
