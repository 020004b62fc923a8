"""MembraneWing.fmu (native FMI layer + solver worker) built and driven by fmpy for real
(no mocked FMI layer): the contract, the physics through the FMU, state, instances,
statuses for failed steps, and the cross-check reference."""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from example_modules import example

fmpy = pytest.importorskip("fmpy")

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,  # noqa: E402
                       fmi2LastSuccessfulTime, fmi2Terminated)
from fmpy.validation import validate_fmu  # noqa: E402

from membrane_core import cosim  # noqa: E402
from membrane_core.io.case import load_case  # noqa: E402
from membrane_core.fmu_build import build, c_compiler  # noqa: E402

if c_compiler() is None:
    pytest.skip("building MembraneWing.fmu needs a C compiler (gcc or cc on PATH, or CC=...)",
                allow_module_level=True)

MAINSAIL = (Path(__file__).parents[1] / "membrane_core" / "cases" / "mainsail.toml").read_text()
SMALL = MAINSAIL.replace("divisions = [40]", "divisions = [6]")


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu")
    case = d / "mainsail-small.toml"
    case.write_text(SMALL)
    return build(str(case), d / "MembraneWing.fmu"), case


def test_model_description_is_valid_and_complete(fmu_path):
    path, _ = fmu_path
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    names = {v.name: v for v in md.modelVariables}
    for name in ["Ed", "rho", "strict", "results_dir", "max_iterations", "max_step_time", "check_stability",
                 "stable", "AWS", "AWA",
                 "heel", "clew.dx", "clew.dy", "clew.dz",
                 "head.dz", "lift", "drag", "Fx", "Fy", "Fz", "Mx", "My", "Mz", "CL", "CDi", "drive", "side",
                 "heel_moment", "ce_height", "tack.Fx", "clew.Fy", "luff.Fx", "head.Fz", "leech_line.tension",
                 "stress_max", "stress_min", "wrinkled_fraction", "converged", "iterations", "residual"]:
        assert name in names, name
    for v in md.modelVariables:
        assert v.description, v.name
        if v.type == "Real" and v.name not in ("CL", "CDi", "wrinkled_fraction", "residual"):
            assert v.unit, v.name
    assert names["AWA"].unit == "deg"
    assert names["check_stability"].type == "Boolean" and names["check_stability"].start == "true"
    assert float(names["AWS"].min) == 0.0
    # parameters: a stiffness or density at or below 1e-6 is refused by the declared min
    assert float(names["Ed"].min) == 1e-6 and float(names["rho"].min) == 1e-6
    # the declared ranges are the accepted ones (membrane_core.cosim checks the same)
    assert (float(names["AWA"].min), float(names["AWA"].max)) == cosim.AWA_RANGE == (-180.0, 180.0)
    assert (float(names["heel"].min), float(names["heel"].max)) == cosim.HEEL_RANGE == (-89.0, 89.0)
    units = {u.name: u for u in md.unitDefinitions}
    assert units["deg"].baseUnit.rad == 1 and math.isclose(units["deg"].baseUnit.factor, math.pi / 180)
    # every unit by its SI definition (kg, m, s exponents)
    si = {"m": (0, 1, 0), "m/s": (0, 1, -1), "N": (1, 1, -2), "N.m": (1, 2, -2), "N/m": (1, 0, -2),
          "kg/m3": (1, -3, 0), "Pa": (1, -1, -2), "s": (0, 0, 1), "1": (0, 0, 0)}
    for name, (kg, m, s_) in si.items():
        if name in units:
            b = units[name].baseUnit
            assert (b.kg, b.m, b.s, b.factor) == (kg, m, s_, 1.0), name
    assert {"m", "N", "N.m", "m/s"} <= set(units)
    assert len(md.outputs) == len(md.initialUnknowns) == sum(v.causality == "output" for v in md.modelVariables)
    assert md.defaultExperiment is not None and md.author and md.version and md.license


class Logger:
    """Collects FMU log messages (status, text)."""

    def __init__(self):
        self.messages = []

        def log(env, instance, status, category, message):
            self.messages.append((status, message.decode()))
        self.callback = fmi2CallbackLoggerTYPE(log)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self.callback
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory


