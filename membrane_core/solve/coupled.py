"""The coupled aeroelastic solve (Jackson & Christie 1987, sec. II "Membrane Equilibrium").

Unknowns: the free nodal coordinates q (restraints map them to positions x). Residual
    r(q) = T^T [ f_int(x) - f_aero(x) - f_applied ]
with f_aero the vortex-lattice loads on the current shape: each element's pressure jump
acts as a follower pressure shared equally by its three nodes, and the in-plane force of
each free boundary segment (leading-edge suction, side-edge force) is shared by its two
nodes.

Tangent, by `solver.aero_stiffness`:
  none      K_int                                  (the paper: aerodynamic term omitted)
  follower  K_int - K_p(dp)                        (load stiffness of the current pressure)
  full      K_int - K_p(dp) - D A^-1 B              (plus the change of the lattice loads)
where B = d(rhs)/dx is the change of the no-penetration right-hand side as the element
normals turn, A the influence matrix and D = d f_aero / d Gamma with the midpoint
velocities frozen. It omits dA/dx (the lattice geometry moving) and the change of the
induced velocities at segment midpoints; tests/test_coupled.py measures how close it is
to a finite-difference Jacobian.

Starts (solve_coupled): a warm shape, a tensioned-membrane guess, then continuation: the
aerodynamic load and prescribed displacements ramp with a load factor lambda (dynamic
pressure lambda q); a failed step is halved. Starts far from equilibrium run the
frozen-lattice outer iterations of lagged.py; Newton's line search is the natural
monotonicity test (newton.py), and its last step reuses the factorisation it has
(CHORD_TAIL).

The lattice is solved on each shape by aeroelastic.aero_solution (the influence LU carried
within one solve, the strengths always the current shape's; docs/coupled.md).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg.spsolve)

from ..aero import vlm
from ..structure.membrane import membrane_response
from .aeroelastic import AeroelasticModel, InfluenceCache, aero_solution, exact_factors
from .aero_tangent import LatticeTangent, aero_load_values
from .lattice_factors import jacobian_values
from .lagged import solve_lagged
from .newton import newton
from .reduction import reduced_tangents
from .stability import NEUTRAL, Stability, assess
from ..structure.equilibrium import StructureResult, internal_forces, structure_result
from ..structure.model import DEFAULT_REGULARIZATION, mode_namer
from .structural import unstable_reason

log = logging.getLogger(__name__)

LAGGED_OUTER = 12  # frozen-lattice outer iterations (true lattice solves) of a start at the full load
PREDICTED_BUDGET = 8  # Newton iterations of a predicted start (a co-simulation step takes 2-4 from it)
FOLD_BUDGET = 20  # Newton iterations per ramp step once the smallest eigenvalue is falling
WATCHDOG = 1  # full Newton steps a plain-Newton solve may take once against its line search (newton watchdog)
CHORD_TAIL = 100.0  # within this factor of the tolerance, after a quadratic step, Newton's last
#                     step reuses the tangent and factorisation it has (newton chord_below)


@dataclass(frozen=True, eq=False)
class CoupledResult:
    structure: StructureResult
    aero: vlm.VLMSolution
    converged: bool
    status: str
    reason: str
    iterations: int
    residual_history: tuple[float, ...]
    influence_builds: int          # LU factorisations of the influence matrix
    load_steps: int = 1
    log: tuple[str, ...] = field(default_factory=tuple)
    lattice_solves: int = 0        # lattice solves: influence matrices built (with or without a new LU)


def structure_at(st, x: np.ndarray, cache: InfluenceCache):
    """internal_forces(st, x), kept in the solve's cache: the frozen-lattice iterations
    evaluate the true residual where their structural solve stopped, and the stability
    test where the solve did."""
    if cache.internal is not None and np.array_equal(cache.internal[0], x):
        return cache.internal[1]
    internal = internal_forces(st, x)
    cache.internal = (x.copy(), internal)
    return internal


def coupled_residual(model: AeroelasticModel, lam: float, cache: InfluenceCache):
    """residual_and_tangent(q) for newton(): (r_q, K_q, f_ref)."""
    st = model.structure
    rmap = st.restraints
    T = rmap.T
    TT = T.T.tocsr()
    x_ref = st.mesh.nodes
    kind = model.aero_stiffness
    v = model.onset.reference_velocity
    # force scale floor: at (near) zero load ||f|| is round-off and a purely relative test
    # could never pass; 1e-3 of the dynamic-pressure force q S is far below any real load
    force_floor = 1e-3 * 0.5 * model.rho * float(v @ v) * float(st.reference.area.sum())

    def fun(q):
        x = rmap.positions(x_ref, q, lam)
        sol = aero_solution(model, x, cache)
        internal = structure_at(st, x, cache)
        f_int = internal.f
        f_ext = lam * (vlm.nodal_forces(model.lattice, sol).ravel() + rmap.applied_force.ravel())
        r_x = f_int - f_ext

        def tangent():
            if kind == "none":      # the structure's own pattern: no lattice entries to fill in
                return (TT @ internal.tangent() @ T).tocsr()
            rt = reduced_tangents(model)
            K_q = rt.K(internal.tangent_values(), aero_load_values(model, st, sol, lam, kind))
            if kind != "full":
                return K_q
            D, B = rt.factors(*jacobian_values(model, sol, rt.pattern))
            aic = cache.aic if cache.factors is sol.factors else None
            return LatticeTangent(K_q, (lam * D).tocsr(), B, sol.factors, aic)        # T^T J T

        f_ref = max(float(np.linalg.norm(f_ext)), float(np.linalg.norm(f_int)), force_floor)
        return TT @ r_x, tangent, f_ref
    return fun


def frozen_lattice_parts(model: AeroelasticModel, lam: float, cache: InfluenceCache):
    """(structural, frozen_lattice) closures of q for lagged.solve_lagged: the structural
    part of the reduced residual T^T (f_int - lam f_applied) with its sparse tangent, and
    the reduced lattice loads lam T^T f_aero at the last evaluated shape with their `full`
    linearisation (K_a, lam T^T D, B T, A's factors), whatever the case's aero_stiffness."""
    st = model.structure
    rmap = st.restraints
    T = rmap.T
    TT = T.T.tocsr()
    x_ref = st.mesh.nodes
    applied = lam * rmap.applied_force.ravel()

    rt = reduced_tangents(model)

    def structural(q):
        x = rmap.positions(x_ref, q, lam)
        internal = structure_at(st, x, cache)

        def tangent():
            return rt.K(internal.tangent_values(), None)
        return TT @ (internal.f - applied), tangent

    def frozen_lattice(q):
        x = rmap.positions(x_ref, q, lam)
        sol = aero_solution(model, x, cache)
        F = TT @ (lam * vlm.nodal_forces(model.lattice, sol).ravel())
        K_a = rt.aero(aero_load_values(model, st, sol, lam, "full"))
        D, B = rt.factors(*jacobian_values(model, sol, rt.pattern))
        return F, K_a, (lam * D).tocsr(), B, sol.factors
    return structural, frozen_lattice


def tension_start(model: AeroelasticModel, lam: float, cache: InfluenceCache) -> np.ndarray:
    """A first guess q for a flat, stress-free membrane: the linear membrane under a
    uniform isotropic tension T loaded by the lattice forces of the flat shape,
    T div grad u = -f. T follows the membrane scaling (strain ~ (w/L)^2, T = Ed strain,
    so T^3 ~ Ed p^2 L^2): one fixed-point update T <- (T^2 Ed e)^(1/3) from the strain e
    the guess produces. Newton then solves the real problem from there; this only
    replaces the pseudo-transient iterations a shape with no out-of-plane stiffness needs."""
    st = model.structure
    rmap = st.restraints
    T = rmap.T
    x = rmap.positions(st.mesh.nodes, np.zeros(rmap.n_dof), lam)
    sol = aero_solution(model, x, cache)
    f = lam * vlm.nodal_forces(model.lattice, sol).ravel()
    ref = st.reference
    lap = ref.area[:, None, None] * np.einsum("mia,mja->mij", ref.grad, ref.grad)       # unit tension
    block = (lap[:, :, None, :, None] * np.eye(3)[None, None, :, None, :]).reshape(-1, 9, 9)
    cab = np.zeros((st.cables.n_elements, 6, 6))
    K1 = (T.T @ st.pattern.assemble([block, cab]) @ T).tocsc()
    rhs = T.T @ f
    if not np.any(rhs):
        return np.zeros(rmap.n_dof)
    try:
        u1 = sp.linalg.spsolve(K1, rhs)            # displacement under unit tension, m per (N/m)
    except RuntimeError:
        return np.zeros(rmap.n_dof)
    if not np.all(np.isfinite(u1)):
        return np.zeros(rmap.n_dof)
    ed = float(np.mean(st.material.Ed))
    area = float(ref.area.sum())
    p = float(np.linalg.norm(rhs)) / area * np.sqrt(st.mesh.n_nodes)   # typical pressure, Pa
    tension = (ed * p**2 * area) ** (1.0 / 3.0)
    for _ in range(2):
        xg = rmap.positions(st.mesh.nodes, u1 / tension, lam)
        e = membrane_response(ref, st.material, xg, tangent=False).strain
        strain = float(np.sum(ref.area * 0.5 * (e[:, 0] + e[:, 1])) / area)
        if strain <= 0:
            break
        tension = (tension**2 * ed * strain) ** (1.0 / 3.0)
    return u1 / tension


def fold_ahead(path: list[tuple[float, float]], target: float) -> str:
    """Why the load path folds before `target`, or "" if it need not.

    path: (load factor, smallest tangent eigenvalue) of the converged ramp steps. Near a
    fold (limit point) the eigenvalue vanishes like sqrt(lambda_c - lambda), so its square
    is linear in lambda: the last two points extrapolate lambda_c."""
    if len(path) < 2:
        return ""
    (la, ea), (lb, eb) = path[-2], path[-1]
    if not (0.0 < eb < ea):
        return ""
    lam_c = lb + eb**2 * (lb - la) / (ea**2 - eb**2)
    if lam_c >= target:
        return ""
    return (f"the smallest tangent eigenvalue fell from {ea:.4g} N/m at load factor {la:.4g} to {eb:.4g} N/m at "
            f"{lb:.4g} and extrapolates to zero (a fold of the equilibrium path) at load factor {lam_c:.4g}")


def equilibrium_stability(model: AeroelasticModel, q: np.ndarray, cache: InfluenceCache,
                          lam: float = 1.0) -> Stability | None:
    """Stability of the coupled equilibrium q at load factor lam from its reduced tangent
    (with the case's aerodynamic stiffness; `full` is the complete linearisation). Only
    the `full` tangent holds A^-1, so only it needs the influence LU of this very shape
    (exact_factors); the others are sparse and a new LU would be thrown away."""
    st = model.structure
    if model.aero_stiffness == "full":
        exact_factors(model, st.restraints.positions(st.mesh.nodes, q, lam), cache)
    K = coupled_residual(model, lam, cache)(q)[1]
    K = K() if callable(K) else K
    return assess(K)


# The verdicts of the last few equilibria tested (model parts, q, Stability). A solve that
# accepts its start as it stands (0 iterations) at one of them - a co-simulation step back
# to the inputs of the equilibrium before (cosim.secant_start) - takes its verdict instead of
# testing the same tangent again (at 1024 elements the test is half of such a step).
# Cleared with analysis.clear_model_cache.
_VERDICTS: list[tuple] = []
VERDICTS_KEPT = 4
VERDICT_MATCH = 1e-12   # the same state: |q - q_tested| within this of |q_tested| (rounding of x <-> q)


def _same_parts(model: AeroelasticModel, other: AeroelasticModel) -> bool:
    """The tangent of `model` and of `other` is the same function of q: the same structure,
    lattice topology and quarter-chord map, onset, density and tangent kind (a relaxed
    wake is never matched)."""
    a, b = model.lattice, other.lattice
    if model.structure is not other.structure or a.seg_nodes is not b.seg_nodes or a.kind != b.kind \
            or a.mirrors != b.mirrors or a.wake is not None or b.wake is not None:
        return False
    if model.onset != other.onset or model.rho != other.rho or model.aero_stiffness != other.aero_stiffness:
        return False
    if (a.node_map is None) != (b.node_map is None):
        return False
    return a.node_map is None or all(np.array_equal(getattr(a.node_map, k), getattr(b.node_map, k))
                                     for k in ("data", "indices", "indptr"))


def known_verdict(model: AeroelasticModel, q: np.ndarray) -> Stability | None:
    """The stability found earlier for this state of this model (_VERDICTS), or None."""
    for other, q_tested, stab in _VERDICTS:
        if q.shape == q_tested.shape and _same_parts(model, other) and \
                np.linalg.norm(q - q_tested) <= VERDICT_MATCH * max(np.linalg.norm(q_tested), 1e-300):
            return stab
    return None


def _remember_verdict(model: AeroelasticModel, q: np.ndarray, stab: Stability) -> None:
    if model.lattice.wake is not None:
        return
    _VERDICTS.insert(0, (model, np.array(q, copy=True), stab))
    del _VERDICTS[VERDICTS_KEPT:]


def forget_verdicts() -> None:
    _VERDICTS.clear()


def _loaded(model: AeroelasticModel, sol: vlm.VLMSolution) -> bool:
    """The lattice carries more than 1e-3 of the dynamic-pressure force q S (the force floor
    of the convergence test): not the unloaded flat sheet."""
    v = model.onset.reference_velocity
    qs = 0.5 * model.rho * float(v @ v) * float(model.structure.reference.area.sum())
    return float(np.linalg.norm(sol.force)) > 1e-3 * qs


def solve_coupled(model: AeroelasticModel, x0: np.ndarray | None = None, *, load_steps: int | None = None,
                  max_halvings: int = 6, warm_iterations: int | None = None,
                  start_label: str = "warm start", x0_is_guess: bool = False,
                  frozen_lattice: bool = True, merit: str = "correction",
                  assess_stability: bool = True, fallback_guess: tuple | None = None,
                  predicted: np.ndarray | None = None) -> CoupledResult:
    """Aeroelastic equilibrium. Starts tried in turn: x0 (n, 3) m, a warm start, given
    `warm_iterations` Newton iterations at the full load (default `solver.max_iterations`);
    then a tensioned-membrane guess at the full load; then a load ramp of `load_steps`
    (default `solver.load_steps`) from the unloaded shape. A start far from equilibrium
    (the tensioned guess; x0 when x0_is_guess, e.g. an interpolated coarse-mesh solution)
    runs the frozen-lattice outer iterations (lagged.py) unless frozen_lattice is False,
    and so does a warm start x0 when the case's tangent is not `full` (plain Newton with
    it converges only linearly). Plain Newton on the coupled residual (the case's
    aero_stiffness tangent) takes over when they stall, solves from a warm start with the
    `full` tangent (there it needs one lattice solve more than the outer iterations but
    half the Newton steps, measured) and runs the ramp. merit: Newton's line
    search test, "correction" (natural monotonicity) or "residual" (Armijo; newton.py).
    assess_stability False (or the model's, `[solver] stability = false`) skips the
    stability test of the converged state (stable None); the load ramp still assesses its
    intermediate steps (fold detection).
    fallback_guess: (label, guess, budget), tried after the tensioned guess and before the
    ramp: guess() -> positions (n, 3) m or None, called only when it is needed (a coarse-mesh
    solution costs its own solve); with it, a stalled frozen-lattice solve from the tensioned
    guess moves on to this guess instead of handing over to plain Newton. Never raises for
    non-convergence: the result's status and reason say what happened.
    predicted: positions (n, 3) m extrapolated along the inputs' path (cosim.secant_start),
    tried first with PREDICTED_BUDGET iterations, then x0 as usual."""
    st = model.structure
    rmap = st.restraints
    x_ref = st.mesh.nodes
    cache = InfluenceCache()
    # starting points, tried in turn at the full load: the given shape x0 (a neighbour's
    # solution; a sweep limits its budget, since a neighbour in another regime - a luffing
    # sail next to a drawing one - can cost more than a fresh start), then a tensioned-
    # membrane guess; the ramp from flat with pseudo-transient regularisation is the last resort
    # label, q (or a thunk giving it), iteration budget, frozen lattice, plain Newton after a stall
    starts: list[tuple[str, object, int, bool, bool]] = []

    def reduced(x):
        return rmap.T.T @ (np.asarray(x, float) - x_ref - rmap.prescribed).ravel()
    if predicted is not None:
        starts.append(("predicted start", reduced(predicted), min(st.max_iterations, PREDICTED_BUDGET),
                       frozen_lattice and model.aero_stiffness != "full", False))
    if x0 is not None:
        starts.append((start_label, reduced(x0), min(st.max_iterations, warm_iterations or st.max_iterations),
                       frozen_lattice and (x0_is_guess or model.aero_stiffness != "full"), True))
    starts.append(("tensioned-membrane guess", lambda: tension_start(model, 1.0, cache), st.max_iterations,
                   frozen_lattice, fallback_guess is None))
    if fallback_guess is not None:
        f_label, f_guess, f_budget = fallback_guess
        starts.append((f_label, lambda: None if (x := f_guess()) is None else reduced(x),
                       min(st.max_iterations, f_budget), frozen_lattice, True))

    def next_start():
        while starts:
            label, q_start, budget, lagged, takeover = starts.pop(0)
            if callable(q_start):
                q_start = q_start()
                if q_start is None or not np.any(q_start):
                    continue
            return label, q_start, budget, lagged, takeover
        return None

    steps = load_steps or max(1, st.load_steps)
    warm, lam, dlam, q, budget, label = False, 0.0, 1.0 / steps, np.zeros(rmap.n_dof), st.max_iterations, ""
    lagged = takeover = False
    start = next_start()
    if start is not None:
        label, q, budget, lagged, takeover = start
        warm, lam, dlam = True, 1.0, 1.0
    namer = mode_namer(st)
    history: list[float] = []
    notes: list[str] = []
    iterations = 0
    halvings = 0
    regularization = 0.0 if warm else DEFAULT_REGULARIZATION
    done_steps = 0
    res = None
    path: list[tuple[float, float]] = []   # (load factor, smallest eigenvalue) along the ramp
    fold = ""
    while True:
        target = lam if warm and done_steps == 0 else min(1.0, lam + dlam)
        if warm and done_steps == 0:
            max_iter = budget
        elif len(path) >= 2 and path[-1][1] < path[-2][1]:
            max_iter = min(st.max_iterations, FOLD_BUDGET)    # approaching a fold: do not creep
        else:
            max_iter = st.max_iterations
        res = None
        if warm and done_steps == 0 and st.line_search and lagged:
            # a start at the full load: outer iterations with the lattice frozen in between
            # (lagged.py); plain Newton takes over from the best iterate when they stall,
            # unless a fallback guess follows (a stall says this start is a poor one)
            res, _ = solve_lagged(coupled_residual(model, target, cache), *frozen_lattice_parts(model, target, cache),
                                  q, tol=st.tolerance, max_outer=LAGGED_OUTER, max_steps=max_iter,
                                  mode_namer=namer, regularization=DEFAULT_REGULARIZATION)
            iterations += res.iterations
            history.extend(res.residual_history if not history else res.residual_history[1:])
            if not res.converged and takeover and max_iter > res.iterations:
                notes.append(f"{label}: {res.reason}; plain Newton from the best iterate")
                q = res.q
                max_iter -= res.iterations
                res = None
        if res is None:
            res = newton(coupled_residual(model, target, cache), q, tol=st.tolerance, max_iter=max_iter,
                         line_search=st.line_search, regularization=regularization, mode_namer=namer,
                         merit=merit, chord_below=CHORD_TAIL * st.tolerance, watchdog=WATCHDOG)
            iterations += res.iterations
            history.extend(res.residual_history if not history else res.residual_history[1:])
        if res.converged:
            q, lam = res.q, target
            done_steps += 1
            if lam >= 1.0:
                break
            stab = equilibrium_stability(model, q, cache, lam)
            if stab is not None:
                path.append((lam, stab.smallest_real))
                if not stab.stable:
                    fold = f"the equilibrium path lost stability at load factor {lam:.4g} ({stab.describe()})"
                    break
                fold = fold_ahead(path, 1.0)      # the path folds before the full load
                if fold:
                    break
            continue
        notes.append(f"load factor {target:.4g}: {res.reason}" if not (warm and done_steps == 0)
                     else f"{label}: {res.reason}")
        if warm and done_steps == 0:
            # this start failed: the next one, else a ramp from the unloaded shape
            start = next_start()
            if start is not None:
                label, q, budget, lagged, takeover = start
            else:
                warm, lam, dlam = False, 0.0, 1.0 / max(2, st.load_steps)
                q = np.zeros(rmap.n_dof)
                regularization = DEFAULT_REGULARIZATION
            continue
        fold = fold_ahead(path, target)
        if fold or halvings >= max_halvings:
            break
        halvings += 1
        dlam *= 0.5
    converged = bool(res.converged and lam >= 1.0)
    status = "converged" if converged else "luffing" if fold else "not_converged"
    x = rmap.positions(x_ref, q if converged else res.q, lam if converged else min(1.0, lam + dlam))
    stab = None
    if converged and assess_stability and model.assess_stability:
        stab = known_verdict(model, q) if iterations == 0 else None
        if stab is None:
            stab = equilibrium_stability(model, q, cache)
            if stab is not None:
                _remember_verdict(model, q, stab)
    if converged:
        reason = unstable_reason(stab, res.reason)
    elif fold:
        reason = (f"luffing: no stable equilibrium at the full dynamic pressure; {fold}; "
                  f"{iterations} iterations; last attempt: {notes[-1] if notes else res.reason}")
    else:
        reason = "; ".join(notes[-3:]) or res.reason
    sol = aero_solution(model, x, cache)
    if (converged and stab is not None and not stab.stable and stab.smallest_real <= NEUTRAL * stab.scale
            and _loaded(model, sol)):
        # a loaded sail whose equilibrium is unstable departs from it: below its fold (the
        # drawing branch ended) the solve can land on the unstable branch - that is luffing.
        # Only when the mode nearest zero is the unstable one: a negative eigenvalue far from
        # zero with the nearest ones positive (det K < 0 alone; measured with the battened
        # mainsail at 400 elements, smallest 31.5 N/m) is another instability, reported as
        # converged with stable = false and the unstable reason
        status = "luffing"
        reason = f"luffing: no stable equilibrium at the full dynamic pressure; the one found is an {reason}"
    srf = structure_result(st, x, q if converged else res.q, pressure=np.zeros(st.mesh.n_elements),
                           extra_force=vlm.nodal_forces(model.lattice, sol),
                           converged=converged, status=status, reason=reason, iterations=iterations,
                           history=history, stability=stab)
    return CoupledResult(structure=srf, aero=sol, converged=converged, status=srf.status, reason=srf.reason,
                         iterations=iterations, residual_history=tuple(history), influence_builds=cache.builds,
                         load_steps=done_steps, log=tuple(notes), lattice_solves=cache.matrices)
