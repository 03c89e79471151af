"""Small dense linear algebra for compiled hot paths (below kinematics and dynamics): the
closed loop's mass-matrix solve and the IK's normal equations, where a LAPACK call from
numba costs more than the solve."""

from __future__ import annotations

import numpy as np

from ._borrow import unowned

__all__ = ["cho_solve_ws"]


@unowned
def cho_solve_ws(M, b, Lc):
    """Solve M x = b for symmetric positive definite M (Cholesky, factor in ``Lc``); b is
    overwritten by x. Returns False when M is not positive definite."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= Lc[j, k] * Lc[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        Lc[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= Lc[i, k] * Lc[j, k]
            Lc[i, j] = t / d
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= Lc[i, k] * b[k]
        b[i] = t / Lc[i, i]
    for i in range(n - 1, -1, -1):
        t = b[i]
        for k in range(i + 1, n):
            t -= Lc[k, i] * b[k]
        b[i] = t / Lc[i, i]
    return True
