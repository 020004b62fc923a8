"""Finite-size corners: restraints over a radius (a clew ring, a head board) and
reinforcement patches with their own stiffness.

References: the St.Venant-Kirchhoff strip in closed form, P = b Ed l (l^2 - 1)/2 (nu = 0),
springs in series, and the geometry of a disc.
"""
import numpy as np
import pytest
from scipy.optimize import brentq

from membrane_core.io.case_schema import ReinforcementSpec, RestraintSpec, SolverSpec
from membrane_core.io.case import parse_case
from membrane_core.structure.materials import Isotropic
from membrane_core.io.mesh import planform
from membrane_core.structure.model import StructureError, build_model, nodes_within, reinforcement_factors
from membrane_core.solve.structural import solve_structure

L, B = 2.0, 0.5
STRIP = [[0, 0, 0], [L, 0, 0], [L, B, 0], [0, B, 0]]
SOLVER = SolverSpec(tolerance=1e-12, max_iterations=60)


def strip(n=8):
    mesh = planform(STRIP, [n, 1], layout="structured")
    return mesh.with_sets({"all": np.arange(mesh.n_nodes)})


def svk_force(lam, Ed, width=B):
    return width * Ed * lam * (lam * lam - 1) / 2


def test_nodes_within_a_radius_are_the_disc():
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [10, 10], layout="structured")
    corner = np.flatnonzero(np.all(np.isclose(mesh.nodes, [1.0, 0.0, 0.0]), axis=1))
    got = nodes_within(mesh, corner, 0.35)
    expect = np.flatnonzero(np.linalg.norm(mesh.nodes - [1.0, 0.0, 0.0], axis=1) <= 0.35)
    np.testing.assert_array_equal(got, expect)
    assert len(got) > 5


def test_a_rigid_end_patch_shortens_the_strip_that_stretches():
    # the end ring of radius B holds every node within B of the two end nodes: x >= L - B on
    # this mesh (node spacing 0.25 m). Moved by d along x it is rigid, so only the free
    # length L - B stretches: l = (L - B + d)/(L - B), and the ring carries the SVK force
    d, Ed = 0.15, 1e3
    mesh = strip()
    rs = [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),
          RestraintSpec(set="leading_edge", type="slide_plane", normal=(1, 0, 0)),
          RestraintSpec(set="le_root", type="fixed"),
          RestraintSpec(set="trailing_edge", type="displacement", displacement=(d, 0, 0), radius=B, name="ring")]
    res = solve_structure(build_model(mesh, Isotropic(Ed=Ed, nu=0.0, wrinkling=False), rs, solver=SOLVER))
    assert res.converged, res.reason
    ring = mesh.nodes[:, 0] >= L - B - 1e-9
    np.testing.assert_allclose(res.displacement[ring], np.tile([d, 0, 0], (ring.sum(), 1)), atol=1e-14)
    lam = (L - B + d) / (L - B)
    assert res.reactions["ring"][0] == pytest.approx(svk_force(lam, Ed), rel=1e-10)
    free = mesh.nodes[:, 0] < L - B - 1e-9
    np.testing.assert_allclose(res.positions[free, 0], lam * mesh.nodes[free, 0], rtol=0, atol=1e-12)


def test_reinforcement_patch_stretches_as_a_stiffer_spring_in_series():
    # factor 4 on the elements touching the nodes beyond x = 1.25 m (radius 0): exactly the
    # elements beyond L/2 on this mesh; each half has its own SVK stretch under the same pull
    Ed, force = 1e3, 60.0
    mesh = strip()
    mesh = mesh.with_sets({"aft": np.flatnonzero(mesh.nodes[:, 0] > L / 2 + 1e-9)})
    patch = [ReinforcementSpec(set="aft", factor=4.0)]
    factor = reinforcement_factors(mesh, patch)
    np.testing.assert_array_equal(factor, np.where(mesh.centroids[:, 0] > L / 2, 4.0, 1.0))
    rs = [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),
          RestraintSpec(set="leading_edge", type="slide_plane", normal=(1, 0, 0)),
          RestraintSpec(set="le_root", type="fixed"),
          RestraintSpec(set="trailing_edge", type="force", force=(force, 0, 0), name="pull")]
    res = solve_structure(build_model(mesh, Isotropic(Ed=Ed, nu=0.0, wrinkling=False), rs, solver=SOLVER,
                                      reinforcements=patch))
    assert res.converged, res.reason
    lam1 = brentq(lambda lam: svk_force(lam, Ed) - force, 1.0, 3.0)
    lam2 = brentq(lambda lam: svk_force(lam, 4 * Ed) - force, 1.0, 3.0)
    x = res.positions[:, 0]
    middle = np.isclose(mesh.nodes[:, 0], L / 2)
    tip = mesh.node_sets["trailing_edge"]
    assert x[middle].mean() / (L / 2) == pytest.approx(lam1, rel=1e-10)
    assert (x[tip].mean() - x[middle].mean()) / (L / 2) == pytest.approx(lam2, rel=1e-10)


@pytest.mark.parametrize("n", [2, 10, 40])
@pytest.mark.parametrize("where, radius, share", [((0.5, 0.5), 0.2, 1.0), ((1.0, 0.0), 0.1, 0.25),
                                                 ((1.0, 0.0), 0.6, 0.25), ((0.5, 0.0), 0.3, 0.5)])
def test_a_patch_adds_its_own_area_whatever_the_mesh(n, where, radius, share):
    # a disc patch about one node (inside, at a corner, on an edge) covers pi r^2 times the
    # share of the disc inside the square, also where the patch is smaller than an element;
    # the covered area is sampled, to 1 % (samples an eighth of the radius apart)
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [n, n], layout="structured")
    node = np.flatnonzero(np.all(np.isclose(mesh.nodes, [*where, 0.0]), axis=1))
    mesh = mesh.with_sets({"p": node})
    factor = reinforcement_factors(mesh, [ReinforcementSpec(set="p", factor=3.0, radius=radius)])
    covered = ((factor - 1.0) / 2.0 * mesh.areas).sum()
    assert covered == pytest.approx(share * np.pi * radius ** 2, rel=0.01)
    assert np.all((factor >= 1.0) & (factor <= 3.0))


def test_reinforcement_that_misses_the_mesh_is_a_clear_error():
    mesh = strip()
    with pytest.raises(StructureError, match=r"\[\[reinforcement\]\] 0 .*larger radius"):
        reinforcement_factors(mesh, [ReinforcementSpec(set="trailing_edge", factor=2.0, radius=1e-3)])


def test_case_file_keys_for_rings_and_patches():
    text = """
name = "t"
frame = "wing"
[mesh]
generator = "quad"
corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
divisions = [4, 4]
[aero]
enabled = false
[material]
Ed = 1000.0
[[restraint]]
set = "leading_edge"
type = "fixed"
[[restraint]]
set = "te_root"
type = "fixed"
radius = 0.3
name = "clew"
[[reinforcement]]
set = "te_root"
factor = 3.0
radius = 0.5
"""
    import tomllib
    case = parse_case(tomllib.loads(text))
    assert case.restraints[1].radius == 0.3
    assert case.reinforcements[0].factor == 3.0 and case.reinforcements[0].radius == 0.5
    bad = tomllib.loads(text.replace("factor = 3.0", ""))
    with pytest.raises(ValueError, match="needs factor"):
        parse_case(bad)
