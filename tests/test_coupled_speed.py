"""Faster, not different: the fast paths of the coupled solve (natural-monotonicity line
search, frozen-lattice outer iterations, mesh sequencing, the Woodbury stability solve)
give the old path's answer to the convergence tolerance (docs/coupled.md)."""
import numpy as np
import pytest

from membrane_core import analysis
from membrane_core.io.case import load_case
from membrane_core.io.transfer import barycentric_map, interpolate
from membrane_core.solve import aeroelastic, coupled
from membrane_core.solve.newton import newton
from membrane_core.solve.stability import _assess


def _solve(model, x0=None, **kw):
    with analysis.one_blas_thread():
        return coupled.solve_coupled(model, x0, **kw)


def test_linear_field_is_interpolated_exactly_between_meshes():
    # a linear function is reproduced exactly by linear interpolation on any triangulation
    # (the transfer of mesh sequencing): coarse and fine meshes of the same flat triangle
    # (the designed mainsail's meshes lie on a curved mould, where it is exact only in the plane)
    coarse = analysis.build_mesh(load_case("triangular-sail", ["mesh.divisions=[5]"]))
    fine = analysis.build_mesh(load_case("triangular-sail", ["mesh.divisions=[13]"]))
    f = lambda x: np.column_stack([2.0 * x[:, 0] - x[:, 2], 0.5 + x[:, 1], x.sum(axis=1)])  # noqa: E731
    got = interpolate(coarse.nodes, coarse.triangles, f(coarse.nodes), fine.nodes)
    np.testing.assert_allclose(got, f(fine.nodes), rtol=0, atol=1e-12)
    elem, w = barycentric_map(coarse.nodes, coarse.triangles, coarse.nodes[coarse.triangles[7]].mean(axis=0)[None])
    assert elem[0] == 7 and np.allclose(w, 1.0 / 3.0)


def test_frozen_lattice_iterations_give_the_plain_newton_equilibrium():
    # the same model from flat with the frozen-lattice outer iterations and with plain
    # Newton: same equilibrium to the force tolerance, far fewer lattice solves
    model, _ = analysis.build_aeroelastic(load_case("mainsail", ["mesh.divisions=[8]"]))
    fast = _solve(model)
    plain = _solve(model, frozen_lattice=False)
    assert fast.converged and plain.converged
    chord = 4.5
    assert np.abs(fast.structure.positions - plain.structure.positions).max() < 1e-6 * chord
    f, g = fast.aero.force, plain.aero.force
    assert np.abs(f - g).max() < 1e-7 * np.linalg.norm(g)
    assert fast.lattice_solves < 0.5 * plain.lattice_solves      # 7 against 21 (both make 3 LUs)
    assert fast.residual_history[-1] <= model.structure.tolerance      # the true residual


def test_mesh_sequencing_gives_the_fine_mesh_equilibrium():
    case = load_case("triangular-sail", ["mesh.divisions=[13]", "solver.aero_stiffness=full"])
    seq, model, mesh = analysis.solve_coupled_case(case, sequencing="first")
    cold, _, _ = analysis.solve_coupled_case(case, sequencing="off")
    assert mesh.n_elements > analysis.SEQUENCE_MIN_ELEMENTS
    assert seq.converged and cold.converged and seq.log[0].startswith("coarse meshes")
    assert np.abs(seq.structure.positions - cold.structure.positions).max() < 1e-6
    assert np.abs(seq.aero.force - cold.aero.force).max() < 1e-7 * np.linalg.norm(cold.aero.force)


