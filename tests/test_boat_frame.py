"""Boat frame: the water-plane image, heel and the port tack, against outside references.

References: (1) the method of images -- a sail over a flat water surface at z = 0 with a
horizontal wind is the upper half of the sail plus its mirror image below z = 0 in an
unbounded flow (e.g. Katz & Plotkin, Low-Speed Aerodynamics, ground effect by images);
(2) the rotation by the heel angle about the x axis, written out by hand (README: heel +
to port tilts the mast towards +y); (3) the mirror symmetry of the whole problem about
the centreplane y = 0 (a port-tack sail is the mirror image of the starboard-tack one).
Rigid solves on a coarse mainsail (36 elements): each test takes about a second.
"""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.analysis import onset_for, rig_for, solve_rigid
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import load_case
from membrane_core.io.mesh import mirrored

COARSE = ["mesh.divisions=[6]"]
TACK, CLEW, HEAD = (0.0, 0.0, 1.8), (-4.3467, 1.1647, 1.8), (0.0, 0.0, 14.8)  # mainsail.toml corners


def mainsail(*overrides):
    return load_case("mainsail", COARSE + list(overrides))


def test_water_plane_image_equals_an_explicitly_mirrored_sail():
    """Water-plane case vs a mesh holding the sail and its image below z = 0 with no
    water plane: same loop strengths on the real sail, and the real sail's Fx, Fy are
    half the pair's (the image carries the mirrored force). Both are the same linear
    system written two ways, so they agree to round-off (1e-9)."""
    case = mainsail()
    assert case.aero.water_plane_z == 0.0
    mesh = build_mesh(case)
    onset = onset_for(case)
    rho = case.flow.rho
    with_plane = vlm.solve(lattice_mod.build_lattice(mesh, "leech", None, 0.0, kind=case.aero.lattice,
                                                     flow=onset.velocity(mesh.nodes)), mesh.nodes, onset, rho)
    pair = mirrored(mesh, axis=2)
    assert pair.n_nodes == 2 * mesh.n_nodes  # the tack is 1.8 m above the water: no shared nodes
    np.testing.assert_array_equal(pair.nodes[mesh.n_nodes:, 2], -mesh.nodes[:, 2])
    explicit = vlm.solve(lattice_mod.build_lattice(pair, "leech", None, None, kind=case.aero.lattice,
                                                   flow=onset.velocity(pair.nodes)), pair.nodes, onset, rho)
    m = mesh.n_elements
    scale = np.abs(with_plane.gamma).max()
    np.testing.assert_allclose(explicit.gamma[:m], with_plane.gamma, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(explicit.gamma[m:], explicit.gamma[:m], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(0.5 * explicit.force[:2], with_plane.force[:2], rtol=1e-9)
    assert abs(explicit.force[2]) <= 1e-9 * np.linalg.norm(explicit.force)  # images cancel Fz
    # without any image the force differs by several per cent: the test has teeth
    free = vlm.solve(lattice_mod.build_lattice(mesh, "leech", None, None, kind=case.aero.lattice,
                                               flow=onset.velocity(mesh.nodes)), mesh.nodes, onset, rho)
    assert abs(np.linalg.norm(free.force) / np.linalg.norm(with_plane.force) - 1.0) > 0.02


@pytest.mark.parametrize("heel", [20.0, -15.0])
def test_positive_heel_tilts_the_masthead_to_port(heel):
    """rig_for rotates the rig about x by the heel: node (x, y, z) goes to
    (x, y cos h + z sin h, -y sin h + z cos h), so the masthead (0, 0, 14.8) moves to +y for
    heel > 0 (README: heel + to port). Restraint vectors turn with it."""
    case = mainsail(f"flow.heel_deg={heel}")
    mesh = build_mesh(case)
    heeled, rig = rig_for(case, mesh)
    h = np.radians(heel)
    x, y, z = mesh.nodes.T
    expected = np.column_stack([x, y * np.cos(h) + z * np.sin(h), -y * np.sin(h) + z * np.cos(h)])
    np.testing.assert_allclose(rig.nodes, expected, rtol=0, atol=1e-12)
    head = mesh.node_sets["head"][0]
    assert np.sign(rig.nodes[head, 1]) == np.sign(heel)
    assert rig.nodes[head, 1] == pytest.approx(14.8 * np.sin(h), rel=1e-12)
    luff = next(r for r in heeled.restraints if r.name == "luff")
    np.testing.assert_allclose(luff.direction, [0.0, np.sin(h), np.cos(h)], atol=1e-15)  # mast track tilts too


def test_heel_reduces_side_force_and_heel_moment_and_pushes_down():
    """Heeling to leeward turns the sail's force out of the horizontal: the side force and
    the heeling moment drop (the classical cos^2(heel) estimate gives 0.88 at 20 deg; we
    ask only for a drop of at least 5 %, the estimate ignores the water gap) and the force
    tilts downwards (Fz more negative by at least side * sin(20) / 2)."""
    upright = solve_rigid(mainsail())
    heeled = solve_rigid(mainsail("flow.heel_deg=20"))
    assert heeled.extra["side"] < 0.95 * upright.extra["side"]
    assert heeled.extra["heel_moment"] < 0.95 * upright.extra["heel_moment"]
    assert heeled.extra["side"] > 0.5 * upright.extra["side"]  # still the same sail, still drawing
    assert heeled.force[2] < upright.force[2] - 0.5 * np.sin(np.radians(20)) * upright.extra["side"]


@pytest.mark.parametrize("heel", [0.0, 12.0])
def test_port_tack_is_the_mirror_image_of_the_starboard_tack(heel):
    """The mainsail on port tack (boom corner at -y, AWA -35, heel -h) is the mirror image
    about y = 0 of the starboard-tack case: Fy, Mx, Mz and side and heel_moment change
    sign; Fx, Fz, My, lift, drag and CL do not (lift is positive to leeward on either tack).
    The mirror is exact in the model, so 1e-9."""
    port_clew = (CLEW[0], -CLEW[1], CLEW[2])
    starboard = solve_rigid(mainsail(f"flow.heel_deg={heel}"))
    port = solve_rigid(mainsail("flow.awa_deg=-35", f"flow.heel_deg={-heel}",
                                f"mesh.corners=[{list(TACK)}, {list(port_clew)}, {list(HEAD)}]"))
    flip = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(port.force, flip * np.array(starboard.force), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(port.moment, -flip * np.array(starboard.moment), rtol=1e-9, atol=1e-9)
    for key in ("lift", "drag", "CL"):
        assert getattr(port, key) == pytest.approx(getattr(starboard, key), rel=1e-9)
    assert starboard.lift > 0 and starboard.extra["side"] > 0
    assert port.extra["side"] == pytest.approx(-starboard.extra["side"], rel=1e-9)
    assert port.extra["heel_moment"] == pytest.approx(-starboard.extra["heel_moment"], rel=1e-9)
    assert port.extra["drive"] == pytest.approx(starboard.extra["drive"], rel=1e-9)
