"""The aeroelastic model and its vortex lattice solved on the current shape, for the
coupled solve (coupled.py) and its tangents (aero_tangent.py).

AeroelasticModel holds what a coupled solve needs, built once per case. The loads on a
shape x come from aero_solution. Within `geometry_tolerance` of the shape the cached LU was
built for, the factors are reused as they are. Beyond it the influence matrix A(x) is built
and the loop strengths are solved to round-off by iterative refinement with the cached LU
while that converges fast (lattice_strengths), else with a new LU. The strengths are the
current shape's either way, so every residual is the true one. InfluenceCache holds that
LU and the last evaluation for one solve only: a solve does not depend on what was solved
before it.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg

from ..aero import vlm
from ..structure.model import StructuralModel


@dataclass(frozen=True, eq=False)
class AeroelasticModel:
    """Everything a coupled solve needs; built once per case (analysis.build_aeroelastic)."""

    structure: StructuralModel
    lattice: vlm.Lattice
    onset: object
    rho: float
    aero_stiffness: str = "follower"
    geometry_tolerance: float = 1e-12
    assess_stability: bool = True   # [solver] stability: the test of the converged state


@dataclass
class InfluenceCache:
    """The last influence-matrix factorisation and the shape it was built for, and the last
    evaluations of the lattice and the structure (one solve)."""

    x: np.ndarray | None = None
    factors: tuple | None = None
    aic: np.ndarray | None = None  # the influence matrix itself (the stability test's Woodbury solve)
    builds: int = 0                # LU factorisations of the influence matrix
    matrices: int = 0              # influence matrices built (lattice solves)
    last: tuple | None = None      # (shape, solution) of the last evaluation: a repeat costs nothing
    latest: tuple | None = None    # (shape, influence matrix) of the last refined solve
    internal: tuple | None = None  # (shape, InternalForces) of the structure's last evaluation (coupled.py)


def aero_solution(model: AeroelasticModel, x: np.ndarray, cache: InfluenceCache) -> vlm.VLMSolution:
    """Lattice loads on shape x. Within the geometry tolerance of the shape the cached
    factorisation was built for, the factors are reused as they are; beyond it the
    influence matrix A(x) is built and the loop strengths solved to round-off by iterative
    refinement preconditioned with the cached LU (lattice_strengths), a new LU only when
    that does not converge quickly. Either way the strengths are those of the current
    shape, so the residual is the true one."""
    lat = model.lattice
    if cache.last is not None and np.array_equal(cache.last[0], x):
        return cache.last[1]
    on = vlm.shape(lat, x, model.onset)          # one geometry for the matrix, rhs and loads
    b = vlm.rhs(lat, x, model.onset, on=on)
    if cache.x is not None and np.abs(x - cache.x).max() <= model.geometry_tolerance:
        gamma = scipy.linalg.lu_solve(cache.factors, b, check_finite=False)
    else:
        aic = vlm.influence(lat, x, model.onset, on=on)
        cache.matrices += 1
        gamma = None if cache.factors is None else lattice_strengths(aic, cache.factors, b)
        if gamma is None:
            cache.aic, cache.factors, cache.x = aic, vlm.factor(aic), x.copy()
            cache.builds += 1
            gamma = scipy.linalg.lu_solve(cache.factors, b, check_finite=False)
        else:
            cache.latest = (x.copy(), aic)
    sol = vlm.loads(lat, x, model.onset, model.rho, gamma, factors=cache.factors, on=on)
    cache.last = (x.copy(), sol)
    return sol


def exact_factors(model: AeroelasticModel, x: np.ndarray, cache: InfluenceCache) -> None:
    """Make the cached LU that of shape x (within the geometry tolerance): after refined
    solves it belongs to an earlier shape, which the iterations tolerate but the stability
    test of the converged state should not. Uses the influence matrix already built for x."""
    if cache.x is not None and np.abs(x - cache.x).max() <= model.geometry_tolerance:
        return
    if cache.latest is not None and np.array_equal(cache.latest[0], x):
        aic = cache.latest[1]
    else:
        aic = vlm.influence(model.lattice, x, model.onset)
        cache.matrices += 1
    cache.aic, cache.factors, cache.x, cache.latest = aic, vlm.factor(aic), x.copy(), None
    cache.builds += 1
    if cache.last is not None and np.array_equal(cache.last[0], x):
        cache.last = (cache.last[0], replace(cache.last[1], factors=cache.factors))


REFINE_RTOL = 1e-13      # iterative refinement: relative residual of A gamma = b reached
REFINE_STEPS = 12        # at most; a step costs O(m^2) against the new LU's O(m^3) (m/9 steps' worth)
REFINE_FIRST = 1e-2      # the cached LU's first solve must leave at most this relative residual:
#                          its A^-1 also serves the iterations' tangent (D A^-1 B), whose error it
#                          then bounds; the stability test refactorises (exact_factors)
REFINE_RATE = 0.1        # each later step must cut the residual at least tenfold


def lattice_strengths(aic: np.ndarray, factors: tuple, b: np.ndarray) -> np.ndarray | None:
    """gamma with aic gamma = b to REFINE_RTOL, by iterative refinement with the LU
    factors of an influence matrix of a nearby shape (a chord/Shamanskii reuse: O(m^2)
    per step against O(m^3) for a new LU); None when the cached LU is too far from aic
    (first relative residual above REFINE_FIRST), or a step contracts less than REFINE_RATE."""
    gamma = scipy.linalg.lu_solve(factors, b, check_finite=False)
    bnorm = float(np.linalg.norm(b)) or 1.0
    limit = REFINE_FIRST * bnorm
    for _ in range(REFINE_STEPS):
        res = b - aic @ gamma
        rn = float(np.linalg.norm(res))
        if not np.isfinite(rn) or rn > limit:
            return None
        if rn <= REFINE_RTOL * bnorm:
            return gamma
        gamma = gamma + scipy.linalg.lu_solve(factors, res, check_finite=False)
        limit = REFINE_RATE * rn
    return None
