"""The contract between the observation strategies (:mod:`prsa_cli.env.observations`) and
their compiled kernel (:mod:`prsa_cli.env._kernels`): the kernel's modes and the layout of
its ``params`` vector. Both import it; neither imports the other at module level, so the
strategies stay importable without numba.
"""

from __future__ import annotations

# Modes of the compiled observation (observe_kernel), with its ``a``:
MAX_THREAT = 0  # z_s = max_i α_i·exp(a·l_i), a = ln η: PRSA, eqs. (8)-(10)
MIN_SCALED = 1  # z_s = a·min_i l_i: LN (a = 1/L_max), IPAPRec (a = 1), Raw (1-beam windows), eq. (2)
MIN_RECIPROCAL = 2  # z_s = 1/(min_i l_i − a), a = j: Rec, eqs. (2)-(3)
# ... and the layout of its ``params``
P_INV_GOAL, P_INV_RANGE, P_INV_V, P_V_LOW, P_INV_W = range(5)
