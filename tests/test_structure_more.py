"""Structural paths beyond tests/test_structure_physics.py: slide_line restraints, reaction
split between groups at one node, cables in a full solve and alone, load stepping,
per-element material arrays, and the case-file front end. Each test names its reference."""
import dataclasses

import numpy as np
import pytest
from scipy.optimize import brentq

from membrane_core.structure.cables import make_cables
from membrane_core.io.case_schema import CableSpec, RestraintSpec, SolverSpec
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import parse_case
from membrane_core.structure.materials import Isotropic
from membrane_core.structure.membrane import SparsePattern, element_dofs
from membrane_core.io.mesh import Mesh, planform
from membrane_core.structure.restraints import reactions
from membrane_core.structure.from_case import build_structure
from membrane_core.structure.equilibrium import full_residual
from membrane_core.structure.model import StructureError, build_model
from membrane_core.solve.structural import solve_structure

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
L, B = 2.0, 0.5                      # strip length along x and width along y, m
STRIP = [[0, 0, 0], [L, 0, 0], [L, B, 0], [0, B, 0]]


def svk_stretch(force, Ed, width=B):
    """Uniaxial St.Venant-Kirchhoff strip (nu = 0 or free contraction): P = b Ed l (l^2 - 1) / 2."""
    return brentq(lambda lam: width * Ed * lam * (lam * lam - 1) / 2 - force, 1.0, 3.0)


def pressure_resultant(x, triangles, p):
    """Follower pressure resultant p * (current area vector), N."""
    return p * 0.5 * np.cross(x[triangles[:, 1]] - x[triangles[:, 0]], x[triangles[:, 2]] - x[triangles[:, 0]]).sum(0)


# ---------------------------------------------------------------- slide_line

def test_strip_end_on_an_inclined_track_is_a_two_force_member():
    """Mast track: a strip (nu = 0, root edge fixed) whose far edge slides on a line d at
    30 deg to the strip in the xz-plane, pulled by 60 N along x. Statics of a two-force
    member on a frictionless track: the strip turns about the root line and stretches
    uniformly; along the track P t.d = F.d with P = b Ed l (l^2 - 1)/2 (SVK), and the
    track pushes with R = P t - F, normal to d. Measured: track travel s = 0.229500 m
    (analytic 0.2294998), |R.d| 7e-16 N, off-line distance 8e-17 m."""
    Ed, force, alpha = 1e3, 60.0, np.radians(30.0)
    d = np.array([np.cos(alpha), 0.0, np.sin(alpha)])
    mesh = planform(STRIP, [8, 1], layout="structured")
    rs = [RestraintSpec(set="leading_edge", type="fixed", name="root"),
          RestraintSpec(set="trailing_edge", type="slide_line", direction=tuple(d), name="track"),
          RestraintSpec(set="trailing_edge", type="force", force=(force, 0, 0), name="pull")]
    res = solve_structure(build_model(mesh, Isotropic(Ed=Ed, nu=0.0, wrinkling=False), rs,
                                      solver=SolverSpec(tolerance=1e-12, max_iterations=100)))
    assert res.converged, res.reason

    def chord(s):  # root-to-tip vector after sliding s along the track
        return np.array([L + s * d[0], 0.0, s * d[2]])

    def along_track(s):
        v = chord(s)
        lam = np.linalg.norm(v) / L
        return B * Ed * lam * (lam**2 - 1) / 2 * (v / np.linalg.norm(v)) @ d - force * d[0]
    s = brentq(along_track, 0.0, 2.0)
    v = chord(s)
    lam = np.linalg.norm(v) / L
    R = B * Ed * lam * (lam**2 - 1) / 2 * v / np.linalg.norm(v) - np.array([force, 0, 0])

    u = res.displacement[mesh.node_sets["trailing_edge"]]
    assert np.abs(np.cross(u, d)).max() < 1e-12         # the end nodes stay on their track lines
    np.testing.assert_allclose(u @ d, s, rtol=1e-10)
    assert abs(res.reactions["track"] @ d) < 1e-9 * force  # a frictionless track pushes only across itself
    np.testing.assert_allclose(res.reactions["track"], R, atol=1e-9 * force)
    total = res.reactions["root"] + res.reactions["track"] + res.reactions["pull"]
    assert np.abs(total).max() < 1e-9 * force              # the pull is a force group: reported as applied