def test_coarse_mesh_guess_is_solved_only_when_the_tensioned_guess_stalls(monkeypatch):
    # the default order from flat ([solver] sequencing = "fallback"; the built-in triangular
    # sail sets "first"): the tensioned-membrane guess first; the coarse-mesh solution is
    # computed and tried only when that start's frozen-lattice solve stalls, which a
    # tensioned guess a hundred times too deep forces here
    case = load_case("triangular-sail", ["mesh.divisions=[13]", "solver.aero_stiffness=full",
                                         "solver.sequencing=fallback"])
    calls = []
    real = analysis.coarse_guess
    monkeypatch.setattr(analysis, "coarse_guess", lambda *a: calls.append(1) or real(*a))
    first, _, _ = analysis.solve_coupled_case(case)
    assert first.converged and not calls and not first.log
    real_start = coupled.tension_start
    monkeypatch.setattr(coupled, "tension_start", lambda *a: 100.0 * real_start(*a))
    fallback, _, _ = analysis.solve_coupled_case(case)
    assert fallback.converged and calls
    assert fallback.log[0].startswith("coarse meshes") and "tensioned-membrane guess" in fallback.log[1]
    assert np.abs(fallback.structure.positions - first.structure.positions).max() < 1e-6
    assert np.abs(fallback.aero.force - first.aero.force).max() < 1e-7 * np.linalg.norm(first.aero.force)
    with pytest.raises(Exception, match=r"\[solver\] sequencing = 'sometimes'; use one of fallback, first, off"):
        load_case("triangular-sail", ["solver.sequencing=sometimes"])


def test_natural_monotonicity_accepts_the_full_newton_step_of_a_stiff_problem():
    # a membrane in two unknowns: r = [E (u - w^2), w - 1], E = 1e6, the stiff in-plane
    # strain u - w^2 driven by the square of the soft out-of-plane w (solution u = w = 1).
    # From (0, 0.5) the full Newton step leaves ||r|| unchanged (Armijo cuts it to a half)
    # although it lands w exactly and leaves a correction a quarter of the step's: the
    # natural monotonicity test takes it, and Newton then finishes in one more step.
    E = 1e6

    def fun(q):
        u, w = q
        return np.array([E * (u - w * w), w - 1.0]), np.array([[E, -2.0 * E * w], [0.0, 1.0]]), E
    a = newton(fun, np.array([0.0, 0.5]), tol=1e-12, merit="residual")
    b = newton(fun, np.array([0.0, 0.5]), tol=1e-12, merit="correction")
    assert a.converged and b.converged
    np.testing.assert_allclose(a.q, [1.0, 1.0], atol=1e-10)
    np.testing.assert_allclose(b.q, [1.0, 1.0], atol=1e-10)
    assert b.iterations == 2 < a.iterations


def test_woodbury_stability_solve_is_the_dense_tangent(monkeypatch):
    case = load_case("triangular-sail", ["mesh.divisions=[6]", "solver.aero_stiffness=full"])
    model, _ = analysis.build_aeroelastic(case)
    r = _solve(model)
    st = model.structure
    q = st.restraints.T.T @ (r.structure.positions - st.mesh.nodes - st.restraints.prescribed).ravel()
    J = coupled.coupled_residual(model, 1.0, aeroelastic.InfluenceCache())(q)[1]()
    dense = J.toarray()
    solve, sign = J.woodbury(-0.3)
    b = np.random.default_rng(1).standard_normal(J.shape[0])
    x = solve(b)
    assert np.linalg.norm((dense + 0.3 * np.eye(len(b))) @ x - b) < 1e-10 * np.linalg.norm(b)
    assert sign == np.sign(np.linalg.det(dense + 0.3 * np.eye(len(b))))
    from membrane_core.solve import stability
    monkeypatch.setattr(stability, "WOODBURY_MIN_DOFS", 0)       # the large-mesh path on a small one
    fast, ref = _assess(J), _assess(dense)
    assert fast.smallest_real == pytest.approx(ref.smallest_real, rel=1e-8)
    assert fast.determinant_sign == ref.determinant_sign and fast.stable == ref.stable


def test_stability_test_can_be_left_out_and_changes_nothing_else():
    # [solver] stability = false: the same equilibrium, no stability outputs, no LU of the
    # converged state's influence matrix for the test (one factorisation fewer)
    opts = ["mesh.divisions=[8]"]
    with_test = analysis.solve(load_case("mainsail", opts))
    without = analysis.solve(load_case("mainsail", opts + ["solver.stability=false"]))
    assert with_test.stable is not None and with_test.smallest_eigenvalue is not None
    assert without.stable is None and without.smallest_eigenvalue is None
    assert without.status == "converged" and without.iterations == with_test.iterations
    np.testing.assert_allclose(without.force, with_test.force, rtol=1e-12)
    with pytest.raises(Exception, match="stability"):
        load_case("mainsail", opts + ["solver.stability=3"])


