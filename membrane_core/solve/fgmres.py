"""Flexible GMRES (Saad, SIAM J. Sci. Comput. 14, 1993): right-preconditioned GMRES that
keeps the preconditioned vectors z_j = M(v_j) and returns x = Z y.

Plain right-preconditioned GMRES forms x = M(V y) at the end and assumes M is one fixed
linear map. A preconditioner applied in single precision is not: it rounds its input and
output to about 1e-7, so the x GMRES returns misses the residual its own iteration reports
by that much times the condition number. Flexible GMRES builds the residual from the z_j
actually used, A z_j computed in double precision, so the residual it reports is the true
one up to double-precision rounding, whatever the preconditioner's precision.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg


def fgmres(matvec: Callable[[np.ndarray], np.ndarray], precondition: Callable[[np.ndarray], np.ndarray],
           b: np.ndarray, rtol: float, maxiter: int) -> tuple[np.ndarray, int]:
    """x with ||b - A x|| <= rtol ||b|| if reached within maxiter iterations (one cycle, no
    restart), A by matvec, the right preconditioner by precondition (each v (n,) -> (n,));
    returns (x, iterations). Orthogonalisation: classical Gram-Schmidt with one
    reorthogonalisation pass (as stable as modified Gram-Schmidt, in matrix products)."""
    b = np.asarray(b, float)
    n = b.shape[0]
    beta = float(np.linalg.norm(b))
    if beta == 0.0 or maxiter < 1:
        return np.zeros(n), 0
    V = np.empty((maxiter + 1, n))
    Z = np.empty((maxiter, n))
    H = np.zeros((maxiter + 1, maxiter))
    cs, sn = np.zeros(maxiter), np.zeros(maxiter)
    g = np.zeros(maxiter + 1)
    g[0] = beta
    V[0] = b / beta
    j = 0
    for j in range(maxiter):
        Z[j] = precondition(V[j])
        w = np.asarray(matvec(Z[j]), float)
        h = V[:j + 1] @ w
        w = w - h @ V[:j + 1]
        h2 = V[:j + 1] @ w
        w = w - h2 @ V[:j + 1]
        H[:j + 1, j] = h + h2
        H[j + 1, j] = float(np.linalg.norm(w))
        if H[j + 1, j] > 0.0:
            V[j + 1] = w / H[j + 1, j]
        for i in range(j):                       # the earlier rotations on the new column
            a, c = H[i, j], H[i + 1, j]
            H[i, j], H[i + 1, j] = cs[i] * a + sn[i] * c, -sn[i] * a + cs[i] * c
        a, c = H[j, j], H[j + 1, j]
        d = float(np.hypot(a, c))
        cs[j], sn[j] = (1.0, 0.0) if d == 0.0 else (a / d, c / d)
        H[j, j], H[j + 1, j] = d, 0.0
        g[j], g[j + 1] = cs[j] * g[j], -sn[j] * g[j]
        if abs(g[j + 1]) <= rtol * beta or H[j, j] == 0.0:
            break
    k = j + 1
    if H[k - 1, k - 1] == 0.0:                  # breakdown on a singular operator
        k -= 1
    if k == 0:
        return np.zeros(n), j + 1
    y = scipy.linalg.solve_triangular(H[:k, :k], g[:k], check_finite=False)
    return y @ Z[:k], j + 1