# ---------------------------------------------------------------- reactions shared at a node

def cylinder_model():
    """Square, x = 0 and x = 1 edges fixed, y = 0 and y = 1 edges on symmetry planes (normal
    y), 0.1 Pa: a cylindrical bulge. Its four corners are in a fixed and a slide_plane group."""
    mesh = planform(SQUARE, [6, 6], layout="structured")
    rs = [RestraintSpec(set="leading_edge", type="fixed", name="le"),
          RestraintSpec(set="trailing_edge", type="fixed", name="te"),
          RestraintSpec(set="root", type="slide_plane", normal=(0, 1, 0), name="sym_root"),
          RestraintSpec(set="tip", type="slide_plane", normal=(0, 1, 0), name="sym_tip")]
    return build_model(mesh, Isotropic(Ed=1e3, nu=0.3), rs, pressure=0.1, solver=SolverSpec(tolerance=1e-11))


def test_reaction_at_a_node_in_two_groups_is_split_and_sums_to_the_total():
    """At a corner in a fixed group and a slide_plane(y) group the support force is the
    nodal residual r = f_int - f_ext (nodal equilibrium). The split P_g M^+ r (docs/structure.md)
    must sum to r, give the slide plane only its normal (y) part, and share that overlapping
    direction equally: fixed gets (rx, ry/2, rz), plane (0, ry/2, 0). Globally the reactions
    balance the pressure resultant (statics). Measured: corner r = (-0.0635, -0.0191, -0.0044) N,
    global imbalance 2.7e-13 N of 0.1 N."""
    model = cylinder_model()
    res = solve_structure(model)
    assert res.converged, res.reason
    mesh = model.mesh
    r_x = full_residual(model, res.positions, model.pressure, tangent=False)[0].reshape(-1, 3)
    corner = mesh.node_sets["le_root"][0]
    at_corner = np.zeros_like(r_x)
    at_corner[corner] = r_x[corner]
    split = reactions(model.restraints, at_corner)
    r = r_x[corner]
    assert abs(r[1]) > 0.1 * np.abs(r).max()   # the corner really loads both groups
    np.testing.assert_allclose(split["le"] + split["sym_root"], r, atol=1e-15)
    np.testing.assert_allclose(split["sym_root"], [0, r[1] / 2, 0], atol=1e-15)
    np.testing.assert_allclose(split["le"], [r[0], r[1] / 2, r[2]], atol=1e-15)
    # global equilibrium: sum of reactions + applied (pressure) load = 0
    load = pressure_resultant(res.positions, mesh.triangles, 0.1)
    total = sum(res.reactions.values())
    assert np.abs(total + load).max() < 1e-9 * np.abs(load).max()
    # and the groups' totals are the summed residual over their nodes (nothing lost in the split)
    restrained = np.unique(np.concatenate([g.nodes for g in model.restraints.groups]))
    np.testing.assert_allclose(total, r_x[restrained].sum(0), atol=1e-12)


# ---------------------------------------------------------------- cables

def edge_cable_model(n, material, cables, pressure=0.0, in_plane=False):
    """Square with the x = 1 edge free of restraints (a leech), x = 0, y = 0, y = 1 fixed."""
    mesh = planform(SQUARE, [n, n], layout="structured")
    mesh = mesh.with_sets({"all": np.arange(mesh.n_nodes)})
    rs = [RestraintSpec(set="leading_edge", type="fixed"), RestraintSpec(set="root", type="fixed"),
          RestraintSpec(set="tip", type="fixed")]
    if in_plane:
        rs.append(RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)))
    return build_model(mesh, material, rs, cables, pressure=pressure,
                       solver=SolverSpec(tolerance=1e-10, max_iterations=100))


