"""MembraneWing.fmu for a rig (`build_fmu.py --case sloop`): per-sail inputs and outputs,
built for real, validated, simulated with fmpy and run in libcosim (libcosimpy)."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from example_modules import example

fmpy = pytest.importorskip("fmpy")

from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from membrane_core import cosim  # noqa: E402
from membrane_core.fmu_build import build, c_compiler  # noqa: E402
from membrane_core.io.case import load_case  # noqa: E402

if c_compiler() is None:
    pytest.skip("building MembraneWing.fmu needs a C compiler (gcc or cc on PATH, or CC=...)",
                allow_module_level=True)

ROOT = Path(__file__).parents[1]
SLOOP = (ROOT / "membrane_core" / "cases" / "sloop.toml").read_text()
SMALL = SLOOP.replace("divisions = [8]", "divisions = [6]")


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig-fmu")
    case = d / "sloop-small.toml"
    case.write_text(SMALL)
    return build(str(case), d / "MembraneWing.fmu"), case


def test_rig_variables(fmu):
    path, _ = fmu
    assert validate_fmu(str(path)) == []
    names = {v.name: v for v in read_model_description(str(path)).modelVariables}
    for sail in ("main", "jib"):
        assert names[f"{sail}.Ed"].causality == "parameter"
        assert names[f"{sail}.clew.dx"].causality == "input" and names[f"{sail}.clew.dz"].unit == "m"
        for what in ("lift", "drag", "drive", "side", "heel_moment", "ce_height", "CL", "clew.Fx", "tack.Fz"):
            assert names[f"{sail}.{what}"].causality == "output", what
    assert names["jib.forestay.tension"].unit == "N" and names["main.leech_line.tension"].causality == "output"
    for total in ("lift", "drag", "drive", "side", "heel_moment", "CL", "Fx"):
        assert names[total].causality == "output"
    assert "Ed" not in names                  # one stiffness per sail instead


def test_fmpy_run_matches_direct_solves_and_mirrors_port_tack(fmu):
    path, case_file = fmu
    signals = np.array([(0.0, 35.0, 0.0), (1.0, 35.0, 0.1), (2.0, -35.0, 0.0), (3.0, -35.0, 0.0)],
                       dtype=[("time", float), ("AWA", float), ("jib.clew.dy", float)])
    out = ["lift", "side", "main.lift", "jib.lift", "main.side", "jib.side", "jib.clew.Fy", "jib.forestay.tension",
           "converged"]
    r = simulate_fmu(str(path), start_time=0.0, stop_time=3.0, output_interval=1.0, input=signals, output=out)
    assert r["converged"].all()
    base = load_case(case_file)
    start = cosim.equilibrium(base, cosim.default_inputs(base), None, None)
    want = cosim.outputs(base, start)
    for k in out[:-1]:
        assert r[k][0] == pytest.approx(want[k], rel=1e-6), k
    # the sails add up to the totals in every row
    assert np.allclose(r["main.lift"] + r["jib.lift"], r["lift"], rtol=1e-9)
    assert np.allclose(r["main.side"] + r["jib.side"], r["side"], rtol=1e-9)
    # the eased jib sheet (at t = 2: the input of the step from 1 to 2) unloads the jib
    assert r["jib.lift"][2] < r["jib.lift"][1]
    # port tack (t = 3): the starboard outputs mirrored, side forces negative
    for k in ("lift", "main.lift", "jib.lift", "jib.forestay.tension"):
        assert r[k][3] == pytest.approx(r[k][0], rel=1e-6), k
    for k in ("side", "main.side", "jib.side", "jib.clew.Fy"):
        assert r[k][3] == pytest.approx(-r[k][0], rel=1e-6), k


def test_libcosim_runs_the_sloop(fmu, tmp_path):
    pytest.importorskip("libcosimpy")
    pytest.importorskip("pythonfmu")
    path, case_file = fmu
    shutil.copy2(ROOT / "examples" / "vpp_cosim" / "OspSystemStructure.xml", tmp_path / "OspSystemStructure.xml")
    (tmp_path / "build").mkdir()
    shutil.copy2(path, tmp_path / "build" / "MembraneWing.fmu")
    final = example("vpp_cosim/run_vpp.py").main(["--system", str(tmp_path / "OspSystemStructure.xml"), "--case", str(case_file),
                                   "--quiet", "--t-max", "4"])
    rows = final["history"]
    assert len(rows) == 4 and all(row["converged"] for row in rows)
    # the rig drives the boat: it accelerates from V0 = 2.5 m/s
    assert rows[-1]["V"] > rows[0]["V"] > 2.5 and rows[-1]["sail_drive"] > 0


def test_fmu_session_carries_a_relaxed_wake_from_step_to_step(tmp_path):
    # the solver worker's session (membrane_core.fmi) with a relaxed wake: each step
    # starts from the last step's wake, and the FMU state carries it (a rollback repeats
    # the step exactly)
    from membrane_core import fmi

    (tmp_path / fmi.CASE_FILE).write_text(SMALL.replace("[aero]\n", "[aero]\nwake = \"relaxed\"\n", 1))
    m = fmi.load_model(tmp_path)
    assert fmi.initialise(m).status == "ok" and m.wake is not None
    state = fmi.save_state(m)
    m.values["AWA"] = 36.0
    assert fmi.step(m).status == "ok"
    first = dict(m.values)
    fmi.restore_state(m, state)
    assert m.wake is not None and m.wake.shape == np.asarray(state["wake"]).shape
    m.values["AWA"] = 36.0
    assert fmi.step(m).status == "ok"
    assert m.values["jib.lift"] == first["jib.lift"] and m.values["main.side"] == first["main.side"]
    assert m.values["iterations"] < 40            # warm shape and warm wake: a few passes


@pytest.mark.slow
def test_vpp_with_the_sloop_settles_with_forces_in_balance(tmp_path):
    # examples/vpp_cosim with the built-in sloop (measured: 7.22 kn after 62 s simulated, drive with viscous drag)
    pytest.importorskip("libcosimpy")
    pytest.importorskip("pythonfmu")
    shutil.copy2(ROOT / "examples" / "vpp_cosim" / "OspSystemStructure.xml", tmp_path / "OspSystemStructure.xml")
    final = example("vpp_cosim/run_vpp.py").main(["--system", str(tmp_path / "OspSystemStructure.xml"), "--case", "sloop",
                                   "--quiet", "--t-max", "200"])
    assert final["settled"]
    assert final["sail_drive"] == pytest.approx(final["resistance"], rel=0.01)
    assert final["sail_heel_moment"] == pytest.approx(final["righting_moment"], rel=0.01)
