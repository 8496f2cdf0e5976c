"""Mapless Artificial Potential Field navigation on the LiDAR scan (Khatib 1986).

It uses what the DRL agent uses, and nothing more: the scan, the goal's distance
and bearing, and the robot's limits. All forces live in the robot frame (x ahead,
y to the left) and are desired velocities, so they are measured in [m/s].

* Attraction, quadratic near the goal and conic far from it (Choset et al. 2005,
  sec. 4.1), so the pull is ``k_att * d_g`` up to ``d_att`` and constant beyond::

      F_att = k_att * min(d_g, d_att) * u_goal

* Repulsion, the Khatib form, from every beam whose obstacle is within the
  influence distance ``rho0``; ``rho`` is the clearance (range minus robot
  radius), and each beam weighs by its angular width ``dalpha`` so the gain does
  not depend on the number of beams::

      F_rep = sum_i k_rep * (1/rho_i - 1/rho0) / rho_i^2 * dalpha * (-u_i)

* Velocity from the total force F: turn towards it, ``w = k_w * angle(F)``, and
  drive at ``v = |F| cos(angle(F))`` (0 when F points backwards), both clipped to
  the robot's limits.

APF has no memory and no map: in a local minimum (a U-shaped trap, a goal behind
a wall) it stalls or circles until the episode's time limit, which the env counts
as "lost" -- the behaviour the paper reports.
"""

from __future__ import annotations

import math

import numpy as np

from prsa_cli.planners.config import APFConfig


def attractive_force(d_goal: float, bearing: float, cfg: APFConfig) -> np.ndarray:
    """F_att [m/s] in the robot frame for a goal at ``d_goal`` [m], ``bearing`` [rad] (left positive)."""
    magnitude = cfg.k_att * min(d_goal, cfg.d_att)
    return magnitude * np.array([math.cos(bearing), math.sin(bearing)])


def repulsive_force(
    ranges: np.ndarray, beam_angles: np.ndarray, range_max: float, robot_radius: float, cfg: APFConfig
) -> np.ndarray:
    """F_rep [m/s] in the robot frame from a scan: ranges [m] at ``beam_angles`` [rad] (robot frame).

    Beams without a return (range >= ``range_max``) and beams whose clearance
    ``range - robot_radius`` exceeds ``rho0`` push nothing.
    """
    if len(ranges) == 0:
        return np.zeros(2)
    dalpha = (
        (beam_angles[-1] - beam_angles[0]) / max(len(beam_angles) - 1, 1) if len(beam_angles) > 1 else 1.0
    )
    rho = np.maximum(ranges - robot_radius, cfg.rho_min)
    active = (rho < cfg.rho0) & (ranges < range_max - 1e-9)
    magnitude = np.where(active, cfg.k_rep * (1.0 / rho - 1.0 / cfg.rho0) / rho**2 * dalpha, 0.0)
    return -np.array([np.sum(magnitude * np.cos(beam_angles)), np.sum(magnitude * np.sin(beam_angles))])


def force_to_velocity(force: np.ndarray, v_max: float, w_max: float, cfg: APFConfig) -> tuple[float, float]:
    """(v [m/s], w [rad/s]) following ``force`` [m/s] (robot frame), in [0, v_max] x [-w_max, w_max]."""
    magnitude = float(np.hypot(force[0], force[1]))
    if magnitude < 1e-9:
        return 0.0, 0.0
    heading = math.atan2(force[1], force[0])
    w = max(-w_max, min(w_max, cfg.k_w * heading))
    speed = magnitude * math.cos(heading) if cfg.heading_slowdown else magnitude
    v = max(0.0, min(v_max, speed))
    return v, w


def apf_command(
    ranges: np.ndarray,
    beam_angles: np.ndarray,
    range_max: float,
    d_goal: float,
    bearing: float,
    robot_radius: float,
    v_max: float,
    w_max: float,
    cfg: APFConfig,
) -> tuple[float, float]:
    """One APF decision: (v [m/s], w [rad/s]) from the scan and the goal (d_goal [m], bearing [rad])."""
    force = attractive_force(d_goal, bearing, cfg) + repulsive_force(
        ranges, beam_angles, range_max, robot_radius, cfg
    )
    return force_to_velocity(force, v_max, w_max, cfg)
