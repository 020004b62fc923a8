"""Static stability of equilibria (stability.py) and the fold test of the load ramp.

References: matrices with a known spectrum; the dense eigenvalues of the coupled tangent
(numpy); a flat stress-free membrane has no out-of-plane stiffness (a classical fact: its
geometric stiffness is the stress, zero); a fold (limit point) of a one-parameter path has
an eigenvalue vanishing like sqrt(lambda_c - lambda).
"""
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from membrane_core.solve import aeroelastic, coupled
from membrane_core.analysis import build_aeroelastic, solve
from membrane_core.io.case import load_case
from membrane_core.solve.coupled import fold_ahead
from membrane_core.solve.stability import assess

# The paper's triangular sail (Fig. 1) as the built-in case was before it was made
# mesh-converged: the quarter-chord lattice, no cloth bending, a point clew, 36 elements.
PAPER_SAIL = ["aero.lattice=quarter-chord", "material.bending=0", "restraint.1.radius=0", "mesh.divisions=[6]"]


def spectrum_matrix(eigenvalues, seed=3):
    """A non-symmetric matrix V diag(w) V^-1 with the given (real) eigenvalues."""
    rng = np.random.default_rng(seed)
    n = len(eigenvalues)
    V = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    return V @ np.diag(eigenvalues) @ np.linalg.inv(V)


@pytest.mark.parametrize("sparse", [False, True])
def test_assess_finds_the_eigenvalue_nearest_zero_and_its_sign(sparse):
    w = np.r_[0.5, np.linspace(10.0, 1e6, 38)]
    K = spectrum_matrix(w)
    s = assess(sp.csr_matrix(K) if sparse else K)
    assert s.stable and s.smallest_real == pytest.approx(0.5, rel=1e-8) and s.determinant_sign == 1
    w[0] = -0.5
    s = assess(sp.csr_matrix(spectrum_matrix(w)) if sparse else spectrum_matrix(w))
    assert not s.stable and s.smallest_real == pytest.approx(-0.5, rel=1e-8) and s.determinant_sign == -1


def test_assess_a_complex_pair_with_negative_real_part_is_unstable():
    K = np.diag(np.linspace(1.0, 100.0, 20))
    K[:2, :2] = [[-0.2, 3.0], [-3.0, -0.2]]        # eigenvalues -0.2 +- 3i
    s = assess(K)
    assert not s.stable and s.smallest.real == pytest.approx(-0.2) and abs(s.smallest.imag) == pytest.approx(3.0)
    assert s.determinant_sign == 1                 # the determinant alone would miss it


def test_assess_a_singular_tangent_is_not_stable():
    K = np.diag(np.r_[0.0, np.linspace(1.0, 10.0, 15)])
    s = assess(K)
    assert not s.stable and abs(s.smallest_real) < 1e-12


def test_flat_unloaded_sheet_at_zero_incidence_is_not_a_stable_equilibrium():
    # the triangular sail at alpha = 0 is loaded by nothing and stays flat and stress-free:
    # an exact equilibrium without out-of-plane stiffness (and, with the full aerodynamic
    # stiffness, a negative one), so it must come back stable = False
    # (the paper's sail: a cloth bending stiffness would give the flat sheet out-of-plane stiffness)
    case = load_case("triangular-sail", PAPER_SAIL + ["flow.alpha_deg=0"])
    for kind in ("follower", "full"):
        r = solve(replace(case, solver=replace(case.solver, aero_stiffness=kind)))
        assert r.status == "converged" and r.stable is False, (kind, r.reason)
        assert r.smallest_eigenvalue <= 1e-12 and "unstable equilibrium" in r.reason
        assert r.to_json()["stable"] is False


def test_loaded_sail_is_stable_and_its_smallest_eigenvalue_is_the_dense_one():
    case = load_case("triangular-sail", PAPER_SAIL)      # 36 elements: the dense eigenvalues stay cheap
    case = replace(case, solver=replace(case.solver, aero_stiffness="full"))
    r = solve(case)
    assert r.converged and r.stable is True and "unstable" not in r.reason
    model, _ = build_aeroelastic(case)
    st = model.structure
    q = st.restraints.T.T @ (r.nodes - st.mesh.nodes - st.restraints.prescribed).ravel()
    K = coupled.coupled_residual(model, 1.0, aeroelastic.InfluenceCache())(q)[1]()
    w = np.linalg.eigvals(K)
    assert r.smallest_eigenvalue == pytest.approx(w.real.min(), rel=1e-7)
    assert solve(case, rigid=True).stable is None


