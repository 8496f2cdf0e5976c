"""numba kernel of the observation hot path: one call fills a whole observation.

The numpy path of :mod:`prsa_cli.env.observations` needs about ten numpy calls per
observation, and right after the simulator's compiled step each of them costs
microseconds of dispatch: that was most of ``env.step``'s overhead. This kernel does
the pooling (eqs. 2, 3, 8–10), the goal, obstacle and velocity blocks in one call.
The numpy path stays as the reference and as the fallback without numba; the tests
check that the two agree.

Window s of the scan is [starts[s], starts[s + 1]) (the last one ends at the last
beam), as built by :func:`prsa_cli.env.observations.pool_starts`; ``mode``, ``a`` and
``params`` are described next to their constants in :mod:`prsa_cli.env.observation_modes`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from prsa_cli.env.observation_modes import (
    MAX_THREAT,
    MIN_SCALED,
    P_INV_GOAL,
    P_INV_RANGE,
    P_INV_V,
    P_INV_W,
    P_V_LOW,
)
from prsa_cli.simulator._kernels import _jit  # njit(cache=True, nogil=True), in-memory fallback

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
IDX = NDArray[np.intp]


@_jit
def observe_kernel(
    mode: int,
    ranges: F64,
    weights: F64,
    a: float,
    starts: IDX,
    angles: F64,
    params: F64,
    obstacle: bool,
    d_goal: float,
    phi_goal: float,
    v: float,
    w: float,
    obs: F32,
) -> None:
    """Fill ``obs``: m pooled scan values, goal, (obstacle,) velocity; see the module docstring."""
    n = ranges.shape[0]
    m = starts.shape[0]
    for s in range(m):
        lo = starts[s]
        hi = starts[s + 1] if s + 1 < m else n
        if mode == MAX_THREAT:
            best = 0.0
            for i in range(lo, hi):
                h = weights[i] * math.exp(ranges[i] * a)
                if h > best:
                    best = h
            obs[s] = best
        else:
            low = ranges[lo]
            for i in range(lo + 1, hi):
                if ranges[i] < low:
                    low = ranges[i]
            obs[s] = a * low if mode == MIN_SCALED else 1.0 / (low - a)
    obs[m] = min(d_goal * params[P_INV_GOAL], 1.0)
    obs[m + 1] = phi_goal / math.pi
    k = m + 2
    if obstacle:
        nearest = 0  # the first minimum, like numpy's argmin
        for i in range(1, n):
            if ranges[i] < ranges[nearest]:
                nearest = i
        obs[k] = ranges[nearest] * params[P_INV_RANGE]
        obs[k + 1] = angles[nearest] / math.pi
        k += 2
    obs[k] = min(max(v * params[P_INV_V], params[P_V_LOW]), 1.0)
    obs[k + 1] = min(max(w * params[P_INV_W], -1.0), 1.0)