def test_follower_stability_test_reuses_the_lattice_factors(monkeypatch):
    # the follower tangent holds no A^-1, so its stability test must not refactorise the
    # influence matrix: a warm re-solve of the triangular sail builds one LU (its first
    # lattice solve), and its stability is that of the tangent with the exact factors
    case = load_case("triangular-sail", ["mesh.divisions=[9]"])
    model, _ = analysis.build_aeroelastic(case)
    assert model.aero_stiffness == "follower"
    first = _solve(model)
    warm_model, _ = analysis.build_aeroelastic(load_case("triangular-sail", ["mesh.divisions=[9]",
                                                                             "flow.alpha_deg=21"]))
    warm = _solve(warm_model, first.structure.positions)
    assert warm.converged and warm.influence_builds == 1
    q = warm.structure.q
    cache = aeroelastic.InfluenceCache()
    x = warm_model.structure.restraints.positions(warm_model.structure.mesh.nodes, q, 1.0)
    aeroelastic.exact_factors(warm_model, x, cache)
    K = coupled.coupled_residual(warm_model, 1.0, cache)(q)[1]()
    exact = _assess(K)
    assert warm.structure.stable == exact.stable
    assert warm.structure.smallest_eigenvalue == pytest.approx(exact.smallest_real, rel=1e-9)


def _counted_cubic(formed):
    """r = [a^3 + a - 2, b - a^2] (root (1, 1)) with a lazy tangent that counts its formations."""
    def fun(q):
        a, b = q

        def tangent():
            formed.append(1)
            return np.array([[3.0 * a * a + 1.0, 0.0], [-2.0 * a, 1.0]])
        return np.array([a**3 + a - 2.0, b - a * a]), tangent, 1.0
    return fun


def test_newton_tail_reuses_the_last_factorisation_and_keeps_the_answer():
    # chord_below: once a step has cut the residual a hundredfold within chord_below of the
    # reference, the next steps reuse the last tangent's factorisation (no tangent formed)
    # while they too contract a hundredfold; the convergence test stays on the true residual
    fresh, chord = [], []
    a = newton(_counted_cubic(fresh), np.array([2.0, 0.0]), tol=1e-12, merit="correction")
    b = newton(_counted_cubic(chord), np.array([2.0, 0.0]), tol=1e-12, merit="correction", chord_below=1e-4)
    assert a.converged and b.converged
    np.testing.assert_allclose(b.q, [1.0, 1.0], atol=1e-12)
    assert len(fresh) == a.iterations == 6                 # a tangent per step
    assert len(chord) == 4 < b.iterations                  # the steps from 7.2e-5 on are chord steps
    assert b.residual_history[-1] <= 1e-12


def test_newton_chord_step_that_fails_its_line_search_falls_back_to_a_fresh_tangent(monkeypatch):
    # a reused factorisation whose direction no longer descends: the step is rejected and the
    # same iterate gets its own tangent; Newton converges as without the chord
    from membrane_core.solve import newton as newton_module
    monkeypatch.setattr(newton_module, "CHORD_CONTRACTION", 10.0)    # a chord from the second step on
    formed, uses = [], []
    base = _counted_cubic(formed)

    class Tangent:
        def __init__(self, K):
            self.K = K

        def factor(self, shift):
            own = []

            def solve(b):       # right for its own step, an ascent direction when reused
                own.append(1)
                uses.append(1)
                x = np.linalg.solve(self.K, b)
                return x if len(own) == 1 else -x
            return solve

    def fun(q):
        r, tangent, ref = base(q)
        return r, (lambda: Tangent(tangent())), ref
    res = newton(fun, np.array([2.0, 0.0]), tol=1e-12, merit="residual", chord_below=1e9)
    assert res.converged
    np.testing.assert_allclose(res.q, [1.0, 1.0], atol=1e-12)
    assert len(formed) == res.iterations and len(uses) > len(formed)   # every chord tried was refused


def _stiff_and_soft(q):
    """r = [30 (a - b^2), b - 1] (root (1, 1)): from (0, 0) the full Newton step moves b to
    1 and raises the stiff residual thirtyfold, and the next step is exact - the pattern
    of a warm membrane step, whose in-plane forces overshoot when the sheet moves."""
    a, b = q
    return np.array([30.0 * (a - b * b), b - 1.0]), np.array([[30.0, -60.0 * b], [0.0, 1.0]]), 1.0


