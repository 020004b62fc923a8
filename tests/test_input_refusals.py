"""Bad input is refused with one line and exit status 2, never a traceback or a silently
wrong number; a solve that runs but does not converge exits 3 with its JSON written."""
from __future__ import annotations

import json
import time

import pytest

from membrane_core.io.case_schema import CaseError
from membrane_core.io.case import load_case
from membrane_core.cli import main

SQUARE = """
name = "square"
[mesh]
generator = "quad"
corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
divisions = [4, 4]
[sets]
rim = { boundary = true }
corner = { nearest = [1, 1, 0] }
[aero]
enabled = false
[material]
Ed = 1.0e4
[[restraint]]
set = "rim"
type = "fixed"
[load]
pressure = 10.0
"""


def refused(argv, capsys) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("membrane-wing: error: ") and "Traceback" not in err, err
    return err


def case_file(tmp_path, text, name="case.toml"):
    f = tmp_path / name
    f.write_text(text)
    return str(f)


# ----------------------------------------------------------------------------- silent wrong results
def test_a_node_fixed_and_displaced_at_once_is_refused(tmp_path, capsys):
    text = SQUARE + '[[restraint]]\nset = "corner"\ntype = "displacement"\ndisplacement = [0, 0, 0.1]\n'
    err = refused(["solve", case_file(tmp_path, text)], capsys)
    assert "node 24 is in [[restraint]] 0 (fixed on set 'rim') and in [[restraint]] 1 (displacement" in err
    assert "fixed and displaced" in err


def test_a_force_on_a_fixed_node_is_refused(tmp_path, capsys):
    text = SQUARE + '[[restraint]]\nset = "corner"\ntype = "force"\nforce = [0, 0, 5]\n'
    err = refused(["solve", case_file(tmp_path, text)], capsys)
    assert "node 24 is in [[restraint]] 1 (force on set 'corner') and in [[restraint]] 0 (fixed" in err


def test_two_restraints_with_one_name_are_refused(tmp_path, capsys):
    text = SQUARE.replace('type = "fixed"', 'type = "fixed"\nname = "edge"') + \
        '[[restraint]]\nset = "corner"\ntype = "slide_plane"\nnormal = [0, 0, 1]\nname = "edge"\n'
    err = refused(["solve", case_file(tmp_path, text)], capsys)
    assert "[[restraint]] 0 and 1 both report as 'edge'" in err


@pytest.mark.parametrize("material, words", [
    ('Ed = 1e4\northotropic = { E1 = 5e9, E2 = 1e9, nu12 = 0.3, G12 = 5e8, thickness = 1e-4 }', "Ed as well"),
    ('aeroelastic_number = 300\northotropic = { E1 = 5e9, E2 = 1e9, nu12 = 0.3, G12 = 5e8, thickness = 1e-4 }',
     "aeroelastic_number as well"),
    ('orthotropic = { E1 = 5e9, E2 = 1e9, nu12 = 0.3, G12 = 5e8 }', "would be read as N/m"),
    ('orthotropic = { E1 = 5e5, E2 = 1e5, nu12 = 0.3, G12 = 5e4, units = "N/m", thickness = 1e-4 }',
     "units = 'N/m' with a thickness"),
])
def test_orthotropic_materials_are_unambiguous(tmp_path, capsys, material, words):
    text = SQUARE.replace("Ed = 1.0e4", material)
    assert words in refused(["solve", case_file(tmp_path, text)], capsys)


def test_orthotropic_units_are_explicit_and_equivalent(tmp_path):
    from membrane_core.analysis import solve
    pa = solve(load_case(case_file(tmp_path, SQUARE.replace(
        "Ed = 1.0e4", "orthotropic = { E1 = 2e7, E2 = 1e7, nu12 = 0.3, G12 = 5e6, thickness = 1e-3 }"), "a.toml")))
    nm = solve(load_case(case_file(tmp_path, SQUARE.replace(
        "Ed = 1.0e4", 'orthotropic = { E1 = 2e4, E2 = 1e4, nu12 = 0.3, G12 = 5e3, units = "N/m" }'), "b.toml")))
    assert pa.converged and nm.converged
    assert nm.max_displacement == pytest.approx(pa.max_displacement, rel=1e-9)   # E t = the N/m value


@pytest.mark.parametrize("heel", ["180", "90", "-95"])
def test_heel_of_90_degrees_or_more_is_refused_naming_the_key(capsys, heel):
    err = refused(["solve", "mainsail", "--rigid", "--set", f"flow.heel_deg={heel}"], capsys)
    assert "[flow] heel_deg" in err and "-90 < heel_deg < 90" in err


