"""Newton on the coupled residual with the lattice frozen between true evaluations.

A lattice evaluation (influence matrix, its LU, the midpoint velocities: O(m^2) to O(m^3))
costs tens to hundreds of times a structural one (membrane and cables: O(n)). The
structure is strongly nonlinear (a membrane's in-plane stiffness E d acts on the
square of its out-of-plane slope), the lattice loads nearly linear in the shape (measured
on the mainsail at a warm start: second-order term 1 % of the first along the Newton
step, against 8x for the membrane). So each outer iteration

1. evaluates the true coupled residual r(q_k) (one lattice solve) and stops when
   ||r|| <= tol f_ref: the convergence test is always on the true residual;
2. freezes the lattice loads at their linearisation about q_k,
   f_a(q) ~ f_a(q_k) + J_a (q - q_k), J_a = K_L + D A^-1 B (aero_tangent.py);
3. solves the structure under that frozen load by Newton (structural evaluations only,
   the same reduced tangent kept in parts, newton.py) to a fraction of ||r(q_k)||.

The outer iteration converges at the rate of the error of J_a (about 1e-2 per outer
iteration on the mainsail), so a warm re-solve takes a handful of lattice solves whatever
the structure's nonlinearity. When an outer step does not halve the true residual, or an
inner solve fails, the caller falls back to plain Newton from the best point. Below a true
residual of REUSE_BELOW the inner steps precondition GMRES with the last sparse LU made
instead of factorising their own (LatticeTangent reuse): the shape then moves little per
step, and GMRES still solves the current tangent (its own LU is made when that takes more
than LatticeTangent.REUSE_MAXITER iterations).
"""
from __future__ import annotations

import logging
from typing import Callable

import numpy as np
import scipy.linalg

from .aero_tangent import LatticeTangent
from .newton import NewtonResult, newton
from .reduction import difference

log = logging.getLogger(__name__)

INNER_FRACTION = 1e-2   # inner solve to this fraction of the current true residual
OUTER_CONTRACTION = 0.5  # an outer step must at least halve the true residual
REUSE_BELOW = 3e-3      # below this true residual the inner steps precondition GMRES with the last
#                         sparse LU made (LatticeTangent reuse). 3e-3 lets a warm +-1 deg step's first
#                         outer iteration reuse its first LU (docs/coupled.md "Globalisation")


def solve_lagged(true_residual: Callable, structural: Callable, frozen_lattice: Callable, q0: np.ndarray, *,
                 tol: float, max_outer: int, max_steps: int, inner_max: int = 40,
                 mode_namer: Callable | None = None, regularization: float = 0.0) -> tuple[NewtonResult, int]:
    """Outer iterations on the frozen-lattice model (module docstring).

    true_residual(q) -> (r (k,), tangent, f_ref): the coupled residual of coupled.py.
    structural(q) -> (r_s (k,), K_s thunk -> (k, k) sparse): T^T (f_int - lam f_applied)
    and its tangent. frozen_lattice(q) -> (F (k,), K_a (k, k) sparse, D (k, m), B (m, k),
    factors): the reduced lattice loads at q and their linearisation
    K_a + D A^-1 B (A by its LU factors), taken at the last true evaluation.
    max_steps caps the Newton steps of all inner solves together (inner_max each). An
    inner solve that fails is tried once more with pseudo-transient regularisation
    (newton.py) when `regularization` > 0.
    Returns (result, lattice_solves): the result's iterations count outer and inner
    steps; residual_history holds the true residual of each outer iterate; `converged`
    False with the best iterate when the outer iteration stalls."""
    q = np.array(q0, float)
    reuse = {"lu": None, "allow": False}    # the inner tangents' last sparse LU (LatticeTangent)
    r, _, f_ref = true_residual(q)
    norm = float(np.linalg.norm(r))
    history = [norm / f_ref]
    iterations = solves = 0
    best = (norm / f_ref, q)

    def result(ok: bool, reason: str) -> tuple[NewtonResult, int]:
        qb = q if ok else best[1]
        return NewtonResult(q=qb, converged=ok, status="converged" if ok else "not_converged", reason=reason,
                            iterations=iterations, residual_history=tuple(history), residual=history[-1],
                            reference_force=f_ref), solves

    for outer in range(max_outer + 1):
        if not np.isfinite(norm):
            return result(False, f"frozen-lattice iteration {outer}: the residual is not finite")
        if norm <= tol * f_ref:
            return result(True, f"relative force residual {norm / f_ref:.2e} <= {tol:g} after {outer} "
                                f"frozen-lattice iterations ({iterations} Newton steps)")
        if outer == max_outer or iterations >= max_steps:
            break
        F, K_a, D, B, factors = frozen_lattice(q)
        q_k = q.copy()
        reuse["allow"] = norm / f_ref <= REUSE_BELOW

        def model(p, q_k=q_k, F=F, K_a=K_a, D=D, B=B, factors=factors):
            r_s, K_s = structural(p)
            dp = p - q_k
            r_in = r_s - F - K_a @ dp - D @ scipy.linalg.lu_solve(factors, B @ dp, check_finite=False)
            return r_in, (lambda: LatticeTangent(difference(K_s(), K_a), D, B, factors, reuse=reuse)), f_ref

        inner_tol = max(0.1 * tol, INNER_FRACTION * norm / f_ref)
        inner = newton(model, q_k, tol=inner_tol, max_iter=min(inner_max, max_steps - iterations),
                       line_search=True, mode_namer=mode_namer, merit="correction")
        iterations += inner.iterations
        if not inner.converged and regularization > 0 and iterations < max_steps:
            # a shape far from equilibrium (a tensioned guess with slack regions) can have an
            # indefinite tangent: pseudo-transient steps (newton.py) on the cheap structural model
            inner = newton(model, q_k, tol=inner_tol, max_iter=min(inner_max, max_steps - iterations),
                           line_search=True, mode_namer=mode_namer, merit="correction",
                           regularization=regularization)
            iterations += inner.iterations
        if not inner.converged:
            return result(False, f"frozen-lattice iteration {outer + 1}: the structural solve under the frozen "
                                 f"lattice loads failed ({inner.reason})")
        r, _, f_new = true_residual(inner.q)
        solves += 1
        n_new = float(np.linalg.norm(r))
        history.append(n_new / f_new)
        log.debug("frozen lattice: outer %d, %d inner steps, relative residual %.3e", outer + 1,
                  inner.iterations, n_new / f_new)
        if not n_new / f_new < OUTER_CONTRACTION * norm / f_ref:
            if n_new / f_new < best[0]:
                best = (n_new / f_new, inner.q)
            return result(False, f"frozen-lattice iteration {outer + 1} did not halve the residual "
                                 f"({norm / f_ref:.2e} -> {n_new / f_new:.2e})")
        q, norm, f_ref = inner.q, n_new, f_new
        best = (norm / f_ref, q)
    return result(False, f"not converged in {outer} frozen-lattice iterations ({iterations} Newton steps): "
                         f"relative force residual {norm / f_ref:.2e} > tolerance {tol:g}")
