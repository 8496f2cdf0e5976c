"""Mapless Artificial Potential Field navigation on the LiDAR scan (Khatib 1986).

It uses what the DRL agent uses, and nothing more: the scan, the goal's distance
and bearing, and the robot's limits. All forces live in the robot frame (x ahead,
y to the left) and are desired velocities, so they are measured in [m/s].

* Attraction, quadratic near the goal and conic far from it (Choset et al. 2005,
  sec. 4.1), so the pull is ``k_att * d_g`` up to ``d_att`` and constant beyond::

      F_att = k_att * min(d_g, d_att) * u_goal

* Repulsion, the Khatib form: each obstacle pushes from its closest point. The
  scan is split into obstacles (:func:`scan_obstacles`: runs of neighbouring
  returns whose ranges differ by less than ``cluster_gap``), and each obstacle
  whose clearance ``rho`` (closest range minus robot radius) is below the
  influence distance ``rho0`` contributes::

      F_rep = sum_obstacles k_rep * (1/rho - 1/rho0) / rho^2 * (-u_closest)

  One force per obstacle, not per beam, so a wall does not outweigh a thin post
  and the gain does not depend on the number of beams (190 or the S1's 730).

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


def scan_obstacles(ranges: np.ndarray, range_max: float, cluster_gap: float) -> np.ndarray:
    """Index of the closest beam of each obstacle in a scan (ranges [m], ``cluster_gap`` [m]).

    An obstacle is a run of neighbouring beams with a return (range < ``range_max``)
    whose consecutive ranges differ by less than ``cluster_gap``.
    """
    hit = ranges < range_max - 1e-9
    if not hit.any():
        return np.zeros(0, dtype=np.int64)
    idx = np.flatnonzero(hit)
    # a new obstacle starts after a beam without a return or at a range jump
    starts = np.ones(len(idx), dtype=bool)
    starts[1:] = (np.diff(idx) > 1) | (np.abs(np.diff(ranges[idx])) >= cluster_gap)
    labels = np.cumsum(starts) - 1
    order = np.lexsort((ranges[idx], labels))  # by obstacle, then by range
    first = np.ones(len(order), dtype=bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    closest: np.ndarray = idx[order[first]]
    return closest


def repulsive_force(
    ranges: np.ndarray, beam_angles: np.ndarray, range_max: float, robot_radius: float, cfg: APFConfig
) -> np.ndarray:
    """F_rep [m/s] in the robot frame from a scan: ranges [m] at ``beam_angles`` [rad] (robot frame).

    Obstacles whose clearance ``range - robot_radius`` is at least ``rho0`` push nothing.
    """
    closest = scan_obstacles(ranges, range_max, cfg.cluster_gap)
    rho = np.maximum(ranges[closest] - robot_radius, cfg.rho_min)
    magnitude = np.where(rho < cfg.rho0, cfg.k_rep * (1.0 / rho - 1.0 / cfg.rho0) / rho**2, 0.0)
    angles = beam_angles[closest]
    return -np.array([np.sum(magnitude * np.cos(angles)), np.sum(magnitude * np.sin(angles))])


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
