"""Dynamic Window Approach local planner, following ROS ``dwa_local_planner``.

One control step (:func:`dwa_step`):

1. **Dynamic window** (:func:`velocity_samples`): the (v, w) reachable within one
   control period ``dt`` under ``acc_lim_x`` / ``acc_lim_theta``, clipped to the
   robot's limits, sampled ``vx_samples`` x ``vth_samples`` evenly (ROS inserts 0
   when the range straddles it). Samples slower than both ``min_trans_vel`` and
   ``min_rot_vel`` are dropped, as in ``SimpleTrajectoryGenerator``.
2. **Forward simulation**: each sample is held for ``sim_time``, with points
   ``sim_granularity`` [m] / ``angular_sim_granularity`` [rad] apart (whichever
   needs more), on the exact unicycle arc.
3. **Critics** (the ROS set and order), on the local costmap:
   oscillation (reject a turn against the latched direction), obstacle (reject a
   point in an inscribed/lethal/off-map cell, else the maximum cell cost), goal-front
   and alignment (distance of the nose point, ``forward_point_distance`` ahead, to
   the local goal and to the path), path and goal (distance of the end point to the
   path and to the local goal; a point that cannot reach them is rejected).
   Distances come from a 4-connected wavefront over the costmap (``MapGrid``), in
   metres here, so the biases read per metre::

       cost = path_distance_bias * (path_dist + align_dist)
            + goal_distance_bias * (goal_dist + goal_front_dist)
            + occdist_scale * max_cell_cost

   "Local goal" is the end of the local plan (the global plan clipped to the local
   costmap); the alignment term is switched off within ``forward_point_distance`` of it.
4. The cheapest valid sample is commanded; if none is valid, the result says so
   and the caller (MoveBase) commands zero and decides about recovery.

Every commanded velocity lies in [min_vel_x, max_vel_x] x [-max_vel_theta,
max_vel_theta] by construction of the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from prsa_cli.planners.config import DWAConfig
from prsa_cli.planners.costmap import INSCRIBED_INFLATED_OBSTACLE, Costmap, GridGeometry

# Rejection codes of a sample's cost (negative = invalid), as in base_local_planner.
REJECT_OSCILLATION = -5.0
REJECT_OBSTACLE = -6.0
REJECT_OFF_MAP = -7.0
REJECT_NO_PATH = -2.0


@dataclass(frozen=True)
class DWAResult:
    """The chosen command and what the scoring saw."""

    v: float  # [m/s]
    w: float  # [rad/s]
    valid: bool  # False: every sample was rejected, (v, w) = (0, 0)
    cost: float  # [-] cost of the chosen sample (negative when invalid)
    samples: np.ndarray  # (n, 2) sampled (v [m/s], w [rad/s])
    costs: np.ndarray  # (n,) cost per sample, negative codes for rejected ones


# --- 1. dynamic window -------------------------------------------------------------------------


def _even_samples(lo: float, hi: float, n: int) -> np.ndarray:
    """``VelocityIterator``: n samples from lo to hi inclusive, plus 0 when the range straddles it."""
    if hi - lo < 1e-12:
        return np.array([lo])
    n = max(2, n)
    values = lo + (hi - lo) / (n - 1) * np.arange(n)
    values[-1] = hi
    if lo < 0.0 < hi:
        k = int(np.searchsorted(values, 0.0))
        if values[k] != 0.0:  # 0 is not a sample yet: insert it
            values = np.concatenate((values[:k], [0.0], values[k:]))
    return values


def velocity_samples(v: float, w: float, dt: float, cfg: DWAConfig, w_max: float | None = None) -> np.ndarray:
    """Samples (n, 2) of (v [m/s], w [rad/s]) in the dynamic window around the current (v, w).

    ``dt`` [s] is the control period; ``w_max`` [rad/s] further caps ``max_vel_theta``.
    """
    th_max = cfg.max_vel_theta if w_max is None else min(cfg.max_vel_theta, w_max)
    v_hi = min(cfg.max_vel_x, v + cfg.acc_lim_x * dt)
    v_lo = max(cfg.min_vel_x, v - cfg.acc_lim_x * dt)
    w_hi = min(th_max, w + cfg.acc_lim_theta * dt)
    w_lo = max(-th_max, w - cfg.acc_lim_theta * dt)
    # Outside the limits already (e.g. faster than max_vel_x): the window collapses onto the nearest limit.
    v_lo, v_hi = min(v_lo, cfg.max_vel_x), max(v_hi, cfg.min_vel_x)
    w_lo, w_hi = min(w_lo, th_max), max(w_hi, -th_max)
    vs = _even_samples(min(v_lo, v_hi), max(v_lo, v_hi), cfg.vx_samples)
    ws = _even_samples(min(w_lo, w_hi), max(w_lo, w_hi), cfg.vth_samples)
    grid = np.column_stack((np.repeat(vs, len(ws)), np.tile(ws, len(vs))))  # vx outer, vth inner (ROS)
    eps = 1e-4
    fast_enough = (np.abs(grid[:, 0]) + eps >= cfg.min_trans_vel) | (
        np.abs(grid[:, 1]) + eps >= cfg.min_rot_vel
    )
    samples: np.ndarray = grid[fast_enough]
    return samples


# --- wavefront distances (MapGrid) -------------------------------------------------------------


@numba.njit(cache=True)
def _wavefront(
    blocked: np.ndarray, targets: np.ndarray, obstacle_value: float, unreachable: float
) -> np.ndarray:
    rows, cols = blocked.shape
    dist = np.full((rows, cols), unreachable)
    queue = np.empty(rows * cols, dtype=np.int64)
    head, tail = 0, 0
    for k in range(targets.shape[0]):
        r, c = targets[k, 0], targets[k, 1]
        if 0 <= r < rows and 0 <= c < cols and dist[r, c] != 0.0:
            dist[r, c] = 0.0
            queue[tail] = r * cols + c
            tail += 1
    while head < tail:
        u = queue[head]
        head += 1
        ur, uc = u // cols, u % cols
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            vr, vc = ur + dr, uc + dc
            if vr < 0 or vr >= rows or vc < 0 or vc >= cols or dist[vr, vc] != unreachable:
                continue
            if blocked[vr, vc]:
                dist[vr, vc] = obstacle_value
                continue
            dist[vr, vc] = dist[ur, uc] + 1.0
            queue[tail] = vr * cols + vc
            tail += 1
    return dist


def wavefront_distance(costmap: Costmap, targets: np.ndarray) -> np.ndarray:
    """4-connected wavefront distance [cells] from the ``targets`` cells ((n, 2) row, col).

    Inscribed and lethal cells get ``rows * cols`` (ROS ``obstacleCosts``), cells the
    wave never reaches ``rows * cols + 1`` (``unreachableCellCosts``).
    """
    size = float(costmap.cost.size)
    blocked = costmap.cost >= INSCRIBED_INFLATED_OBSTACLE
    return _wavefront(blocked, np.ascontiguousarray(targets, dtype=np.int64), size, size + 1.0)


# --- local plan ---------------------------------------------------------------------------------


def prune_plan(path: np.ndarray, position: tuple[float, float], prune_distance: float) -> np.ndarray | None:
    """Drop the leading plan points until the first one within ``prune_distance`` [m] (``prunePlan``).

    None when no point is that close (the robot has left its plan).
    """
    near = np.hypot(path[:, 0] - position[0], path[:, 1] - position[1]) < prune_distance
    if not near.any():
        return None
    return path[int(np.argmax(near)) :]


def local_plan(path: np.ndarray, position: tuple[float, float], radius: float) -> np.ndarray:
    """The leading run of plan points within ``radius`` [m] of the robot (``transformGlobalPlan``)."""
    inside = np.hypot(path[:, 0] - position[0], path[:, 1] - position[1]) <= radius
    n = len(path) if inside.all() else max(1, int(np.argmin(inside)))
    return path[:n]


def _cells_in(geometry: GridGeometry, points: np.ndarray) -> np.ndarray:
    rows = np.floor((points[:, 1] - geometry.origin[1]) / geometry.resolution).astype(np.int64)
    cols = np.floor((points[:, 0] - geometry.origin[0]) / geometry.resolution).astype(np.int64)
    inside = (rows >= 0) & (rows < geometry.shape[0]) & (cols >= 0) & (cols < geometry.shape[1])
    return np.column_stack((rows[inside], cols[inside]))


# --- 2-3. forward simulation and critics ---------------------------------------------------------


@numba.njit(cache=True)
def _lookup(grid: np.ndarray, x: float, y: float, ox: float, oy: float, res: float) -> tuple[bool, int, int]:
    r = math.floor((y - oy) / res)
    c = math.floor((x - ox) / res)
    return 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1], r, c


@numba.njit(cache=True, inline="always")  # inlined into _score_samples: its speed is unchanged
def _arc_chord(
    v: float, w: float, sim_time: float, sim_granularity: float, angular_sim_granularity: float
) -> tuple[int, float, float, float, float]:
    """The forward simulation of (v [m/s], w [rad/s]) for ``sim_time`` [s]: its number of
    points and the one identical chord between them, on the exact unicycle arc: advance
    (fwd, left) [m] in the heading frame, then turn the heading by (cos, sin) of w * step."""
    n = math.ceil(max(abs(v) * sim_time / sim_granularity, abs(w) * sim_time / angular_sim_granularity))
    n = max(n, 1)
    step = sim_time / n  # [s]
    dth = w * step
    if abs(dth) > 1e-9:
        fwd, left = v / w * math.sin(dth), v / w * (1.0 - math.cos(dth))
    else:
        fwd, left = v * step, 0.5 * v * step * dth
    return n, fwd, left, math.cos(dth), math.sin(dth)


@numba.njit(cache=True, inline="always")  # as _arc_chord
def _critics(
    r: int,
    c: int,
    nose: tuple[float, float],
    max_cost: float,
    path_dist: np.ndarray,
    goal_dist: np.ndarray,
    front_dist: np.ndarray,
    grid: tuple[float, float, float],
    scales: tuple[float, float, float, float],
) -> float:
    """The weighted critics of a valid arc ending in cell (r, c) with its nose point at
    ``nose`` [m] (module docstring); -4 when the nose point is off the map."""
    path_scale, align_scale, goal_scale, occ_scale = scales
    # path_dist has the costmap's shape (and a star-unpacked grid is 20 % slower in numba)
    nose_in, nr, nc = _lookup(path_dist, nose[0], nose[1], grid[0], grid[1], grid[2])
    if not nose_in:
        return -4.0
    total: float = (
        path_scale * path_dist[r, c]
        + align_scale * path_dist[nr, nc]
        + goal_scale * (goal_dist[r, c] + front_dist[nr, nc])
        + occ_scale * max_cost
    )
    return total


@numba.njit(cache=True)
def _score_samples(
    samples: np.ndarray,
    pose: tuple[float, float, float],
    sim_time: float,
    sim_granularity: float,
    angular_sim_granularity: float,
    cost: np.ndarray,
    path_dist: np.ndarray,
    goal_dist: np.ndarray,
    front_dist: np.ndarray,
    grid: tuple[float, float, float],
    forward_point_distance: float,
    scales: tuple[float, float, float, float],
    rot_only: int,
) -> np.ndarray:
    """Cost of each (v, w) sample; negative codes mark rejected samples (see the module docstring)."""
    ox, oy, res = grid
    size = float(cost.size)  # obstacleCosts; size + 1 is unreachableCellCosts
    out = np.empty(samples.shape[0])
    for i in range(samples.shape[0]):
        v, w = samples[i, 0], samples[i, 1]
        if (rot_only > 0 and w < 0.0) or (rot_only < 0 and w > 0.0):
            out[i] = -5.0  # oscillation critic
            continue
        n, fwd, left, cr, sr = _arc_chord(v, w, sim_time, sim_granularity, angular_sim_granularity)
        # walk the arc chord by chord, turning the heading (hx, hy): no trigonometry in the loop
        x, y = pose[0], pose[1]
        hx, hy = math.cos(pose[2]), math.sin(pose[2])
        max_cost = 0.0
        result = 0.0
        r, c = 0, 0
        for _ in range(n):
            x += hx * fwd - hy * left
            y += hy * fwd + hx * left
            hx, hy = hx * cr - hy * sr, hx * sr + hy * cr
            inside, r, c = _lookup(cost, x, y, ox, oy, res)
            if not inside:
                result = -7.0
                break
            if cost[r, c] >= 253:
                result = -6.0
                break
            if path_dist[r, c] >= size or goal_dist[r, c] >= size:
                result = -2.0  # no clear path from this point to the path / local goal
                break
            max_cost = max(max_cost, float(cost[r, c]))
        if result < 0.0:
            out[i] = result
            continue
        nose = (x + forward_point_distance * hx, y + forward_point_distance * hy)
        out[i] = _critics(r, c, nose, max_cost, path_dist, goal_dist, front_dist, grid, scales)
    return out


class OscillationFlags:
    """``OscillationCostFunction`` for a robot that only drives forward.

    After the robot turns in place one way and then the other, only the latest
    direction stays allowed until it has moved ``reset_dist`` [m] or turned
    ``reset_angle`` [rad] since the latch was set.
    """

    def __init__(self, reset_dist: float, reset_angle: float) -> None:
        self.reset_dist = reset_dist  # [m]
        self.reset_angle = reset_angle  # [rad]
        self.reset()

    def reset(self) -> None:
        self.rot_pos = self.rot_neg = False
        self.rot_only = 0  # +1: only w >= 0 allowed, -1: only w <= 0, 0: free
        self._latched_at: tuple[float, float, float] | None = None

    def update(self, pose: tuple[float, float, float], v: float, w: float, min_trans_vel: float) -> None:
        """Record the chosen command (v [m/s], w [rad/s]) at ``pose``; latch or release the flags."""
        if self._latched_at is not None:
            x0, y0, th0 = self._latched_at
            turned = abs(math.remainder(pose[2] - th0, math.tau))
            if math.hypot(pose[0] - x0, pose[1] - y0) > self.reset_dist or turned > self.reset_angle:
                self.reset()
        if abs(v) > min_trans_vel:
            return
        latched = False
        if w < 0.0:
            if self.rot_pos:
                self.rot_only, latched = -1, True
            self.rot_pos, self.rot_neg = False, True
        elif w > 0.0:
            if self.rot_neg:
                self.rot_only, latched = 1, True
            self.rot_neg, self.rot_pos = False, True
        if latched:
            self._latched_at = pose


def dwa_step(
    pose: tuple[float, float, float],
    velocity: tuple[float, float],
    plan: np.ndarray,
    costmap: Costmap,
    cfg: DWAConfig,
    dt: float,
    oscillation: OscillationFlags | None = None,
    w_max: float | None = None,
) -> DWAResult:
    """Choose (v, w) for one control period ``dt`` [s] from the robot ``pose`` (x, y [m], theta [rad]).

    ``velocity`` is the current (v [m/s], w [rad/s]); ``plan`` (n, 2) [m] is the local plan:
    the part of the global plan from near the robot to the edge of the local costmap.
    """
    samples = velocity_samples(velocity[0], velocity[1], dt, cfg, w_max)
    geo = costmap.geometry
    path_cells = _cells_in(geo, plan)
    if len(path_cells) == 0:
        return DWAResult(0.0, 0.0, False, REJECT_NO_PATH, samples, np.full(len(samples), REJECT_NO_PATH))
    # As in DWAPlanner::updatePlanAndLocalCosts, "goal" is the end of the local plan: the
    # goal-front target is that point shifted forward along the robot->end direction, so the
    # nose is drawn to it, and the alignment term is off once the robot is that close to it.
    end = plan[-1]
    angle_to_end = math.atan2(end[1] - pose[1], end[0] - pose[0])
    front_plan = plan.copy()
    front_plan[-1] += cfg.forward_point_distance * np.array([math.cos(angle_to_end), math.sin(angle_to_end)])
    front_cells = _cells_in(geo, front_plan)
    if len(front_cells) == 0:
        front_cells = path_cells
    path_dist = wavefront_distance(costmap, path_cells)
    goal_dist = wavefront_distance(costmap, path_cells[-1:])
    front_dist = wavefront_distance(costmap, front_cells[-1:])
    near_end = math.hypot(end[0] - pose[0], end[1] - pose[1]) <= cfg.forward_point_distance
    res = geo.resolution
    scales = (
        cfg.path_distance_bias * res,  # distances are in cells: bias [1/m] * res [m/cell]
        0.0 if near_end else cfg.path_distance_bias * res,
        cfg.goal_distance_bias * res,
        cfg.occdist_scale,
    )
    costs = _score_samples(
        samples, pose, cfg.sim_time, cfg.sim_granularity, cfg.angular_sim_granularity,
        costmap.cost, path_dist, goal_dist, front_dist, (geo.origin[0], geo.origin[1], res),
        cfg.forward_point_distance, scales, 0 if oscillation is None else oscillation.rot_only,
    )  # fmt: skip
    valid = costs >= 0.0
    if not valid.any():
        if oscillation is not None:
            oscillation.update(pose, 0.0, 0.0, cfg.min_trans_vel)
        return DWAResult(
            0.0, 0.0, False, float(costs.max()) if len(costs) else REJECT_NO_PATH, samples, costs
        )
    best = int(np.argmin(np.where(valid, costs, np.inf)))  # first minimum, like ROS
    v, w = float(samples[best, 0]), float(samples[best, 1])
    if oscillation is not None:
        oscillation.update(pose, v, w, cfg.min_trans_vel)
    return DWAResult(v, w, True, float(costs[best]), samples, costs)
