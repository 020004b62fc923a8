"""Faster paths against the plain ones they replace: the vectorised quarter-chord map
against the per-node rule written out as a loop, the cached model build against a fresh
one, the node-shared Biot-Savart kernels against the segment formula evaluated directly,
and the Krylov solve of the full tangent against its dense LU."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core import analysis

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import load_case


def loop_map(mesh, flow, on_plane, te_sides, shift):
    """Rows of W for the downstream rule, one node at a time (docs/vlm.md): the
    reference the vectorised vlm.quarter_chord_map is checked against."""
    x, n = mesh.nodes, mesh.n_nodes
    nbrs = [[] for _ in range(n)]
    for a, b in mesh.edges:
        nbrs[a].append(b)
        nbrs[b].append(a)
    node_normal = np.zeros((n, 3))
    for e, tri in enumerate(mesh.triangles):
        node_normal[tri] += mesh.normals[e] * mesh.areas[e]
    node_normal /= np.linalg.norm(node_normal, axis=1, keepdims=True)
    is_te = np.zeros(n, bool)
    is_te[te_sides.ravel()] = True
    W = np.eye(n)
    for p in range(n):
        t = flow[p] - (flow[p] @ node_normal[p]) * node_normal[p]
        t /= np.linalg.norm(t)
        nb = [q for q in nbrs[p] if not on_plane[p] or on_plane[q]]
        if not nb:
            continue
        c = [(x[q] - x[p]) @ t / np.linalg.norm(x[q] - x[p]) for q in nb]
        k = int(np.argmin(c) if is_te[p] else np.argmax(c))
        if abs(c[k]) > np.cos(np.radians(45.0)):
            w = -shift if is_te[p] else shift
            W[p, p] -= w
            W[p, nb[k]] += w
    return W


@pytest.mark.parametrize("name, opts", [("mainsail", ["mesh.divisions=[12]"]),
                                        ("arrow-wing", []), ("triangular-sail", ["mesh.divisions=[9]"])])
def test_vectorised_quarter_chord_map_equals_the_node_loop(name, opts):
    case = load_case(name, opts + ["aero.lattice=quarter-chord"])
    mesh = build_mesh(case)
    onset = analysis.onset_for(case)
    flow = onset.velocity(mesh.nodes)
    lat = analysis.lattice_for(case, mesh, onset)
    # the same map without the side-edge rows: compare only nodes off the free side edges
    on_plane = np.zeros(mesh.n_nodes, bool)
    tol = 1e-9 * float(np.ptp(mesh.nodes, axis=0).max())
    for mi in lat.mirrors:
        if mi.odd:
            on_plane |= np.linalg.norm(mesh.nodes * np.asarray(mi.scale) + np.asarray(mi.offset) - mesh.nodes,
                                       axis=1) <= tol
    ref = loop_map(mesh, flow, on_plane, lat.te_sides, lattice_mod._CHORD_SHIFT["quarter-chord"])
    W = lat.node_map.toarray()
    side = np.flatnonzero(np.abs(W - ref).sum(axis=1) > 0)
    # the rows that differ are exactly those the side-edge rule adds 1/4 to (rows sum to 1)
    assert np.allclose(W.sum(axis=1), 1.0)
    assert np.allclose(np.abs(W[side] - ref[side]).sum(axis=1), 0.5)
    assert len(side) < 0.25 * mesh.n_nodes


def test_cached_model_equals_a_fresh_build_after_awa_and_heel_changes():
    """The second and later builds reuse the mesh, structure and lattice topology of a case
    that differs only in its wind; every array a solve reads must equal a fresh build's."""
    analysis.clear_model_cache()
    opts = ["mesh.divisions=[8]"]
    analysis.build_aeroelastic(load_case("mainsail", opts))
    # AWA 120 deg turns the flow enough to pick other downstream neighbours (another W)
    for change in (["flow.awa_deg=36"], ["flow.awa_deg=36", "flow.heel_deg=10"], ["flow.aws=9"],
                   ["flow.awa_deg=120"]):
        case = load_case("mainsail", opts + change)
        cached, _ = analysis.build_aeroelastic(case)
        fresh, _ = analysis.build_aeroelastic(case, cache=False)
        assert np.array_equal(cached.structure.mesh.nodes, fresh.structure.mesh.nodes)
        assert np.array_equal(cached.structure.restraints.T.toarray(), fresh.structure.restraints.T.toarray())
        assert np.array_equal(cached.structure.material.Ed, fresh.structure.material.Ed)
        assert (cached.lattice.node_map != fresh.lattice.node_map).nnz == 0
        assert np.array_equal(cached.lattice.seg_nodes, fresh.lattice.seg_nodes)
        assert np.array_equal(cached.onset.reference_velocity, fresh.onset.reference_velocity)
        x = cached.structure.mesh.nodes
        assert np.array_equal(vlm.influence(cached.lattice, x, cached.onset),
                              vlm.influence(fresh.lattice, x, fresh.onset))
    # the heel rotates the rig: the upright and heeled models must differ
    upright, _ = analysis.build_aeroelastic(load_case("mainsail", opts))
    heeled, _ = analysis.build_aeroelastic(load_case("mainsail", opts + ["flow.heel_deg=10"]))
    assert not np.allclose(upright.structure.mesh.nodes, heeled.structure.mesh.nodes)