def test_edge_cable_in_a_prestressed_sheet_forms_an_arc_of_radius_T_over_sigma():
    """Form finding of tension structures (e.g. Lewis, Tension Structures, 2003, ch. 3): a
    free membrane edge with uniform stress sigma (N/m) bordered by a cable of tension T is a
    circular arc of radius R = T / sigma, sag R - sqrt(R^2 - (l/2)^2) over the span l. Here the
    membrane prestress 1 N/m dominates (Ed = 1 N/m, in-plane), cable prestress 50 N. Measured
    (8 x 8): sag 2.464e-3 m vs 2.492e-3 m (-1.1 %; -0.7 % as Ed -> 0: the prestress is a constant
    2nd-PK, so the Cauchy stress changes by O(strain) = O(sag/l)); fitted radius 1.1 % above T/sigma."""
    sigma, T0 = 1.0, 50.0
    model = edge_cable_model(8, Isotropic(Ed=1.0, nu=0.3, prestress=sigma),
                             [CableSpec(set="trailing_edge", EA=1e4, prestress=T0, name="edge")], in_plane=True)
    res = solve_structure(model)
    assert res.converged, res.reason
    T = res.cable_tension["edge"]
    assert T0 < T < 1.01 * T0             # lengthened a little by the sag (EA = 1e4 N)
    R = T / sigma
    sag_exact = R - np.sqrt(R**2 - 0.25)
    te = model.mesh.node_sets["trailing_edge"]
    sag = -res.displacement[te, 0].min()
    assert sag == pytest.approx(sag_exact, rel=0.02)
    x, y = res.positions[te, 0], res.positions[te, 1]
    c = np.linalg.lstsq(np.c_[x, y, np.ones_like(x)], -(x**2 + y**2), rcond=None)[0]  # x^2+y^2+ax+by+c=0
    assert np.sqrt(c[0]**2 / 4 + c[1]**2 / 4 - c[2]) == pytest.approx(R, rel=0.02)
    assert res.state.max() == 0           # prestress keeps the whole sheet taut


def test_edge_cable_under_pressure_carries_tension_and_holds_the_free_edge():
    """Bulging sheet (0.1 Pa, Ed = 1e3 N/m) with its free edge bordered by a cable (EA 1e3 N,
    prestress 1 N). References: statics (reactions + pressure resultant = 0, the cable forces
    being internal) and Hooke's law for the cable (T = P + EA (l - L0)/L0 from the solved
    node positions). Measured: tension 1.042 N; the free edge's midpoint rises 1.25 mm with
    the cable vs 17.9 mm without, and is pulled 0.84 mm inwards (the edge sags)."""
    mat = Isotropic(Ed=1e3, nu=0.3)
    cable = CableSpec(set="trailing_edge", EA=1e3, prestress=1.0, name="leech")
    with_cable = solve_structure(edge_cable_model(8, mat, [cable], pressure=0.1))
    bare = solve_structure(edge_cable_model(8, mat, [], pressure=0.1))
    assert with_cable.converged and bare.converged, (with_cable.reason, bare.reason)
    model = edge_cable_model(8, mat, [cable], pressure=0.1)
    mesh = model.mesh
    te = mesh.node_sets["trailing_edge"]
    mid = te[np.argmin(np.abs(mesh.nodes[te, 1] - 0.5))]
    x = with_cable.positions
    cab = model.cables
    length = np.linalg.norm(x[cab.edges[:, 1]] - x[cab.edges[:, 0]], axis=1)
    hooke = cable.prestress + cable.EA * (length - cab.rest_length) / cab.rest_length
    assert with_cable.cable_tension["leech"] == pytest.approx(hooke.max(), rel=1e-12)
    assert with_cable.cable_tension["leech"] > cable.prestress      # stretched by the edge's deflection
    assert with_cable.displacement[mid, 0] < -5e-4                   # sags inwards (measured -0.84 mm)
    assert with_cable.displacement[mid, 2] < 0.1 * bare.displacement[mid, 2]
    load = pressure_resultant(x, mesh.triangles, 0.1)
    assert np.abs(sum(with_cable.reactions.values()) + load).max() < 1e-9 * np.abs(load).max()


