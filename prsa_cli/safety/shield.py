"""A safety shield between any policy and the robot (paper section 6: "mandatory constraints").

Each control step the shield gets the commanded velocity (v, ω) and the current scan. It
predicts where the robot goes if it follows the command for one control period ``dt``
and then brakes to a stop at its maximum deceleration *along the same arc*; the command
is **admissible** when every predicted centre position stays at least
``collision_distance + margin`` from every scan point. An inadmissible command is
replaced by the admissible candidate closest to it in the normalised metric

    ‖((v − v_cmd) / v_max, (ω − ω_cmd) / ω_max)‖₂,

searched over a grid of (v, ω) within the robot's limits. A standing rotation (v = 0) is
always admissible for the round robot: turning in place moves no part of it closer to
anything, so the shield never leaves the robot without an action.

Assumptions (documented, not hidden): the scan is the robot's only knowledge, static
points stay where they are during the horizon, and the braking deceleration is the
robot's ``accel_lin`` (with unlimited acceleration the robot stops within the step).
Moving obstacles are not yet extrapolated here.

Units: metres, seconds, radians; scan index 0 = rightmost beam (prsa's convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from prsa_cli.simulator.simulator import D_COLL

FloatArray = NDArray[np.float64]
MIN_SPEED = 1e-6  # [m/s] below this a command moves the robot by less than a micrometre per step


@dataclass(frozen=True)
class ShieldConfig:
    collision_distance: float = D_COLL  # [m] centre-to-surface distance that counts as a collision
    margin: float = 0.05  # [m] kept on top of it
    v_samples: int = 6  # candidate linear speeds, v_min..v_max
    w_samples: int = 17  # candidate angular speeds, -w_max..w_max
    arc_samples: int = 12  # predicted positions along the horizon


@dataclass(frozen=True)
class Decision:
    v: float  # [m/s]
    w: float  # [rad/s]
    intervened: bool
    change: float  # the metric distance between the command and the decision


class SafetyShield:
    """The shield for one robot and LiDAR; :meth:`filter` is called once per control step."""

    def __init__(
        self,
        *,
        n_beams: int,
        fov_deg: float,
        v_min: float,
        v_max: float,
        w_max: float,
        dt: float,
        decel: float | None = None,
        config: ShieldConfig | None = None,
    ) -> None:
        self.config = config or ShieldConfig()
        fov = math.radians(fov_deg)
        self.angles = np.linspace(-fov / 2.0, fov / 2.0, n_beams) if n_beams > 1 else np.zeros(1)
        self.cos, self.sin = np.cos(self.angles), np.sin(self.angles)
        self.v_min, self.v_max, self.w_max, self.dt = float(v_min), float(v_max), float(w_max), float(dt)
        self.decel = None if decel is None else float(decel)
        self.clearance = self.config.collision_distance + self.config.margin
        vs = np.linspace(self.v_min, self.v_max, self.config.v_samples)
        ws = np.linspace(-self.w_max, self.w_max, self.config.w_samples)
        self.candidates = np.array([(v, w) for v in vs for w in ws], dtype=np.float64)
        self.reach = self.horizon(self.v_max) + self.clearance  # scan points farther away never matter
        self._candidate_arcs = np.stack(
            [self._arc(float(v), float(w)) if v > MIN_SPEED else np.zeros((self.config.arc_samples, 2))
             for v, w in self.candidates]
        )  # fmt: skip

    def horizon(self, v: float) -> float:
        """[m] distance travelled along the arc: one step at ``v``, then braking to a stop."""
        v = max(v, 0.0)
        braking = 0.0 if self.decel is None else v * v / (2.0 * self.decel)
        return v * self.dt + braking

    def _points(self, ranges: FloatArray) -> FloatArray:
        near = ranges < self.reach
        return np.stack([ranges[near] * self.cos[near], ranges[near] * self.sin[near]], axis=1)

    def admissible(self, v: float, w: float, points: FloatArray) -> bool:
        """Whether (v, w) keeps the predicted centre ``clearance`` away from every point."""
        if v <= MIN_SPEED or points.size == 0:
            return True  # a standing rotation (or a creep that moves nothing), or nothing within reach
        arc = self._arc(v, w)
        d2 = ((arc[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
        return bool(d2.min() >= self.clearance * self.clearance)

    def _arc(self, v: float, w: float) -> FloatArray:
        s = np.linspace(0.0, self.horizon(v), self.config.arc_samples)
        kappa = w / v
        if abs(kappa) < 1e-9:
            return np.stack([s, np.zeros_like(s)], axis=1)
        return np.stack([np.sin(kappa * s) / kappa, (1.0 - np.cos(kappa * s)) / kappa], axis=1)

    def filter(self, ranges: FloatArray, v_cmd: float, w_cmd: float) -> Decision:
        """The command if admissible, else the closest admissible candidate (see the module docstring)."""
        v_cmd = min(max(float(v_cmd), self.v_min), self.v_max)
        w_cmd = min(max(float(w_cmd), -self.w_max), self.w_max)
        points = self._points(np.asarray(ranges, dtype=np.float64))
        if self.admissible(v_cmd, w_cmd, points):
            return Decision(v_cmd, w_cmd, False, 0.0)
        scale = np.array([max(self.v_max, 1e-9), self.w_max])
        cost = (((self.candidates - (v_cmd, w_cmd)) / scale) ** 2).sum(axis=1)
        ok = self._admissible_all(points)
        if ok.any():
            i = int(np.flatnonzero(ok)[np.argmin(cost[ok])])  # the closest admissible candidate
            v, w = float(self.candidates[i, 0]), float(self.candidates[i, 1])
        else:  # unreachable while v_min <= 0 (a standing rotation is a candidate)
            v, w = max(0.0, self.v_min), w_cmd
        return Decision(v, w, True, _metric(v, w, v_cmd, w_cmd, scale))

    def _admissible_all(self, points: FloatArray) -> NDArray[np.bool_]:
        """:meth:`admissible` of every candidate at once (the compiled kernel, or numpy without numba)."""
        ok = np.empty(len(self.candidates), dtype=np.bool_)
        moving = self.candidates[:, 0] > MIN_SPEED
        try:
            from prsa_cli.safety._kernels import admissible_kernel
        except ImportError:  # numba missing: the same test, as one array expression
            d2 = ((self._candidate_arcs[:, :, None, :] - points[None, None, :, :]) ** 2).sum(axis=3)
            return np.asarray((d2.min(axis=(1, 2)) >= self.clearance**2) | ~moving)
        admissible_kernel(self._candidate_arcs, moving, np.ascontiguousarray(points), self.clearance**2, ok)
        return ok


def _metric(v: float, w: float, v_cmd: float, w_cmd: float, scale: FloatArray) -> float:
    return float(math.hypot((v - v_cmd) / scale[0], (w - w_cmd) / scale[1]))
