"""numba kernel of the shield's search: which candidate arcs keep their clearance.

One call checks every candidate (v, ω) arc against the scan points within reach and
stops at the first violation of each arc, so a decision costs tens of microseconds
instead of the milliseconds of one array expression over all candidates, samples and
points. :meth:`prsa_cli.safety.shield.SafetyShield.admissible` is the reference.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from prsa_cli.simulator._kernels import _jit  # njit(cache=True, nogil=True), in-memory fallback


@_jit
def admissible_kernel(
    arcs: NDArray[np.float64],  # (C, S, 2) predicted centre positions of each candidate [m]
    moving: NDArray[np.bool_],  # (C,) v > 0 (a standing rotation is always admissible)
    points: NDArray[np.float64],  # (P, 2) scan points within reach [m]
    clearance2: float,  # [m^2]
    out: NDArray[np.bool_],  # (C,)
) -> None:
    n_c, n_s, _ = arcs.shape
    n_p = points.shape[0]
    for c in range(n_c):
        ok = True
        if moving[c]:
            for s in range(n_s):
                x, y = arcs[c, s, 0], arcs[c, s, 1]
                for p in range(n_p):
                    dx, dy = x - points[p, 0], y - points[p, 1]
                    if dx * dx + dy * dy < clearance2:
                        ok = False
                        break
                if not ok:
                    break
        out[c] = ok


@_jit
def conflict_kernel(
    paths: NDArray[np.float64],  # (C, K, 2) the centre at each instant when the candidate is kept [m]
    times: NDArray[np.float64],  # (K,) the instants [s]
    ok: NDArray[np.bool_],  # (C,) candidates to check (the statically admissible ones)
    points: NDArray[np.float64],  # (P, 2) moving points at time 0 [m]
    velocities: NDArray[np.float64],  # (P, 2) their velocities [m/s]
    clearance2: float,  # [m^2]
    out: NDArray[np.float64],  # (C,) first conflict time [s]; inf: none; -inf: not checked
) -> None:
    n_c, n_k, _ = paths.shape
    n_p = points.shape[0]
    for c in range(n_c):
        if not ok[c]:
            out[c] = -np.inf
            continue
        first = np.inf
        for k in range(n_k):
            t = times[k]
            x, y = paths[c, k, 0], paths[c, k, 1]
            for p in range(n_p):
                dx = x - (points[p, 0] + velocities[p, 0] * t)
                dy = y - (points[p, 1] + velocities[p, 1] * t)
                if dx * dx + dy * dy < clearance2:
                    first = t
                    break
            if first < np.inf:
                break
        out[c] = first


@_jit
def cluster_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],  # (N,) beam directions in the robot frame
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) x [m], y [m], yaw [rad]
    reach: float,  # [m]
    gap: float,  # [m]
    max_extent: float,  # [m]
    starts: NDArray[np.int64],  # (N,) out: [start, end) of each trackable cluster
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (N, 2) out: odometry frame [m]
    partial: NDArray[np.bool_],  # (N,) out: cut by the field's edge or by a nearer neighbour
) -> int:
    """The trackable clusters of one scan (:func:`prsa_cli.safety.tracking._clusters` and what
    :meth:`~prsa_cli.safety.tracking.MovingObstacleTracker.update` derives from them, in one pass)."""
    n = ranges.shape[0]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    count = 0
    i = 0
    while i < n:
        if ranges[i] >= reach:
            i += 1
            continue
        a = i
        sx = 0.0
        sy = 0.0
        while True:
            lx, ly = ranges[i] * cos[i], ranges[i] * sin[i]
            sx += pose[0] + c * lx - s * ly
            sy += pose[1] + s * lx + c * ly
            i += 1
            if i >= n or ranges[i] >= reach or abs(ranges[i] - ranges[i - 1]) > gap:
                break
        b = i
        dx = ranges[b - 1] * cos[b - 1] - ranges[a] * cos[a]
        dy = ranges[b - 1] * sin[b - 1] - ranges[a] * sin[a]
        if dx * dx + dy * dy <= max_extent * max_extent:
            starts[count] = a
            ends[count] = b
            centroids[count, 0] = sx / (b - a)
            centroids[count, 1] = sy / (b - a)
            left = a == 0 or ranges[a - 1] < ranges[a]
            right = b == n or ranges[b] < ranges[b - 1]
            partial[count] = left or right
            count += 1
    return count


@_jit
def command_clear_kernel(
    v: float,  # [m/s] the command (v > 0)
    w: float,  # [rad/s]
    length: float,  # [m] along the arc: one step, then braking (SafetyShield.horizon)
    samples: int,  # positions checked along it, 0..length
    ranges: NDArray[np.float64],  # (N,) the scan [m]
    cos: NDArray[np.float64],  # (N,) beam directions in the robot frame
    sin: NDArray[np.float64],
    reach: float,  # [m] beams at or beyond this are not points
    clearance2: float,  # [m^2]
) -> bool:
    """:meth:`~prsa_cli.safety.shield.SafetyShield.admissible` of the command, on the scan itself:
    the same arc (as ``np.linspace``) and points, without building either as arrays."""
    kappa = w / v
    step = length / (samples - 1)
    n = ranges.shape[0]
    for k in range(samples):
        s = length if k == samples - 1 else k * step
        if abs(kappa) < 1e-9:
            x, y = s, 0.0
        else:
            x, y = np.sin(kappa * s) / kappa, (1.0 - np.cos(kappa * s)) / kappa
        for i in range(n):
            r = ranges[i]
            if r >= reach:
                continue
            dx, dy = x - r * cos[i], y - r * sin[i]
            if dx * dx + dy * dy < clearance2:
                return False
    return True


@_jit
def scan_points_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    reach: float,  # [m]
    out: NDArray[np.float64],  # (N, 2) out: the points within reach, robot frame [m]
) -> int:
    """How many beams end within ``reach``; their points fill ``out`` in beam order."""
    count = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if r < reach:
            out[count, 0] = r * cos[i]
            out[count, 1] = r * sin[i]
            count += 1
    return count


@_jit
def match_kernel(
    centroids: NDArray[np.float64],  # (M, 2) this scan's cluster centroids, odometry frame [m]
    partial: NDArray[np.bool_],  # (M,) seen only in part: no velocity from it
    previous: NDArray[np.float64],  # (L, 2) the last scan's centroids [m]
    previous_velocities: NDArray[np.float64],  # (L, 2) [m/s]
    previous_measured: NDArray[np.bool_],  # (L,)
    dt: float,  # [s] between the scans (> 0)
    max_speed: float,  # [m/s]
    smoothing: float,  # weight of the newest measurement
    velocities: NDArray[np.float64],  # (M, 2) out [m/s] (zero where not measured)
    measured: NDArray[np.bool_],  # (M,) out
    seen_again: NDArray[np.bool_],  # (L,) out: matched by some cluster of this scan
) -> None:
    """The matching of :meth:`~prsa_cli.safety.tracking.MovingObstacleTracker.update`: each
    centroid to the nearest previous one (first of equals, as ``argmin``), if within
    ``max_speed * dt``; the same float operations as its numpy reference."""
    m, n_prev = centroids.shape[0], previous.shape[0]
    for j in range(n_prev):
        seen_again[j] = False
    for i in range(m):
        velocities[i, 0] = 0.0
        velocities[i, 1] = 0.0
        measured[i] = False
        best, nearest = np.inf, -1
        for j in range(n_prev):
            dx, dy = centroids[i, 0] - previous[j, 0], centroids[i, 1] - previous[j, 1]
            d = np.sqrt(dx * dx + dy * dy)
            if d < best:
                best, nearest = d, j
        if nearest < 0 or not best <= max_speed * dt:
            continue
        seen_again[nearest] = True
        if partial[i]:  # no measurement from a cut-off view: the track keeps its velocity
            if previous_measured[nearest]:
                velocities[i, 0] = previous_velocities[nearest, 0]
                velocities[i, 1] = previous_velocities[nearest, 1]
                measured[i] = True
            continue
        for a in range(2):
            now = (centroids[i, a] - previous[nearest, a]) / dt
            if previous_measured[nearest]:
                now = smoothing * now + (1.0 - smoothing) * previous_velocities[nearest, a]
            velocities[i, a] = now
        measured[i] = True


@_jit
def closing_points_kernel(
    starts: NDArray[np.int64],  # (M,) each cluster's beams [start, end)
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (M, 2) odometry frame [m]
    velocities: NDArray[np.float64],  # (M, 2) [m/s]
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    robot: NDArray[np.float64],  # (2,) odometry frame [m]
    yaw: float,  # [rad]
    min_speed: float,  # [m/s] slower clusters are static
    min_closing_speed: float,  # [m/s] of the velocity's component towards the robot
    points: NDArray[np.float64],  # (N, 2) out: robot frame [m]
    point_velocities: NDArray[np.float64],  # (N, 2) out: robot frame [m/s]
) -> int:
    """The points of the clusters closing in on the robot, with their clusters' velocities
    turned into the robot frame; returns how many."""
    c, s = np.cos(yaw), np.sin(yaw)
    count = 0
    for k in range(starts.shape[0]):
        tx, ty = robot[0] - centroids[k, 0], robot[1] - centroids[k, 1]
        distance = max(np.hypot(tx, ty), 1e-9)
        vx, vy = velocities[k, 0], velocities[k, 1]
        if np.hypot(vx, vy) < min_speed or (vx * tx + vy * ty) / distance < min_closing_speed:
            continue
        rx, ry = c * vx + s * vy, -s * vx + c * vy
        for i in range(starts[k], ends[k]):
            points[count, 0] = ranges[i] * cos[i]
            points[count, 1] = ranges[i] * sin[i]
            point_velocities[count, 0] = rx
            point_velocities[count, 1] = ry
            count += 1
    return count


@_jit
def track_kernel(
    ranges: NDArray[np.float64],  # (N,) [m]
    cos: NDArray[np.float64],
    sin: NDArray[np.float64],
    pose: NDArray[np.float64],  # (3,) x [m], y [m], yaw [rad], odometry frame
    params: NDArray[np.float64],  # reach, gap, max_extent, max_speed, smoothing, min_speed, min_closing_speed
    previous: NDArray[np.float64],  # (L, 2) the last scan's centroids [m]
    previous_velocities: NDArray[np.float64],  # (L, 2) [m/s]
    previous_measured: NDArray[np.bool_],  # (L,)
    dt: float,  # [s] since the last scan; <= 0: no last scan (nothing is matched)
    starts: NDArray[np.int64],  # (N,) out, as cluster_kernel
    ends: NDArray[np.int64],
    centroids: NDArray[np.float64],  # (N, 2) out
    partial: NDArray[np.bool_],  # (N,) out
    velocities: NDArray[np.float64],  # (N, 2) out, as match_kernel
    measured: NDArray[np.bool_],  # (N,) out
    seen_again: NDArray[np.bool_],  # (L,) out
    points: NDArray[np.float64],  # (N, 2) out, as closing_points_kernel
    point_velocities: NDArray[np.float64],  # (N, 2) out
) -> tuple[int, int]:
    """One tracker step in one call (clusters, matching, closing points): the number of
    clusters and of closing points. Each part is the kernel above it, so the reference for
    each stays :mod:`prsa_cli.safety.tracking`'s numpy code."""
    n_c = cluster_kernel(
        ranges, cos, sin, pose, params[0], params[1], params[2], starts, ends, centroids, partial
    )
    for i in range(n_c):
        velocities[i, 0] = 0.0
        velocities[i, 1] = 0.0
        measured[i] = False
    for j in range(previous.shape[0]):
        seen_again[j] = False
    if dt > 0.0 and previous.shape[0] > 0 and n_c > 0:
        match_kernel(
            centroids[:n_c], partial[:n_c], previous, previous_velocities, previous_measured, dt,
            params[3], params[4], velocities[:n_c], measured[:n_c], seen_again,
        )  # fmt: skip
    moving = False
    for i in range(n_c):
        if velocities[i, 0] != 0.0 or velocities[i, 1] != 0.0:
            moving = True
            break
    n_p = 0
    if moving:
        n_p = closing_points_kernel(
            starts[:n_c], ends[:n_c], centroids[:n_c], velocities[:n_c], ranges, cos, sin, pose[:2],
            pose[2], params[5], params[6], points, point_velocities,
        )  # fmt: skip
    return n_c, n_p


