"""Analytic derivatives against central finite differences (relative error < 1e-6).

Every hand-written tangent (material, CST element, cable, follower pressure, assembled
structure) is compared with (f(x + h) - f(x - h)) / 2h, column by column.
"""
import numpy as np
import pytest

from membrane_core.structure.cables import cable_response, make_cables
from membrane_core.io.case_schema import RestraintSpec
from membrane_core.structure.loads import pressure_forces
from membrane_core.structure.materials import (SLACK, TAUT, WRINKLED, Isotropic, Orthotropic, element_material,
                                     stress_and_tangent)
from membrane_core.structure.membrane import membrane_response, reference_geometry
from membrane_core.io.mesh import planform
from membrane_core.structure.equilibrium import full_residual
from membrane_core.structure.model import build_model

from finite_differences import fd_jacobian

RNG = np.random.default_rng(7)


def rel_err(A, B):
    return np.linalg.norm(A - B) / np.linalg.norm(B)


def sheet(n=2):
    """A small distorted, doubly curved sheet: 2 n^2 elements, unit square."""
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [n, n], layout="structured")
    X = mesh.nodes.copy()
    X[:, :2] += 0.05 * RNG.standard_normal((len(X), 2))
    X[:, 2] = 0.1 * X[:, 0] ** 2 - 0.05 * X[:, 1] ** 2
    return X, mesh.triangles


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def deformed(X, tri, stretch):
    """Current positions: an in-plane-ish homogeneous stretch of each element plus a rigid
    rotation; stretch = (l1, l2) along the global x, y axes."""
    Fm = np.diag([stretch[0], stretch[1], 1.0])
    Fm[0, 1] = 0.003  # a little shear so principal axes are not the mesh axes
    return (X @ Fm.T) @ rotation([0.3, -0.5, 0.8], 0.4).T + np.array([0.1, -0.2, 0.3])


MATERIALS = {
    "isotropic": Isotropic(Ed=1e3, nu=0.3, wrinkling=True),
    "isotropic_prestress": Isotropic(Ed=1e3, nu=0.3, prestress=2.0, wrinkling=True),
    "orthotropic": Orthotropic(E1=5e9, E2=1e9, nu12=0.3, G12=0.5e9, thickness=1e-6,
                               fibre_direction=(1.0, 0.6, 0.2), wrinkling=True),
}
STATES = {"taut": ((1.02, 1.01), TAUT), "wrinkled": ((1.02, 0.98), WRINKLED), "slack": ((0.98, 0.97), SLACK)}


@pytest.mark.parametrize("mat_name", list(MATERIALS))
@pytest.mark.parametrize("state_name", list(STATES))
def test_material_tangent_matches_fd(mat_name, state_name):
    X, tri = sheet()
    ref = reference_geometry(X, tri)
    mat = element_material(MATERIALS[mat_name], ref.frames)
    stretch, state = STATES[state_name]
    e = 0.5 * np.array([stretch[0] ** 2 - 1, stretch[1] ** 2 - 1, 0.01]) + 1e-4 * RNG.standard_normal((len(tri), 3))
    if mat_name == "isotropic_prestress" and state_name == "slack":
        e -= 0.01  # prestress 2 N/m shifts the slack boundary by about 1.4e-3 strain
    S, D, st = stress_and_tangent(mat, e)
    assert np.all(st == state)
    for k in range(len(e)):
        fd = fd_jacobian(lambda v: stress_and_tangent(
            _one(mat, k), v[None])[0][0], e[k], 1e-7)
        assert rel_err(D[k], fd) < 1e-6, (k, D[k], fd)


def _one(mat, k):
    from dataclasses import replace
    return replace(mat, C=mat.C[k:k + 1], strain_offset=mat.strain_offset[k:k + 1], Ed=mat.Ed[k:k + 1])