def _arctan(q):
    """r = arctan q (root 0): from 3 the full Newton step lands at -9.5, from where plain
    Newton diverges."""
    return np.arctan(q), np.array([[1.0 / (1.0 + q[0] ** 2)]]), 1.0


@pytest.mark.parametrize("merit", ["correction", "residual"])
def test_newton_watchdog_takes_a_full_step_that_pays_off_and_undoes_one_that_does_not(merit):
    # watchdog=1: a full step the line search refuses is taken once anyway, and kept only when
    # the next step beats the iterate before it. Reference: the roots (1, 1) and 0, and Newton
    # with the line search alone
    plain = newton(_stiff_and_soft, np.zeros(2), tol=1e-12, merit=merit)
    watched = newton(_stiff_and_soft, np.zeros(2), tol=1e-12, merit=merit, watchdog=1)
    assert plain.converged and watched.converged
    np.testing.assert_allclose(watched.q, [1.0, 1.0], atol=1e-12)
    assert watched.iterations == 2 < plain.iterations
    assert watched.residual_history[1] == pytest.approx(30.0 * watched.residual_history[0])  # taken on trust
    plain = newton(_arctan, np.array([3.0]), tol=1e-12, merit=merit)
    watched = newton(_arctan, np.array([3.0]), tol=1e-12, merit=merit, watchdog=1)
    assert plain.converged and watched.converged and abs(watched.q[0]) < 1e-12
    # the full step and the one after it are spent, then Newton goes on from 3 as without it
    assert watched.iterations == plain.iterations + 2
    assert watched.residual_history[1] > watched.residual_history[0]
    assert watched.residual_history[2:] == plain.residual_history


def test_newton_watchdog_that_runs_out_of_iterations_returns_the_better_iterate():
    res = newton(_arctan, np.array([3.0]), tol=1e-12, max_iter=1, watchdog=1)
    assert not res.converged and res.q[0] == 3.0
    assert res.residual == pytest.approx(np.arctan(3.0)) == res.residual_history[0]


def test_chord_tail_of_a_warm_coupled_step_gives_the_fresh_tangent_answer(monkeypatch):
    # the coupled solve's tail (coupled.CHORD_TAIL): a warm +1 deg step of the mainsail takes
    # its last step with the tangent of the step before; against fresh tangents throughout:
    # one factorisation fewer, the same iterations and equilibrium to the tolerance
    opts = ["mesh.divisions=[8]", "solver.stability=false"]
    flat = analysis.solve_coupled_case(load_case("mainsail", opts))[0]
    model, _ = analysis.build_aeroelastic(load_case("mainsail", opts + ["flow.awa_deg=36"]))
    factored = []
    real = coupled.LatticeTangent.factor
    monkeypatch.setattr(coupled.LatticeTangent, "factor", lambda self, shift: factored.append(1) or real(self, shift))
    results, counts = [], []
    for tail in (coupled.CHORD_TAIL, 0.0):
        monkeypatch.setattr(coupled, "CHORD_TAIL", tail)
        factored.clear()
        results.append(_solve(model, flat.structure.positions))
        counts.append(len(factored))
    chord, fresh = results
    assert chord.converged and fresh.converged and chord.iterations == fresh.iterations
    assert counts[0] == counts[1] - 1, counts
    assert chord.residual_history[-1] <= model.structure.tolerance
    assert np.abs(chord.structure.positions - fresh.structure.positions).max() < 1e-6 * 4.35
    np.testing.assert_allclose(chord.aero.force, fresh.aero.force, rtol=1e-8)


