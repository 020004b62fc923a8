"""Lattice fields that the totals do not show: element areas, normals and pressure jumps.

References: the planform area and normal of a flat triangle wing written out by hand (the
Jackson & Christie triangle, 0.5 m^2, moved away from the origin so that no element
touches it), and the definition of the pressure jump (normal force per area): its integral
is the force along the plate's normal.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.analysis import onset_for
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import load_case


def test_areas_normals_and_pressure_jump_of_a_flat_wing_away_from_the_origin():
    case = load_case("triangular-sail", ["mesh.divisions=[6]"])
    mesh = build_mesh(case)
    shift = np.array([3.0, 0.0, -2.0])          # in the symmetry plane y = 0: the image stays valid
    mesh = replace(mesh, nodes=mesh.nodes + shift)
    onset = onset_for(case)
    centroids, normals, areas = vlm.element_geometry(mesh.triangles, mesh.nodes)
    assert abs(areas.sum() - 0.5) < 1e-12
    np.testing.assert_allclose(areas, 0.5 / 36, rtol=1e-12)       # 6 divisions: 36 equal triangles
    np.testing.assert_allclose(centroids.mean(axis=0), shift + [2 / 3, 1 / 3, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.abs(normals[:, 2]), 1.0, atol=1e-12)
    # paper lattice: loops on the mesh nodes, the pressure jump integrates to the normal
    # force exactly; quarter-chord lattice (loops on moved lattice nodes): within 0.5 %
    for kind, areas_tol, force_tol in (("paper", 1e-12, 1e-12), ("quarter-chord", 0.02, 5e-3)):
        lattice = lattice_mod.build_lattice(mesh, "trailing_edge", "y=0", kind=kind, flow=onset.velocity(mesh.nodes))
        sol = vlm.solve(lattice, mesh.nodes, onset, case.flow.rho)
        assert abs(sol.areas.sum() / 0.5 - 1.0) < areas_tol, kind
        n = sol.normals[0]
        np.testing.assert_allclose(sol.normals, np.broadcast_to(n, sol.normals.shape), atol=1e-12)  # one plate
        assert abs(abs(n[2]) - 1.0) < 1e-12
        normal_force = float(np.sum(sol.pressure_jump * sol.areas))
        assert abs(normal_force / float(sol.force @ n) - 1.0) < force_tol, kind
        assert abs(normal_force) > 1.0               # a loaded wing: alpha 20 deg at 10 m/s