def test_fold_extrapolation_recovers_a_square_root_fold():
    lam_c, c = 0.8437, 37.0
    path = [(lam, c * np.sqrt(lam_c - lam)) for lam in (0.5, 0.75)]
    text = fold_ahead(path, 1.0)
    assert "0.8437" in text
    assert fold_ahead(path, 0.84) == ""                  # the fold lies beyond the target
    assert fold_ahead([(0.5, 3.0), (0.75, 4.0)], 1.0) == ""   # a stiffening path has no fold
    assert fold_ahead(path[:1], 1.0) == ""


def test_flat_cut_mainsail_below_its_fold_reports_luffing_quickly():
    # The built-in mainsail cut flat (its [design] stripes left out), 400 elements: the
    # smallest eigenvalue falls 33.8 / 17.6 / 6.3 / 1.7 N/m at AWA 25 / 20 / 18 / 17 deg,
    # and below about 16.5 deg the drawing branch has ended (a fold). Below it the solve must
    # say "luffing" after a few dozen iterations (measured 13 and 20 at 16 and 14 deg),
    # not spend hundreds on halved load steps. (The moulded sail holds on to AWA 11 deg and
    # at 9 deg fails without a fold: docs/guide.md.)
    case = replace(load_case("mainsail", ["mesh.divisions=[20]"]), design=None)
    r18 = solve(replace(case, flow=replace(case.flow, awa_deg=18.0)))
    assert r18.converged and r18.stable and 0.0 < r18.smallest_eigenvalue < 20.0
    for awa in (16.0, 14.0):
        r = solve(replace(case, flow=replace(case.flow, awa_deg=awa)), x0=r18.nodes, warm_iterations=20)
        assert r.status == "luffing", r.reason
        assert r.iterations < 100, r.iterations
        assert r.reason.startswith("luffing: no stable equilibrium")