@pytest.mark.parametrize("rate, along, refined", [(0.03, 0.05, True), (0.3, 0.01, False)])
def test_refinement_with_a_nearby_lu_reaches_round_off_or_gives_way_to_a_new_lu(rate, along, refined):
    # aeroelastic.lattice_strengths: the LU of a nearby influence matrix A as the preconditioner
    # of iterative refinement on A + E. With E = rate A u u^T (|u| = 1) each step cuts the
    # error by exactly `rate`; the right-hand side's small component along u keeps the first
    # residual below REFINE_FIRST. At 0.03 per step (the 4096-element mainsail's tail: 1.7e-3
    # -> 1.9e-5 -> 2.6e-7 ...) it refines to REFINE_RTOL; at 0.3 per step, slower than
    # REFINE_RATE, it returns None (a new LU is made)
    import scipy.linalg
    rng = np.random.default_rng(3)
    m = 300
    A = np.eye(m) + rng.standard_normal((m, m)) / (4.0 * np.sqrt(m))
    u = rng.standard_normal(m)
    u /= np.linalg.norm(u)
    E = rate * (A @ u)[:, None] * u[None, :]
    y = rng.standard_normal(m)
    y += (along * np.linalg.norm(y) - u @ y) * u                # A^-1 b: this fraction along u
    b = A @ y
    first = np.linalg.norm(E @ y) / np.linalg.norm(b)
    assert first < aeroelastic.REFINE_FIRST
    gamma = aeroelastic.lattice_strengths(A + E, scipy.linalg.lu_factor(A), b)
    if refined:
        assert gamma is not None
        assert np.linalg.norm((A + E) @ gamma - b) <= aeroelastic.REFINE_RTOL * np.linalg.norm(b)
    else:
        assert gamma is None


def test_tangent_reuses_an_earlier_lu_as_preconditioner_and_falls_back_to_its_own(monkeypatch):
    # LatticeTangent(reuse={"lu", "allow"}): GMRES preconditioned by the LU of a nearby K of
    # the same pattern solves J without factorising K; an LU of a matrix far from K leaves
    # GMRES short within REUSE_MAXITER, and K's own LU is made and kept for the next tangent
    import scipy.linalg
    import scipy.sparse as sp

    from membrane_core.solve import aero_tangent, sparse_lu
    rng = np.random.default_rng(5)
    n, m = 60, 8
    base = sp.random(n, n, density=0.1, random_state=6, format="csr") + sp.identity(n, format="csr") * 4.0
    K = (base + base.T).tocsr()
    D = sp.csr_matrix(rng.standard_normal((n, m)) * 0.1)
    B = sp.csr_matrix(rng.standard_normal((m, n)) * 0.1)
    A = np.eye(m) + 0.1 * rng.standard_normal((m, m))
    factors = scipy.linalg.lu_factor(A)
    J = K.toarray() - D.toarray() @ np.linalg.solve(A, B.toarray())
    b = rng.standard_normal(n)
    made = []
    real = sparse_lu.factor
    monkeypatch.setattr(sparse_lu, "factor", lambda P, **kw: made.append(1) or real(P, **kw))
    near = (K + 1e-6 * sp.identity(n, format="csr")).tocsr()
    far = sp.diags(np.logspace(-3.0, 3.0, n) * rng.choice([-1.0, 1.0], n), format="csr")   # unrelated to K
    for old, lus in ((real(near), 0), (real(far), 1)):
        made.clear()
        reuse = {"lu": old, "allow": True}
        t = aero_tangent.LatticeTangent(K, D, B, factors, reuse=reuse)
        t.forcing(1e-12)
        x = t.factor(0.0)(b)
        assert np.linalg.norm(J @ x - b) < 1e-9 * np.linalg.norm(b)
        assert len(made) == lus
        assert (reuse["lu"] is old) == (lus == 0)          # its own LU replaces a poor one
    made.clear()
    aero_tangent.LatticeTangent(K, D, B, factors, reuse={"lu": real(near), "allow": False}).factor(0.0)
    assert len(made) == 1                                   # not allowed: its own LU, as before


def _ill_conditioned_tangent(n=200, m=12, seed=11):
    # K like a membrane's (stiff chain plus soft diagonal, condition about 4e5) and a small
    # dense lattice part, as LatticeTangent holds them
    import scipy.linalg
    import scipy.sparse as sp
    rng = np.random.default_rng(seed)
    lap = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr")
    K = (lap * 1e4 + sp.diags(np.logspace(-1.0, 1.0, n))).tocsr()
    D = sp.csr_matrix(rng.standard_normal((n, m)))
    B = sp.csr_matrix(rng.standard_normal((m, n)) * 0.1)
    A = np.eye(m) + 0.1 * rng.standard_normal((m, m))
    J = K.toarray() - D.toarray() @ np.linalg.solve(A, B.toarray())
    return K, D, B, scipy.linalg.lu_factor(A), J, rng.standard_normal(n)