def open_slave(path, tmp, name="wing", logger=None, start=None, logging_on=True, initialise=True):
    md = read_model_description(str(path))
    unzip = extract(str(path), unzipdir=str(tmp / f"unzip_{name}"))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate(callbacks=logger.callbacks if logger else None, loggingOn=logging_on)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    for k, v in (start or {}).items():
        if isinstance(v, bool):
            slave.setBoolean([vr[k]], [v])
        elif isinstance(v, int):
            slave.setInteger([vr[k]], [v])
        elif isinstance(v, str):
            slave.setString([vr[k]], [v])
        else:
            slave.setReal([vr[k]], [v])
    if initialise:
        slave.exitInitializationMode()
    return slave, vr, md


def outputs(slave, vr, md):
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return dict(zip(names, slave.getReal([vr[n] for n in names])))


INPUTS = [(8.0, 35.0, 0.0), (8.0, 36.0, 0.0), (9.0, 40.0, 0.05), (7.5, 45.0, -0.05)]  # AWS, AWA, clew.dx


def test_every_output_matches_a_direct_solve(fmu_path, tmp_path):
    path, case_file = fmu_path
    slave, vr, md = open_slave(path, tmp_path)
    base = load_case(case_file)
    x = previous = None
    t = 0.0
    for aws, awa, dx in INPUTS:
        slave.setReal([vr["AWS"], vr["AWA"], vr["clew.dx"]], [aws, awa, dx])
        slave.doStep(t, 1.0)
        t += 1.0
        got = outputs(slave, vr, md)
        assert slave.getBoolean([vr["converged"]])[0]
        inputs = cosim.Inputs(AWS=aws, AWA=awa, heel=0.0, displacements={"head": (0.0, 0.0, 0.0), "clew": (dx, 0, 0)})
        # the FMU's initialisation starts from the equilibrium shipped with it (the start inputs
        # solved from flat when it was built); steps are warm-started
        if x is None:
            start = cosim.equilibrium(base, cosim.default_inputs(base), None, None)
            x, previous = start.nodes, cosim.default_inputs(base)
        ref = cosim.equilibrium(base, inputs, previous, x)
        x, previous = ref.nodes, inputs
        want = cosim.outputs(base, ref)
        for k, v in want.items():
            assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-6 * (1 + abs(v))), k
        # the boat-frame outputs by their README definitions, from the direct solve's force
        # and moment (not from the same output mapping): drive = Fx, side = Fy, heel_moment = -Mx
        fx, fy = ref.force[0], ref.force[1]
        assert got["drive"] == pytest.approx(fx, rel=1e-6) and got["side"] == pytest.approx(fy, rel=1e-6)
        assert got["heel_moment"] == pytest.approx(-ref.moment[0], rel=1e-6)
        assert got["ce_height"] == pytest.approx(-ref.moment[0] / fy, rel=1e-6)
        assert got["Fx"] == pytest.approx(fx, rel=1e-6) and got["Mx"] == pytest.approx(ref.moment[0], rel=1e-6)
    slave.terminate()
    slave.freeInstance()


def test_state_rollback_reproduces_the_trajectory(fmu_path, tmp_path):
    path, _ = fmu_path
    slave, vr, md = open_slave(path, tmp_path)
    slave.doStep(0.0, 1.0)
    state = slave.getFMUstate()
    serialized = slave.serializeFMUstate(state)
    first = []
    for k, awa in enumerate([38.0, 42.0]):
        slave.setReal([vr["AWA"]], [awa])
        slave.doStep(1.0 + k, 1.0)
        first.append(outputs(slave, vr, md))
    slave.setFMUstate(state)
    again = []
    for k, awa in enumerate([38.0, 42.0]):
        slave.setReal([vr["AWA"]], [awa])
        slave.doStep(1.0 + k, 1.0)
        again.append(outputs(slave, vr, md))
    assert again == first
    restored = slave.deSerializeFMUstate(serialized)
    slave.setFMUstate(restored)
    slave.setReal([vr["AWA"]], [38.0])
    slave.doStep(1.0, 1.0)
    assert outputs(slave, vr, md) == first[0]
    slave.freeFMUstate(state)
    slave.freeFMUstate(restored)
    slave.terminate()
    slave.freeInstance()