def test_large_dense_algebra_takes_two_blas_threads_and_the_same_answer(monkeypatch):
    # kernels.dense_threads: an operation above its size runs on two BLAS threads (on a
    # machine with two cores), serial_dense() keeps one (a sweep's workers); the stability
    # of an equilibrium is the same either way, to round-off. The size limit is lowered so
    # that a small mesh's tangent counts as large.
    import contextlib
    import os

    from threadpoolctl import threadpool_info

    from membrane_core import analysis
    from membrane_core.aero import kernels
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one core: dense_threads keeps one thread")

    def blas_threads():
        return max(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
    with analysis.one_blas_thread():
        with kernels.dense_threads(1e12):
            assert blas_threads() == 2
        with kernels.serial_dense(), kernels.dense_threads(1e12):
            assert blas_threads() == 1
        with kernels.dense_threads(1e6):
            assert blas_threads() == 1
        assert blas_threads() == 1
    case = load_case("mainsail", ["mesh.divisions=[8]", "solver.aero_stiffness=full"])
    model, _ = build_aeroelastic(case)
    r = coupled.solve_coupled(model, assess_stability=False)
    q = r.structure.q
    found = {}
    for label, serial in (("two", False), ("one", True)):
        monkeypatch.setattr(kernels, "_DENSE_WORK", 0.0)
        with analysis.one_blas_thread(), (kernels.serial_dense() if serial else contextlib.nullcontext()):
            found[label] = coupled.equilibrium_stability(model, q, aeroelastic.InfluenceCache())
    assert found["two"].stable == found["one"].stable is True
    assert found["two"].determinant_sign == found["one"].determinant_sign == 1
    assert found["two"].smallest_real == pytest.approx(found["one"].smallest_real, rel=1e-8)


def _mainsail_tangent():
    case = load_case("mainsail", ["mesh.divisions=[8]", "solver.aero_stiffness=full"])
    model, _ = build_aeroelastic(case)
    r = coupled.solve_coupled(model, assess_stability=False)
    cache = aeroelastic.InfluenceCache()
    st = model.structure
    aeroelastic.exact_factors(model, st.restraints.positions(st.mesh.nodes, r.structure.q, 1.0), cache)
    return coupled.coupled_residual(model, 1.0, cache)(r.structure.q)[1]()


def test_single_precision_test_of_a_large_tangent_agrees_with_the_double_one(monkeypatch):
    # the large-mesh path (LatticeTangent of >= SINGLE_MIN_DOFS dofs) taken on a small one:
    # its J is formed in float32 and never in float64, and its verdict is the double-precision
    # one, the smallest eigenvalue within 1e-7 of the scale (single-precision rounding: 7e-9
    # of the scale measured at 1024 elements)
    from membrane_core.solve import stability
    from membrane_core.solve.aero_tangent import LatticeTangent
    J = _mainsail_tangent()
    ref = assess(J.toarray())
    formed = []
    monkeypatch.setattr(LatticeTangent, "toarray", lambda self: formed.append(1) or np.asarray(self.toarray_single()))
    monkeypatch.setattr(stability, "SINGLE_MIN_DOFS", 0)
    single = assess(_mainsail_tangent())
    assert not formed, "the double-precision tangent was formed"
    assert ref.stable and single.stable and single.determinant_sign == ref.determinant_sign == 1
    assert single.smallest_real != ref.smallest_real                       # the single path was taken
    assert abs(single.smallest_real - ref.smallest_real) < 1e-7 * ref.scale
    assert single.scale == pytest.approx(ref.scale, rel=1e-6)


@pytest.mark.parametrize("doubt", ["near neutral", "not converged"])
def test_single_precision_test_hands_a_doubtful_verdict_to_double_precision(monkeypatch, doubt):
    # a smallest eigenvalue below SINGLE_MARGIN of the scale (here: a margin of 1, every
    # eigenvalue), or Arnoldi not converged in single precision (made to fail here: on these
    # tangents it converges in a few restarts), is decided in double precision: the same
    # bits as the double-precision test
    import scipy.sparse.linalg as spla
    from membrane_core.solve import stability
    J = _mainsail_tangent()
    ref = assess(J.toarray())
    monkeypatch.setattr(stability, "SINGLE_MIN_DOFS", 0)
    if doubt == "near neutral":
        monkeypatch.setattr(stability, "SINGLE_MARGIN", 1.0)
    else:
        nearest = stability._nearest

        def failing(op, n, k, tol, maxiter=None):
            if maxiter == stability.SINGLE_ARPACK_RESTARTS:
                raise spla.ArpackNoConvergence("no convergence (forced)", np.array([]), np.array([]))
            return nearest(op, n, k, tol, maxiter)
        monkeypatch.setattr(stability, "_nearest", failing)
    again = assess(_mainsail_tangent())
    assert again.smallest == ref.smallest and again.determinant_sign == ref.determinant_sign


def test_a_step_back_to_the_equilibrium_before_takes_that_equilibriums_verdict(monkeypatch):
    # AWA 35 -> 36 -> 35 through the co-simulation layer: the step back starts at the
    # equilibrium found for 35 and accepts it as it stands (0 iterations); its stability is
    # the verdict found there, not a second test of the same tangent. Reference: the test
    # run afresh on that state once the verdicts are forgotten.
    from membrane_core import analysis, cosim
    analysis.clear_model_cache()
    case = load_case("mainsail", ["mesh.divisions=[8]"])
    tests = []
    real = coupled.equilibrium_stability
    monkeypatch.setattr(coupled, "equilibrium_stability", lambda *a, **k: tests.append(1) or real(*a, **k))
    a = cosim.default_inputs(case)
    b = cosim.Inputs(AWS=a.AWS, AWA=a.AWA + 1.0)
    first = cosim.equilibrium(case, a, None, None)
    ahead = cosim.equilibrium(case, b, a, first.nodes)
    assert first.converged and ahead.converged and len(tests) == 2
    back = cosim.equilibrium(case, a, b, ahead.nodes, before=(a, first.nodes))
    assert back.converged and back.iterations == 0 and len(tests) == 2
    assert back.stable is first.stable is True
    assert back.smallest_eigenvalue == first.smallest_eigenvalue != ahead.smallest_eigenvalue
    analysis.clear_model_cache()
    again = cosim.equilibrium(case, a, b, ahead.nodes, before=(a, first.nodes))
    assert again.iterations == 0 and len(tests) == 3
    assert again.smallest_eigenvalue == pytest.approx(back.smallest_eigenvalue, rel=1e-9)


def test_a_verdict_is_taken_only_for_the_same_state_of_the_same_model():
    from membrane_core import analysis
    analysis.clear_model_cache()
    case = load_case("mainsail", ["mesh.divisions=[8]"])
    model, _ = build_aeroelastic(case)
    r = coupled.solve_coupled(model)
    q = r.structure.q
    found = coupled.known_verdict(model, q)
    assert found is not None and found.smallest_real == r.structure.smallest_eigenvalue
    assert coupled.known_verdict(model, q * (1.0 + 1e-13)) is found      # rounding of x <-> q
    assert coupled.known_verdict(model, q * (1.0 + 1e-9)) is None        # another state
    assert coupled.known_verdict(replace(model, rho=1.1 * model.rho), q) is None
    assert coupled.known_verdict(replace(model, aero_stiffness="none"), q) is None
    other, _ = build_aeroelastic(replace(case, flow=replace(case.flow, awa_deg=case.flow.awa_deg + 1.0)))
    assert other.structure is model.structure                             # the same cached structure
    assert coupled.known_verdict(other, q) is None                        # in another wind
    analysis.clear_model_cache()
    assert coupled.known_verdict(model, q) is None


def _recording_factor(monkeypatch):
    """sparse_lu.factor, recording the precision of every factorisation."""
    from membrane_core.solve import sparse_lu
    made, factor = [], sparse_lu.factor

    def recorded(A, single=False):
        made.append(single)
        return factor(A, single)
    monkeypatch.setattr(sparse_lu, "factor", recorded)
    return made


def test_sparse_tangent_is_tested_in_single_precision_when_clearly_stable(monkeypatch):
    # a sparse tangent of at least SINGLE_SPARSE_MIN_DOFS dofs (here: any) is tested with a
    # single-precision LU first: the triangular sail's `follower` tangent, clearly stable,
    # is decided there, with its smallest eigenvalue within 1e-7 of the scale of the dense
    # eigenvalues (numpy; measured at 1024 elements: 5e-10) and no double-precision LU made
    from membrane_core.solve import stability
    case = load_case("triangular-sail", ["mesh.divisions=[10]"])
    r = solve(case)
    model, _ = build_aeroelastic(case)
    assert model.aero_stiffness == "follower"
    st = model.structure
    q = st.restraints.T.T @ (r.nodes - st.mesh.nodes - st.restraints.prescribed).ravel()
    K = coupled.coupled_residual(model, 1.0, aeroelastic.InfluenceCache())(q)[1]()
    assert sp.issparse(K)
    monkeypatch.setattr(stability, "SINGLE_SPARSE_MIN_DOFS", 0)
    made = _recording_factor(monkeypatch)
    s = assess(K)
    dense = np.linalg.eigvals(K.toarray()).real.min()
    assert made == [True]
    assert s.stable and s.determinant_sign == 1 and abs(s.smallest_real - dense) < 1e-7 * s.scale
    assert s.smallest_real > 100 * stability.SINGLE_MARGIN * s.scale


@pytest.mark.parametrize("smallest", [-0.5, 1e-4])
def test_sparse_tangent_unstable_or_near_neutral_is_decided_in_double_precision(monkeypatch, smallest):
    # unstable (an eigenvalue -0.5) or within SINGLE_MARGIN of neutral (1e-4, scale ~2.6e5):
    # the single-precision verdict is not taken; the double-precision test decides, with
    # the bits of a test made in double precision alone
    from membrane_core.solve import stability
    w = np.r_[smallest, np.linspace(10.0, 1e6, 38)]
    K = sp.csr_matrix(spectrum_matrix(w))
    ref = assess(K)
    monkeypatch.setattr(stability, "SINGLE_SPARSE_MIN_DOFS", 0)
    made = _recording_factor(monkeypatch)
    s = assess(K)
    assert made == [True, False]
    assert s.smallest == ref.smallest and s.stable == ref.stable and s.determinant_sign == ref.determinant_sign
    assert abs(s.smallest_real - smallest) < 1e-12 * s.scale


def test_permutation_sign_is_the_determinant_of_the_permutation_matrix():
    from membrane_core.solve.stability import _perm_sign
    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 40):
        for _ in range(20):
            p = rng.permutation(n)
            P = np.zeros((n, n))
            P[np.arange(n), p] = 1.0
            assert _perm_sign(p) == round(np.linalg.det(P))
    assert _perm_sign(np.arange(9)) == 1 and _perm_sign(np.r_[1, 0, np.arange(2, 9)]) == -1
