"""MembraneWing.fmu's native FMI layer from outside Python's reach: a plain C master
(native/fmi2_test_host.c, compiled here with the system compiler) that dlopens the FMU
with no LD_PRELOAD, PYTHONHOME or PYTHONPATH; master mistakes through fmpy, each run in a
fresh process; valgrind on the C master (slow)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from membrane_core.fmu_build import build, c_compiler  # noqa: E402

if c_compiler() is None:
    pytest.skip("building MembraneWing.fmu needs a C compiler (gcc or cc on PATH, or CC=...)",
                allow_module_level=True)

ROOT = Path(__file__).parents[1]
HOST = ROOT / "native" / "fmi2_test_host.c"
SMALL = (ROOT / "membrane_core" / "cases" / "mainsail.toml").read_text().replace("divisions = [40]", "divisions = [6]")
CC = c_compiler()


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    d = tmp_path_factory.mktemp("native")
    case = d / "mainsail-small.toml"
    case.write_text(SMALL)
    return build(str(case), d / "MembraneWing.fmu")


@pytest.fixture(scope="module")
def host(fmu, tmp_path_factory):
    """(command prefix, environment) of the C master for the unzipped FMU."""
    d = tmp_path_factory.mktemp("host")
    exe = d / "fmi2_test_host"
    subprocess.run([CC, "-std=c11", "-D_GNU_SOURCE", "-g", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HOST),
                    "-ldl"], check=True, capture_output=True)
    unzip = d / "fmu"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    md = (unzip / "modelDescription.xml").read_text()
    guid = re.search(r'guid="([^"]+)"', md).group(1)
    vr = {m.group(1): m.group(2) for m in re.finditer(r'name="([^"]+)" valueReference="(\d+)"', md)}
    # nothing of Python in the master's environment
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    return [str(exe), str(unzip), guid, vr["AWA"], vr["drive"]], env


def test_the_library_needs_no_python(fmu, tmp_path):
    with zipfile.ZipFile(fmu) as z:
        z.extract("binaries/linux64/MembraneWing.so", tmp_path)
    readelf = shutil.which("readelf")
    if not readelf:
        pytest.skip("readelf not found")
    out = subprocess.run([readelf, "-d", str(tmp_path / "binaries/linux64/MembraneWing.so")], capture_output=True,
                         text=True, check=True).stdout
    needed = re.findall(r"\(NEEDED\).*\[(.+)\]", out)
    assert needed and not any("python" in n for n in needed), needed


def test_c_master_runs_20_times(host):
    cmd, env = host
    runs = [subprocess.run(cmd + ["10"], capture_output=True, text=True, env=env, timeout=300) for _ in range(20)]
    assert [r.returncode for r in runs] == [0] * 20, [r.stderr[-1500:] for r in runs if r.returncode][:1]
    steps = [line.split() for line in runs[0].stdout.splitlines()]
    assert len(steps) == 10
    # the master's three mistakes were refused and logged by name, with logging off
    assert "drive is an output" in runs[0].stderr and "unknown value reference 100000" in runs[0].stderr
    # every run computed the same numbers: the drive at AWA 35 and 36 deg
    assert all(r.stdout == runs[0].stdout for r in runs)
    drive35, drive36 = float(steps[0][3]), float(steps[1][3])
    assert 0 < drive35 < drive36        # more drive when bearing away, close-hauled


def test_a_failed_instantiation_exits_cleanly(host):
    # a wrong GUID: fmi2Instantiate logs why and returns NULL; the master exits by itself
    # (status 1 from the host), no abort at exit
    cmd, env = host
    run = subprocess.run([cmd[0], cmd[1], "{not-this-fmu}", *cmd[3:], "1"], capture_output=True, text=True, env=env,
                         timeout=60)
    assert run.returncode == 1, run.stderr[-1500:]
    assert "fmuGUID does not match" in run.stderr and "fmi2Instantiate returned NULL" in run.stderr


def test_cpp_master_runs(host, tmp_path):
    # the same master compiled as C++ (the FMI functions are plain C symbols)
    cxx = shutil.which("g++") or shutil.which("c++")
    if not cxx:
        pytest.skip("no C++ compiler (g++ or c++) on PATH")
    cmd, env = host
    exe = tmp_path / "fmi2_test_host_cpp"
    subprocess.run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HOST), "-ldl"],
                   check=True, capture_output=True)
    run = subprocess.run([str(exe), *cmd[1:], "3"], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-1500:]
    c = subprocess.run(cmd + ["3"], capture_output=True, text=True, env=env, timeout=300)
    assert run.stdout == c.stdout and len(run.stdout.splitlines()) == 3


def test_c_master_matches_fmpy(host, fmu):
    import fmpy
    import numpy as np

    cmd, env = host
    run = subprocess.run(cmd + ["2"], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-1500:]
    drive = [float(line.split()[3]) for line in run.stdout.splitlines()]
    signal = np.array([(0.0, 35.0), (0.999999, 35.0), (1.0, 36.0), (2.0, 36.0)], dtype=[("time", float),
                                                                                        ("AWA", float)])
    ref = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=1.0, input=signal, output=["drive"])
    np.testing.assert_allclose(drive, ref["drive"][1:], rtol=1e-10)


MISUSE = r'''
import sys
from fmpy import read_model_description, extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

path = sys.argv[1]
md = read_model_description(path)
unzip = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}


def refused(call, *args):
    try:
        call(*args)
    except FMICallException as exc:
        assert exc.status == 3, (call.__name__, exc.status)   # fmi2Error, never fmi2Fatal
        return
    raise AssertionError(f"{call.__name__}{args} was accepted")


s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="MembraneWing", instanceName="misuse")
s.instantiate(loggingOn=False)
s.setupExperiment(startTime=0.0)
refused(s.doStep, 0.0, 1.0)                        # a step before initialisation
s.enterInitializationMode()
s.exitInitializationMode()
drive = s.getReal([vr["drive"]])
refused(s.setReal, [vr["drive"]], [1.0])           # an output, twice, then a step
refused(s.setReal, [vr["drive"]], [1.0])
s.doStep(0.0, 1.0)
refused(s.setReal, [10**6], [1.0])                 # unknown value references
refused(s.getReal, [10**6])
refused(s.getBoolean, [vr["drive"]])               # the wrong type
refused(s.setReal, [vr["Ed"]], [2e6])              # a fixed parameter after initialisation
assert s.getReal([vr["Ed"]]) == [1e6]
refused(s.doStep, 1.0, 0.0)                        # step sizes 0 and -1
refused(s.doStep, 1.0, -1.0)
refused(s.setReal, [vr["AWA"]], [720.0])
state = s.getFMUstate()
blob = bytes(s.serializeFMUstate(state))
for bad in (blob[:-1], blob[:40], blob[:30] + bytes([blob[30] ^ 1]) + blob[31:], bytes(len(blob))):
    refused(s.deSerializeFMUstate, bad)             # truncated, flipped bit, zeros of the right size
refused(s.setFMUstate, None)
s.setReal([vr["AWA"]], [36.0])                     # and the instance goes on
s.doStep(1.0, 1.0)
assert s.getBoolean([vr["converged"]]) == [True] and s.getReal([vr["drive"]]) != drive
assert s.getStatus(0) == 0                         # fmi2GetStatus(fmi2DoStepStatus): fmi2OK
s.setFMUstate(s.deSerializeFMUstate(blob))
s.doStep(1.0, 1.0)
s.terminate()
s.freeInstance()
print("misuse: all refused")
'''


def test_master_mistakes_are_errors_and_the_run_goes_on(fmu, tmp_path):
    # each in a fresh process, which must exit 0 (pythonfmu 0.7.0 crashed here, 5 runs of 5)
    script = tmp_path / "misuse.py"
    script.write_text(MISUSE)
    runs = [subprocess.run([sys.executable, str(script), str(fmu)], capture_output=True, text=True, timeout=300)
            for _ in range(3)]
    assert [r.returncode for r in runs] == [0] * 3, [r.stderr[-2000:] for r in runs if r.returncode][:1]
    assert all("misuse: all refused" in r.stdout for r in runs)


@pytest.mark.slow
def test_c_master_is_clean_under_valgrind(host):
    valgrind = shutil.which("valgrind")
    if not valgrind:
        pytest.skip("valgrind not installed (apt-get install valgrind)")
    cmd, env = host
    run = subprocess.run([valgrind, "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite",
                          *cmd, "10"], capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in run.stderr
    assert "Invalid read" not in run.stderr and "Invalid write" not in run.stderr


HANGING_WORKER = """#!{python}
# the FMU's solver worker with a step that never returns (a solver stuck in compiled code)
import runpy, sys, time
sys.argv = sys.argv[2:]                     # drop -E: [MembraneWing.py, resources]
sys.path.insert(0, sys.argv[1])
from membrane_core import fmi
fmi.step = lambda model: time.sleep(3600)
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def test_a_stuck_step_is_stopped_at_the_hard_limit(fmu, tmp_path, monkeypatch):
    # the layer waits 2 max_step_time + 10 s for an answer, then kills the worker: fmi2Error;
    # fmi2Reset starts a new worker and the instance initialises again
    import time

    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    fake = tmp_path / "hanging_python"
    fake.write_text(HANGING_WORKER.format(python=sys.executable))
    fake.chmod(0o755)
    monkeypatch.setenv("MEMBRANE_WING_PYTHON", str(fake))
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(tmp_path / "u")),
                      modelIdentifier="MembraneWing", instanceName="stuck")
    slave.instantiate(loggingOn=False)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["max_step_time"]], [0.25])
    slave.exitInitializationMode()
    t0 = time.perf_counter()
    with pytest.raises(FMICallException) as exc:
        slave.doStep(0.0, 1.0)
    took = time.perf_counter() - t0
    assert exc.value.status == 3 and 10.4 <= took < 10.5 + 5.0
    with pytest.raises(FMICallException):
        slave.doStep(0.0, 1.0)                      # no worker: an error, not a crash
    slave.reset()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    assert slave.getBoolean([vr["converged"]])[0]
    slave.terminate()
    slave.freeInstance()
