"""Static stability of an equilibrium from its reduced tangent K_q = dr/dq.

An equilibrium is statically stable when every eigenvalue of K_q has a positive real
part: a small displacement is then resisted. With follower and aerodynamic loads K_q is
not symmetric; a real eigenvalue that reaches zero along a load path is a fold (limit
point) or a divergence, where the steady branch ends - for a sail, the luffing limit.

We take the few eigenvalues of K_q nearest zero by shift-invert Arnoldi
(scipy.sparse.linalg.eigs, shift slightly below zero so an exactly singular tangent - a
flat, stress-free sheet - still factors) and the sign of det K_q from an LU factorisation
(the parity of the number of negative real eigenvalues, which catches an odd count far from
zero). A membrane's spectrum spans the in-plane stiffness (Ed) down to the out-of-plane
stiffness (tension / element size^2), so the eigenvalues that decide stability are the
small ones the shift-invert finds first. Cost: one sparse or dense LU of K_q plus a few
dozen solves with it (docs/coupled.md has the measured times).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from ..aero.kernels import lu_factor
from . import sparse_lu

log = logging.getLogger(__name__)

NEUTRAL = 1e-10  # eigenvalues with real part below this fraction of mean |diag K| count as zero
EIGENVALUES = 6  # how many eigenvalues nearest zero are taken
# a LatticeTangent larger than this is not formed (LatticeTangent.woodbury). Measured on the
# built-in mainsail, one BLAS thread: 3824 dofs dense 3.6 s, Woodbury 4.3 s; 6241 dofs
# 11.2-12.6 s both. With the dense way's A^-1 B and LU on two threads (kernels.dense_threads;
# Woodbury's m-column sparse solve gains nothing from them) 6241 dofs take 8.8-9.8 s dense
# against 12.4-13.5 s Woodbury, in the 4096-element solve from flat 31.8-32.3 s against
# 35.0-35.2 s, peak memory 1535-1541 MB against 1361-1366 MB. With J formed in place in
# Fortran order and factored in place (no identity, no k x k temporaries) the dense test
# takes 5.7-5.9 s and the solve from flat 23.0-23.1 s at 1185-1187 MB peak (7.7-8.1 s,
# 24.6-26.3 s, 1538-1541 MB before, alternated runs). 8000 dofs keeps the dense arrays
# (J, A^-1 B) near 1 GB.
WOODBURY_MIN_DOFS = 8000
# A LatticeTangent of at least SINGLE_MIN_DOFS (up to WOODBURY_MIN_DOFS) is tested first in
# single precision (LatticeTangent.toarray_single, _single): its A^-1 B, dense LU and solves
# take about half the time. The single-precision tangent moves the eigenvalues near zero by
# about 1e-8 of the scale (mean |diag K|; measured on the built-in mainsail at 1024
# elements: smallest 22.57 against 22.55 N/m, scale 2.4e6 N/m), so its verdict is taken
# only for a stable equilibrium whose smallest eigenvalue is above SINGLE_MARGIN of the
# scale, 100 times that error; an unstable, near-neutral or unconverged one is decided in
# double precision, so every loss of stability (a fold, luffing) is found as before.
SINGLE_MIN_DOFS = 1000
# A sparse tangent (the `none` and `follower` ones) of at least this many dofs is tested
# first with a single-precision sparse LU, accepted by the same rule. Measured on the
# triangular sail at 1024 elements (1542 dofs): LU 17.5 -> 13.7 ms and 30 -> 21 solves
# (12.5 -> 9.8 ms); the smallest eigenvalue 4.019889 against 4.019937 N/m, 5e-10 of the
# scale (1.0e5 N/m).
SINGLE_SPARSE_MIN_DOFS = 500
SINGLE_MARGIN = 1e-6
SINGLE_ARPACK_TOL = 1e-6
SINGLE_ARPACK_RESTARTS = 100


@dataclass(frozen=True, eq=False)
class Stability:
    """stable: all eigenvalues found have real part > NEUTRAL * scale and det K_q > 0;
    smallest: the eigenvalue of smallest real part among those nearest zero, N/m
    (complex); scale: mean |diag K_q|, N/m; negative: how many of those found have a
    negative real part; determinant_sign: +1 or -1 (0 if the LU failed)."""

    stable: bool
    smallest: complex
    scale: float
    negative: int
    determinant_sign: int

    @property
    def smallest_real(self) -> float:
        return float(np.real(self.smallest))

    def describe(self) -> str:
        return (f"smallest tangent eigenvalue {self.smallest_real:.4g} N/m "
                f"({self.smallest_real / self.scale:.2e} of the mean diagonal stiffness)")


def _det_sign_sparse(lu) -> int:
    d = lu.U.diagonal()
    sign = np.prod(np.sign(d)) * _perm_sign(lu.perm_r) * _perm_sign(lu.perm_c)
    return int(sign)


def _perm_sign(p: np.ndarray) -> int:
    """The sign of the permutation p: (-1)^(n - its number of cycles), the cycles counted as
    the connected components of the graph i -> p[i]."""
    p = np.asarray(p)
    n = len(p)
    if n == 0 or np.array_equal(p, np.arange(n)):
        return 1
    graph = sp.csr_matrix((np.ones(n), (np.arange(n), p)), shape=(n, n))
    cycles = connected_components(graph, directed=True, connection="weak", return_labels=False)
    return -1 if (n - cycles) % 2 else 1


def assess(K) -> Stability | None:
    """Stability of the equilibrium whose reduced tangent is K (k, k), sparse or dense, N/m;
    None if the eigenvalue iteration fails (logged)."""
    try:
        return _assess(K)
    except (RuntimeError, ValueError, np.linalg.LinAlgError, spla.ArpackError) as exc:
        log.warning("stability: eigenvalues of the tangent not found (%s)", exc)
        return None


def _assess(K) -> Stability:
    n = K.shape[0]
    if hasattr(K, "toarray_single") and SINGLE_MIN_DOFS <= n <= WOODBURY_MIN_DOFS:
        J = K.toarray_single()
        if J is not None:
            found = _single(J)
            del J
            if found is not None:
                return found
    woodbury = None
    if hasattr(K, "woodbury") and n > WOODBURY_MIN_DOFS:
        # a large tangent kept in parts (solve/aero_tangent.LatticeTangent): solves without
        # forming it; the scale is that of its sparse part (the lattice adds little to the
        # diagonal). Below the threshold the dense tangent is as cheap or cheaper (measured
        # at 1612 dofs: 1.55 s dense, 1.85 s Woodbury, SuperLU's many-column solve dominating)
        diag = np.abs(K.K.diagonal())
        scale = float(diag.mean()) if n else 1.0
        scale = scale if scale > 0 else 1.0
        try:
            woodbury = K.woodbury(-1e-9 * scale)
        except RuntimeError:
            K = K.toarray()
    if woodbury is None:
        K = K.toarray() if hasattr(K, "woodbury") else K
        diag = np.abs(K.diagonal()) if sp.issparse(K) else np.abs(np.diag(K))
        scale = float(diag.mean()) if n else 1.0
        scale = scale if scale > 0 else 1.0
    shift = -1e-9 * scale
    if woodbury is not None:
        solve, det_sign = woodbury
        op = spla.LinearOperator((n, n), matvec=solve, dtype=float)
    elif sp.issparse(K):
        A = (K - shift * sp.identity(n, format="csr")).tocsr()     # sparse_lu.factor takes CSR
        found = _single_sparse(A, scale, shift) if n >= SINGLE_SPARSE_MIN_DOFS else None
        if found is not None:
            return found
        lu = sparse_lu.factor(A)
        det_sign = _det_sign_sparse(lu.lu)
        op = spla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    else:
        # K - shift I as one Fortran-ordered copy, which LAPACK factors in place (an identity
        # and a C-ordered difference were two more n x n arrays: 0.6 GB at 6241 dofs)
        A = np.array(K, dtype=float, order="F", copy=True)
        A[np.diag_indices(n)] -= shift
        op, det_sign = _dense_inverse(A)
    k = min(EIGENVALUES, n - 2)
    if k < 1:
        w = np.linalg.eigvals(K.toarray() if sp.issparse(K) or woodbury is not None else np.asarray(K, float))
    else:
        w = shift + 1.0 / _nearest(op, n, k, tol=1e-8)
    return _verdict(w, scale, det_sign)


def _dense_inverse(A: np.ndarray):
    """(operator b -> A^-1 b, sign of det A) from A's LU, factored in place (A is lost); the
    operator works in A's precision and returns float64."""
    n = A.shape[0]
    lu = lu_factor(A, overwrite_a=True)
    d = np.diag(lu[0])
    det_sign = int((-1) ** np.sum(lu[1] != np.arange(n)) * np.prod(np.sign(d)))
    dtype = A.dtype
    op = spla.LinearOperator((n, n), dtype=float,
                             matvec=lambda b: sla.lu_solve(lu, np.asarray(b, dtype), check_finite=False).astype(float))
    return op, det_sign