def test_two_instances_are_independent(fmu_path, tmp_path):
    path, _ = fmu_path
    a, vr, md = open_slave(path, tmp_path, "a")
    b, _, _ = open_slave(path, tmp_path, "b", start={"AWA": 50.0})
    a.doStep(0.0, 1.0)
    b.doStep(0.0, 1.0)
    oa, ob = outputs(a, vr, md), outputs(b, vr, md)
    assert oa["drive"] != ob["drive"]
    solo, _, _ = open_slave(path, tmp_path, "solo", start={"AWA": 50.0})
    solo.doStep(0.0, 1.0)
    assert outputs(solo, vr, md) == ob
    for s in (a, b, solo):
        s.terminate()
        s.freeInstance()


def test_check_stability_false_is_taken_and_gives_the_same_outputs(fmu_path, tmp_path):
    # the parameter set before initialisation reaches the solver worker and reads back;
    # leaving the stability test out changes no output (stable stays true)
    path, _ = fmu_path
    runs = {}
    for check in (True, False):
        slave, vr, md = open_slave(path, tmp_path, f"check_{check}", start={"check_stability": check})
        assert slave.getBoolean([vr["check_stability"]])[0] == check
        for t, awa in enumerate((36.0, 34.0)):
            slave.setReal([vr["AWA"]], [awa])
            slave.doStep(float(t), 1.0)
        assert slave.getBoolean([vr["converged"]])[0] and slave.getBoolean([vr["stable"]])[0]
        runs[check] = outputs(slave, vr, md)
        slave.terminate()
        slave.freeInstance()
    assert runs[False] == runs[True]


@pytest.mark.parametrize("name, value", [("AWS", float("nan")), ("AWS", -2.0), ("AWA", 360.0), ("AWA", 1e9),
                                         ("AWA", -180.5), ("heel", 89.5), ("heel", 90.0), ("heel", -90.0),
                                         ("heel", float("nan"))])
def test_value_outside_the_declared_range_is_refused(fmu_path, tmp_path, name, value):
    # FMI 2.0: a value outside [min, max] of modelDescription.xml is a master mistake:
    # fmi2Error, the value is not taken, and the instance goes on
    path, _ = fmu_path
    log = Logger()
    slave, vr, md = open_slave(path, tmp_path, logger=log, logging_on=False)
    before = outputs(slave, vr, md)
    with pytest.raises(FMICallException) as exc:
        slave.setReal([vr[name]], [value])
    assert exc.value.status == 3  # fmi2Error
    # the message reaches the logger although logging is off, and names the input
    assert any(status == 3 and f"{name} = " in text for status, text in log.messages), log.messages
    assert slave.getReal([vr[name]])[0] == {"AWS": 8.0, "AWA": 35.0, "heel": 0.0}[name]
    slave.doStep(0.0, 1.0)
    assert outputs(slave, vr, md) == pytest.approx(before, rel=1e-9)
    slave.setReal([vr["AWA"]], [180.0 if name == "AWA" else 35.0])   # the edge of the range is accepted
    slave.terminate()
    slave.freeInstance()


def test_non_converging_input_keeps_the_run_alive(fmu_path, tmp_path):
    case = tmp_path / "stubborn.toml"
    case.write_text(SMALL.replace("max_iterations = 80", "max_iterations = 1"))
    path = build(str(case), tmp_path / "Stubborn.fmu")
    log = Logger()
    # a non-converged first equilibrium is a failed initialisation (fmi2Error), strict or not
    for strict in (False, True):
        slave, vr, md = open_slave(path, tmp_path, f"init{strict}", logger=log, start={"strict": strict},
                                   initialise=False)
        with pytest.raises(FMICallException) as exc:
            slave.exitInitializationMode()
        assert exc.value.status == 3
        assert any("no equilibrium" in text and "initialisation failed" in text for _, text in log.messages)
        slave.freeInstance()
    # a step that does not converge: warning, outputs kept, converged = false
    slave, vr, md = open_slave(fmu_path[0], tmp_path, "warn", logger=log, start={"max_iterations": 1})
    before = outputs(slave, vr, md)
    slave.setReal([vr["AWA"]], [60.0])
    slave.doStep(0.0, 1.0)                         # fmi2Warning: fmpy does not raise
    assert not slave.getBoolean([vr["converged"]])[0]
    assert outputs(slave, vr, md) == before
    assert any(status == 1 and "no equilibrium" in text and "AWA 60" in text for status, text in log.messages)
    assert slave.getRealStatus(fmi2LastSuccessfulTime) == 1.0
    slave.terminate()
    slave.freeInstance()