@pytest.mark.parametrize("mat_name", list(MATERIALS))
@pytest.mark.parametrize("state_name", list(STATES))
def test_element_stiffness_matches_fd(mat_name, state_name):
    X, tri = sheet()
    ref = reference_geometry(X, tri)
    mat = element_material(MATERIALS[mat_name], ref.frames)
    stretch, state = STATES[state_name]
    if mat_name == "isotropic_prestress" and state_name == "slack":
        stretch = (0.97, 0.96)
    x = deformed(X, tri, stretch)
    resp = membrane_response(ref, mat, x)
    assert np.all(resp.state == state)
    for k in range(len(tri)):
        sub = reference_geometry(X[tri[k]], np.array([[0, 1, 2]]))
        one = _one(mat, k)
        fd = fd_jacobian(lambda y: membrane_response(sub, one, y, tangent=False).forces, x[tri[k]], 1e-7)
        assert rel_err(resp.stiffness[k], fd) < 1e-6


@pytest.mark.parametrize("scale, taut_expected", [(1.02, True), (0.95, False)])
def test_cable_tangent_matches_fd(scale, taut_expected):
    X = np.array([[0, 0, 0], [1, 0, 0], [2, 0.5, 0.1]], float)
    cab = make_cables(X, [("bolt_rope", np.array([[0, 1], [1, 2]]), 5e3, 10.0, 0.99)])
    x = scale * X @ rotation([1, 2, 3], 0.7).T + 0.001 * RNG.standard_normal(X.shape)
    f, K, T, taut = cable_response(cab, x)
    assert np.all(taut == taut_expected)
    for k in range(2):
        e = cab.edges[k]
        fd = fd_jacobian(lambda y: cable_response(_sub_cable(cab, k), y, tangent=False)[0], x[e], 1e-7)
        assert rel_err(K[k], fd) < 1e-6


def _sub_cable(cab, k):
    from dataclasses import replace
    return replace(cab, edges=np.array([[0, 1]]), rest_length=cab.rest_length[k:k + 1], EA=cab.EA[k:k + 1],
                   prestress=cab.prestress[k:k + 1], cable=cab.cable[k:k + 1])


def test_follower_pressure_stiffness_matches_fd():
    X, tri = sheet()
    x = deformed(X, tri, (1.01, 1.0))
    p = 1.0 + RNG.random(len(tri))
    f, K = pressure_forces(tri, x, p)
    for k in range(len(tri)):
        fd = fd_jacobian(lambda y: pressure_forces(np.array([[0, 1, 2]]), y, p[k], tangent=False)[0],
                         x[tri[k]], 1e-6)
        assert rel_err(K[k], fd) < 1e-6


def _model(material, pressure=0.0):
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [3, 3], layout="structured")
    X, _ = sheet(3)
    mesh = type(mesh)(X, mesh.triangles, dict(mesh.node_sets))
    return build_model(mesh, material, [RestraintSpec(set="root", type="fixed")], pressure=pressure)


def test_assembled_tangent_matches_fd_and_is_symmetric():
    """The full structural tangent (membrane, mixed taut/wrinkled states) is the derivative
    of the assembled residual, and is symmetric (hyperelastic isotropic law, no pressure)."""
    model = _model(Isotropic(Ed=1e3, nu=0.3))
    X = model.mesh.nodes
    x = X + 0.01 * RNG.standard_normal(X.shape)
    r, K, st = full_residual(model, x, model.pressure)
    assert {TAUT, WRINKLED} <= set(st.membrane.state.tolist())
    Kd = K.toarray()
    fd = fd_jacobian(lambda y: full_residual(model, y, model.pressure, tangent=False)[0], x, 1e-7)
    assert rel_err(Kd, fd) < 1e-6
    assert np.abs(Kd - Kd.T).max() < 1e-12 * np.abs(Kd).max()


def test_assembled_tangent_with_pressure_matches_fd():
    model = _model(Orthotropic(E1=5e3, E2=1e3, nu12=0.3, G12=5e2), pressure=3.0)
    X = model.mesh.nodes
    x = X + 0.01 * RNG.standard_normal(X.shape)
    r, K, st = full_residual(model, x, model.pressure)
    fd = fd_jacobian(lambda y: full_residual(model, y, model.pressure, tangent=False)[0], x, 1e-7)
    assert rel_err(K.toarray(), fd) < 1e-6