@_jit
def choose_kernel(
    candidates: NDArray[np.float64],  # (C, 2) (v [m/s], w [rad/s])
    v_cmd: float,
    w_cmd: float,
    scale: NDArray[np.float64],  # (2,) the metric's normalisation (v_max, w_max)
    ok: NDArray[np.bool_],  # (C,) statically admissible
    ttc: NDArray[np.float64],  # (C,) first conflict time [s] (inf: none)
    last: int,  # the candidate chosen last step to escape a conflict; -1: none
    tolerance: float,  # [s] escape_tolerance
) -> tuple[int, float]:
    """The shield's choice among the candidates (:meth:`SafetyShield.filter`'s numpy code, in
    one pass): the index (-1 if none is admissible) and the latest conflict time."""
    latest = -np.inf
    for c in range(candidates.shape[0]):
        if ok[c] and ttc[c] > latest:
            latest = ttc[c]
    if latest == -np.inf:
        return -1, latest
    threshold = latest if latest == np.inf else latest - tolerance
    if latest < np.inf and last >= 0 and ok[last] and ttc[last] >= threshold:
        return last, latest
    best, best_cost = -1, np.inf
    for c in range(candidates.shape[0]):
        if ok[c] and ttc[c] >= threshold:
            dv = (candidates[c, 0] - v_cmd) / scale[0]
            dw = (candidates[c, 1] - w_cmd) / scale[1]
            cost = dv * dv + dw * dw
            if best < 0 or cost < best_cost:
                best, best_cost = c, cost
    return best, latest
