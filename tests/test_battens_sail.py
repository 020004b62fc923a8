"""Battens and mast bend in a sail: the structural tangent with battens against finite
differences, a battened mainsail that converges with its battens supporting the leech,
the prescribed mast bend, and one-line refusals."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from finite_differences import fd_jacobian
from membrane_core import load_case
from membrane_core.analysis import solve
from membrane_core.io.case_schema import CaseError
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import CaseText
from membrane_core.structure.beams import beam_terms
from membrane_core.structure.cables import cable_response, sliding_bars, sliding_blocks
from membrane_core.structure.membrane import SparsePattern, element_dofs
from membrane_core.structure.from_case import build_structure
from membrane_core.structure.equilibrium import full_residual, internal_forces

HEIGHTS = (4.4, 7.0, 9.6)      # mainsail.toml: the battens' heights, m


def battens(ei: float) -> str:
    """A --set value giving the mainsail four full-length battens of bending stiffness ei."""
    items = []
    for i, z in enumerate(HEIGHTS):
        eta = (z - 1.8) / 13.0
        items.append(f'{{ from = [0.0, 0.0, {z}], to = [{-4.3467 * (1 - eta):.4f}, {1.1647 * (1 - eta):.4f}, {z}], '
                     f'EI = {ei}, name = "batten_{i + 1}" }}')
    return "batten=[" + ", ".join(items) + "]"


def unbattened():
    """The built-in mainsail without its [[batten]] entries."""
    t = CaseText.read("mainsail")
    head, rest = t.text.split("# Three full-length battens", 1)
    return CaseText(head + rest[rest.index("[solver]"):], "unbattened.toml", t.base_dir)


def test_structural_tangent_with_battens_matches_finite_differences():
    """full_residual's tangent of the battened mainsail (structure only, a pressure load,
    a displaced shape) against central differences, relative error < 1e-6."""
    case = load_case("mainsail", ["mesh.divisions=[10]", battens(50.0)])
    mesh = build_mesh(case)
    model = build_structure(case, mesh)
    assert model.beams.n_elements > 0
    rng = np.random.default_rng(5)
    x = mesh.nodes + 0.02 * rng.standard_normal(mesh.nodes.shape)
    p = np.full(mesh.n_elements, 30.0)
    _, K, _ = full_residual(model, x, p)
    J = fd_jacobian(lambda y: full_residual(model, y, p, tangent=False)[0], x, 1e-7)
    assert np.abs(K.toarray() - J).max() < 1e-6 * np.abs(J).max()


def test_structural_tangent_in_one_pass_is_the_sum_of_its_parts():
    """The tangent is assembled in one bincount over the model's tangent_pattern; the
    built-in mainsail has every part (membrane, its sliding leech line, battens, cloth
    bending). Each part assembled on its own (the cables' block pattern, the sliding
    cable's block scattered by COO, the battens' blocks, the bending's matrix) and added
    gives the same matrix to rounding, with and without a subtracted load stiffness."""
    case = load_case("mainsail", ["mesh.divisions=[10]"])
    model = build_structure(case, build_mesh(case))
    assert model.beams.n_elements and model.cables.sliding.any() and model.bending is not None
    x = model.mesh.nodes + 0.02 * np.random.default_rng(6).standard_normal(model.mesh.nodes.shape)
    internal = internal_forces(model, x)
    Kp = np.random.default_rng(7).standard_normal(internal.membrane.stiffness.shape)
    n3 = x.size
    _, Kc, _, _ = cable_response(model.cables, x)
    sliding = sp.csr_matrix((n3, n3))
    for bars, k in zip(sliding_bars(model.cables), sliding_blocks(model.cables, x)):
        d = element_dofs(model.cables.edges[bars]).ravel()
        sliding = sliding + sp.csr_matrix((k.ravel(), (np.repeat(d, len(d)), np.tile(d, len(d)))), shape=(n3, n3))
    _, blocks = beam_terms(model.beams, x)
    battens = SparsePattern.from_blocks([element_dofs(model.beams.triples), element_dofs(model.beams.bars)],
                                        n3).assemble(list(blocks))
    for minus in (None, Kp):
        Km = internal.membrane.stiffness - (0.0 if minus is None else minus)
        parts = model.pattern.assemble([Km, Kc]) + sliding + battens + model.bending.K
        K = internal.tangent(membrane_minus=minus)
        assert abs(K - parts).max() <= 1e-14 * abs(parts).max()


def test_battens_support_the_leech():
    """Same sail and wind, without battens and with stiff (200 N m^2) full-length battens:
    the battened sail converges and its leech moves less at every batten height."""
    # on the 100-element mesh (at the converged 1600-element default the two leeches move
    # alike at the upper battens: 0.237 / 0.236 m and 0.296 / 0.293 m at 7.0 and 9.6 m)
    plain = solve(load_case(unbattened(), ["mesh.divisions=[10]"]))
    stiff = solve(load_case(unbattened(), ["mesh.divisions=[10]", battens(200.0)]))
    assert plain.converged and stiff.converged
    leech = plain.mesh.node_sets["leech"]

    def moved(r):
        u = np.linalg.norm(r.nodes[leech] - r.mesh.nodes[leech], axis=1)
        z = r.mesh.nodes[leech][:, 2]
        return np.array([u[np.argmin(np.abs(z - h))] for h in HEIGHTS])
    assert np.all(moved(stiff) < moved(plain))
    assert set(stiff.batten_moment) == {f"batten_{i}" for i in range(1, 4)}
    assert all(m > 0 for m in stiff.batten_moment.values())


@pytest.mark.parametrize("divisions", [4, 6, 10, 20])
def test_built_in_mainsail_has_three_full_length_battens(divisions):
    """From 4 divisions on, each batten runs from a luff node to a leech node over at
    least three nodes."""
    case = load_case("mainsail", [f"mesh.divisions=[{divisions}]"])
    model = build_structure(case, build_mesh(case))
    assert model.beams.names == ("batten_1", "batten_2", "batten_3")
    mesh = model.mesh
    for i in range(3):
        tri = model.beams.triples[model.beams.beam == i]
        assert tri[0, 0] in mesh.node_sets["luff"] and tri[-1, 2] in mesh.node_sets["leech"]


def test_prescribed_mast_bend_moves_the_luff_and_flattens_the_sail():
    """bend = [0.1, 0, 0] on the luff's slide line: the mid-luff node moves 0.1 m forward
    (4 s (1 - s) bend at s = 1/2) and the tack and head not at all; the mast bend takes
    luff round out of the sail, so the section at half height is flatter."""
    straight = solve(load_case("mainsail", ["mesh.divisions=[10]"]))
    bent = solve(load_case("mainsail", ["mesh.divisions=[10]", "restraint.1.bend=[0.1, 0.0, 0.0]"]))
    assert bent.converged
    luff = bent.mesh.node_sets["luff"]
    z = bent.mesh.nodes[luff][:, 2]
    mid = luff[np.argmin(np.abs(z - 8.3))]
    assert bent.nodes[mid, 0] - bent.mesh.nodes[mid, 0] == pytest.approx(0.1, abs=1e-9)
    for corner in ("tack", "head"):
        n = bent.mesh.node_sets[corner][0]
        assert bent.nodes[n, 0] - bent.mesh.nodes[n, 0] == pytest.approx(0.0, abs=1e-9)
    assert bent.sections[1]["camber"] < straight.sections[1]["camber"]


@pytest.mark.parametrize("value, words", [
    ('batten=[{ from = [0, 0, 4.4], EI = 20.0 }]', "needs to"),
    ('batten=[{ from = [0, 0, 4.4], to = [-3, 1, 4.4], EI = 0.0 }]', "positive"),
    ('batten=[{ from = [0, 0, 4.4], to = [-3, 1], EI = 20.0 }]', "is not a point"),
    ('restraint.0.bend=[0.1, 0, 0]', "bends a slide_line"),
])
def test_bad_batten_input_is_one_line(value, words):
    with pytest.raises(CaseError) as exc:
        load_case("mainsail", [value])
    assert words in str(exc.value) and "\n" not in str(exc.value)