def _nearest(op, n: int, k: int, tol: float, maxiter: int | None = None) -> np.ndarray:
    """The k eigenvalues mu of op = (K - shift)^-1 largest in modulus (those of K nearest the
    shift); maxiter: ARPACK's restarts (default 50 n). A fixed start vector: ARPACK's default
    is random, and every process (a sweep's dask workers, the FMU's worker) must return the
    same bits for the same tangent."""
    return spla.eigs(op, k=k, which="LM", return_eigenvectors=False, maxiter=maxiter or 50 * n, tol=tol,
                     v0=np.full(n, 1.0 / np.sqrt(n)))


def _verdict(w: np.ndarray, scale: float, det_sign: int) -> Stability:
    smallest = complex(w[np.argmin(w.real)])
    negative = int(np.sum(w.real < 0))
    stable = bool(smallest.real > NEUTRAL * scale and det_sign > 0)
    return Stability(stable=stable, smallest=smallest, scale=scale, negative=negative, determinant_sign=det_sign)


def _single(J: np.ndarray) -> Stability | None:
    """The test on the single-precision tangent J (float32, Fortran-ordered; factored in
    place). Accepted only when it finds the equilibrium stable with its smallest eigenvalue
    above SINGLE_MARGIN of the scale; None otherwise (not converged, unstable or near
    neutral), and the caller decides in double precision."""
    n = J.shape[0]
    scale = float(np.abs(np.diag(J)).astype(float).mean()) or 1.0
    shift = -1e-9 * scale
    J[np.diag_indices(n)] -= np.float32(shift)
    op, det_sign = _dense_inverse(J)
    return _single_verdict(op, n, det_sign, scale, shift)