def test_cached_solve_equals_a_fresh_solve():
    """A warm FMU-like sequence solved through the cache gives the solve of a fresh build
    to the last bit (the same arrays go into the same arithmetic)."""
    from membrane_core.solve.coupled import solve_coupled
    analysis.clear_model_cache()
    opts = ["mesh.divisions=[8]"]
    first = analysis.solve(load_case("mainsail", opts))
    case = load_case("mainsail", opts + ["flow.awa_deg=36"])
    via_cache = analysis.solve(case, x0=first.nodes)
    fresh_model, _ = analysis.build_aeroelastic(case, cache=False)
    with analysis.one_blas_thread():
        fresh = solve_coupled(fresh_model, x0=first.nodes)
    assert via_cache.converged and fresh.converged
    assert np.array_equal(via_cache.nodes, fresh.structure.positions)
    assert via_cache.force == tuple(fresh.aero.force)


def segment_velocity(p, a, b, core):
    """Katz & Plotkin (2001) eq. 10.115 for one unit vortex a -> b at points p (k, 3),
    with the n = 2 Vatistas core of radius core |b - a| (as documented in kernels)."""
    r1, r2, r0 = p - a, p - b, b - a
    c = np.cross(r1, r2)
    c2 = np.einsum("ij,ij->i", c, c)
    l2 = r0 @ r0
    u = r1 / np.linalg.norm(r1, axis=1)[:, None] - r2 / np.linalg.norm(r2, axis=1)[:, None]
    # |r1 x r2|^2 = h^2 |r0|^2, so h^4 + r_c^4 with r_c = core |r0| is (c2^2 + (core l2)^4) / l2^2
    k = (u @ r0) / (4 * np.pi * np.sqrt(c2 * c2 + (core * l2) ** 4))
    return k[:, None] * c


@pytest.mark.parametrize("core", [0.0, 0.01])
def test_node_shared_kernels_equal_the_segment_formula(core):
    """The kernels compute each point's distances to the nodes once and share them among
    the segments meeting there, for blocks of points at a time (kernels._LANES); the
    velocities must be the segment-by-segment formula's. 75 points: two full blocks and a
    short one; a second copy of the nodes with sense -1 (an odd mirror image) is the same
    segments run backwards."""
    from membrane_core.aero import kernels
    rng = np.random.default_rng(3)
    nodes = rng.standard_normal((12, 3))
    image = nodes * [1.0, -1.0, 1.0]
    ends = np.array([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [1, 5], [7, 3], [9, 11]], np.int64)
    points = rng.standard_normal((75, 3)) * 2.0
    gamma = rng.standard_normal(len(ends))
    normals = rng.standard_normal((75, 3))
    elem = np.column_stack([np.arange(len(ends)) % 20, -np.ones(len(ends), np.int64)])
    sign = np.column_stack([np.ones(len(ends)), np.zeros(len(ends))])
    for copies, sense in ((nodes[None], np.ones(1)), (np.stack([nodes, image]), np.array([1.0, -1.0]))):
        none = np.zeros((len(sense), 0, 3))
        v = kernels.induced_velocity(points, copies, ends, gamma, none, none, np.zeros(0), sense, core, np.zeros(0))
        ref = sum(g * segment_velocity(points, nodes[a], nodes[b], core) for g, (a, b) in zip(gamma, ends))
        if len(sense) == 2:
            ref = ref + sum(g * segment_velocity(points, image[b], image[a], core) for g, (a, b) in zip(gamma, ends))
        np.testing.assert_allclose(v, ref, rtol=1e-12, atol=1e-14 * np.abs(ref).max())
        A = kernels.influence_matrix(points, normals, copies, ends, elem, sign, none, none,
                                     np.zeros((0, 2), np.int64), np.zeros((0, 2)), sense, core, np.zeros(0))
        assert A.shape == (75, 75) and A.flags.f_contiguous
        for j, (a, b) in enumerate(ends):
            expected = segment_velocity(points, nodes[a], nodes[b], core)
            if len(sense) == 2:
                expected = expected + segment_velocity(points, image[b], image[a], core)
            np.testing.assert_allclose(A[:, j], np.einsum("ij,ij->i", expected, normals), rtol=1e-11, atol=1e-13)


