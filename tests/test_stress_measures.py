"""Stress measures that converge with the mesh (structure.stress_measures).

References: the quantiles of a known field (a linear field on a square: the p-quantile of
x over the unit square's area is p); a uniform stress (all measures equal it); the
point-supported clew of the paper's Fig. 3 wing, where the element maximum is a
singularity (it grows as the mesh refines) while an area percentile settles.
"""
import numpy as np
import pytest

from membrane_core.io.case_schema import RestraintSpec, SolverSpec
from membrane_core.structure.materials import Isotropic
from membrane_core.io.mesh import planform
from membrane_core.structure.equilibrium import area_percentile, stress_measures
from membrane_core.structure.model import build_model
from membrane_core.solve.structural import solve_structure


def square(n):
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [n, n], layout="structured")
    p = mesh.nodes[mesh.triangles]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    return p.mean(axis=1), area


@pytest.mark.parametrize("percent", [5.0, 50.0, 95.0, 99.0])
def test_area_percentile_of_a_linear_field_is_the_area_quantile(percent):
    centroid, area = square(40)
    # sigma = x on the unit square: the share of the area with x < s is s
    assert area_percentile(centroid[:, 0], area, percent) == pytest.approx(percent / 100, abs=0.02)
    # and it does not depend on how the elements are numbered
    perm = np.random.default_rng(0).permutation(len(area))
    assert area_percentile(centroid[perm, 0], area[perm], percent) == area_percentile(centroid[:, 0], area, percent)


def test_uniform_stress_gives_that_stress_for_every_measure():
    _, area = square(6)
    s = stress_measures(np.tile([120.0, 30.0], (len(area), 1)), area)
    assert s["max_principal_p99"] == s["max_principal_p95"] == s["max_principal"] == pytest.approx(120.0)
    assert s["min_principal_p01"] == s["min_principal"] == pytest.approx(30.0)


def fig3_stress(n):
    """The paper's Fig. 3 wing (structure only, c_p = 1 on q = 1 Pa, AE = 1e3), clew a point support."""
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [n])
    rs = [RestraintSpec(set="leading_edge", type="fixed"), RestraintSpec(set="te_root", type="fixed", name="clew"),
          RestraintSpec(set="root", type="slide_plane", normal=(0, 1, 0), name="symmetry")]
    res = solve_structure(build_model(mesh, Isotropic(Ed=1e3, nu=0.3), rs, pressure=1.0,
                                      solver=SolverSpec(tolerance=1e-10, max_iterations=100)))
    assert res.converged, res.reason
    return res.stress_summary


def test_area_percentile_settles_where_the_element_maximum_diverges():
    # measured (N/m): element max 13.3, 22.6, 39.9, 72.5 at n = 8, 16, 32, 64 (singular at
    # the clew); 95th percentile 5.16, 4.62, 4.65, 4.57; 99th 12.3, 9.45, 8.28, 8.46
    s16, s32 = fig3_stress(16), fig3_stress(32)
    assert s32["max_principal"] > 1.5 * s16["max_principal"]
    assert s32["max_principal_p95"] == pytest.approx(s16["max_principal_p95"], rel=0.05)


@pytest.mark.slow
def test_99th_percentile_settles_on_the_finest_meshes():
    s32, s64 = fig3_stress(32), fig3_stress(64)
    assert s64["max_principal_p99"] == pytest.approx(s32["max_principal_p99"], rel=0.05)
    assert s64["max_principal"] > 1.5 * s32["max_principal"]
