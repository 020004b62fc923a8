"""Faster paths against the plain ones they replace: the vectorised quarter-chord map
against the per-node rule written out as a loop, and the cached model build against a
fresh one."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core import analysis, vlm
from membrane_core.case import build_mesh, load_case


def loop_map(mesh, flow, on_plane, te_sides):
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
            w = -0.25 if is_te[p] else 0.25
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
    ref = loop_map(mesh, flow, on_plane, lat.te_sides)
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
    from membrane_core.coupled import solve_coupled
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