def test_a_discarded_step_changes_nothing_and_the_run_goes_on(fmu_path, tmp_path):
    # strict = true: AWS = 0 (no wind, no equilibrium) discards the step; not terminated
    path, _ = fmu_path
    log = Logger()
    slave, vr, md = open_slave(path, tmp_path, "strict", logger=log, start={"strict": True})
    twin, _, _ = open_slave(path, tmp_path, "twin", start={"strict": True})
    before = outputs(slave, vr, md)
    state = [slave.getBoolean([vr["converged"]]), slave.getInteger([vr["iterations"]])]
    slave.setReal([vr["AWS"]], [0.0])
    with pytest.raises(FMICallException) as exc:
        slave.doStep(0.0, 1.0)
    assert exc.value.status == 2  # fmi2Discard
    assert slave.getBooleanStatus(fmi2Terminated) is False
    assert slave.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    assert outputs(slave, vr, md) == before
    assert [slave.getBoolean([vr["converged"]]), slave.getInteger([vr["iterations"]])] == state
    assert any(status == 2 and "AWS = 0" in text for status, text in log.messages), log.messages
    # the identical step again would be discarded again: refused (a master retrying it would loop)
    with pytest.raises(FMICallException) as exc:
        slave.doStep(0.0, 1.0)
    assert exc.value.status == 3
    # the next step with wind is the one an instance that never saw AWS = 0 takes
    for s in (slave, twin):
        s.setReal([vr["AWS"], vr["AWA"]], [9.0, 40.0])
        s.doStep(0.0, 1.0)
    assert outputs(slave, vr, md) == outputs(twin, vr, md)
    for s in (slave, twin):
        s.terminate()
        s.freeInstance()


def test_one_bad_sample_does_not_end_the_simulation(fmu_path, tmp_path):
    # fmpy.simulate_fmu through an input table with AWS = 0 at t = 4 s: all 11 rows; the
    # step at t = 4 keeps the outputs (warning), and from t = 6 the rows are a clean run's
    path, _ = fmu_path
    t = np.arange(11.0)
    clean = np.array([(ti, 8.0, 30.0 + 2.0 * ti) for ti in t], dtype=[("time", float), ("AWS", float),
                                                                      ("AWA", float)])
    bad = clean.copy()
    bad["AWS"][4] = 0.0
    names = ["drive", "side", "heel_moment", "clew.Fx", "converged"]
    ref = fmpy.simulate_fmu(str(path), stop_time=10.0, output_interval=1.0, input=clean, output=names)
    got = fmpy.simulate_fmu(str(path), stop_time=10.0, output_interval=1.0, input=bad, output=names)
    assert len(got) == len(ref) == 11
    assert not got["converged"][5] and all(got["converged"][k] for k in range(11) if k != 5)
    for name in names[:-1]:
        np.testing.assert_allclose(got[name][:5], ref[name][:5], rtol=1e-12)
        assert got[name][5] == got[name][4]                     # kept
        np.testing.assert_allclose(got[name][6:], ref[name][6:], rtol=1e-6)


def test_failed_initialisation_is_an_error(fmu_path, tmp_path):
    path, _ = fmu_path
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    for start, word in (({"AWS": 0.0}, "AWS = 0"), ({"results_dir": str(blocker / "vtu")}, "results_dir")):
        log = Logger()
        slave, vr, md = open_slave(path, tmp_path, "fail", logger=log, start=start, initialise=False)
        with pytest.raises(FMICallException) as exc:
            slave.exitInitializationMode()
        assert exc.value.status == 3
        assert any(status == 3 and word in text for status, text in log.messages), log.messages
        with pytest.raises(FMICallException):
            slave.doStep(0.0, 1.0)                   # no step after a failed initialisation
        slave.reset()                                # reset, and initialise with good values
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        assert slave.getBoolean([vr["converged"]])[0]
        slave.freeInstance()


def _shipped_start(path):
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("resources/start.json"))