def test_flexible_gmres_reaches_the_true_residual_with_a_single_precision_preconditioner():
    # fgmres.py against a direct solve; scipy's right-preconditioned GMRES with the same
    # single-precision preconditioner reports convergence but its x misses the tolerance
    import scipy.sparse.linalg as spla

    from membrane_core.solve import sparse_lu
    from membrane_core.solve.fgmres import fgmres
    K, D, B, factors, J, b = _ill_conditioned_tangent()
    lu = sparse_lu.factor(K, single=True)
    x, its = fgmres(lambda v: J @ v, lu.solve, b, 1e-12, 60)
    exact = np.linalg.solve(J, b)
    assert np.linalg.norm(J @ x - b) < 1e-11 * np.linalg.norm(b)
    assert np.linalg.norm(x - exact) < 1e-6 * np.linalg.norm(exact)
    assert its < 60
    op = spla.LinearOperator(J.shape, matvec=lambda y: J @ lu.solve(y), dtype=float)
    y, _ = spla.gmres(op, b, rtol=1e-12, atol=0.0, restart=60, maxiter=1)
    assert np.linalg.norm(J @ lu.solve(y) - b) > 1e-10 * np.linalg.norm(b)


def test_a_single_precision_preconditioner_still_solves_the_tangent_to_its_tolerance(monkeypatch):
    # LatticeTangent.SINGLE_LU_MIN_DOFS: K's LU in single precision, with flexible GMRES. The
    # step must reach the Krylov tolerance on J itself with that LU alone (no double-precision
    # LU, no dense fallback) and equal the double-precision step to that tolerance
    from membrane_core.solve import aero_tangent, sparse_lu
    K, D, B, factors, J, b = _ill_conditioned_tangent()
    made = []
    real = sparse_lu.factor
    monkeypatch.setattr(sparse_lu, "factor", lambda P, single=False: made.append(single) or real(P, single=single))
    steps = {}
    for single in (False, True):
        monkeypatch.setattr(aero_tangent.LatticeTangent, "SINGLE_LU_MIN_DOFS", 0 if single else 10**9)
        made.clear()
        t = aero_tangent.LatticeTangent(K, D, B, factors)
        t.forcing(1e-12)
        x = t.factor(0.0)(b)
        assert made == [single]
        assert t._dense is None                                  # no dense fallback
        assert np.linalg.norm(J @ x - b) < 1e-9 * np.linalg.norm(b)
        steps[single] = x
    assert np.linalg.norm(steps[True] - steps[False]) < 1e-8 * np.linalg.norm(steps[False])


def test_a_failing_single_precision_preconditioner_hands_over_to_the_double_precision_lu(monkeypatch):
    # when the Krylov solve with K's single-precision LU falls short, K's double-precision LU
    # is made and tried before the dense tangent
    from membrane_core.solve import aero_tangent, sparse_lu
    K, D, B, factors, J, b = _ill_conditioned_tangent()
    made = []
    real = sparse_lu.factor
    monkeypatch.setattr(sparse_lu, "factor", lambda P, single=False: made.append(single) or real(P, single=single))
    monkeypatch.setattr(aero_tangent.LatticeTangent, "SINGLE_LU_MIN_DOFS", 0)
    monkeypatch.setattr(aero_tangent, "fgmres", lambda *a, **k: (np.zeros(len(b)), 1))   # falls short
    t = aero_tangent.LatticeTangent(K, D, B, factors)
    t.forcing(1e-12)
    x = t.factor(0.0)(b)
    assert made == [True, False]
    assert t._dense is None
    assert np.linalg.norm(J @ x - b) < 1e-9 * np.linalg.norm(b)


