"""Sliding cables (a leech line free in its tabling): one tension along the whole cable."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core.structure.cables import cable_response, make_cables, sliding_bars, sliding_blocks
from membrane_core.structure.membrane import assemble_vector, element_dofs

from finite_differences import fd_jacobian


def _forces_and_tangent(cables, x):
    n3 = x.size
    f, K, T, _ = cable_response(cables, x, True)
    dofs = element_dofs(cables.edges)
    F = assemble_vector(dofs, f.reshape(len(f), 6), n3)
    Kd = np.zeros((n3, n3))
    for d, k in zip(dofs, K):
        Kd[np.ix_(d, d)] += k
    for bars, k in zip(sliding_bars(cables), sliding_blocks(cables, x)):
        d = dofs[bars].ravel()                  # a node shared by two bars appears twice: add.at
        np.add.at(Kd, np.ix_(d, d), k)
    return F, Kd, T


def _chain(sliding: bool):
    nodes = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.0], [2.0, -0.1, 0.2], [3.1, 0.0, 0.1], [4.0, 0.3, 0.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4]])
    return nodes, make_cables(nodes, [("line", edges, 2.0e5, 50.0, 0.98, sliding)])


@pytest.mark.parametrize("sliding", [True, False])
def test_cable_tangent_against_finite_differences(sliding):
    nodes, cables = _chain(sliding)
    x = nodes + 0.05 * np.sin(np.arange(nodes.size)).reshape(nodes.shape)
    _, K, _ = _forces_and_tangent(cables, x)
    fd = fd_jacobian(lambda y: _forces_and_tangent(cables, y)[0], x, 1e-6)
    assert np.linalg.norm(K - fd) / np.linalg.norm(fd) < 1e-6


def test_a_sliding_cable_has_one_tension_the_bonded_one_does_not():
    nodes, sliding = _chain(True)
    _, bonded = _chain(False)
    x = nodes.copy()
    x[2] += [0.0, 0.0, 0.3]                  # stretch the middle bars more than the end ones
    T_s = cable_response(sliding, x, False)[2]
    T_b = cable_response(bonded, x, False)[2]
    np.testing.assert_allclose(T_s, T_s[0], rtol=1e-14)
    # the one tension is that of the total length: P + EA (sum L - sum L0) / sum L0
    L = np.linalg.norm(np.diff(x, axis=0), axis=1)
    L0 = 0.98 * np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    assert T_s[0] == pytest.approx(50.0 + 2.0e5 * (L.sum() - L0.sum()) / L0.sum(), rel=1e-12)
    assert np.ptp(T_b) > 0.1 * T_b.mean()


@pytest.mark.parametrize("sliding, centred", [(True, True), (False, False)])
def test_a_load_on_a_frictionless_pulley_slides_to_the_middle(sliding, centred):
    # A rope from A = (0,0,0) over a free node M to B = (2,0,0), M pulled straight down:
    # running free through M (a frictionless pulley) the rope has one tension, so the two
    # legs make equal angles with the load and M ends at x = 1 wherever it starts (statics
    # of a pulley on a rope). Bonded to M, the legs' tensions differ and M stays off-centre.
    nodes = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, -0.5], [2.0, 0.0, 0.0]])
    cables = make_cables(nodes, [("rope", np.array([[0, 1], [1, 2]]), 1.0e4, 0.0, 1.0, sliding)])
    load = np.array([0.0, 0.0, -100.0])
    x = nodes.copy()
    free = [3, 4, 5]
    for _ in range(50):
        F, K, _ = _forces_and_tangent(cables, x)
        r = F[free] - load
        if np.linalg.norm(r) < 1e-10:
            break
        K_ff = K[np.ix_(free, free)] + 1e-9 * np.eye(3)   # y is a zero-stiffness direction
        x[1] -= np.linalg.solve(K_ff, r)
    assert np.linalg.norm(r) < 1e-10
    if centred:
        assert x[1, 0] == pytest.approx(1.0, abs=1e-9)
    else:
        assert abs(x[1, 0] - 1.0) > 0.1