def test_initialisation_starts_from_the_equilibrium_shipped_with_the_fmu(fmu_path, tmp_path):
    # the build solves the start values from flat and ships the equilibrium
    # (resources/start.json); at those inputs initialisation then takes 0 Newton iterations
    # and gives the outputs of a solve from flat, after a reset too. With other start
    # values it is their warm start, the same solve as a direct one from that shape.
    path, case_file = fmu_path
    base = load_case(case_file)
    shipped = _shipped_start(path)
    cold = cosim.equilibrium(base, cosim.default_inputs(base), None, None)
    assert cold.converged and cold.iterations > 0
    np.testing.assert_allclose(np.array(shipped["x"]), cold.nodes, rtol=0, atol=1e-9 * 13.0)
    want = cosim.outputs(base, cold)
    slave, vr, md = open_slave(path, tmp_path)
    for attempt in range(2):
        assert slave.getInteger([vr["iterations"]])[0] == 0 and slave.getBoolean([vr["converged"]])[0]
        got = outputs(slave, vr, md)
        for k, v in want.items():
            assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-6 * (1 + abs(v))), k
        slave.reset()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
    slave.freeInstance()

    slave, vr, md = open_slave(path, tmp_path, "other", start={"AWA": 40.0})
    inputs = replace(cosim.default_inputs(base), AWA=40.0)
    ref = cosim.equilibrium(base, inputs, cosim.default_inputs(base), np.array(shipped["x"]))
    assert ref.converged and slave.getInteger([vr["iterations"]])[0] == ref.iterations > 0
    got = outputs(slave, vr, md)
    for k, v in cosim.outputs(base, ref).items():
        assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-9 * (1 + abs(v))), k
    slave.freeInstance()