def string_model(T0, EA, P, n=8, span=2.0):
    """A free-standing string of n cable elements between two fixed points, point load P
    (N, along -z) at its centre. build_model only puts cables on mesh boundary edges, so the
    string is made with make_cables; the mesh needs one (fixed, unloaded) triangle."""
    chain = np.c_[np.linspace(0.0, span, n + 1), np.zeros(n + 1), np.zeros(n + 1)]
    nodes = np.vstack([[[0, 5, 0], [1, 5, 0], [0, 6, 0]], chain])
    string = 3 + np.arange(n + 1)
    mesh = Mesh(nodes, np.array([[0, 1, 2]]), {"sheet": np.arange(3), "ends": string[[0, -1]],
                                               "centre": string[[n // 2]]})
    rs = [RestraintSpec(set="sheet", type="fixed"), RestraintSpec(set="ends", type="fixed"),
          RestraintSpec(set="centre", type="force", force=(0, 0, -P))]
    model = build_model(mesh, Isotropic(Ed=1e3), rs, solver=SolverSpec(tolerance=1e-12))
    cab = make_cables(nodes, [("string", np.c_[string[:-1], string[1:]], EA, T0, 1.0)])
    pattern = SparsePattern.from_blocks([element_dofs(mesh.triangles), element_dofs(cab.edges)], 3 * mesh.n_nodes)
    return dataclasses.replace(model, cables=cab, pattern=pattern), string


def test_prestressed_string_under_a_central_load_matches_the_two_bar_truss():
    """Taut string (prestress 100 N, EA 1e4 N, span 2 m), 1 N at midspan. Exact: both halves
    stay straight (two-bar truss), 2 T w / l = P with l = sqrt((L/2)^2 + w^2),
    T = T0 + EA (l - L/2)/(L/2). Small-sag limit when the prestress dominates:
    w = P L / (4 T0) = 5 mm. Measured: w = 4.993835 mm (truss 4.993835, rel 3e-12; -0.12 % from
    the small-sag formula, the EA stiffening)."""
    T0, EA, P, span = 100.0, 1e4, 1.0, 2.0
    model, string = string_model(T0, EA, P, span=span)
    res = solve_structure(model)
    assert res.converged, res.reason
    w = -res.displacement[string[len(string) // 2], 2]
    a = span / 2

    def vertical(w):
        l = np.hypot(a, w)
        return 2 * (T0 + EA * (l - a) / a) * w / l - P
    w_truss = brentq(vertical, 1e-9, 1.0)
    assert w == pytest.approx(w_truss, rel=1e-9)
    assert w == pytest.approx(P * span / (4 * T0), rel=5e-3)
    # both halves straight: deflection linear in x
    z = -res.displacement[string, 2]
    xs = model.mesh.nodes[string, 0]
    np.testing.assert_allclose(z, w * (1 - np.abs(xs - a) / a), atol=1e-12)
    assert res.cable_tension["string"] == pytest.approx(T0 + EA * (np.hypot(a, w) - a) / a, rel=1e-9)


# ---------------------------------------------------------------- load stepping

def test_load_steps_reach_the_single_step_equilibrium():
    """Uniqueness of the taut equilibrium: a clamped square at 1 Pa (deflection 2.8 % of the
    side) solved in 4 load steps lands on the single-step solution to solver tolerance.
    Measured: 11 iterations in one step, 29 in four; positions differ by 5e-16 m, stresses
    by 1e-12 relative."""
    mesh = planform(SQUARE, [8, 8], layout="structured")
    mesh = mesh.with_sets({"rim": mesh.boundary_nodes})
    runs = {}
    for steps in (1, 4):
        model = build_model(mesh, Isotropic(Ed=1e3, nu=0.3), [RestraintSpec(set="rim", type="fixed")], pressure=1.0,
                            solver=SolverSpec(tolerance=1e-11, load_steps=steps, max_iterations=60))
        runs[steps] = solve_structure(model)
        assert runs[steps].converged, runs[steps].reason
    one, four = runs[1], runs[4]
    assert four.reason.startswith("load step 4/4:")
    assert four.iterations > one.iterations
    assert np.abs(four.positions - one.positions).max() < 1e-9 * one.max_displacement
    s_max = np.abs(one.principal_stress).max()
    assert np.abs(four.principal_stress - one.principal_stress).max() < 1e-8 * s_max
    np.testing.assert_allclose(four.reactions["rim"], one.reactions["rim"], atol=1e-9)


# ---------------------------------------------------------------- per-element materials

def uniaxial_restraints(force):
    return [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),
            RestraintSpec(set="leading_edge", type="slide_plane", normal=(1, 0, 0)),
            RestraintSpec(set="le_root", type="fixed"),
            RestraintSpec(set="trailing_edge", type="force", force=(force, 0, 0), name="pull")]


def test_two_stiffness_halves_stretch_as_springs_in_series():
    """Strip with Ed = 1e3 N/m on x < L/2 and 4e3 N/m beyond, nu = 0, pulled by 60 N: springs
    in series carry the same force, each half has its own SVK stretch b Ed_i l_i (l_i^2-1)/2 = P,
    and the Green strains satisfy E_1/E_2 = (Ed_2/Ed_1)(l_2/l_1) (S = P/(b l); -> Ed_2/Ed_1 = 4
    at small strain). Measured: l = 1.1034075, 1.0287484 to 2e-14; E_1/E_2 = 3.72935."""
    Ed1, Ed2, force = 1e3, 4e3, 60.0
    mesh = planform(STRIP, [8, 1], layout="structured")
    mesh = mesh.with_sets({"all": np.arange(mesh.n_nodes)})
    Ed = np.where(mesh.centroids[:, 0] < L / 2, Ed1, Ed2)
    res = solve_structure(build_model(mesh, Isotropic(Ed=Ed, nu=0.0, wrinkling=False), uniaxial_restraints(force),
                                      solver=SolverSpec(tolerance=1e-12, max_iterations=60)))
    assert res.converged, res.reason
    lam1, lam2 = svk_stretch(force, Ed1), svk_stretch(force, Ed2)
    x = res.positions[:, 0]
    middle = np.flatnonzero(np.isclose(mesh.nodes[:, 0], L / 2))
    tip = mesh.node_sets["trailing_edge"]
    assert x[middle].mean() / (L / 2) == pytest.approx(lam1, rel=1e-10)
    assert (x[tip].mean() - x[middle].mean()) / (L / 2) == pytest.approx(lam2, rel=1e-10)
    E_major = res.principal_strain[:, 0]  # along x (element frames differ, principal values do not)
    np.testing.assert_allclose(E_major[Ed == Ed1], (lam1**2 - 1) / 2, rtol=1e-10)
    np.testing.assert_allclose(E_major[Ed == Ed2], (lam2**2 - 1) / 2, rtol=1e-10)
    ratio = E_major[Ed == Ed1].mean() / E_major[Ed == Ed2].mean()
    assert ratio == pytest.approx(Ed2 / Ed1 * lam2 / lam1, rel=1e-10)
    assert np.abs(res.principal_strain[:, 1]).max() < 1e-12  # nu = 0: no lateral strain


def test_per_element_array_of_the_wrong_length_is_a_clear_error():
    mesh = planform(SQUARE, [2, 2], layout="structured")
    mesh = mesh.with_sets({"rim": mesh.boundary_nodes})
    with pytest.raises(StructureError, match=r"Ed.*\b8\b"):
        build_model(mesh, Isotropic(Ed=np.full(5, 1e3)), [RestraintSpec(set="rim", type="fixed")])


# ---------------------------------------------------------------- case-file front end

STRIP_CASE = {
    "name": "strip",
    "mesh": {"generator": "quad", "corners": STRIP, "divisions": [8, 1], "layout": "structured"},
    "sets": {"all": {"box": [[-1, -1, -1], [3, 3, 1]]}},
    "material": {"E": 1e6, "thickness": 1e-3, "nu": 0.3, "wrinkling": False},   # Ed = E t = 1e3 N/m
    "restraint": [{"set": "all", "type": "slide_plane", "normal": [0, 0, 1]},
                  {"set": "leading_edge", "type": "slide_plane", "normal": [1, 0, 0]},
                  {"set": "le_root", "type": "fixed"},
                  {"set": "trailing_edge", "type": "force", "force": [60.0, 0, 0], "name": "pull"}],
    "solver": {"tolerance": 1e-12, "max_iterations": 60},
}

SQUARE_CASE = {
    "name": "square",
    "mesh": {"corners": SQUARE, "divisions": [6, 6], "layout": "structured"},
    "sets": {"rim": {"boundary": True}},
    "material": {"Ed": 1e3, "nu": 0.3},
    "restraint": [{"set": "rim", "type": "fixed"}],
    "load": {"pressure": 0.1},
    "solver": {"tolerance": 1e-11},
}


def test_case_file_strip_matches_st_venant_kirchhoff_and_the_python_api():
    """[material] E and thickness, [[restraint]] incl. a force group, [sets] box: the uniaxial
    strip, analytic SVK stretch with free contraction l2 = sqrt(1 - nu (l^2 - 1)).
    Measured: stretch to 2e-14; identical to the build_model path."""
    case = parse_case(STRIP_CASE)
    mesh = build_mesh(case)
    res = solve_structure(build_structure(case, mesh))
    assert res.converged, res.reason
    lam = svk_stretch(60.0, 1e3)
    x = res.positions
    assert x[mesh.node_sets["trailing_edge"], 0].mean() / L == pytest.approx(lam, rel=1e-10)
    width = (x[mesh.node_sets["tip"], 1] - x[mesh.node_sets["root"], 1]).mean() / B
    assert width == pytest.approx(np.sqrt(1 - 0.3 * (lam**2 - 1)), rel=1e-10)
    api = solve_structure(build_model(mesh, Isotropic(Ed=1e3, nu=0.3, wrinkling=False), uniaxial_restraints(60.0),
                                      solver=SolverSpec(tolerance=1e-12, max_iterations=60)))
    np.testing.assert_allclose(res.positions, api.positions, rtol=0, atol=1e-13)
    assert res.reactions["pull"] == pytest.approx([60.0, 0, 0])


def test_case_file_pressure_load_matches_the_python_api():
    """[load] pressure and a [sets] boundary selector: same equilibrium as build_model with the
    same mesh; reactions balance the pressure resultant (statics). Measured: identical
    positions, centre deflection 13.1 mm."""
    case = parse_case(SQUARE_CASE)
    mesh = build_mesh(case)
    res = solve_structure(build_structure(case, mesh))
    assert res.converged, res.reason
    api = solve_structure(build_model(mesh, Isotropic(Ed=1e3, nu=0.3), [RestraintSpec(set="rim", type="fixed")],
                                      pressure=0.1, solver=SolverSpec(tolerance=1e-11)))
    np.testing.assert_allclose(res.positions, api.positions, rtol=0, atol=1e-13)
    # regression pin (this mesh's own earlier answer); membrane deflection under pressure is
    # validated against Hencky's solution in tests/test_structure_physics.py
    assert res.max_displacement == pytest.approx(0.01314, rel=1e-3)
    load = pressure_resultant(res.positions, mesh.triangles, 0.1)
    assert np.abs(res.reactions["rim"] + load).max() < 1e-9 * np.abs(load).max()
