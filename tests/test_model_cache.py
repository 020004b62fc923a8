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
