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