def test_frozen_lattice_tail_reuses_the_sparse_lu_and_keeps_the_equilibrium(monkeypatch):
    # lagged.REUSE_BELOW: below a true residual of 1e-4 the inner steps precondition GMRES
    # with the last sparse LU made. From flat on the 100-element mainsail: fewer sparse LUs
    # than with the reuse off, the same iterations and equilibrium to the tolerance
    from membrane_core.solve import lagged, sparse_lu
    model, _ = analysis.build_aeroelastic(load_case("mainsail", ["mesh.divisions=[10]", "solver.stability=false"]))
    made = []
    real = sparse_lu.factor
    monkeypatch.setattr(sparse_lu, "factor", lambda P, **kw: made.append(1) or real(P, **kw))
    results, counts = [], []
    for below in (lagged.REUSE_BELOW, 0.0):
        monkeypatch.setattr(lagged, "REUSE_BELOW", below)
        made.clear()
        results.append(_solve(model))
        counts.append(len(made))
    reused, fresh = results
    assert reused.converged and fresh.converged and reused.iterations == fresh.iterations
    assert counts[0] < counts[1], counts
    assert np.abs(reused.structure.positions - fresh.structure.positions).max() < 1e-6 * 4.35
    np.testing.assert_allclose(reused.aero.force, fresh.aero.force, rtol=1e-8)


def test_sparse_lu_gives_the_same_bits_first_time_and_after(monkeypatch):
    # sparse_lu.factor: the ordering is found once per pattern and every factorisation, the
    # first included, factors the permuted matrix in it, so a solve does not depend on what
    # was factorised before (the first one used to return the ordering run's own LU, and a
    # solve in a fresh process differed from the same solve after others by 1e-14 of the
    # force: a resumed sweep's CSV was then not byte-identical)
    import scipy.sparse as sp

    from membrane_core.solve import sparse_lu
    monkeypatch.setattr(sparse_lu, "_ORDERINGS", type(sparse_lu._ORDERINGS)())
    rng = np.random.default_rng(8)
    n = 300
    A = sp.random(n, n, density=0.02, random_state=9, format="csc")
    A = (A + A.T + sp.diags(rng.uniform(4.0, 8.0, n))).tocsc()
    A.data += 1e-3 * rng.standard_normal(A.nnz)                 # not symmetric in value
    b = rng.standard_normal(n)
    first = sparse_lu.factor(A).solve(b)
    again = sparse_lu.factor(A).solve(b)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_allclose(A @ first, b, rtol=0, atol=1e-12 * np.abs(b).max())

    # and the coupled solve: the second point of a warm-started chain solved in a fresh
    # state (no orderings known) equals the chain's own
    monkeypatch.setattr(sparse_lu, "_ORDERINGS", type(sparse_lu._ORDERINGS)())
    cases = [load_case("triangular-sail", ["mesh.divisions=[10]", f"flow.alpha_deg={a}"]) for a in (4, 6)]
    x = analysis.solve(cases[0]).nodes
    chain = analysis.solve(cases[1], x0=x).force
    monkeypatch.setattr(sparse_lu, "_ORDERINGS", type(sparse_lu._ORDERINGS)())
    np.testing.assert_array_equal(analysis.solve(cases[1], x0=x).force, chain)