@pytest.mark.parametrize("spoil", ["case", "shape"])
def test_a_shipped_start_that_does_not_fit_is_ignored_with_a_warning(fmu_path, tmp_path, spoil):
    # a start.json solved for another case.toml, or with the wrong number of nodes: the
    # instance says so in one line and solves from the flat sail, to the same outputs
    path, _ = fmu_path
    md = read_model_description(str(path))
    unzip = Path(extract(str(path), unzipdir=str(tmp_path / "unzip")))
    start = unzip / "resources" / "start.json"
    data = json.loads(start.read_text())
    if spoil == "case":
        data["case_sha256"] = "0" * 64
    else:
        data["x"] = data["x"][:-1]
    start.write_text(json.dumps(data))
    log = Logger()
    slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="spoilt")
    slave.instantiate(callbacks=log.callbacks, loggingOn=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()                    # fmi2OK: no exception
    why = "another case.toml" if spoil == "case" else "coordinates"
    notes = [text for _, text in log.messages if "start.json" in text]
    assert len(notes) == 1 and why in notes[0] and "flat sail" in notes[0] and "\n" not in notes[0], log.messages
    assert slave.getInteger([vr["iterations"]])[0] > 0 and slave.getBoolean([vr["converged"]])[0]
    got = outputs(slave, vr, md)
    slave.freeInstance()
    good, vr2, md2 = open_slave(path, tmp_path, "good")
    for k, v in outputs(good, vr2, md2).items():
        assert got[k] == pytest.approx(v, rel=1e-6, abs=1e-6 * (1 + abs(v))), k
    good.freeInstance()


def test_port_tack_is_the_mirror_image_of_starboard(fmu_path, tmp_path):
    # Wind over port (AWA < 0): the rig set on the other side, i.e. the starboard case
    # mirrored about the centreplane y = 0 (heel and clew.dy mirrored with it). Forces
    # along y and the moments about x and z reverse; drive, drag and lift (towards leeward
    # on either tack, README) do not.
    from membrane_core.analysis import solve

    path, case_file = fmu_path
    star, vr, md = open_slave(path, tmp_path, "star", start={"AWA": 35.0, "heel": 5.0, "clew.dy": 0.05})
    port, _, _ = open_slave(path, tmp_path, "port", start={"AWA": -35.0, "heel": -5.0, "clew.dy": -0.05})
    s, p = outputs(star, vr, md), outputs(port, vr, md)
    # outside the FMU: the core's own solve of the port-tack case file (boom corner at -y)
    text = SMALL.replace("[-4.3467, 1.1647, 1.8]", "[-4.3467, -1.1647, 1.8]")
    assert text != SMALL
    mirrored_file = tmp_path / "port-tack.toml"
    mirrored_file.write_text(text)
    port_case = load_case(mirrored_file, ["flow.awa_deg=-35", "flow.heel_deg=-5",
                                          "restraint.3.displacement=[0,-0.05,0]"])   # restraint 3: the clew
    direct = cosim.outputs(port_case, solve(port_case))
    for k, v in direct.items():
        assert p[k] == pytest.approx(v, rel=1e-6, abs=1e-6), k
    flips = {"Fy", "Mx", "Mz", "side", "heel_moment"} | {k for k in s if k.endswith(".Fy")}
    assert s["lift"] > 0 and p["lift"] == pytest.approx(s["lift"], rel=1e-9)
    for k in s:
        want = -s[k] if k in flips else s[k]
        assert p[k] == pytest.approx(want, rel=1e-9, abs=1e-9), k
    # a boat on port tack is pushed to starboard and heels to starboard
    assert s["side"] > 0 and p["side"] < 0 and p["heel_moment"] < 0 and p["drive"] == s["drive"] > 0
    # tacking in one instance: a step from +35 to -35 reaches the same equilibrium
    star.setReal([vr["AWA"], vr["heel"], vr["clew.dy"]], [-35.0, -5.0, -0.05])
    star.doStep(0.0, 1.0)
    assert star.getBoolean([vr["converged"]])[0]
    tacked = outputs(star, vr, md)
    for k in ("drive", "side", "heel_moment", "clew.Fy"):
        assert tacked[k] == pytest.approx(p[k], rel=1e-6), k
    for x in (star, port):
        x.terminate()
        x.freeInstance()


def test_step_budget_is_honoured(fmu_path, tmp_path):
    # AWA 35 -> 5 deg from the drawing sail takes 24 Newton iterations and about 0.4 s on
    # the small mesh (96 and 2 s before the frozen-lattice solve, with a 0.5 s budget);
    # budgets below that stop the step with a warning, outputs kept
    import time

    path, _ = fmu_path
    for start, check in (({"max_step_time": 0.1}, "max_step_time = 0.1 s"),
                         ({"max_iterations": 10}, "max_iterations = 10 Newton iterations")):
        log = Logger()
        slave, vr, md = open_slave(path, tmp_path, "budget", logger=log, start=start)
        before = outputs(slave, vr, md)
        slave.setReal([vr["AWA"]], [5.0])
        t0 = time.perf_counter()
        slave.doStep(0.0, 1.0)
        took = time.perf_counter() - t0
        assert not slave.getBoolean([vr["converged"]])[0] and outputs(slave, vr, md) == before
        assert any(status == 1 and check in text for status, text in log.messages), log.messages
        if "max_step_time" in start:
            assert took < 0.1 + 0.75   # the budget's overshoot bound, as with the 0.5 s budget
        else:
            # each Newton run is capped at the budget left; one solve may run Newton up to 9
            # times (warm start, tensioned guess, a load ramp with up to 6 halvings): 90 measured
            assert slave.getInteger([vr["iterations"]])[0] <= 9 * 10
        slave.terminate()
        slave.freeInstance()
    # strict: the budget discards the step instead
    slave, vr, md = open_slave(path, tmp_path, "strict_budget", start={"max_step_time": 0.1, "strict": True})
    slave.setReal([vr["AWA"]], [5.0])
    with pytest.raises(FMICallException) as exc:
        slave.doStep(0.0, 1.0)
    assert exc.value.status == 2
    slave.terminate()
    slave.freeInstance()


def test_fmpy_simulate_api_and_command_line(fmu_path, tmp_path):
    path, _ = fmu_path
    signals = np.array([(0.0, 8.0, 35.0), (2.0, 8.0, 35.0), (3.0, 10.0, 45.0), (4.0, 10.0, 45.0)],
                       dtype=[("time", float), ("AWS", float), ("AWA", float)])
    result = fmpy.simulate_fmu(str(path), stop_time=4.0, output_interval=1.0, input=signals)
    assert len(result) == 5 and np.all(np.isfinite(result["drive"])) and np.all(result["drive"] > 0)
    assert result["lift"][-1] != result["lift"][0]
    csv = tmp_path / "in.csv"
    csv.write_text('"time","AWS","AWA"\n0,8,35\n2,8,35\n3,10,45\n4,10,45\n')
    out = tmp_path / "out.csv"
    fmpy_cmd = shutil.which("fmpy") or str(Path(sys.executable).parent / "fmpy")
    proc = subprocess.run([fmpy_cmd, "simulate", str(path), "--stop-time", "4", "--output-interval", "1",
                           "--input-file", str(csv), "--output-file", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    cli = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_allclose(cli["drive"], result["drive"], rtol=1e-9)


LOADS = """
import fmpy, sys
for i in range(3):
    r = fmpy.simulate_fmu(sys.argv[1], stop_time=1.0, output_interval=1.0)
assert r["lift"][-1] > 0
"""


def test_repeated_loads_in_fresh_processes_exit_cleanly(fmu_path, tmp_path):
    # Loading the FMU several times in one process, then exiting: each load starts and
    # stops a solver worker, and the master process must exit 0 every time.
    path, _ = fmu_path
    script = tmp_path / "loads.py"
    script.write_text(LOADS)
    runs = [subprocess.run([sys.executable, str(script), str(path)], capture_output=True, timeout=300)
            for _ in range(2)]
    assert [r.returncode for r in runs] == [0] * 2, [r.stderr.decode()[-800:] for r in runs if r.returncode][:1]


def test_cross_check_reference_result(tmp_path):
    # FMI cross-check artefacts in fmu_src/: the default FMU driven through the input file
    # must reproduce the checked-in reference. The reference is not the FMU's own output: it
    # comes from cold direct solves through membrane_core.analysis at tolerance 1e-10
    # (fmu_src/make_reference.py). Band: 1e-4 of each value (the two paths differ only by
    # the solver tolerance and the warm start: 1e-7 relative measured; a 1 % force error
    # fails by a factor 100),
    # and one element of 100 for wrinkled_fraction (a count of elements).
    from fmpy.util import read_csv, validate_result

    here = Path(__file__).parents[1] / "fmu_src"
    sys.path.insert(0, str(here))
    try:
        import make_reference
    finally:
        sys.path.remove(str(here))
    opts = dict(line.split(",") for line in (here / "MembraneWing_ref.opt").read_text().splitlines() if line.strip())
    assert float(opts["StopTime"]) == make_reference.STOP_TIME == 10.0
    result = make_reference.simulate(build("mainsail", tmp_path / "MembraneWing.fmu"))
    reference = read_csv(here / "MembraneWing_ref.csv")
    assert len(result) == len(reference) == 11
    np.testing.assert_allclose(result["time"], reference["time"])
    for name in make_reference.OUTPUTS:
        got, want = np.asarray(result[name]), np.asarray(reference[name])
        if name == "wrinkled_fraction":
            np.testing.assert_allclose(got, want, rtol=0, atol=0.011, err_msg=name)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-9 * np.abs(want).max(), err_msg=name)
    assert validate_result(result, reference, stop_time=float(opts["StopTime"])) == 0  # fmpy's own check


def test_cross_check_reference_rows_are_the_direct_solves_at_the_right_inputs():
    # the row at t = 1 s holds the equilibrium for the inputs at t = 0 (fmpy applies inputs
    # at a step's start and records its end): rows 0 and 1 equal, and row 3 is the
    # solve at the input file's t = 2 s (AWS 8, AWA 36) -- spot-checked by a fresh solve
    here = Path(__file__).parents[1] / "fmu_src"
    sys.path.insert(0, str(here))
    try:
        import make_reference
    finally:
        sys.path.remove(str(here))
    from fmpy.util import read_csv

    reference = read_csv(here / "MembraneWing_ref.csv")
    assert reference["lift"][0] == reference["lift"][1]
    assert make_reference.inputs_at(make_reference.input_table(), 2.0)["AWA"] == 36.0
    fresh = make_reference.direct_outputs(8.0, 36.0, {})
    for name in ("lift", "drive", "side", "heel_moment", "clew.Fx"):
        assert reference[name][3] == pytest.approx(fresh[name], rel=1e-9), name


def test_quick_start_summary_script(tmp_path):
    # README quick start, the last part: the summary table and the PNG of an fmpy result
    mod = example("fmu_summary.py")
    out = mod.main([str(Path(__file__).parents[1] / "fmu_src" / "MembraneWing_ref.csv"), "--plot", str(tmp_path / "p.png")])
    assert out["rows"] == 11 and (tmp_path / "p.png").stat().st_size > 10_000
