"""Small pure functions of the navigation task: action mapping and goal state.

All angles in [rad], lengths in [m], velocities in [m/s] and [rad/s]. Scalars use
:mod:`math`, not numpy: these run once per env step and numpy scalar calls cost
about ten times more.
"""

from __future__ import annotations

import math

from prsa_cli.simulator.geometry import wrap_angle

__all__ = ["action_to_velocity", "goal_state", "velocity_to_action", "wrap_angle"]


def action_to_velocity(
    a_v: float, a_w: float, v_min: float, v_max: float, w_max: float
) -> tuple[float, float]:
    """Map a normalised action a ∈ [-1, 1]² to (v [m/s], w [rad/s]), eq. (13).

    ``w_min = -w_max``. The caller clips ``a`` to [-1, 1] first; values outside
    extrapolate linearly.
    """
    v = v_min + (1.0 + a_v) * (v_max - v_min) / 2.0  # eq. (13)
    w = -w_max + (1.0 + a_w) * (2.0 * w_max) / 2.0  # eq. (13), w_min = -w_max
    return v, w


def velocity_to_action(v: float, w: float, v_min: float, v_max: float, w_max: float) -> tuple[float, float]:
    """Inverse of :func:`action_to_velocity`: (v, w) -> a ∈ [-1, 1]² (for planners)."""
    a_v = 2.0 * (v - v_min) / (v_max - v_min) - 1.0
    a_w = w / w_max
    return a_v, a_w


def goal_state(x: float, y: float, theta: float, goal_x: float, goal_y: float) -> tuple[float, float]:
    """Distance d_g [m] and bearing φ_g [rad] ∈ (-π, π] of the goal seen from the robot.

    eq. (11): d_g = ‖p_t − p_g‖; eq. (12): φ_g = atan2(Δy, Δx) − ϑ_t, wrapped.
    φ_g > 0 means the goal is to the robot's left (counter-clockwise).
    """
    dx = goal_x - x
    dy = goal_y - y
    d_goal = math.hypot(dx, dy)  # eq. (11)
    phi_goal = wrap_angle(math.atan2(dy, dx) - theta)  # eq. (12)
    return d_goal, phi_goal
