"""Cloth bending (structure/bending.py): energy of a bent sheet, rigid-motion invariance,
forces as the energy's gradient, and a simply supported strip against beam theory.

References: the bending energy 1/2 B kappa^2 per unit area of a cylinder; the Euler-
Bernoulli beam under a uniform load, w_mid = 5 p L^4 / (384 B) (B per unit width).
"""
import numpy as np
import pytest

from membrane_core.io.case_schema import ReinforcementSpec, RestraintSpec, SolverSpec
from membrane_core.io.case import parse_case
from membrane_core.io.mesh import planform
from membrane_core.solve.structural import solve_structure
from membrane_core.structure.bending import bending_energy, bending_forces, make_bending, recovered_hessian
from membrane_core.structure.materials import Isotropic
from membrane_core.structure.model import build_model, patch_bending
from tests.finite_differences import fd_jacobian

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


def bent(nodes, kappa, angle_deg):
    """The flat sheet rolled onto a cylinder of curvature kappa about an in-plane axis
    normal to the direction at angle_deg (an isometry: no stretch)."""
    a = np.radians(angle_deg)
    d = np.array([np.cos(a), np.sin(a), 0.0])
    s = nodes @ d
    R = 1.0 / kappa
    x = nodes - np.outer(s, d) + np.outer(R * np.sin(s / R), d)
    x[:, 2] = R * (1 - np.cos(s / R))
    return x


def test_a_rolled_sheet_stores_half_B_kappa_squared_per_area_at_any_orientation():
    # A cylinder has |grad grad w|^2 = kappa^2; gradient recovery is one-sided at the edge,
    # so the energy converges to 1/2 B kappa^2 A at first order in h (measured: deficit
    # 5.3 % at 32 x 32, 10.7 % at 16 x 16), the same for every direction of the axis.
    B, kappa = 2.0, 0.7
    deficit = []
    for k in (16, 32):
        mesh = planform(SQUARE, (k, k))
        bend = make_bending(mesh.nodes, mesh.triangles, np.full(mesh.n_elements, B))
        ratio = [bending_energy(bend, bent(mesh.nodes, kappa, a), mesh.nodes) / (0.5 * B * kappa**2)
                 for a in (0.0, 30.0, 45.0, 70.0)]
        assert max(ratio) - min(ratio) < 0.02 * max(ratio)
        deficit.append(1.0 - np.mean(ratio))
    assert 0 < deficit[1] < 0.07
    assert 1.7 < deficit[0] / deficit[1] < 2.3            # first order


def test_a_rigid_motion_costs_nothing_even_a_large_rotation():
    mesh = planform(SQUARE, (6, 6))
    bend = make_bending(mesh.nodes, mesh.triangles, np.ones(mesh.n_elements))
    th = 1.1
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    x = mesh.nodes @ R.T + [0.3, -2.0, 0.5]
    assert bending_energy(bend, x, mesh.nodes) < 1e-24
    assert np.abs(bending_forces(bend, x, mesh.nodes)).max() < 1e-12


def test_forces_are_the_gradient_of_the_energy_and_the_tangent_is_symmetric():
    mesh = planform([[0, 0, 0], [1.0, 0.1, 0], [0.9, 1.2, 0], [-0.2, 0.8, 0]], (4, 4))   # distorted
    rng = np.random.default_rng(3)
    bend = make_bending(mesh.nodes, mesh.triangles, rng.uniform(0.5, 2.0, mesh.n_elements))
    x = mesh.nodes + 0.05 * rng.standard_normal(mesh.nodes.shape)
    fd = fd_jacobian(lambda y: bending_energy(bend, y, mesh.nodes), x, 1e-6).ravel()
    f = bending_forces(bend, x, mesh.nodes)
    assert np.abs(f - fd).max() < 1e-6 * np.abs(f).max()
    K = bend.K.toarray()
    assert np.abs(K - K.T).max() < 1e-12 * np.abs(K).max()


def test_the_recovered_hessian_vanishes_on_linear_fields_and_is_exact_inside_for_quadratics():
    mesh = planform([[0, 0, 0], [1.0, 0.1, 0], [0.9, 1.2, 0], [-0.2, 0.8, 0]], (6, 6))
    H, area = recovered_hessian(mesh.nodes, mesh.triangles)
    lin = mesh.nodes @ [2.0, -3.0, 0.0] + 1.0
    assert np.abs(H @ lin).max() < 1e-10
    assert area.sum() == pytest.approx(mesh.areas.sum(), rel=1e-12)
    quad = mesh.nodes[:, 0] ** 2            # d2/dx2 = 2; on a uniform structured mesh the
    uniform = planform(SQUARE, (8, 8), layout="structured")           # interior elements get it exactly
    Hq = (recovered_hessian(uniform.nodes, uniform.triangles)[0] @ uniform.nodes[:, 0] ** 2).reshape(-1, 9)
    far = np.flatnonzero(~np.isin(uniform.triangles, uniform.boundary_nodes).any(axis=1))
    inner = [t for t in far if not np.isin(uniform.triangles[t], np.unique(uniform.triangles[
        np.isin(uniform.triangles, uniform.boundary_nodes).any(axis=1)])).any()]
    np.testing.assert_allclose(Hq[inner, 0], 2.0, rtol=1e-10)
    assert quad is not None


