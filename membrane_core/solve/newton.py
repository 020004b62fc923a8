"""Generic Newton-Raphson with backtracking line search and pseudo-transient regularisation.

Used for the structural solve and the coupled aero-structural solve: the tangent may be
non-symmetric (follower pressure, aerodynamic stiffness), so the linear solve is a sparse
LU (scipy.sparse.linalg.splu) or a dense LU.

Convergence is measured in force units: ||r|| <= tol * f_ref, where f_ref is the force
scale returned by the residual function (structure: max(||f_ext||, ||f_int||) over all
nodal dofs, restrained ones included, so a stiff support reaction sets the scale when
there is no applied load). If the function returns no scale, ||r(q0)|| is used.

Regularisation (Kelley & Keyes 1998, pseudo-transient continuation; Levenberg-style):
each step solves (K + mu I) dq = -r with
  mu_k = c_k * mean|diag K_k| * ||r_k|| / ||r_0||
c_0 = `regularization`; c is divided by 10 after a full step and multiplied by 10 after a
rejected one. Because mu_k shrinks with the residual the converged answer is unchanged and
the final iterations are Newton's (quadratic). It supplies the out-of-plane stiffness a
flat, stress-free membrane lacks at the first iterations.

Line search (merit): "residual" backtracks until ||r||^2 falls (Armijo). "correction" is
Deuflhard's natural monotonicity test (Deuflhard 2004, Newton Methods for Nonlinear
Problems, sec. 3.3): a trial q + alpha dq is accepted when the simplified Newton
correction dq_bar = -K_k^-1 r(q + alpha dq), taken with the factorisation already made,
satisfies ||dq_bar|| <= (1 - alpha/4) ||dq||, or when the Armijo test passes (with an
approximate tangent, e.g. `follower`, the correction alone can stall far from the
solution where ||r|| still falls). It measures progress in the unknowns, not
in forces: a membrane's residual is dominated by its stiff in-plane modes (E d / h), so
a Newton step that is 99 % right can raise ||r|| twenty-fold and be cut by an Armijo
test, where the correction it leaves is 1 % of the step. Either way the convergence
test is on the true residual.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..aero.kernels import lu_factor
from . import sparse_lu

log = logging.getLogger(__name__)

_PIVOT_TOL = 1e-12  # |U_ii| below this fraction of max |U_ii|: the tangent is singular
_PTC_GROWTH = 10.0  # a pseudo-transient step may raise ||r|| up to this factor
_PTC_DECAY = 0.5  # regularisation factor multiplier per accepted step (times the residual ratio)
_NEWTON_PHASE = 1e-9  # below this factor the shift is negligible: plain Newton with line search
CHORD_CONTRACTION = 1e-2  # chord_below: the last step must have cut the residual this much (the tail)


@dataclass(frozen=True, eq=False)
class NewtonResult:
    """q (ndof,) solution (or last iterate); status "converged" | "not_converged"; reason:
    one line; iterations: linear solves done; residual_history: relative residual
    ||r|| / f_ref at the start and after each step; residual: the last of those;
    reference_force: f_ref at the last iterate, N."""

    q: np.ndarray
    converged: bool
    status: str
    reason: str
    iterations: int
    residual_history: tuple[float, ...]
    residual: float
    reference_force: float


class _Singular(Exception):
    def __init__(self, null_vector: np.ndarray | None):
        self.null_vector = null_vector


def _factor(K, shift: float):
    """LU of K + shift I; raises _Singular with an estimated null vector."""
    n = K.shape[0]
    if sp.issparse(K):
        A = (K + shift * sp.identity(n, format="csr")).tocsc() if shift else sp.csc_matrix(K)
        try:
            # symmetric-pattern ordering with preference for diagonal pivots: the FE
            # tangent is structurally symmetric (about 30 % faster than COLAMD here),
            # found once per sparsity pattern (sparse_lu.py)
            lu = sparse_lu.factor(A)
        except RuntimeError:  # "Factor is exactly singular"
            raise _Singular(_null_vector(A)) from None
        u = np.abs(lu.lu.U.diagonal())
        if u.size and u.min() < _PIVOT_TOL * u.max():
            raise _Singular(_null_vector(A))
        return lu.solve
    A = np.array(K, dtype=float, order="F", copy=True)
    if shift:
        A[np.diag_indices(n)] += shift
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sla.LinAlgWarning)
        lu, piv = lu_factor(A, overwrite_a=True)     # A is this function's own copy: no second one
    u = np.abs(np.diag(lu))
    if not np.all(np.isfinite(u)) or u.min() < _PIVOT_TOL * u.max():
        raise _Singular(_null_vector(np.asarray(K, float) + shift * np.eye(n)))
    return lambda b: sla.lu_solve((lu, piv), b, check_finite=False)


def _null_vector(A) -> np.ndarray | None:
    """Approximate null vector by inverse iteration on A + delta I (delta tiny)."""
    n = A.shape[0]
    scale = float(np.abs(A.diagonal()).mean()) or 1.0
    try:
        if sp.issparse(A):
            solve = spla.splu((A + 1e-8 * scale * sp.identity(n)).tocsc()).solve
        else:
            f = sla.lu_factor(A + 1e-8 * scale * np.eye(n))
            solve = lambda b: sla.lu_solve(f, b)  # noqa: E731
        v = np.random.default_rng(0).standard_normal(n)
        for _ in range(3):
            v = solve(v)
            v /= np.linalg.norm(v)
        return v if np.all(np.isfinite(v)) else None
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return None


def _evaluate(fun, q):
    out = fun(q)
    if len(out) == 3:
        r, K, ref = out
    else:
        (r, K), ref = out, None
    return np.asarray(r, float), K, ref


def _reference(ref, f_ref: float) -> float:
    """The force reference of a trial point: its own when it gives one, else f_ref."""
    return float(ref) if ref is not None and ref > 0 else f_ref


def newton(residual_and_tangent: Callable, q0: np.ndarray, *, tol: float = 1e-8, max_iter: int = 50,
           line_search: bool = True, regularization: float = 0.0,
           mode_namer: Callable[[np.ndarray], str] | None = None,
           armijo: float = 1e-4, min_step: float = 1.0 / 256, merit: str = "residual",
           chord_below: float = 0.0, watchdog: int = 0) -> NewtonResult:
    """Solve r(q) = 0.

    residual_and_tangent(q) -> (r (ndof,), K (ndof, ndof) sparse or dense[, f_ref float]).
    K = dr/dq, any symmetry; K may also be a zero-argument callable returning it, so an
    expensive tangent is formed only at accepted iterates that need a step. regularization: initial pseudo-transient factor c_0 (0 = plain
    Newton). line_search: backtracking (halving down to min_step) on the merit: "residual"
    (Armijo on ||r||^2) or "correction" (natural monotonicity, module docstring).
    mode_namer(v) -> str names a null vector of a singular K (e.g. "translation along z").
    chord_below: in the tail, once the relative residual is at most this and the last step
    contracted it at least CHORD_CONTRACTION-fold, the next step reuses the last tangent and
    its factorisation (a chord step: no tangent formed, no LU) instead of forming a new one;
    a chord step that contracts less returns to fresh tangents. 0 (default): every step
    forms its tangent. The convergence test stays on the true residual.
    watchdog: how many times a full step that fails the line search's test may be taken
    anyway (plain Newton only, no regularisation). The next step must then bring the
    relative residual below that of the iterate before the full step, else Newton returns
    to that iterate and searches along its direction as usual (the coupled solve passes
    coupled.WATCHDOG = 1; docs/coupled.md "Globalisation").
    Never raises for non-convergence: returns a NewtonResult whose reason says why.
    """
    q = np.array(q0, float)
    r, K, ref = _evaluate(residual_and_tangent, q)
    norm = float(np.linalg.norm(r))
    norm0 = norm
    f_ref = float(ref) if ref is not None else norm0
    f_ref = f_ref if f_ref > 0 else 1.0
    history = [norm / f_ref]
    c = float(regularization)
    it = 0
    solve, K_used, chord_ok = None, None, True     # the last factorisation and its tangent
    watch, watch_left = None, int(watchdog)        # (q, r, K, norm, f_ref) before a full step taken on trust

    def result(ok: bool, reason: str) -> NewtonResult:
        return NewtonResult(q=q, converged=ok, status="converged" if ok else "not_converged", reason=reason,
                            iterations=it, residual_history=tuple(history), residual=history[-1],
                            reference_force=f_ref)

    while True:
        if not np.isfinite(norm):
            return result(False, f"residual is not finite at iteration {it}")
        if norm <= tol * f_ref:
            return result(True, f"relative force residual {norm / f_ref:.2e} <= {tol:g} after {it} iterations")
        if it >= max_iter:
            if watch is not None and watch[3] / watch[4] < norm / f_ref:
                q, r, K, norm, f_ref = watch       # the better of the last two iterates
                history.append(norm / f_ref)
            return result(False, f"not converged in {max_iter} iterations: relative force residual "
                                 f"{norm / f_ref:.2e} > tolerance {tol:g}")
        it += 1
        chord = (chord_ok and solve is not None and c == 0.0 and norm <= chord_below * f_ref
                 and len(history) >= 2 and history[-1] <= CHORD_CONTRACTION * history[-2])
        if chord:           # the tail: the last tangent and its factorisation serve this step too
            K_step = K_used
        else:
            if callable(K):  # a lazy tangent: formed only when a step needs it
                K = K()
            K_step, solve = K, None
        shift = 0.0
        if c > 0:
            # a tangent kept in parts (coupled.LatticeTangent) gives its sparse part's diagonal
            part = getattr(K_step, "sparse_part", K_step)
            diag = np.abs(part.diagonal()) if sp.issparse(part) else np.abs(np.diag(part))
            shift = c * float(diag.mean())
        if hasattr(K_step, "forcing"):       # an iterative tangent solve: its tolerance (inexact Newton)
            K_step.forcing(norm / f_ref)
        try:
            # a tangent kept in parts (coupled.LatticeTangent) factors itself
            if solve is None:
                solve = K_step.factor(shift) if hasattr(K_step, "factor") else _factor(K_step, shift)
                K_used = K_step
        except _Singular as exc:
            if c > 0 and c < 1e6:
                c *= 10.0
                continue
            what = mode_namer(exc.null_vector) if (mode_namer and exc.null_vector is not None) else \
                "zero-stiffness mode"
            return result(False, f"singular tangent stiffness at iteration {it}: {what}")
        dq = -solve(r)
        if not np.all(np.isfinite(dq)):
            return result(False, f"linear solve gave a non-finite step at iteration {it}")
        alpha, accepted = 1.0, False
        pseudo_transient = shift > 0.0 and c > _NEWTON_PHASE
        natural = merit == "correction" and line_search and not pseudo_transient
        dq_norm = float(np.linalg.norm(dq))
        while True:
            q_try = q + alpha * dq
            r_try, K_try, ref_try = _evaluate(residual_and_tangent, q_try)
            n_try = float(np.linalg.norm(r_try))
            if not np.isfinite(n_try):
                pass
            elif natural:
                ref_next = _reference(ref_try, f_ref)
                if n_try <= tol * ref_next or n_try**2 <= (1.0 - 2.0 * armijo * alpha) * norm**2:
                    accepted = True
                    break
                correction = solve(r_try)
                if np.all(np.isfinite(correction)) and \
                        float(np.linalg.norm(correction)) <= (1.0 - 0.25 * alpha) * dq_norm:
                    accepted = True
                    break
            elif pseudo_transient:
                # a pseudo-time step may raise ||r|| for a while (a flat sheet must stretch
                # in-plane before it carries pressure); only a blow-up is rejected
                accepted = n_try <= _PTC_GROWTH * norm
                break
            elif not line_search or n_try**2 <= (1.0 - 2.0 * armijo * alpha) * norm**2:
                accepted = True
                break
            if alpha == 1.0 and watch_left > 0 and watch is None and not chord and c == 0.0 \
                    and np.isfinite(n_try):
                watch, watch_left, accepted = (q, r, K_step, norm, f_ref), watch_left - 1, True
                break
            alpha *= 0.5
            if alpha < min_step:
                break
        if watch is not None and watch[0] is not q and (not accepted or n_try / _reference(ref_try, f_ref)
                                                          >= (1.0 - armijo) * watch[3] / watch[4]):
            # the step after the full one taken on trust did not beat the iterate before it:
            # back to that iterate, whose direction is searched as usual
            q, r, K, norm, f_ref = watch
            watch, solve, chord_ok = None, None, True
            history.append(norm / f_ref)
            log.debug("newton: watchdog step undone at iteration %d", it)
            continue
        if watch is not None and watch[0] is not q:
            watch = None                           # the full step paid off
        if not accepted and chord:
            chord_ok = False       # the old tangent no longer serves: a fresh one, from the same iterate
            it -= 1
            continue
        if not accepted:
            if c > 0 and c < 1e6:
                c = max(10.0 * c, _NEWTON_PHASE * 10.0)
                log.debug("newton: step rejected at iteration %d, regularisation factor -> %g", it, c)
                history.append(norm / f_ref)
                continue
            return result(False, f"line search failure at iteration {it}: no decrease of the residual "
                                 f"along the Newton direction (relative residual {norm / f_ref:.2e})")
        if c > 0:
            # switched evolution relaxation (Kelley & Keyes): the pseudo time step grows as
            # the residual falls; the extra factor keeps it growing on a plateau
            c *= _PTC_DECAY * min(n_try / norm, 1.0 / _PTC_DECAY)
        q, r, K, norm = q_try, r_try, K_try, n_try
        f_ref = _reference(ref_try, f_ref)
        history.append(norm / f_ref)
        log.debug("newton: iteration %d, alpha %.3g, relative residual %.3e, regularisation %.1e",
                  it, alpha, norm / f_ref, shift)
