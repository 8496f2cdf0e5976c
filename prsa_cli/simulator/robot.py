"""Differential-drive robot: limits and exact unicycle kinematics.

The paper's robot (section 4.2.1) drives with v in [0, 0.5] m/s and w in
[-0.8, 0.8] rad/s; the control period is the simulator's ``dt`` (0.1 s by default).
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator

from prsa_cli.simulator.geometry import Pose, wrap_angle

__all__ = ["Pose", "RobotConfig", "integrate_unicycle", "limit_command"]


class RobotConfig(BaseModel):
    """Footprint and velocity limits of the robot."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    radius: float = Field(0.3, gt=0.0, description="footprint radius [m]")
    v_max: float = Field(0.5, description="max linear velocity [m/s]")
    w_max: float = Field(0.8, gt=0.0, description="max |angular velocity| [rad/s]")
    v_min: float = Field(0.0, description="min linear velocity [m/s] (0: no reversing)")
    accel_lin: float | None = Field(None, gt=0.0, description="max |dv/dt| [m/s^2]; None: unlimited")
    accel_ang: float | None = Field(None, gt=0.0, description="max |dw/dt| [rad/s^2]; None: unlimited")

    @model_validator(mode="after")
    def _check(self) -> RobotConfig:
        if self.v_min > self.v_max:
            raise ValueError(f"v_min ({self.v_min}) must not exceed v_max ({self.v_max})")
        return self


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def limit_command(
    v_cmd: float, w_cmd: float, v_prev: float, w_prev: float, cfg: RobotConfig, dt: float
) -> tuple[float, float]:
    """Clip a velocity command to the robot's limits.

    Velocities are clipped to [v_min, v_max] x [-w_max, w_max]; with acceleration
    limits the change from the previous velocity over ``dt`` [s] is clipped too.
    A non-finite command is treated as a stop (0, 0) so that one bad action cannot
    poison the state.
    """
    if not (math.isfinite(v_cmd) and math.isfinite(w_cmd)):
        v_cmd, w_cmd = 0.0, 0.0
    v = _clip(v_cmd, cfg.v_min, cfg.v_max)
    w = _clip(w_cmd, -cfg.w_max, cfg.w_max)
    if cfg.accel_lin is not None:
        dv = cfg.accel_lin * dt
        v = _clip(v, v_prev - dv, v_prev + dv)
    if cfg.accel_ang is not None:
        dw = cfg.accel_ang * dt
        w = _clip(w, w_prev - dw, w_prev + dw)
    return v, w


def integrate_unicycle(pose: Pose, v: float, w: float, dt: float) -> Pose:
    """Exact pose after driving at constant (v [m/s], w [rad/s]) for ``dt`` [s].

    x' = v cos(theta), y' = v sin(theta), theta' = w, solved in closed form: the robot
    moves along an arc of radius v / w (a line when w = 0), whose chord has length
    v dt sinc(w dt / 2) and points along the mid-step heading theta + w dt / 2. This
    form is exact and numerically stable for every w, including w -> 0.
    """
    x, y, th = pose
    half = 0.5 * w * dt
    # sinc(half); below 1e-6 its series, whose next term is O(half^4) < 1e-24
    sinc = math.sin(half) / half if abs(half) > 1e-6 else 1.0 - half * half / 6.0
    chord = v * dt * sinc
    thm = th + half
    return Pose(x + chord * math.cos(thm), y + chord * math.sin(thm), wrap_angle(th + 2.0 * half))
