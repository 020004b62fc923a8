"""The structure-only static solve: Newton (newton.py) on the reduced residual of
structure/model.py, with optional load stepping, then the stability of the equilibrium
(stability.py)."""
from __future__ import annotations

import numpy as np

from ..structure.equilibrium import StructureResult, reduced_residual, structure_result
from ..structure.model import StructuralModel, mode_namer
from .newton import newton
from .stability import Stability, assess


def solve_structure(model: StructuralModel, pressure: float | np.ndarray | None = None,
                    x0: np.ndarray | None = None) -> StructureResult:
    """Static equilibrium. pressure: overrides model.pressure (scalar or (m,) Pa); x0: start
    positions (n, 3) m (default: the reference mesh). Never raises for non-convergence."""
    p = model.pressure if pressure is None else np.broadcast_to(
        np.asarray(pressure, float), (model.mesh.n_elements,)).copy()
    rmap = model.restraints
    x_ref = model.mesh.nodes
    steps = max(1, int(model.load_steps))
    if x0 is None:
        q = np.zeros(rmap.n_dof)
    else:
        q = rmap.T.T @ (np.asarray(x0, float) - x_ref - rmap.prescribed).ravel()
    history: list[float] = []
    iterations = 0
    namer = mode_namer(model)
    res = None
    for s in range(1, steps + 1):
        lam = s / steps
        res = newton(reduced_residual(model, p, lam), q, tol=model.tolerance, max_iter=model.max_iterations,
                     line_search=model.line_search, regularization=model.regularization, mode_namer=namer)
        history.extend(res.residual_history if not history else res.residual_history[1:])
        iterations += res.iterations
        q = res.q
        if not res.converged:
            break
    reason = res.reason if steps == 1 else f"load step {s}/{steps}: {res.reason}"
    x = rmap.positions(x_ref, q, lam)
    stab = None
    if res.converged:
        stab = assess(reduced_residual(model, p, lam)(q)[1])
        reason = unstable_reason(stab, reason)
    return structure_result(model, x, q, pressure=lam * p, load_factor=lam, converged=res.converged,
                            status=res.status, reason=reason, iterations=iterations, history=history,
                            stability=stab)


def unstable_reason(stability: Stability | None, reason: str) -> str:
    """The reason of a converged solve, prefixed when the equilibrium is not stable."""
    if stability is None or stability.stable:
        return reason
    return (f"unstable equilibrium ({stability.describe()}; a sheet without tension or a luffing sail): "
            f"{reason}")