def test_kernel_results_do_not_depend_on_blocks_or_threads():
    """The kernels take the control points in blocks (kernels._LANES) and split them over
    threads; a point's row of the influence matrix and its induced velocity must be the
    same bits whichever block it falls in, whatever the thread count (a sweep worker, the
    FMU worker and a many-core machine must agree). Half arrow wing with its y = 0 image,
    quarter-chord lattice (cores on)."""
    import numba
    from membrane_core.aero import kernels
    from membrane_core.aero.flow import wing_onset
    from membrane_core.io.mesh import planform
    mesh = planform([[0, 0, 0], [2, 0, 0], [2.25, 2.25, 0], [2.25, 2.25, 0]], (8, 16))
    onset = wing_onset(1.0, 4.0)
    lat = lattice_mod.build_lattice(mesh, "trailing_edge", symmetry="y=0", kind="quarter-chord",
                                    flow=onset.velocity(mesh.nodes))
    xv = lat.lattice_nodes(mesh.nodes)
    cp, nrm, _ = vlm.control_points(lat, xv, onset)
    vort = vlm._vortices(lat, xv, onset)
    gamma = np.random.default_rng(5).standard_normal(len(lat.seg_nodes))
    leg_gamma = np.random.default_rng(6).standard_normal(len(lat.te_nodes))

    def matrix(points, normals):
        return kernels.influence_matrix(points, normals, vort.nodes, lat.seg_nodes, lat.seg_elem, lat.seg_sign,
                                        vort.leg_p, vort.leg_u, lat.leg_elem, lat.leg_sign, vort.sense,
                                        vort.core, vort.leg_core)

    def velocity(points):
        return kernels.induced_velocity(points, vort.nodes, lat.seg_nodes, gamma, vort.leg_p, vort.leg_u,
                                        leg_gamma, vort.sense, vort.core, vort.leg_core)

    m = len(cp)
    assert m > 3 * kernels._LANES
    A, v = matrix(cp, nrm), velocity(cp)
    # the points renumbered so that every block boundary falls elsewhere (columns stay the elements)
    shifted = np.roll(np.arange(m), -47)
    assert np.array_equal(matrix(cp[shifted], nrm[shifted]), A[shifted])
    assert np.array_equal(velocity(cp[shifted]), v[shifted])
    assert np.array_equal(velocity(cp[:47]), v[:47])
    previous = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert np.array_equal(matrix(cp, nrm), A) and np.array_equal(velocity(cp), v)
    finally:
        numba.set_num_threads(previous)


def test_krylov_steps_give_the_dense_newton_solution(monkeypatch):
    """The full tangent solved by GMRES (LatticeTangent) against the same solve with every
    step taken by the dense LU of the formed tangent, as before: the same Newton iterations
    and the same shape within the convergence tolerance."""
    from membrane_core.solve import coupled
    from membrane_core.solve import newton
    from membrane_core.solve.coupled import solve_coupled
    analysis.clear_model_cache()
    case = load_case("mainsail", ["mesh.divisions=[10]"])
    model, _ = analysis.build_aeroelastic(case)
    fast = solve_coupled(model)
    monkeypatch.setattr(coupled.LatticeTangent, "factor", lambda self, shift: newton._factor(self.toarray(), shift))
    dense = solve_coupled(model)
    assert fast.converged and dense.converged
    assert fast.iterations == dense.iterations
    chord = 4.35                        # the mainsail's foot, m
    assert np.abs(fast.structure.positions - dense.structure.positions).max() < 1e-6 * chord
    np.testing.assert_allclose(fast.aero.force, dense.aero.force, rtol=1e-7)


