"""Vortex lattice on rigid surfaces against outside references."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.analysis import solve_rigid
from membrane_core.io.case_schema import CaseError
from membrane_core.io.case import load_case
from membrane_core.aero.flow import UniformOnset, wing_axes, wing_onset
from membrane_core.io.mesh import Mesh, MeshError, loft, mirrored, planform, validate

ARROW = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.25, 2.25, 0.0], [2.25, 2.25, 0.0]]  # Table 1 planform
RECT = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 4.0, 0.0], [0.0, 4.0, 0.0]]       # AR 8 half wing


def coefficients(mesh: Mesh, alpha_deg: float, symmetry: str | None = "y=0", onset=None):
    onset = onset or wing_onset(1.0, alpha_deg)
    lat = lattice_mod.build_lattice(mesh, "trailing_edge", symmetry=symmetry)
    sol = vlm.solve(lat, mesh.nodes, onset, rho=1.0)
    drag_dir, lift_dir = wing_axes(onset.reference_velocity)
    qs = 0.5 * float(onset.reference_velocity @ onset.reference_velocity) * mesh.areas.sum()
    return sol.force @ lift_dir / qs, sol.force @ drag_dir / qs, sol.trefftz_drag / qs, sol


@pytest.mark.parametrize("divisions, cl_alpha, cdi_cl2", [((4, 8), 0.0606, 0.064), ((6, 10), 0.0600, 0.070)])
def test_table1_triangular_lattice(divisions, cl_alpha, cdi_cl2):
    # Jackson & Christie 1987, Table 1, triangular-lattice rows: lift slope per degree and
    # near-field induced drag CDi/CL^2 on the 45-deg, taper-0, AR-4.5 arrow wing. The
    # built-in case uses the 'uniform' layout: N x M triangles (32, 60), as the paper's,
    # and the paper's lattice (aero.lattice = "paper").
    result = solve_rigid(load_case("arrow-wing", [f"mesh.divisions={list(divisions)}", "flow.alpha_deg=2",
                                                  "aero.lattice=paper"]))
    assert result.mesh.n_elements == divisions[0] * divisions[1]
    assert result.CL / 2.0 == pytest.approx(cl_alpha, rel=0.02)
    assert result.CDi / result.CL**2 == pytest.approx(cdi_cl2, rel=0.10)


def test_flat_plate_at_zero_incidence_carries_no_load():
    # Potential flow past a flat plate aligned with the stream: no circulation, no force.
    cl, cd, cdt, sol = coefficients(planform(ARROW, (6, 10)), 0.0)
    assert np.abs(sol.gamma).max() < 1e-12
    assert np.abs(sol.force).max() < 1e-12
    assert abs(cdt) < 1e-12


def test_lift_is_linear_at_small_incidence():
    # Linear lifting-surface theory: CL proportional to alpha for small alpha. The wake
    # follows the onset, so a small nonlinearity remains: 0.06 % measured over 1..4 deg;
    # the test allows 0.5 %.
    mesh = planform(RECT, (6, 16))
    slopes = [coefficients(mesh, a)[0] / a for a in (1.0, 2.0, 4.0)]
    assert max(slopes) / min(slopes) - 1 < 5e-3
    # and the sign: positive alpha lifts
    assert slopes[0] > 0


def elliptic_wing(n_chord: int, n_span: int) -> Mesh:
    """Half of an elliptic wing, root chord 1, semispan 3 (AR = 4 b/(pi c0) = 7.64), with
    a straight quarter-chord line; stations clustered towards the tip, the tip a point."""
    theta = np.linspace(0.0, 0.5 * np.pi, n_span + 1)
    y = 3.0 * np.sin(theta)
    chord = np.cos(theta)
    le = np.column_stack([-0.25 * chord, y, 0 * y])
    te = np.column_stack([0.75 * chord, y, 0 * y])
    te[-1] = le[-1]
    return loft(le, te, n_chord, layout="structured")


def test_elliptic_planform_has_unit_span_efficiency():
    # Prandtl lifting-line theory: an elliptic planform has an elliptic load and span
    # efficiency e = CL^2 / (pi AR CDi) = 1 (e.g. Katz & Plotkin 2001, sec. 8.1.3).
    # Far-field (Trefftz) drag at a fine mesh, within 3 %; measured e = 1.016 here
    # (1.031 at 8 x 20, 1.011 at 12 x 60: converging to 1).
    mesh = elliptic_wing(8, 40)
    area = mesh.areas.sum()
    aspect = (2 * 3.0) ** 2 / (2 * area)
    cl, cd, cdt, _ = coefficients(mesh, 4.0)
    e = cl**2 / (np.pi * aspect * cdt)
    assert e == pytest.approx(1.0, abs=0.03)


def test_half_wing_with_symmetry_image_equals_full_wing():
    # Method of images: a y = 0 mirror plane is exact for symmetric flow, so the half
    # wing's loads must equal those of the full wing (to round-off).
    half = planform(ARROW, (6, 10))
    cl_h, cd_h, cdt_h, sol_h = coefficients(half, 3.0, symmetry="y=0")
    cl_f, cd_f, cdt_f, sol_f = coefficients(mirrored(half), 3.0, symmetry=None)
    assert cl_f == pytest.approx(cl_h, rel=1e-9)
    assert cd_f == pytest.approx(cd_h, rel=1e-9)
    assert cdt_f == pytest.approx(cdt_h, rel=1e-9)


def test_renumbering_and_reorienting_change_nothing():
    mesh = planform(ARROW, (6, 10))
    rng = np.random.default_rng(7)
    perm = rng.permutation(mesh.n_nodes)          # new index of old node i is inv[i]
    inv = np.argsort(perm)
    tris = inv[mesh.triangles][rng.permutation(mesh.n_elements)]
    flip = rng.random(len(tris)) < 0.5
    tris[flip] = tris[flip][:, ::-1]              # orientation repaired by validate
    shuffled = validate(mesh.nodes[perm], tris, {"trailing_edge": inv[mesh.node_sets["trailing_edge"]]})
    ref = coefficients(mesh, 4.0)
    new = coefficients(shuffled, 4.0)
    for a, b in zip(ref[:3], new[:3]):
        assert b == pytest.approx(a, rel=1e-10)


def test_rigid_rotation_of_the_whole_problem_rotates_the_force():
    # Galilean/rotational invariance of potential flow: rotate geometry and onset together
    # and the force rotates with them. Full wing, no mirror planes (they are fixed in space).
    mesh = mirrored(planform(RECT, (4, 8)))
    onset = wing_onset(7.0, 5.0, 3.0)
    a, b, c = np.radians([30.0, -50.0, 110.0])
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rx = np.array([[1, 0, 0], [0, np.cos(c), -np.sin(c)], [0, np.sin(c), np.cos(c)]])
    rot = rz @ ry @ rx
    lat = lattice_mod.build_lattice(mesh, "trailing_edge")
    ref = vlm.solve(lat, mesh.nodes, onset, 1.2)
    turned = vlm.solve(lat, mesh.nodes @ rot.T, UniformOnset(tuple(rot @ onset.reference_velocity)), 1.2)
    np.testing.assert_allclose(turned.force, rot @ ref.force, rtol=0, atol=1e-10 * np.linalg.norm(ref.force))
    np.testing.assert_allclose(turned.moment, rot @ ref.moment, rtol=0, atol=1e-10 * np.linalg.norm(ref.moment))
    assert turned.trefftz_drag == pytest.approx(ref.trefftz_drag, rel=1e-10)


def test_lift_slope_converges_at_the_observed_order():
    # The paper (Fig. 4, Table 1) reports O(h) = O(N^-1/2) convergence of lift for its
    # uniform layout. On the rectangular AR-8 wing, refined by 4x in element count each
    # time, the successive changes d_k = CLa_k - CLa_{k+1} fall like N^-p, the same order
    # as the error itself for a power law. We observe p = 0.38 (a bit slower than the
    # paper's 0.5; docs/vlm.md), and pin that, so a change of discretisation order shows.
    counts, slopes = [], []
    for divisions in [(3, 8), (6, 16), (12, 32), (24, 64)]:
        mesh = planform(RECT, divisions)
        counts.append(mesh.n_elements)
        slopes.append(coefficients(mesh, 2.0)[0] / 2.0)
    d = -np.diff(slopes)
    assert np.all(d > 0), "lift slope must fall monotonically on this sequence"
    p = -np.polyfit(np.log(counts[:-1]), np.log(d), 1)[0]
    assert p == pytest.approx(0.38, abs=0.05)


def test_trefftz_and_near_field_drag_both_converge():
    # Near field (segment forces) and far field (Trefftz plane) drag, rectangular AR 8,
    # cosine grading. Both converge (successive changes shrink); they do not meet: the
    # triangular lattice's leading-edge vortex with a centroid control point misrepresents
    # the leading-edge singularity (the paper's own explanation of its slow drag
    # convergence), which leaves the near-field suction biased. The gap (near/far - 1) we
    # measure is -7 % .. -4.5 % and shrinking; docs/vlm.md has the study.
    near, far = [], []
    for n in [(4, 8), (8, 16), (16, 32)]:
        cl, cd, cdt, _ = coefficients(planform(RECT, n, grading="cosine"), 4.0)
        near.append(cd / cl**2)
        far.append(cdt / cl**2)
    near, far = np.array(near), np.array(far)
    assert np.all(np.abs(np.diff(near))[1:] < np.abs(np.diff(near))[:-1])
    assert np.all(np.abs(np.diff(far))[1:] < np.abs(np.diff(far))[:-1])
    gap = np.abs(near / far - 1)
    assert np.all(np.diff(gap) < 0)
    assert gap[-1] < 0.05


# ------------------------------------------------------------ the quarter-chord lattice

def _ellipse(n_chord: int, n_span: int):
    """AR-8 elliptic half wing (semispan 4, root chord 32/(8 pi)), quarter-chord line
    straight, spanwise stations clustered towards the tip (eta = sin(pi t / 2))."""
    b, c0 = 8.0, 4.0 / np.pi
    y = 0.5 * b * np.sin(0.5 * np.pi * np.linspace(0.0, 1.0, n_span + 1))
    c = c0 * np.sqrt(np.maximum(1.0 - (2.0 * y / b) ** 2, 0.0))
    zero = np.zeros_like(y)
    return loft(np.column_stack([c0 / 4 - c / 4, y, zero]), np.column_stack([c0 / 4 + 3 * c / 4, y, zero]), n_chord)


def quarter_chord(mesh: Mesh, alpha_deg: float = 2.0, symmetry: str | None = "y=0", kind: str = "quarter-chord"):
    onset = wing_onset(1.0, alpha_deg)
    lat = lattice_mod.build_lattice(mesh, "trailing_edge", symmetry=symmetry, kind=kind,
                                    flow=onset.velocity(mesh.nodes))
    sol = vlm.solve(lat, mesh.nodes, onset, rho=1.0)
    drag_dir, lift_dir = wing_axes(onset.reference_velocity)
    qs = 0.5 * mesh.areas.sum()
    return sol.force @ lift_dir / qs, sol.force @ drag_dir / qs, sol.trefftz_drag / qs, sol, lat


@pytest.mark.parametrize("divisions", [(6, 36), (8, 48)])
def test_quarter_chord_rectangular_wing_matches_avl(divisions):
    # AVL 3.x core (optvl 2.5), rectangular AR-6 half wing: converged CL_alpha = 0.07334/deg;
    # Trefftz CDi/CL^2 = 0.05369 (12 x 100 per half, uniform). The quarter-chord lattice at
    # 432 and 768 triangles: CL_alpha 0.07317 and 0.07321 (-0.2 %), CDi/CL^2 0.05316 and
    # 0.05334 (-1.0 %, -0.7 %).
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 3, 0], [0, 3, 0]], divisions, span_grading="cosine")
    assert mesh.n_elements <= 1000
    cl, _, cdt, _, _ = quarter_chord(mesh)
    assert cl / 2.0 == pytest.approx(0.07334, rel=0.01)
    assert cdt / cl**2 == pytest.approx(0.05369, rel=0.02)


@pytest.mark.parametrize("divisions", [(6, 30), (8, 40)])
def test_quarter_chord_elliptic_wing_matches_avl_and_lifting_line(divisions):
    # AR-8 elliptic wing: AVL's converged CL_alpha is about 0.0836/deg; lifting-line theory
    # gives the Trefftz CDi/CL^2 = 1/(pi AR) = 0.03979 (e = 1). Measured at 230 and 408
    # triangles: CL_alpha 0.08350, 0.08315; CDi/CL^2 0.03904, 0.03926 (-1.9 %, -1.3 %).
    mesh = _ellipse(*divisions)
    cl, cdi, cdt, sol, _ = quarter_chord(mesh)
    assert cl / 2.0 == pytest.approx(0.0836, rel=0.01)
    assert cdt / cl**2 == pytest.approx(1.0 / (np.pi * 8.0), rel=0.02)
    # the near-field drag the membrane feels is the far-field one (vlm.loads)
    assert cdi == pytest.approx(cdt, rel=1e-9)


def test_quarter_chord_lift_slope_converges_at_its_observed_order():
    # Rectangular AR-6 half wing, divisions (3k, 6k), k = 1, 2, 4, 8 (36 .. 2304
    # triangles): successive changes of CL_alpha fall as N^-0.61 and N^-0.52, against
    # N^-0.37 for the paper's lattice (docs/vlm.md); the fitted order is pinned at 0.55 +- 0.1.
    n, cla = [], []
    for k in (1, 2, 4, 8):
        mesh = planform([[0, 0, 0], [1, 0, 0], [1, 3, 0], [0, 3, 0]], (3 * k, 6 * k))
        n.append(mesh.n_elements)
        cla.append(quarter_chord(mesh)[0] / 2.0)
    order = -np.polyfit(np.log(n[:-1]), np.log(np.abs(np.diff(cla))), 1)[0]
    assert order == pytest.approx(0.55, abs=0.1)
    assert cla[-1] == pytest.approx(0.07334, rel=0.002)      # AVL, as above


DELTA = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]   # Fig. 1 planform: 45-deg leading edge, AR 4


def rigid_slope(corners, divisions, kind):
    """CL_alpha per degree of a flat half wing with the y = 0 image, at 2 deg."""
    return quarter_chord(planform(corners, divisions), 2.0, kind=kind)[0] / 2.0


@pytest.mark.parametrize("divisions", [(8,), (16,)])
def test_swept_lattice_matches_avl_on_the_delta_wing_at_coarse_meshes(divisions):
    # AVL 3.x core (optvl 2.5) on the Fig. 1 planform as a full AR-4 delta (y-duplicated,
    # flat): CL_alpha = 0.05846/deg, the same to 4 digits at 8x16 .. 20x120 vortices per half
    # (benchmarks/peers.run_avl). Measured at 64 / 256 near-square triangles (the built-in
    # sails' layout): 'swept' 0.05811 / 0.05807
    # (-0.6 %, -0.7 %); 'quarter-chord' 0.05616 / 0.05719 (-3.9 %, -2.2 %), checked as the
    # contrast that makes 'swept' the sails' lattice.
    assert rigid_slope(DELTA, divisions, "swept") == pytest.approx(0.05846, rel=0.01)
    assert rigid_slope(DELTA, divisions, "quarter-chord") < 0.05846 * 0.98


def test_swept_lattice_matches_avl_on_the_arrow_wing():
    # Table 1 arrow wing (45-deg sweep, taper 0, AR 4.5): AVL converged CL_alpha = 0.06047/deg
    # (docs/vlm.md). 'swept' at (12,) = 144 near-square triangles: 0.06007 (-0.7 %); with cells
    # twice as long chordwise as wide, (8, 16), it is -2.7 % (its weakness, docs/vlm.md).
    assert rigid_slope(ARROW, (12,), "swept") == pytest.approx(0.06047, rel=0.01)


def test_swept_lattice_keeps_the_straight_wing_within_one_percent_at_576_triangles():
    # The straight wing is the swept lattice's weaker case: rectangular AR 6, uniform (12, 24):
    # CL_alpha 0.07291 (-0.6 % of AVL's 0.07334), against 0.07322 for 'quarter-chord'.
    assert rigid_slope([[0, 0, 0], [1, 0, 0], [1, 3, 0], [0, 3, 0]], (12, 24), "swept") == pytest.approx(
        0.07334, rel=0.01)


def centre_of_pressure(corners, divisions, kind, layout="uniform"):
    """x_cp (m) of a flat half wing at 4 deg: minus the pitching moment about x = 0 over the
    normal force."""
    sol = quarter_chord(planform(corners, divisions, layout=layout), 4.0, kind=kind)[3]
    return -sol.moment[1] / sol.force[2]


@pytest.mark.parametrize("kind", ["quarter-chord", "swept"])
@pytest.mark.parametrize("divisions", [(6, 24), (12, 48)])
def test_centre_of_pressure_of_the_rectangular_wing_within_half_a_percent_chord(kind, divisions):
    # Flat rectangular AR-8 wing: AVL (optvl 2.5, Cm about the leading edge) puts x_cp at
    # 0.24204 / 0.24176 / 0.24167 c with 6x24 / 12x48 / 24x96 vortices per half. Measured with
    # 6 chordwise elements (6, 24): quarter-chord 0.2421 c, swept 0.2404 c; (12, 48): 0.2424 c,
    # 0.2420 c (the paper lattice: 0.221 c; the quarter-chord lattice with the quad lattice's
    # shift of 1/4: 0.2504 c).
    assert centre_of_pressure(RECT, divisions, kind, layout="structured") == pytest.approx(0.24167, abs=0.005)


def test_centre_of_pressure_of_the_delta_wing_with_the_swept_lattice():
    # Fig. 1 planform (root chord 1 m): AVL x_cp = 0.5615 m (Cm 0.8423 of the 2/3 m mean
    # chord, 20x120 vortices per half). Swept lattice at 64 / 256 triangles: 0.5586 / 0.5597 m;
    # the quarter-chord lattice 0.5699 / 0.5659 m (+0.8 % of the root chord at 64).
    assert centre_of_pressure(DELTA, (8,), "swept") == pytest.approx(0.5615, abs=0.005)
    assert centre_of_pressure(DELTA, (16,), "swept") == pytest.approx(0.5615, abs=0.005)


@pytest.mark.parametrize("kind", ["paper", "quarter-chord"])
def test_coincident_plates_are_refused_and_close_ones_solved(kind):
    # Two copies of a plate 1e-9 m apart make the influence matrix singular to rounding
    # (reciprocal condition ~1e-19): a MeshError, not a number. 1e-3 m apart they are two
    # plates (reciprocal condition ~1e-6) and solve.
    plate = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], (3, 4))
    onset = wing_onset(1.0, 4.0)
    for dz, singular in ((1e-9, True), (1e-3, False)):
        te = plate.node_sets["trailing_edge"]
        mesh = validate(np.vstack([plate.nodes, plate.nodes + [0.0, 0.0, dz]]),
                        np.vstack([plate.triangles, plate.triangles + plate.n_nodes]),
                        {"trailing_edge": np.concatenate([te, te + plate.n_nodes])})
        lat = lattice_mod.build_lattice(mesh, "trailing_edge", kind=kind, flow=onset.velocity(mesh.nodes))
        if singular:
            with pytest.raises(MeshError, match="singular"):
                vlm.solve(lat, mesh.nodes, onset, rho=1.0)
        else:
            assert np.isfinite(vlm.solve(lat, mesh.nodes, onset, rho=1.0).force).all()


def test_refined_single_precision_solve_equals_the_double_precision_lu():
    # vlm.refined_solve: single-precision LU, double-precision residuals; on the arrow wing
    # (condition ~1e2-1e3) the loop strengths agree with the double-precision LU solve to
    # round-off; a matrix of condition ~1e12 does not refine and is handed back (None)
    import scipy.linalg
    mesh = planform(ARROW, (12, 24))
    onset = wing_onset(1.0, 4.0)
    lat = lattice_mod.build_lattice(mesh, "trailing_edge", symmetry="y=0", kind="quarter-chord",
                                    flow=onset.velocity(mesh.nodes))
    A, b = vlm.influence(lat, mesh.nodes, onset), vlm.rhs(lat, mesh.nodes, onset)
    exact = scipy.linalg.solve(A, b)
    got = vlm.refined_solve(A, b)
    assert got is not None
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    u, _, vt = np.linalg.svd(A)
    ill = (u * np.geomspace(1.0, 1e-12, len(b))) @ vt
    assert vlm.refined_solve(ill, b) is None


def test_quarter_chord_loads_reach_the_mesh_with_the_same_total():
    # W has rows summing to one, so the mesh nodal forces W^T f_v add up to the lattice
    # force (less the in-plane part of interior segments, which is not carried).
    mesh = planform(RECT, (6, 16))
    _, _, _, sol, lat = quarter_chord(mesh, 4.0)
    f = vlm.nodal_forces(lat, sol)
    np.testing.assert_allclose(f.sum(axis=0), sol.force, rtol=0, atol=1e-2 * np.linalg.norm(sol.force))
    np.testing.assert_allclose(np.asarray(lat.node_map.sum(axis=1)).ravel(), 1.0, atol=1e-12)


def test_quarter_chord_half_wing_equals_full_wing():
    # Mirror image vs the mirrored mesh, as for the paper lattice.
    half = planform(RECT, (4, 8))
    cl_h, cd_h, cdt_h, _, _ = quarter_chord(half, 3.0)
    full = mirrored(half)
    cl_f, cd_f, cdt_f, _, _ = quarter_chord(full, 3.0, symmetry=None)
    assert cl_f == pytest.approx(cl_h, rel=1e-9)
    assert cdt_f == pytest.approx(cdt_h, rel=1e-9)


def test_sideslip_with_a_symmetry_image_is_refused():
    # A y=0 image models a symmetric half; sideslip makes the flow cross the plane.
    with pytest.raises(CaseError, match="beta_deg = 5.*mirror plane"):
        solve_rigid(load_case("arrow-wing", ["flow.beta_deg=5"]))


def test_flow_through_the_water_plane_is_refused():
    # A wing-frame case with a water plane and an incidence from alpha: the onset flow
    # crosses the plane, the image would be wrong.
    with pytest.raises(CaseError, match="water_plane_z with \\[flow\\] alpha_deg = 5"):
        solve_rigid(load_case("rectangular-wing", ["aero.water_plane_z=-1.0", "flow.alpha_deg=5"]))


def test_port_tack_lift_is_positive_and_mirrors_starboard():
    # README: lift is positive for a drawing sail on either tack. The mainsail mirrored
    # about the centreplane (boom to starboard) at AWA -35 is the +35 sail seen in a
    # mirror: the same CL, drive and lift; side force and heeling moment reversed.
    star = solve_rigid(load_case("mainsail", ["mesh.divisions=[6]"]))
    port = solve_rigid(load_case("mainsail", ["mesh.divisions=[6]", "flow.awa_deg=-35",
                                              "mesh.corners=[[0,0,1.8],[-4.3467,-1.1647,1.8],[0,0,14.8]]"]))
    assert star.CL > 0 and port.CL == pytest.approx(star.CL, rel=1e-9)
    assert port.lift == pytest.approx(star.lift, rel=1e-9)
    assert port.extra["drive"] == pytest.approx(star.extra["drive"], rel=1e-9)
    assert port.extra["side"] == pytest.approx(-star.extra["side"], rel=1e-9)
    assert port.extra["heel_moment"] == pytest.approx(-star.extra["heel_moment"], rel=1e-9)


def _wing_and_plate_in_its_wake(offset: float, kind: str):
    """Two pieces in one mesh: a rectangular wing at alpha 5 and, downstream, a plate lying
    in the plane of the wing's wake legs (parallel to the onset), moved `offset` m off that
    plane. Returns (total lift, lift on the plate), N at q = 1/2."""
    a = np.radians(5.0)
    wing = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], (4, 16))
    normal = np.array([-np.sin(a), 0.0, np.cos(a)])
    t = np.tan(a)
    plate = planform(np.array([[2, 0.5, t], [3, 0.5, 2 * t], [3, 1.5, 2 * t], [2, 1.5, t]]) + offset * normal, (4, 4))
    te = np.concatenate([wing.node_sets["trailing_edge"], plate.node_sets["trailing_edge"] + wing.n_nodes])
    mesh = validate(np.vstack([wing.nodes, plate.nodes]),
                    np.vstack([wing.triangles, plate.triangles + wing.n_nodes]), {"trailing_edge": te})
    onset = wing_onset(1.0, 5.0)
    lat = lattice_mod.build_lattice(mesh, "trailing_edge", kind=kind, flow=onset.velocity(mesh.nodes))
    sol = vlm.solve(lat, mesh.nodes, onset, rho=1.0)
    lift_dir = wing_axes(onset.reference_velocity)[1]
    on_plate = lat.seg_elem[:, 0] >= wing.n_elements
    return float(sol.force @ lift_dir), float(sol.segment_force[on_plate].sum(axis=0) @ lift_dir)


def test_vortex_core_keeps_a_wake_through_another_surface_bounded():
    # The wing's wake legs run through the plate's bound segments. Without a core (the
    # paper lattice) the Kutta-Joukowski force of a segment whose midpoint is 1e-9 m from
    # a leg is of order 1/distance: measured total lift -1.25e5 N against +0.165 N at 0
    # offset. With the quarter-chord lattice's cores (vlm.SEGMENT_CORE, LEG_CORE) the
    # lift changes by less than 1e-6 of itself from offset 0 to 1e-9 and 1e-7 m.
    base_total, base_plate = _wing_and_plate_in_its_wake(0.0, "quarter-chord")
    for offset in (1e-9, 1e-7):
        total, plate = _wing_and_plate_in_its_wake(offset, "quarter-chord")
        assert total == pytest.approx(base_total, rel=1e-6)
        assert plate == pytest.approx(base_plate, rel=1e-5)
    paper_near, _ = _wing_and_plate_in_its_wake(1e-9, "paper")
    assert abs(paper_near) > 1e3 * abs(base_total)        # what the core prevents


def test_vortex_core_bounds_the_velocity_of_a_wake_leg():
    # kernels._semi_infinite with core r_c: |v| <= 1/(2 sqrt(2) pi r_c) for a unit leg, and
    # far from its start and beyond 3 r_c the Biot-Savart value 1/(2 pi h) within 0.7 %.
    from membrane_core.aero import kernels
    rc = 0.01
    h = np.geomspace(1e-12, 0.3, 200)
    points = np.column_stack([np.full_like(h, 50.0), h, np.zeros_like(h)])
    v = kernels.induced_velocity(points, np.zeros((1, 0, 3)), np.zeros((0, 2), np.int64), np.zeros(0),
                                 np.zeros((1, 1, 3)), np.array([[[1.0, 0.0, 0.0]]]),
                                 np.ones(1), np.ones(1), 0.0, np.array([rc]))
    speed = np.linalg.norm(v, axis=1)
    assert speed.max() <= 1.0 / (2.0 * np.sqrt(2.0) * np.pi * rc) * (1 + 1e-9)
    far = h >= 3 * rc
    np.testing.assert_allclose(speed[far], 1.0 / (2.0 * np.pi * h[far]), rtol=7e-3)


@pytest.mark.slow
def test_quarter_chord_mainsail_drive_settles_with_the_mesh():
    # The rigid built-in mainsail's drive changes by less than 1 % between 400 and 1600
    # elements with the quarter-chord lattice (measured 1040.8 -> 1045.1 N, +0.41 %). On the
    # sail before its corner rings, battens and designed mould (766.3 -> 760.8 N) the paper
    # lattice moved 2.0 % and was checked here as the contrast; on this sail it settles as
    # well (1066.1 -> 1060.3 N, -0.54 %), so only the bound on the shipped lattice remains.
    def drive(n, lattice):
        return solve_rigid(load_case("mainsail", [f"mesh.divisions=[{n}]", f"aero.lattice={lattice}"])).extra["drive"]
    assert abs(drive(40, "quarter-chord") / drive(20, "quarter-chord") - 1.0) < 0.01