def test_a_simply_supported_strip_under_pressure_deflects_as_a_beam():
    # Strip L x b, w = 0 on the ends x = 0, L (free to slide in-plane, so the sheet bends
    # without stretching), free sides; uniform follower pressure p << B/L^3 (small deflection).
    Lx, b, B, p = 1.0, 0.5, 1.0, 1e-4
    mesh = planform([[0, 0, 0], [Lx, 0, 0], [Lx, b, 0], [0, b, 0]], (32, 16), layout="structured")
    ends = np.flatnonzero(np.isclose(mesh.nodes[:, 0], 0) | np.isclose(mesh.nodes[:, 0], Lx))
    pin = np.flatnonzero(np.all(np.isclose(mesh.nodes, 0), axis=1))
    guide = np.flatnonzero(np.isclose(mesh.nodes[:, 0], Lx) & np.isclose(mesh.nodes[:, 1], 0))
    mesh = mesh.with_sets({"ends": ends, "pin": pin, "guide": guide})
    restraints = [RestraintSpec(set="ends", type="slide_plane", normal=(0, 0, 1)),
                  RestraintSpec(set="pin", type="fixed"),
                  RestraintSpec(set="guide", type="slide_line", direction=(1, 0, 0))]
    # tolerance 1e-6: the bending tangent (~B/h^4) against forces ~p h^2 leaves round-off near 1e-7
    model = build_model(mesh, Isotropic(Ed=1e3, nu=0.0, wrinkling=False), restraints, pressure=p,
                        solver=SolverSpec(tolerance=1e-6, max_iterations=40), bending=B, regularization=0.0)
    res = solve_structure(model)
    assert res.converged
    mid = np.isclose(mesh.nodes[:, 0], 0.5 * Lx)
    w_mid = np.abs(res.displacement[mid, 2]).mean()
    # measured: +0.55 % at 16 x 8, -0.03 % at 32 x 16
    assert w_mid == pytest.approx(5 * p * Lx**4 / (384 * B), rel=0.005)


def test_a_patch_bending_stiffness_adds_on_its_elements_and_the_case_keys_parse():
    mesh = planform(SQUARE, (4, 4))
    mesh = mesh.with_sets({"corner": np.array([0])})
    B = patch_bending(mesh, [ReinforcementSpec(set="corner", bending=3.0), ReinforcementSpec(set="corner", bending=1.0)])
    touching = np.isin(mesh.triangles, [0]).any(axis=1)
    np.testing.assert_array_equal(B, np.where(touching, 4.0, 0.0))
    case = parse_case({"mesh": {"corners": SQUARE}, "material": {"Ed": 1e5, "bending": 0.2},
                       "reinforcement": [{"set": "le_root", "bending": 1.5, "radius": 0.3}],
                       "restraint": [{"set": "leading_edge", "type": "fixed"}]})
    assert case.material.bending == 0.2 and case.reinforcements[0].bending == 1.5
    assert case.reinforcements[0].factor == 1.0


def test_a_patch_without_factor_or_bending_is_refused_in_one_line():
    with pytest.raises(Exception) as err:
        parse_case({"mesh": {"corners": SQUARE}, "material": {"Ed": 1e5},
                    "reinforcement": [{"set": "le_root", "radius": 0.3}],
                    "restraint": [{"set": "leading_edge", "type": "fixed"}]}, source="case.toml")
    msg = str(err.value)
    assert "case.toml" in msg and "[[reinforcement]] 0" in msg and "bending" in msg and "\n" not in msg


def test_the_built_in_mainsail_carries_its_cloth_bending():
    # [material] bending = 10 N m reaches the structural model of the case (a merge once
    # dropped it, and the mainsail's forces drifted with the mesh again: docs/convergence.md)
    from membrane_core.io.case_mesh import build_mesh
    from membrane_core.io.case import load_case
    from membrane_core.structure.from_case import build_structure
    case = load_case("mainsail")
    model = build_structure(case, build_mesh(case))
    assert case.material.bending == 10.0
    assert model.bending is not None and model.bending.K.nnz > 0
