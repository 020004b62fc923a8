"""Bad structural input gives one clear line (StructureError / MaterialError), never a traceback
from deep inside, and a singular solve names the mode that is loose."""
import numpy as np
import pytest

from membrane_core.io.case_schema import CableSpec, MaterialSpec, RestraintSpec
from membrane_core.structure.materials import Isotropic, MaterialError, Orthotropic
from membrane_core.io.mesh import planform
from membrane_core.structure.model import StructureError, build_model, material_from_spec
from membrane_core.solve.structural import solve_structure

SQUARE = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
MAT = Isotropic(Ed=1e3, nu=0.3)


def one_line(exc):
    text = str(exc.value)
    assert "\n" not in text and text
    return text


@pytest.fixture
def mesh():
    return planform(SQUARE, [3, 3], layout="structured")


def test_unrestrained_translation_is_named(mesh):
    # a symmetry plane alone leaves the sheet free to slide in x and z
    with pytest.raises(StructureError) as exc:
        build_model(mesh, MAT, [RestraintSpec(set="root", type="slide_plane", normal=(0, 1, 0))])
    text = one_line(exc)
    assert "unrestrained rigid-body mode: translation along x; translation along z" in text


def test_unrestrained_rotation_about_a_line_is_named(mesh):
    # fixing only the root edge (along x through the origin) leaves the rotation about it
    with pytest.raises(StructureError) as exc:
        build_model(mesh, MAT, [RestraintSpec(set="le_root", type="fixed"),
                                RestraintSpec(set="te_root", type="fixed")])
    text = one_line(exc)
    assert "rotation about an axis along x through" in text


def test_fully_held_model_passes_the_rigid_mode_check(mesh):
    build_model(mesh, MAT, [RestraintSpec(set="root", type="fixed"), RestraintSpec(set="le_tip", type="fixed")])


def test_negative_thickness():
    with pytest.raises(StructureError) as exc:
        material_from_spec(MaterialSpec(E=1e9, thickness=-1e-3))
    assert "thickness" in one_line(exc) and "positive" in str(exc.value)
    with pytest.raises(MaterialError) as exc:
        Isotropic.from_modulus(1e9, 0.3, thickness=0.0)
    assert "thickness = 0 m must be positive" in one_line(exc)


def test_orthotropic_not_positive_definite_says_which_condition():
    with pytest.raises(MaterialError) as exc:
        Orthotropic(E1=1e9, E2=5e9, nu12=0.5, G12=1e8)
    assert "nu12^2 E2/E1 = 1.25 >= 1" in one_line(exc)
    with pytest.raises(MaterialError) as exc:
        Orthotropic(E1=1e9, E2=5e8, nu12=0.3, G12=-1.0)
    assert "G12" in one_line(exc)


def test_poisson_ratio_out_of_range():
    with pytest.raises(MaterialError) as exc:
        Isotropic(Ed=1e3, nu=0.7)
    assert "-1 < nu <= 0.5" in one_line(exc)


def test_cable_on_unknown_set_names_it_and_lists_known_sets(mesh):
    with pytest.raises(StructureError) as exc:
        build_model(mesh, MAT, [RestraintSpec(set="root", type="fixed"), RestraintSpec(set="tip", type="fixed")],
                    cables=[CableSpec(set="bolt_rope", EA=1e4)])
    text = one_line(exc)
    assert "'bolt_rope'" in text and "leading_edge" in text and "[[cable]] 0" in text


def test_restraint_on_unknown_set(mesh):
    with pytest.raises(StructureError) as exc:
        build_model(mesh, MAT, [RestraintSpec(set="mast", type="fixed")])
    assert "no node set named 'mast'" in one_line(exc)


def test_aeroelastic_number_alone_is_not_enough_for_a_structure_only_case():
    with pytest.raises(StructureError) as exc:
        material_from_spec(MaterialSpec(aeroelastic_number=1e3))
    assert "aeroelastic_number" in one_line(exc)


def test_singular_solve_names_the_flat_sheet_mechanism(mesh):
    # plain Newton (no regularisation) from a flat, stress-free sheet stretched in its plane:
    # no out-of-plane stiffness at the first iteration
    model = build_model(mesh, MAT, [RestraintSpec(set="root", type="fixed"),
                                    RestraintSpec(set="tip", type="displacement", displacement=(0, 0.01, 0))],
                        regularization=0.0)
    res = solve_structure(model)
    assert res.status == "not_converged"
    assert "singular tangent stiffness" in res.reason and "zero-stiffness mechanism" in res.reason


def test_singular_solve_names_a_rigid_mode_when_the_check_is_skipped(mesh):
    # in-plane problem restrained only out of plane: the sheet can slide along z-normal plane
    all_nodes = mesh.with_sets({"all": np.arange(mesh.n_nodes)})
    model = build_model(all_nodes, MAT, [RestraintSpec(set="all", type="slide_plane", normal=(0, 0, 1)),
                                         RestraintSpec(set="tip", type="force", force=(1.0, 0, 0))],
                        regularization=0.0, check_rigid_modes=False)
    res = solve_structure(model)
    assert res.status == "not_converged"
    assert "unrestrained rigid-body mode" in res.reason
