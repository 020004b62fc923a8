"""The membrane-wing command: cases, solve --rigid --json, overrides and one-line errors."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from membrane_core.io.case import apply_override, load_case, parse_value
from membrane_core.cli import main


def run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_cases_lists_builtins_with_descriptions(capsys):
    rc, out, _ = run(["cases"], capsys)
    assert rc == 0
    names = [line.split()[0] for line in out.splitlines()]
    assert {"arrow-wing", "rectangular-wing"} <= set(names)
    assert all(len(line.split(maxsplit=1)) == 2 for line in out.splitlines())


def test_solve_rigid_json_has_the_contract_keys(capsys):
    rc, out, _ = run(["solve", "arrow-wing", "--rigid", "--json", "-"], capsys)
    assert rc == 0
    data = json.loads(out)
    keys = {"case", "status", "converged", "iterations", "residual", "CL", "CDi", "CDi_trefftz", "lift", "drag",
            "force", "moment", "reference_area", "reference_chord", "dynamic_pressure", "aeroelastic_number",
            "reactions", "cable_tension", "stress", "wrinkled_fraction", "slack_fraction", "max_displacement",
            "n_nodes", "n_elements"}
    assert keys <= set(data)
    assert data["status"] == "converged" and data["n_elements"] == 32
    # reference area of the half wing: 0.5 * root chord 2 m * semispan 2.25 m
    assert data["reference_area"] == pytest.approx(2.25)
    assert data["reference_chord"] == pytest.approx(2.0)
    assert data["dynamic_pressure"] == pytest.approx(0.5 * 1.225 * 10.0**2)
    assert data["lift"] == pytest.approx(data["CL"] * data["dynamic_pressure"] * 2.25)


def test_console_script_runs_as_a_module():
    import os
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}   # this tree's package
    proc = subprocess.run([sys.executable, "-m", "membrane_core", "solve", "rectangular-wing", "--rigid",
                           "--json", "-"], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["CL"] > 0


def test_set_parses_numbers_booleans_lists_and_strings():
    assert parse_value("5") == 5 and parse_value("2.5") == 2.5
    assert parse_value("false") is False and parse_value("[6,10]") == [6, 10]
    assert parse_value("cosine") == "cosine" and parse_value('"y=0"') == "y=0"
    data = {"restraint": [{"set": "a", "type": "fixed"}]}
    apply_override(data, "restraint.0.type=displacement")
    apply_override(data, "material.wrinkling=false")
    assert data == {"restraint": [{"set": "a", "type": "displacement"}], "material": {"wrinkling": False}}
    case = load_case("arrow-wing", ["mesh.divisions=[6,10]", "flow.alpha_deg=4"])
    assert case.mesh.divisions == (6, 10) and case.flow.alpha_deg == 4.0


BAD = [
    (["--set", "mesh.divison=3"], "unknown key 'divison' in [mesh]; did you mean 'divisions'?"),
    (["--set", "flow.sped=3"], "did you mean 'speed'?"),
    (["--set", "aero.trailing_edge=nope"], "trailing edge set 'nope' does not exist"),
    (["--set", "aero.trailing_edge=root"], "a trailing-edge side lies in the symmetry or water plane"),
    (["--set", "aero.trailing_edge=le_root"], "contains no boundary edge"),
    (["--set", "sets.far={ line = [[9,9,9],[10,10,10]] }"], "'far': the line selector selects no node"),
    (["--set", "flow.speed=nan"], "[flow].speed = nan is not a non-negative number"),
    (["--set", "flow.speed=-3"], "[flow].speed = -3 is not a non-negative number"),
    (["--set", "flow.speed=0"], "speed = 0.0 must be positive"),
    (["--set", "mesh.corners=[[0,0,0],[1,0,0],[2,0,0],[3,0,0]]"], "collinear"),
    (["--set", "mesh.divisions=[0,3]"], "not a list of positive integers"),
    (["--set", "mesh.generator=hex"], "generator = 'hex'"),
    (["--set", "frobnicate=1"], "unknown key 'frobnicate' in the top level"),
    (["--set", "novalue"], "expected KEY=VALUE"),
]


@pytest.mark.parametrize("extra, message", BAD)
def test_bad_input_is_one_line_and_exit_2(extra, message, capsys):
    rc, out, err = run(["solve", "arrow-wing", "--rigid", *extra], capsys)
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("membrane-wing: error: ")
    assert message in err


def test_degenerate_mesh_file_is_rejected(tmp_path, capsys):
    obj = tmp_path / "bad.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n")
    case = tmp_path / "case.toml"
    case.write_text('[mesh]\nfile = "bad.obj"\n[sets]\nte = { nodes = [1, 3] }\n[aero]\ntrailing_edge = "te"\n')
    rc, _, err = run(["solve", str(case), "--rigid"], capsys)
    # named in the file's own numbering: OBJ counts faces and vertices from 1
    assert rc == 2 and "face 1 (vertex 1, vertex 2, vertex 3) has zero area" in err and "count from 1" in err


def test_missing_case_and_unknown_builtin(capsys, tmp_path):
    rc, _, err = run(["solve", str(tmp_path / "none.toml"), "--rigid"], capsys)
    assert rc == 2 and "case file not found" in err
    rc, _, err = run(["solve", "arow-wing", "--rigid"], capsys)
    assert rc == 2 and "did you mean 'arrow-wing'?" in err


CLAMPED_SQUARE = """
name = "clamped-square"
[mesh]
generator = "quad"
corners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
divisions = [8, 8]
[sets]
rim = { boundary = true }
[aero]
enabled = false
[material]
Ed = 1.0e4
nu = 0.3
[[restraint]]
set = "rim"
type = "fixed"
[load]
pressure = 10.0
"""


def test_structure_only_case_fills_the_structural_keys_and_writes_vtu(tmp_path, capsys):
    meshio = pytest.importorskip("meshio")
    case = tmp_path / "square.toml"
    case.write_text(CLAMPED_SQUARE)
    vtu = tmp_path / "square.vtu"
    rc, out, err = run(["solve", str(case), "--json", "-", "--vtu", str(vtu)], capsys)
    assert rc == 0, err
    data = json.loads(out)
    assert data["status"] == "converged" and data["CL"] is None
    # statics: the rim reaction balances the pressure resultant p * A = 10 N along -z
    assert data["reactions"]["rim"][2] == pytest.approx(-10.0, rel=1e-6)
    assert data["max_displacement"] > 0 and data["stress"]["max_principal"] > 0
    assert 0.0 <= data["wrinkled_fraction"] <= 1.0
    mesh = meshio.read(vtu)
    assert "displacement [m]" in mesh.point_data
    assert "wrinkle_state (0 taut, 1 wrinkled, 2 slack)" in mesh.cell_data
    assert np.abs(mesh.point_data["displacement [m]"]).max() == pytest.approx(data["max_displacement"], rel=1e-9)


def test_structure_errors_are_one_line(tmp_path, capsys):
    case = tmp_path / "bad.toml"
    case.write_text(CLAMPED_SQUARE.replace('set = "rim"', 'set = "edge"'))
    rc, _, err = run(["solve", str(case)], capsys)
    assert rc == 2 and err.count("\n") == 1 and "'edge'" in err
    case.write_text(CLAMPED_SQUARE.replace('type = "fixed"', 'type = "slide_plane"\nnormal = [0, 0, 1]'))
    rc, _, err = run(["solve", str(case)], capsys)
    assert rc == 2 and err.count("\n") == 1 and "rigid-body mode" in err


def test_an_aeroelastic_number_override_replaces_the_case_stiffness():
    """hang-glider.toml gives Ed; --set material.aeroelastic_number must win (it used to be
    silently outranked by Ed), and Ed = AE q c follows from it."""
    from membrane_core.analysis import solve

    ae = 300.0
    r = solve(load_case("hang-glider", [f"material.aeroelastic_number={ae}"]))
    assert r.aeroelastic_number == pytest.approx(ae, rel=1e-12)
    r2 = solve(load_case("hang-glider", [f"material.Ed={ae * r.dynamic_pressure * r.reference_chord}"]))
    assert r2.CL == pytest.approx(r.CL, rel=1e-9)
    # and the other way round: Ed on a case that gives the aeroelastic number
    c = load_case("triangular-sail", ["material.Ed=5e4"])
    assert c.material.Ed == 5e4 and c.material.aeroelastic_number is None


def test_two_stiffnesses_in_one_file_are_refused(tmp_path):
    from membrane_core.io.case_schema import CaseError

    text = (Path(__file__).resolve().parents[1] / "membrane_core" / "cases" / "hang-glider.toml").read_text()
    f = tmp_path / "both.toml"
    f.write_text(text.replace("Ed = 5.0e5", "Ed = 5.0e5\naeroelastic_number = 300"))
    with pytest.raises(CaseError, match="both.toml.*Ed and aeroelastic_number"):
        load_case(f)