def test_fixed_pattern_products_are_the_sparse_products_and_do_not_depend_on_history():
    # reduction.ReducedTangents: the reduced tangent T^T K_s T - (W T)^T K_a (W T) and the
    # lattice factors B (W T), (W T)^T D on patterns found once, against scipy's own sparse
    # products of the same matrices; a model with another lattice-node map of the same
    # pattern (its weights changed) reweights the patterns and gets the bits of a fresh build
    from dataclasses import replace

    import scipy.sparse as sp

    from membrane_core.solve import aero_tangent, lattice_factors, reduction
    from membrane_core.structure.equilibrium import internal_forces
    reduction._REDUCED.clear()
    rng = np.random.default_rng(2)
    for name in ("triangular-sail", "mainsail"):
        case = load_case(name, ["mesh.divisions=[8]"])
        model = analysis.build_aeroelastic(case)[0]
        x = analysis.solve_coupled_case(case)[0].structure.positions
        W = model.lattice.node_map.copy()
        W.data = W.data * (1.0 + 0.1 * rng.standard_normal(W.nnz))
        other = replace(model, lattice=replace(model.lattice, node_map=W))
        for m in (model, other):
            st = m.structure
            T = st.restraints.T
            sol = aeroelastic.aero_solution(m, x, aeroelastic.InfluenceCache())
            internal = internal_forces(st, x)
            rt = reduction.reduced_tangents(m)
            fresh = reduction.ReducedTangents(m)
            assert (rt._K is fresh._K) is False and (m is model or rt._K._terms is reduction.reduced_tangents(
                model)._K._terms)                   # the other model reweights the first one's patterns
            got = rt.K(internal.tangent_values(), aero_tangent.aero_load_values(m, st, sol, 1.0, "full"))
            want = (T.T @ (internal.tangent() - aero_tangent.aero_load_stiffness(m, st, sol, 1.0, "full")) @ T)
            scale = abs(want).max()
            assert abs(got - want).max() <= 1e-14 * scale
            values = lattice_factors.jacobian_values(m, sol, rt.pattern)
            D, B = rt.factors(*values)
            D0, B0 = lattice_factors.lattice_jacobian_factors(m, x, sol, T)
            assert abs(D - D0).max() <= 1e-14 * abs(D0).max() and abs(B - B0).max() <= 1e-14 * abs(B0).max()
            again = fresh.K(internal.tangent_values(), aero_tangent.aero_load_values(m, st, sol, 1.0, "full"))
            np.testing.assert_array_equal(got.data, again.data)
            np.testing.assert_array_equal(fresh.factors(*values)[0].data, D.data)
            # K_s alone and K_a alone share the pattern, so their difference is the whole
            assert sp.isspmatrix_csr(got)
            diff = reduction.difference(rt.K(internal.tangent_values(), None),
                                        rt.aero(aero_tangent.aero_load_values(m, st, sol, 1.0, "full")))
            np.testing.assert_array_equal(diff.indices, got.indices)
            assert abs(diff - got).max() <= 1e-14 * scale
    assert reduction.reduced_tangents(other) is rt


def test_fixed_product_of_random_maps_is_the_sparse_product():
    # FixedProduct against scipy on random patterns with duplicate input entries and maps
    # with rows of zero to three entries; reweighted maps of the same pattern as well
    import scipy.sparse as sp

    from membrane_core.solve.reduction import FixedProduct
    rng = np.random.default_rng(3)
    rows, cols = rng.integers(0, 40, 500), rng.integers(0, 40, 500)
    L = sp.random(40, 15, density=0.08, random_state=4, format="csr")
    R = sp.random(40, 12, density=0.08, random_state=5, format="csr")
    vals = rng.standard_normal(500)
    X = sp.coo_matrix((vals, (rows, cols)), shape=(40, 40)).tocsr()
    r2, c2 = rows % 15, cols % 15                  # a second term with the identity on the left
    X2 = sp.coo_matrix((vals, (r2, c2)), shape=(15, 15)).tocsr()
    P = FixedProduct((15, 12), [(rows, cols, L, R), (r2, c2, None, R[:15])])
    want = L.T @ X @ R + X2 @ R[:15]
    got = P(vals, vals)
    assert abs(got - want).max() <= 1e-13 * abs(want).max()
    L2, R2 = L.copy(), R.copy()
    L2.data = rng.standard_normal(L.nnz)
    R2.data = rng.standard_normal(R.nnz)
    got2 = P.reweighted([(L2, R2), (None, R2[:15])])(vals, vals)
    want2 = L2.T @ X @ R2 + X2 @ R2[:15]
    assert abs(got2 - want2).max() <= 1e-13 * abs(want2).max()


def test_sparse_lu_keys_that_collide_still_factor_each_matrix(monkeypatch):
    # the kept ordering carries a map of where the permuted matrix's entries sit; two
    # patterns under one key (a hash collision, forced here) must each be factorised as
    # themselves, not through the other's map
    import scipy.sparse as sp

    from membrane_core.solve import sparse_lu
    monkeypatch.setattr(sparse_lu, "_ORDERINGS", type(sparse_lu._ORDERINGS)())
    monkeypatch.setattr(sparse_lu, "_key", lambda A: "one key")
    rng = np.random.default_rng(4)
    b = rng.standard_normal(120)
    for seed in (1, 2, 1):
        A = sp.random(120, 120, density=0.03, random_state=seed, format="csr")
        A = (A + A.T + sp.diags(rng.uniform(4.0, 8.0, 120))).tocsr()
        x = sparse_lu.factor(A).solve(b)
        np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12 * np.abs(b).max())