def test_inexact_newton_forcing_cuts_krylov_iterations_not_the_answer(monkeypatch):
    # LatticeTangent.forcing: the Krylov tolerance follows the nonlinear residual
    # (FORCING_FACTOR ||r|| / f_ref, between KRYLOV_RTOL and FORCING_MAX); newton() sets it
    # before each step. Against KRYLOV_RTOL throughout: fewer Krylov iterations, the same
    # Newton iterations and equilibrium
    import scipy.sparse as sp

    from membrane_core.solve import coupled
    LT = coupled.LatticeTangent
    t = LT(sp.identity(3, format="csr"), sp.csr_matrix((3, 1)), sp.csr_matrix((1, 3)), None)
    for relative, want in ((1.0, LT.FORCING_MAX), (1e-12, LT.KRYLOV_RTOL), (float("nan"), LT.KRYLOV_RTOL),
                           (1e-6, LT.FORCING_FACTOR * 1e-6)):
        t.forcing(relative)
        assert t.rtol == pytest.approx(want, rel=1e-12)
    model, _ = analysis.build_aeroelastic(load_case("mainsail", ["mesh.divisions=[10]"]))
    counts = []
    real = LT._krylov

    def counted(self, lu, b, shift=0.0, limit=None):
        before = self.krylov_iterations
        x = real(self, lu, b, shift, limit)
        counts[-1] += self.krylov_iterations - before
        return x
    monkeypatch.setattr(LT, "_krylov", counted)
    results = []
    for forcing_max in (LT.FORCING_MAX, LT.KRYLOV_RTOL):
        monkeypatch.setattr(LT, "FORCING_MAX", forcing_max)
        counts.append(0)
        with analysis.one_blas_thread():
            results.append(coupled.solve_coupled(model))
    forced, exact = results
    assert forced.converged and exact.converged and forced.iterations == exact.iterations
    assert counts[0] < 0.75 * counts[1], counts
    assert np.abs(forced.structure.positions - exact.structure.positions).max() < 1e-6 * 4.35
    np.testing.assert_allclose(forced.aero.force, exact.aero.force, rtol=1e-8)


def test_lattice_tangent_krylov_solve_matches_its_dense_matrix():
    from membrane_core.solve import aeroelastic, coupled
    case = load_case("mainsail", ["mesh.divisions=[8]"])
    model, _ = analysis.build_aeroelastic(case)
    res = coupled.solve_coupled(model)
    st = model.structure
    q = st.restraints.T.T @ (res.structure.positions - st.mesh.nodes - st.restraints.prescribed).ravel()
    K = coupled.coupled_residual(model, 1.0, aeroelastic.InfluenceCache())(q)[1]()
    assert isinstance(K, coupled.LatticeTangent)
    b = np.random.default_rng(0).standard_normal(K.shape[0])
    x = K.factor(0.0)(b)
    assert K.krylov_iterations > 0
    np.testing.assert_allclose(x, np.linalg.solve(K.toarray(), b), rtol=1e-8, atol=1e-9 * np.abs(x).max())


def test_tangent_products_in_single_precision_match_double_and_ill_conditioned_ones_stay_double(monkeypatch):
    # LatticeTangent.matvec solves with the single-precision copy of A's LU (vlm.Factors)
    # while the Krylov tolerance is at least SINGLE_RTOL: on the converged 100-element
    # mainsail J v then agrees with the double-precision product to 1e-6 of |J v| (measured
    # 1e-8-1e-7); at tighter tolerances it is the double product. A matrix whose LU pivots
    # spread beyond SINGLE_PIVOT_RATIO offers no single-precision copy. And a solve from flat
    # never falls back to the dense tangent (with single precision at every tolerance, GMRES
    # stalled short of 1e-11 on this mesh and one step formed the dense J)
    import scipy.sparse as sp

    from membrane_core.solve import aeroelastic, coupled
    model, _ = analysis.build_aeroelastic(load_case("mainsail", ["mesh.divisions=[10]", "solver.stability=false"]))
    dense = []
    real = coupled.LatticeTangent.toarray
    monkeypatch.setattr(coupled.LatticeTangent, "toarray", lambda self: dense.append(1) or real(self))
    r = coupled.solve_coupled(model)
    assert r.converged and not dense
    st = model.structure
    q = st.restraints.T.T @ (r.structure.positions - st.mesh.nodes - st.restraints.prescribed).ravel()
    J = coupled.coupled_residual(model, 1.0, aeroelastic.InfluenceCache())(q)[1]()
    assert isinstance(J.factors, vlm.Factors) and J.factors.single() is not None
    double = coupled.LatticeTangent(J.K, J.D, J.B, tuple(J.factors))        # a plain tuple: double precision
    for seed in range(3):
        v = np.random.default_rng(seed).standard_normal(J.shape[0])
        J.forcing(1e-3)                                                     # Krylov tolerance 1e-5
        a, b = J.matvec(v), double.matvec(v)
        assert np.linalg.norm(a - b) < 1e-6 * np.linalg.norm(b)
        assert np.linalg.norm(a - b) > 0.0                                  # it did take the single path
        J.forcing(1e-12)                                                    # 1e-11: double precision
        np.testing.assert_array_equal(J.matvec(v), b)
    graded = np.diag(np.logspace(0.0, -5.0, 40)) + 1e-9 * np.ones((40, 40))
    f = vlm.factor(graded)
    assert f.single() is None
    t = coupled.LatticeTangent(sp.identity(40, format="csr"), sp.identity(40, format="csr"),
                               sp.identity(40, format="csr"), f)
    v = np.ones(40)
    np.testing.assert_allclose(t.matvec(v), v - np.linalg.solve(graded, v), rtol=1e-12)
