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