def _single_sparse(A: sp.csr_matrix, scale: float, shift: float) -> Stability | None:
    """The test with a single-precision sparse LU of A = K - shift I, by the rule of
    _single_verdict; None also when A does not factor in single precision."""
    n = A.shape[0]
    try:
        lu = sparse_lu.factor(A, single=True)
    except RuntimeError:
        return None
    return _single_verdict(spla.LinearOperator((n, n), matvec=lu.solve, dtype=float), n, _det_sign_sparse(lu.lu),
                           scale, shift)


def _single_verdict(op, n: int, det_sign: int, scale: float, shift: float) -> Stability | None:
    """The verdict from a single-precision shift-invert operator op = (K - shift)^-1 and the
    sign of det K from the same factorisation: accepted only when stable with the smallest
    eigenvalue above SINGLE_MARGIN of the scale; None otherwise (_single)."""
    try:
        # ARPACK's tolerance on mu: 1e-6, where single-precision rounding of the operator
        # (about 1e-7 of its output) still lets the Ritz values converge; a few restarts
        # suffice (30 solves at 1024 elements, as in double precision), and a run that
        # needs more than SINGLE_ARPACK_RESTARTS goes to double precision
        w = shift + 1.0 / _nearest(op, n, min(EIGENVALUES, n - 2), tol=SINGLE_ARPACK_TOL,
                                   maxiter=SINGLE_ARPACK_RESTARTS)
    except spla.ArpackNoConvergence:
        return None
    found = _verdict(w, scale, det_sign)
    if not found.stable or found.smallest_real <= SINGLE_MARGIN * scale:
        return None
    return found
