"""VTU export for ParaView: what is written is what meshio (an independent reader) reads back."""
import meshio
import numpy as np
import pytest

from membrane_core.io.case_schema import RestraintSpec, SolverSpec
from membrane_core.io.export import (DISPLACEMENT, PRESSURE_JUMP, PRINCIPAL_DIRECTION, PRINCIPAL_STRESS, STRAIN,
                                  WRINKLE_STATE, result_fields, split_fields, write_result_vtu, write_vtu)
from membrane_core.structure.materials import SLACK, TAUT, Isotropic
from membrane_core.io.mesh import planform
from membrane_core.io.results import Result
from membrane_core.structure.model import build_model
from membrane_core.solve.structural import solve_structure

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
CELL_NAMES = {*PRINCIPAL_STRESS, *PRINCIPAL_DIRECTION, *STRAIN, WRINKLE_STATE}


@pytest.fixture(scope="module")
def solved():
    """Clamped square, 6 x 6 structured, 0.1 Pa (as tests/test_structure_physics.py)."""
    mesh = planform(SQUARE, [6, 6], layout="structured")
    mesh = mesh.with_sets({"rim": mesh.boundary_nodes})
    model = build_model(mesh, Isotropic(Ed=1e3, nu=0.3), [RestraintSpec(set="rim", type="fixed")], pressure=0.1,
                        solver=SolverSpec(tolerance=1e-10))
    res = solve_structure(model)
    assert res.converged, res.reason
    return mesh, res


def cell(m, name):
    (values,) = m.cell_data[name]  # one triangle block
    return values


def test_structure_result_round_trips_through_meshio(solved, tmp_path):
    mesh, res = solved
    jump = np.linspace(0.05, 0.15, mesh.n_elements)
    point_data, cell_data = split_fields(result_fields(res, pressure_jump=jump))
    path = write_vtu(tmp_path / "square.vtu", mesh, res.positions, point_data=point_data, cell_data=cell_data)
    m = meshio.read(path)
    # geometry: the loaded shape and the same triangles
    np.testing.assert_array_equal(m.points, res.positions)
    assert [b.type for b in m.cells] == ["triangle"]
    np.testing.assert_array_equal(m.cells[0].data, mesh.triangles)
    assert set(m.point_data) == {DISPLACEMENT}
    assert set(m.cell_data) == CELL_NAMES | {PRESSURE_JUMP}
    # displacement is positions - reference
    u = m.point_data[DISPLACEMENT]
    assert u.shape == (mesh.n_nodes, 3)
    assert np.abs(u - (m.points - mesh.nodes)).max() < 1e-12
    assert u[:, 2].max() > 0.01  # the sheet bulges along +z under +0.1 Pa (centre 0.013 m)
    # per-element values, shapes and types
    for k in range(2):
        np.testing.assert_array_equal(cell(m, PRINCIPAL_STRESS[k]), res.principal_stress[:, k])
        np.testing.assert_array_equal(cell(m, STRAIN[k]), res.principal_strain[:, k])
        d = cell(m, PRINCIPAL_DIRECTION[k])
        assert d.shape == (mesh.n_elements, 3)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    state = cell(m, WRINKLE_STATE)
    assert np.issubdtype(state.dtype, np.integer) and set(np.unique(state)) <= {0, 1, 2}
    np.testing.assert_array_equal(state, res.state)
    # the corner triangles have all three nodes on the clamped rim: zero strain, so slack
    assert (state == TAUT).sum() > 0.9 * mesh.n_elements and (state == SLACK).sum() >= 1
    np.testing.assert_array_equal(cell(m, PRESSURE_JUMP), jump)


def test_result_writes_the_fields_it_has(solved, tmp_path):
    mesh, res = solved
    result = Result(case="square", status="converged", iterations=res.iterations, residual=res.residual,
                    CL=None, CDi=None, CDi_trefftz=None, lift=None, drag=None, force=None, moment=None,
                    reference_area=None, reference_chord=None, dynamic_pressure=None, aeroelastic_number=None,
                    mesh=mesh, nodes=res.positions,
                    fields={"principal_stress": res.principal_stress, "state": res.state,
                            "gamma": np.zeros(mesh.n_elements)})  # gamma: not a ParaView field here
    m = meshio.read(write_result_vtu(tmp_path / "result.vtu", result))
    assert set(m.cell_data) == {*PRINCIPAL_STRESS, WRINKLE_STATE}
    # no "displacement" in fields: computed from the loaded nodes
    assert np.abs(m.point_data[DISPLACEMENT] - res.displacement).max() < 1e-12
    np.testing.assert_array_equal(cell(m, PRINCIPAL_STRESS[1]), res.principal_stress[:, 1])


def test_write_errors_name_the_path_and_the_reason(solved, tmp_path):
    mesh, res = solved
    missing = tmp_path / "no-such-folder" / "out.vtu"
    with pytest.raises(ValueError, match=r"cannot write .*out\.vtu: folder .*no-such-folder does not exist"):
        write_vtu(missing, mesh, res.positions)
    (tmp_path / "taken.vtu").mkdir()  # the OS refuses: the path is a folder
    with pytest.raises(ValueError, match=r"cannot write .*taken\.vtu: "):
        write_vtu(tmp_path / "taken.vtu", mesh, res.positions)
    with pytest.raises(ValueError, match=r"cannot write .*out\.vtk: a VTU file needs the \.vtu suffix"):
        write_vtu(tmp_path / "out.vtk", mesh, res.positions)
    with pytest.raises(ValueError, match=r"field 'bad' has shape \(3,\), expected one row per element \(72, \.\.\.\)"):
        write_vtu(tmp_path / "out.vtu", mesh, res.positions, cell_data={"bad": np.zeros(3)})
    with pytest.raises(ValueError, match=r"nodes have shape \(2, 3\), the mesh needs \(49, 3\)"):
        write_vtu(tmp_path / "out.vtu", mesh, res.positions[:2])
