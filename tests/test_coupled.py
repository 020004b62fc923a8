"""The coupled aeroelastic solve: scaling laws, limits, sign conventions, derivatives."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core.analysis import build_aeroelastic, solve, solve_rigid
from membrane_core.io.case import load_case
from membrane_core.aero import vlm
from membrane_core.solve.aeroelastic import InfluenceCache, aero_solution
from membrane_core.solve.aero_tangent import aero_jacobian_lattice_part, aero_load_stiffness
from membrane_core.solve.coupled import solve_coupled
from membrane_core.aero.flow import boat_axes

from finite_differences import fd_jacobian

# The paper's triangular sail (Fig. 1) as the built-in case was before it was made
# mesh-converged: the quarter-chord lattice, no cloth bending, a point clew, 36 elements.
PAPER_SAIL = ["aero.lattice=quarter-chord", "material.bending=0", "restraint.1.radius=0", "mesh.divisions=[6]"]


def test_equal_aeroelastic_number_gives_equal_lift_and_strain():
    # Paper, sec. I: two membrane wings of different size with the same AE = Ed/(q c),
    # shape and restraints develop the same CL and strains. Case B is 3x larger and flies
    # 2.5x faster in a different air density; Ed follows from AE in both.
    # The paper's membrane: a cloth bending stiffness (N m) and a clew ring of given radius
    # (m) are lengths of their own that do not scale with the sail, so they are switched off.
    tight = ["solver.tolerance=1e-12", "mesh.divisions=[5]", "material.bending=0", "restraint.1.radius=0"]
    a = solve(load_case("triangular-sail", tight))
    b = solve(load_case("triangular-sail", tight + ["mesh.corners=[[0,0,0],[3,0,0],[3,3,0]]",
                                                   "flow.speed=25.0", "flow.rho=1.0"]))
    assert a.converged and b.converged
    assert b.CL == pytest.approx(a.CL, rel=1e-6)
    assert b.CDi == pytest.approx(a.CDi, rel=1e-6)
    np.testing.assert_allclose(b.fields["principal_strain"], a.fields["principal_strain"], rtol=1e-6,
                               atol=1e-9 * np.abs(a.fields["principal_strain"]).max())
    # the shapes are similar: displacement / chord agrees
    assert b.max_displacement / 3.0 == pytest.approx(a.max_displacement / 1.0, rel=1e-6)


def test_stiff_membrane_approaches_the_rigid_wing():
    # AE -> infinity: the membrane no longer deforms and the coupled lift tends to the
    # rigid lattice's (the same lattice on the unloaded shape). A flat membrane's
    # deflection, hence its camber-induced extra lift, scales like (q c / Ed)^(1/3)
    # (Foppl-Hencky membrane theory), so 100x the stiffness cuts the gap by 100^(1/3) =
    # 4.64: measured 4.93 and 4.70; the gap is 0.37 % at AE = 1e8.
    rigid = solve_rigid(load_case("swept-wing")).CL
    gaps = [abs(solve(load_case("swept-wing", [f"material.aeroelastic_number={ae}"])).CL - rigid) / rigid
            for ae in (1e4, 1e6, 1e8)]
    assert gaps[0] / gaps[1] == pytest.approx(100 ** (1 / 3), rel=0.15)
    assert gaps[1] / gaps[2] == pytest.approx(100 ** (1 / 3), rel=0.15)
    assert gaps[2] < 5e-3


@pytest.mark.parametrize("awa", [30.0, 60.0, 90.0])
def test_mainsail_drives_forward_and_heels_to_leeward(awa):
    # Boat frame (README): wind over starboard (AWA > 0) moves the air aft and to port, so
    # the sail's side force points to port (+y), it heels the boat to port (heel_moment
    # > 0), and on these headings the sail drives the boat forward (drive = Fx > 0).
    r = solve(load_case("mainsail", [f"flow.awa_deg={awa}", "mesh.divisions=[6]"]))
    assert r.converged, r.reason
    assert r.extra["drive"] > 0
    assert r.extra["side"] > 0 and r.extra["heel_moment"] > 0
    # the centre of effort lies on the sail, between the foot (1.8 m) and the head (14.8 m)
    assert 1.8 < r.extra["ce_height"] < 14.8
    # drive/side are the force components; lift/drag are along/normal to the wind
    drag_dir, lift_dir = boat_axes(np.array([-np.cos(np.radians(awa)), np.sin(np.radians(awa)), 0.0]))
    assert r.lift == pytest.approx(np.dot(r.force, lift_dir), rel=1e-9)
    assert r.extra["drive"] == pytest.approx(r.lift * np.sin(np.radians(awa)) - r.drag * np.cos(np.radians(awa)),
                                            rel=1e-9, abs=1e-9)


def test_boat_axes_signs():
    drag_dir, lift_dir = boat_axes(np.array([0.0, 5.0, 0.0]))     # AWA 90: wind from starboard beam
    np.testing.assert_allclose(lift_dir, [1.0, 0.0, 0.0], atol=1e-15)  # lift drives the boat forward
    np.testing.assert_allclose(drag_dir, [0.0, 1.0, 0.0], atol=1e-15)  # drag pushes to port


# ---------------------------------------------------------------- aerodynamic stiffness

@pytest.fixture(scope="module", params=["paper", "quarter-chord"])
def cambered_sail(request):
    model, mesh = build_aeroelastic(load_case("triangular-sail", ["mesh.divisions=[4]",
                                                                  f"aero.lattice={request.param}"]))
    x = mesh.nodes.copy()
    x[:, 2] += 0.02 * np.sin(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1])   # a cambered state
    return model, mesh, x


def lattice_nodal_loads(model, x, gamma_seg, v_mid):
    """Independent re-implementation of the nodal lattice loads at given segment strengths
    and midpoint velocities (Kutta-Joukowski on each segment, normal part to the element,
    in-plane part of free segments to its end nodes)."""
    lat = model.lattice
    tri = lat.triangles
    p = x[tri]
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n_e = c / np.linalg.norm(c, axis=1, keepdims=True)
    a, b = x[lat.seg_nodes[:, 0]], x[lat.seg_nodes[:, 1]]
    F = model.rho * gamma_seg[:, None] * np.cross(v_mid, b - a)
    f = np.zeros_like(x)
    for s in range(len(F)):
        for k in range(2):
            e = lat.seg_elem[s, k]
            if e < 0:
                continue
            fn = F[s] @ n_e[e]
            w = 1.0 if lat.seg_free[s] else 0.5
            for node in tri[e]:
                f[node] += w * fn * n_e[e] / 3.0
            if lat.seg_free[s]:
                for node in lat.seg_nodes[s]:
                    f[node] += 0.5 * (F[s] - fn * n_e[e])
    return f.ravel()


def test_lattice_load_stiffness_is_the_exact_frozen_strength_derivative(cambered_sail):
    # On the lattice nodes x_v = W x; the mesh loads are W^T f(W x), so their derivative
    # is W^T K W (W = identity for the paper lattice).
    model, mesh, x = cambered_sail
    lat = model.lattice
    sol = aero_solution(model, x, InfluenceCache())
    W = lat.node_map.toarray() if lat.node_map is not None else np.eye(mesh.n_nodes)

    def mesh_loads(xm):
        f = lattice_nodal_loads(model, W @ xm, sol.segment_strength, sol.midpoint_velocity)
        return (W.T @ f.reshape(-1, 3)).ravel()

    if lat.kind == "paper":   # the quarter-chord loads add the (frozen) suction correction
        np.testing.assert_allclose(mesh_loads(x), vlm.nodal_forces(lat, sol).ravel(), rtol=0,
                                   atol=1e-12 * np.abs(mesh_loads(x)).max())
    K = aero_load_stiffness(model, model.structure, sol, 1.0, "full").toarray()
    fd = fd_jacobian(mesh_loads, x, 1e-6)
    assert np.linalg.norm(K - fd) / np.linalg.norm(fd) < 1e-6


def test_full_aerodynamic_stiffness_against_finite_differences(cambered_sail):
    # The 'full' option is an approximation (module docstring of coupled.py): measured
    # against central differences of the complete lattice loads it is within 7 % on the
    # normal-normal block (the part that matters for camber and luffing) and 27 % overall,
    # where the follower-pressure stiffness is 110 % off (it wrongly lets an element's
    # force grow with its area). Tolerances 10 % / 35 %.
    model, mesh, x = cambered_sail
    n3 = x.size

    def loads(xf):
        sol = aero_solution(model, xf, InfluenceCache())
        return vlm.nodal_forces(model.lattice, sol).ravel()

    sol = aero_solution(model, x, InfluenceCache())
    fd = fd_jacobian(loads, x, 1e-6)
    st = model.structure
    full = aero_load_stiffness(model, st, sol, 1.0, "full").toarray() + aero_jacobian_lattice_part(model, x, sol)
    follower = aero_load_stiffness(model, st, sol, 1.0, "follower").toarray()
    z = np.arange(2, n3, 3)
    err = lambda J, idx=slice(None): np.linalg.norm((J - fd)[np.ix_(idx, idx)] if not isinstance(idx, slice)
                                                    else J - fd) / np.linalg.norm(fd if isinstance(idx, slice)
                                                                                  else fd[np.ix_(idx, idx)])
    # The quarter-chord lattice's tangent also omits the change of its suction correction
    # (vlm.loads): measured 11.5 % on the normal-normal block and 39.6 % overall; its own
    # bands are 15 % / 45 %. The paper lattice keeps 10 % / 35 %.
    paper = model.lattice.kind == "paper"
    assert err(full, z) < (0.10 if paper else 0.15)
    assert err(full) < (0.35 if paper else 0.45)
    assert err(full) < 0.5 * err(follower)


def test_full_stiffness_converges_faster_than_the_papers_scheme():
    # The paper omits the aerodynamic stiffness; Newton then converges linearly with a
    # ratio set by the omitted part. With 'full' the tail ratio is far smaller.
    ratios = {}
    iterations = {}
    for option in ("none", "full"):
        model, _ = build_aeroelastic(load_case("triangular-sail", PAPER_SAIL + [f"solver.aero_stiffness={option}",
                                                                                "solver.tolerance=1e-11"]))
        r = solve_coupled(model, frozen_lattice=False)     # plain Newton with this tangent
        assert r.converged, r.reason
        h = np.array(r.residual_history)
        ratios[option] = float(np.max(h[-3:] / h[-4:-1]))
        # iterations from the first residual below 1e-3 of the start to convergence: the
        # tail the tangent decides (the path from flat before it depends on the
        # globalisation; measured 13 'none' against 14 'full' iterations in all, tails 6 and 3)
        iterations[option] = len(h) - int(np.argmax(h < 1e-3 * h[0]))
    assert ratios["full"] < 0.03 < ratios["none"]
    assert iterations["full"] < iterations["none"]


def test_warm_restart_after_one_degree_takes_few_iterations():
    opts = ["mesh.divisions=[8]", "solver.aero_stiffness=full"]
    first = solve(load_case("triangular-sail", opts))
    again = solve(load_case("triangular-sail", opts + ["flow.alpha_deg=21"]), x0=first.nodes)
    assert again.converged and again.iterations <= 4
    cold = solve(load_case("triangular-sail", opts + ["flow.alpha_deg=21"]))
    assert again.CL == pytest.approx(cold.CL, rel=1e-7)


def test_true_wind_with_gradient_twists_the_apparent_wind():
    # Apparent wind = true wind (power-law gradient) - boat velocity (README, boat frame).
    # Higher up the true wind is stronger, so the apparent wind is stronger and comes from
    # further aft: AWA(z) = atan2(W(z) sin TWA, W(z) cos TWA + Vb), analytic.
    from membrane_core.aero.flow import BoatOnset

    onset = BoatOnset(tws=6.0, twa_deg=50.0, boat_speed=3.0, reference_height=10.0, gradient_exponent=0.14)
    z = np.array([2.0, 6.0, 10.0, 14.0])
    v = onset.velocity(np.column_stack([0 * z, 0 * z, z]))
    awa = np.degrees(np.arctan2(v[:, 1], -v[:, 0]))
    w = 6.0 * (z / 10.0) ** 0.14
    expected = np.degrees(np.arctan2(w * np.sin(np.radians(50)), w * np.cos(np.radians(50)) + 3.0))
    np.testing.assert_allclose(awa, expected, rtol=1e-12)
    assert np.all(np.diff(awa) > 0)
    # a uniform true wind with the boat at rest is the plain apparent wind
    still = BoatOnset(tws=6.0, twa_deg=50.0).velocity(np.array([[0.0, 0.0, 3.0]]))[0]
    np.testing.assert_allclose(still, [-6 * np.cos(np.radians(50)), 6 * np.sin(np.radians(50)), 0.0], atol=1e-12)
    # and the mainsail solves in that twisted wind and drives forward
    from dataclasses import replace

    case = load_case("mainsail", ["mesh.divisions=[6]"])
    case = replace(case, flow=replace(case.flow, aws=None, awa_deg=None, tws=6.0, twa_deg=60.0, boat_speed=2.5,
                                      gradient_exponent=0.14))
    r = solve(case)
    assert r.converged, r.reason
    assert r.extra["drive"] > 0 and r.extra["side"] > 0


def test_reduced_lattice_jacobian_equals_the_projected_full_one():
    """aero_jacobian_lattice_part(..., T) = T^T J T, the product order changed for speed."""
    from membrane_core.analysis import build_aeroelastic

    model, mesh = build_aeroelastic(load_case("mainsail", ["mesh.divisions=[4]"]))
    x = mesh.nodes + 0.01 * np.sin(mesh.nodes)           # a non-flat shape
    cache = InfluenceCache()
    sol = aero_solution(model, x, cache)
    T = model.structure.restraints.T
    full = aero_jacobian_lattice_part(model, x, sol)
    reduced = aero_jacobian_lattice_part(model, x, sol, T)
    ref = (T.T @ (T.T @ full).T).T
    assert np.abs(reduced - ref).max() <= 1e-12 * np.abs(ref).max()