def test_beyond_the_attached_flow_range_a_warning_in_json_and_on_stderr(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", "rectangular-wing", "--rigid", "--set", "flow.alpha_deg=90", "--json", str(out)]) == 0
    err = capsys.readouterr().err
    data = json.loads(out.read_text())
    assert len(data["warnings"]) == 1 and "90.0 deg, beyond the attached-flow limit of 25 deg" in data["warnings"][0]
    assert "membrane-wing: warning: the onset flow meets the surface at 90.0 deg" in err
    assert main(["solve", "rectangular-wing", "--rigid", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["warnings"] == [] and "warning" not in capsys.readouterr().err


@pytest.mark.parametrize("spec, words", [
    ("{ nearest = [300, 0, 0] }", "the nearest point [300.0, 0.0, 0.0] is 297.8 m from the nearest node"),
    ("{ path = [[0, 0, 0], [0, 500, 0]] }", "is 497.8 m from the nearest boundary node"),
])
def test_selector_points_far_from_the_mesh_are_refused(capsys, spec, words):
    err = refused(["solve", "arrow-wing", "--rigid", "--set", f"sets.far={spec}"], capsys)
    assert words in err and "the mesh is 2.25 m across" in err


def test_a_far_point_may_be_allowed_with_tol():
    from membrane_core.io.case_mesh import build_mesh
    mesh = build_mesh(load_case("arrow-wing", ["sets.far={ nearest = [3, 0, 0], tol = 2 }"]))
    assert len(mesh.node_sets["far"]) == 1


def test_a_solve_that_does_not_converge_exits_3_with_its_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["solve", "mainsail", "--set", "mesh.divisions=[10]", "--set", "material.Ed=1e300", "--json", str(out)])
    err = capsys.readouterr().err
    assert rc == 3
    data = json.loads(out.read_text())
    assert data["status"] == "not_converged" and data["converged"] is False and data["reason"]
    assert "membrane-wing: not converged: mainsail.toml:" in err and "RuntimeWarning" not in err


# ----------------------------------------------------------------------------- tracebacks
def test_obj_face_index_out_of_range(tmp_path, capsys):
    (tmp_path / "w.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    text = '[mesh]\nfile = "w.obj"\n[aero]\nreference_chord = 1.0\n'
    err = refused(["solve", case_file(tmp_path, text), "--rigid"], capsys)
    assert "face 1 refers to vertex 7, but the file defines vertices 1..3" in err


def test_deep_nesting_in_a_case_file_or_a_set_value(tmp_path, capsys):
    deep = "[" * 3000 + "]" * 3000
    err = refused(["solve", case_file(tmp_path, f"name = {deep}\n"), "--rigid"], capsys)
    assert "nested" in err
    err = refused(["solve", case_file(tmp_path, "x = " + "[" * 40 + "]" * 40 + "\n", "b.toml"), "--rigid"], capsys)
    assert "nested more than 16 levels" in err
    err = refused(["solve", "arrow-wing", "--rigid", "--set", f"mesh.divisions={deep}"], capsys)
    assert "--set" in err and "nested" in err


def test_a_mesh_too_big_for_memory_is_refused_before_it_is_built(capsys):
    t0 = time.monotonic()
    err = refused(["solve", "arrow-wing", "--rigid", "--set", "mesh.divisions=[500, 500]"], capsys)
    assert time.monotonic() - t0 < 5
    assert "about 250000 elements" in err and "GB limit" in err and "memory_limit_gb" in err
    # the limit is configurable: 1 GB refuses a mesh a default machine would take
    err = refused(["solve", "arrow-wing", "--rigid", "--set", "mesh.divisions=[60, 60]",
                   "--set", "solver.memory_limit_gb=0.5"], capsys)
    assert "about 3600 elements" in err and "1.29 GB" in err and "0.5 GB limit ([solver] memory_limit_gb)" in err


def test_the_memory_estimate_bounds_a_measured_solve():
    """Estimated peak memory vs a measured 3200-element rigid solve (420 MB peak RSS, docs/results.md)."""
    from membrane_core.io.memory import estimated_elements, estimated_memory
    case = load_case("rectangular-wing", ["mesh.divisions=[40, 40]"])
    assert estimated_elements(case.mesh) == 3200
    assert 420e6 < estimated_memory(3200) < 3 * 420e6


@pytest.mark.parametrize("target", ["missing/r.json", "."])
def test_json_to_a_missing_folder_or_a_folder_fails_before_the_solve(tmp_path, capsys, monkeypatch, target):
    import membrane_core.analysis as analysis
    monkeypatch.setattr(analysis, "solve", lambda *a, **k: pytest.fail("solved before checking --json"))
    err = refused(["solve", "arrow-wing", "--rigid", "--json", str(tmp_path / target)], capsys)
    assert "--json" in err


def test_vtu_path_is_checked_before_the_solve(tmp_path, capsys, monkeypatch):
    import membrane_core.analysis as analysis
    monkeypatch.setattr(analysis, "solve", lambda *a, **k: pytest.fail("solved before checking --vtu"))
    assert "give a .vtu file" in refused(["solve", "arrow-wing", "--rigid", "--vtu", str(tmp_path / "a.txt")], capsys)
    assert "does not exist" in refused(["solve", "arrow-wing", "--rigid", "--vtu", str(tmp_path / "n/a.vtu")], capsys)


# ----------------------------------------------------------------------------- misleading messages
def test_a_nan_vertex_is_named(tmp_path, capsys):
    (tmp_path / "w.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    text = '[mesh]\nfile = "w.obj"\n[aero]\nreference_chord = 1.0\n'
    assert "vertex 3 has a non-finite coordinate" in refused(["solve", case_file(tmp_path, text), "--rigid"], capsys)


def test_huge_corners_are_not_called_collinear(capsys):
    err = refused(["solve", "arrow-wing", "--rigid", "--set",
                   "mesh.corners=[[0,0,0],[1e200,0,0],[1e200,1e200,0],[0,1e200,0]]"], capsys)
    assert "from the origin" in err and "collinear" not in err


def test_a_byte_order_mark_is_not_an_error(tmp_path):
    from membrane_core.io.case import CaseText
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + CaseText.read("arrow-wing").text.encode())
    assert load_case(f).name == "arrow-wing"


def test_poisson_ratio_message_quotes_the_value(capsys):
    err = refused(["solve", "arrow-wing", "--set", "material.nu=0.5000001"], capsys)
    assert "nu = 0.5000001 is outside -1 < nu <= 0.5" in err


def test_reference_chord_of_a_mesh_file(tmp_path, capsys):
    """A mesh file names no leading edge: the chord is measured to the case's trailing-edge
    set (it used to come out 0, and an aeroelastic number turned into Ed = 0 N/m)."""
    meshio = pytest.importorskip("meshio")
    from membrane_core.io.mesh import planform
    m = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], [4, 6])
    meshio.write(tmp_path / "w.vtu", meshio.Mesh(m.nodes, [("triangle", m.triangles)]))
    text = '[mesh]\nfile = "w.vtu"\n[sets]\nte = { line = [[1, 0, 0], [1, 2, 0]] }\n[aero]\ntrailing_edge = "te"\n'
    out = tmp_path / "r.json"
    assert main(["solve", case_file(tmp_path, text), "--rigid", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["reference_chord"] == pytest.approx(1.0)
    from membrane_core.io.case_mesh import reference_values
    case = load_case(case_file(tmp_path, '[mesh]\nfile = "w.vtu"\n[aero]\ntrailing_edge = "nope"\n', "b.toml"))
    from membrane_core.io.case_mesh import build_mesh
    with pytest.raises(CaseError, match="give \\[aero\\] reference_chord"):
        reference_values(case, build_mesh(case))


def test_a_set_into_a_missing_array_is_blamed_on_the_option(capsys):
    err = refused(["solve", "arrow-wing", "--set", "cable.0.EA=5"], capsys)
    assert err.startswith("membrane-wing: error: --set cable.0.EA: the case has no [[cable]] entries")


@pytest.mark.parametrize("argv", [["solve"], ["frob"], ["solve", "arrow-wing", "--bogus"]])
def test_command_line_mistakes_are_one_line(argv, capsys):
    assert "--help" in refused(argv, capsys)


def test_an_unreadable_vtu_is_one_line_not_meshio_exiting(tmp_path, capsys):
    """meshio's VTU reader prints a panel and calls sys.exit(1) on a bad file (found by the campaign)."""
    (tmp_path / "w.vtu").write_bytes(b"")
    text = '[mesh]\nfile = "w.vtu"\n[aero]\nreference_chord = 1.0\n'
    err = refused(["solve", case_file(tmp_path, text), "--rigid"], capsys)
    assert "w.vtu: meshio could not read it" in err


def test_an_orthotropic_override_replaces_the_isotropic_stiffness():
    """As for Ed/E/aeroelastic_number: a --set of one way of giving the stiffness replaces
    the file's others (here Ed and nu), instead of being refused for giving two."""
    case = load_case("mainsail", ["material.orthotropic={E1=2e6, E2=1e6, nu12=0.3, G12=4e5, units=\"N/m\"}"])
    assert case.material.Ed is None and case.material.orthotropic["E1"] == 2e6
    assert load_case("mainsail", ["material.orthotropic={E1=2e6, E2=1e6, nu12=0.3, G12=4e5, units=\"N/m\"}",
                                  "material.Ed=1e6"]).material.orthotropic is None
