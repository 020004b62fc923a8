"""Build and validate MembraneWing.fmu (FMI 2.0 co-simulation, linux64).

The FMU holds:
  binaries/linux64/MembraneWing.so  the native FMI layer (native/, see fmi2_layer.h),
                                    compiled here with the system C compiler; it runs the
                                    solver in a worker process per instance;
  resources/MembraneWing.py         that worker (fmu_src/MembraneWing.py), with a copy of
                                    membrane_core and the case file (case.toml) beside it;
  resources/numba_cache/            the numba kernels compiled at build time, loaded by a
                                    first initialisation on the same kind of machine
                                    (same numba, Python and CPU; elsewhere they compile);
  resources/start.json              the equilibrium at the FMU's start values, solved here:
                                    initialisation starts from it (membrane_core.fmi);
  modelDescription.xml              written here from membrane_core.fmi.variables_for.

The worker runs in the Python that builds the FMU (its path is compiled into the layer;
MEMBRANE_WING_PYTHON overrides it), which needs numpy, scipy, numba and meshio. The host
needs no Python at all. fmpy.validate_fmu must find no problem, else the build fails and
the FMU is removed.
"""
from __future__ import annotations

import argparse
import datetime
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from importlib import resources
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from . import __version__
from .io.case_schema import CaseError
from .io.case import load_case

ROOT = Path(__file__).resolve().parents[1]
WORKER = ROOT / "fmu_src" / "MembraneWing.py"
NATIVE = ROOT / "native"
LAYER_SOURCES = ("fmi2_membrane_wing.c", "fmu_state.c", "worker.c", "text.c")   # + fmi2_layer.h
MODEL = "MembraneWing"
DESCRIPTION = ("Quasi-static aeroelastic membrane wing (triangular vortex lattice + nonlinear membrane FE, "
               "Jackson & Christie 1987): each communication point is the equilibrium for the current inputs")
LOG_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll")


class BuildError(RuntimeError):
    """The FMU could not be built or did not validate."""


def _case_text(case: str) -> tuple[str, Path | None]:
    load_case(case)  # validate first: a bad case must fail the build with its own message
    p = Path(case)
    if p.suffix == ".toml" or p.is_file():
        return p.read_text(), p.resolve().parent
    return (resources.files("membrane_core.cases") / f"{case}.toml").read_text(), None


def _number(x: float) -> str:
    return f"{x:.16g}"


def model_description(variables, guid: str) -> bytes:
    """modelDescription.xml (FMI 2.0) for the variable table; value reference = index."""
    from .fmi import UNITS

    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": MODEL, "guid": guid, "description": DESCRIPTION,
        "author": "membrane-wing developers", "version": __version__, "license": "MIT",
        "generationTool": f"membrane-wing {__version__} (membrane_core.fmu_build)",
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0"})
    SubElement(root, "CoSimulation", {
        "modelIdentifier": MODEL, "needsExecutionTool": "false", "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false", "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    units = SubElement(root, "UnitDefinitions")
    for name in sorted({v.unit for v in variables if v.unit}):
        exps, factor = UNITS[name]
        base = {k: str(e) for k, e in exps.items()}
        if factor != 1.0:
            base["factor"] = _number(factor)
        SubElement(SubElement(units, "Unit", {"name": name}), "BaseUnit", base)
    cats = SubElement(root, "LogCategories")
    for name in LOG_CATEGORIES:
        SubElement(cats, "Category", {"name": name})
    SubElement(root, "DefaultExperiment", {"startTime": "0", "stopTime": "10", "stepSize": "1"})
    mv = SubElement(root, "ModelVariables")
    for ref, v in enumerate(variables):
        attrs = {"name": v.name, "valueReference": str(ref), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        node = SubElement(mv, "ScalarVariable", attrs)
        typed = {}
        if v.causality != "output":
            typed["start"] = (("true" if v.start else "false") if v.type == "Boolean" else
                              str(int(v.start)) if v.type == "Integer" else
                              _number(v.start) if v.type == "Real" else str(v.start))
        if v.unit:
            typed["unit"] = v.unit
        for key in ("min", "max"):
            value = getattr(v, key)
            if value is not None and v.type in ("Real", "Integer"):
                typed[key] = _number(value) if v.type == "Real" else str(int(value))
        SubElement(node, v.type, typed)
    structure = SubElement(root, "ModelStructure")
    outputs, initial = SubElement(structure, "Outputs"), SubElement(structure, "InitialUnknowns")
    for ref, v in enumerate(variables):
        if v.causality == "output":
            SubElement(outputs, "Unknown", {"index": str(ref + 1)})
            SubElement(initial, "Unknown", {"index": str(ref + 1)})
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def c_compiler() -> str | None:
    """The C compiler the build uses: $CC, else gcc or cc on PATH; None when there is none."""
    return os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")


def compile_layer(guid: str, python: str, output: Path) -> None:
    """Compile the native layer (native/*.c but the test host) into `output` with the system C compiler."""
    cc = c_compiler()
    if not cc:
        raise BuildError("building the FMU needs a C compiler (gcc or cc on PATH, or CC=...): apt-get install gcc")
    with tempfile.TemporaryDirectory(prefix="membrane_wing_cc_") as tmp:
        (Path(tmp) / "membrane_wing_config.h").write_text(
            "/* written by membrane_core/fmu_build.py */\n"
            f"#define MW_GUID {_c_string(guid)}\n#define MW_PYTHON {_c_string(python)}\n")
        cmd = [cc, "-std=c11", "-D_GNU_SOURCE", "-O2", "-g", "-Wall", "-Wextra", "-fPIC", "-shared",
               "-fvisibility=hidden", "-I", tmp, "-I", str(NATIVE), "-o", str(output),
               *[str(NATIVE / f) for f in LAYER_SOURCES], "-ldl"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling the native layer in {NATIVE} failed ({cmd[0]}): {proc.stderr.strip()[-2000:]}")


# A small rigid solve and a small coupled solve call every kernel with the argument
# types of the FMU's solves, so compiling them fills the cache with all it will need.
_COMPILE_SNIPPET = ("from membrane_core.analysis import solve, solve_rigid; from membrane_core.io.case import load_case;"
                    "solve_rigid(load_case('arrow-wing')); solve(load_case('triangular-sail', ['mesh.divisions=[4]']))")


def compile_kernels(resources: Path) -> None:
    """Compile the numba kernels of the staged membrane_core into resources/numba_cache
    (keyed by the content of kernels.py; numba keys each entry by its own version, the
    Python version and the CPU): a first initialisation on this kind of machine then
    loads them instead of compiling for seconds (membrane_core.aero.kernels). The builder's own
    cache is copied when it holds both kernels already."""
    from .aero import kernels
    own = kernels.cache_folder()
    if own is not None and all(any(own.glob(f"kernels.{k}-*.nbi")) for k in ("influence_matrix", "induced_velocity")):
        shutil.copytree(own, resources / "numba_cache" / own.name, ignore=shutil.ignore_patterns("*.part"))
        return
    with tempfile.TemporaryDirectory(prefix="membrane_wing_kernels_") as tmp:
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        env.update(XDG_CACHE_HOME=tmp, PYTHONPATH=str(resources))
        out = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], cwd=resources, env=env,
                             capture_output=True, text=True, timeout=600)
        if out.returncode != 0:
            raise BuildError(f"compiling the kernels failed: {out.stderr.strip()[-2000:]}")
        compiled = Path(tmp) / "membrane-wing" / "numba"
        for folder in compiled.iterdir():
            shutil.copytree(folder, resources / "numba_cache" / folder.name)


def solve_start(resources: Path) -> None:
    """Initialise the staged FMU's session in this process, at its variables' start values,
    and ship the equilibrium as resources/start.json: an instance's initialisation then
    starts from it (a residual check and the stability test when the start values are kept,
    a warm start when they are not). No start is shipped when that initialisation fails:
    the FMU's own would fail the same way and report why."""
    from . import fmi
    model = fmi.load_model(resources)
    if fmi.initialise(model).ok:          # ok or warning: model.x is the equilibrium
        fmi.write_start(resources, model)


def build(case: str = "mainsail", output: str | Path = "dist/MembraneWing.fmu") -> Path:
    """Build the FMU for a case (file or built-in name) and validate it. Returns its path."""
    try:
        from fmpy.validation import validate_fmu
    except ImportError as exc:
        raise BuildError(f"validating the FMU needs fmpy: pip install -e '.[fmu]' ({exc})") from None
    for src in (WORKER, *[NATIVE / f for f in LAYER_SOURCES]):
        if not src.is_file():
            raise BuildError(f"{src} is missing: build the FMU from a checkout of the repository")
    from .fmi import variables_for

    text, base_dir = _case_text(case)
    data = load_case(case)
    output = Path(output).resolve()
    output.parent.mkdir(parents=True, exist_ok=True)
    guid = "{" + str(uuid.uuid4()) + "}"
    with tempfile.TemporaryDirectory(prefix="membrane_wing_fmu_") as tmp:
        stage = Path(tmp)
        res = stage / "resources"
        (stage / "binaries" / "linux64").mkdir(parents=True)
        res.mkdir()
        shutil.copy2(WORKER, res / WORKER.name)
        shutil.copytree(Path(__file__).resolve().parent, res / "membrane_core",
                        ignore=shutil.ignore_patterns("__pycache__", "*.nb?"))
        if data.mesh.file is not None:
            src = data.mesh.file if data.mesh.file.is_absolute() else (base_dir or Path.cwd()) / data.mesh.file
            shutil.copy2(src, res / data.mesh.file.name)
            text = text.replace(str(data.mesh.file), data.mesh.file.name)
        mould = data.design.mould if data.design is not None else None
        if mould is not None:                    # a [design] mould travels like a mesh file
            src = mould if mould.is_absolute() else (base_dir or Path.cwd()) / mould
            shutil.copy2(src, res / mould.name)
            text = text.replace(str(mould), mould.name)
        (res / "case.toml").write_text(text)
        compile_kernels(res)
        solve_start(res)
        (stage / "modelDescription.xml").write_bytes(model_description(variables_for(data), guid))
        compile_layer(guid, sys.executable, stage / "binaries" / "linux64" / f"{MODEL}.so")
        tmp_fmu = output.with_name(output.name + ".part")
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(stage.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(stage).as_posix())
        tmp_fmu.replace(output)
    problems = validate_fmu(str(output))
    if problems:
        output.unlink(missing_ok=True)
        raise BuildError("fmpy.validate_fmu found problems: " + "; ".join(str(p) for p in problems))
    return output


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="build_fmu.py", description="Build and validate MembraneWing.fmu.")
    ap.add_argument("--case", default="mainsail", help="case file or built-in case (default: mainsail)")
    ap.add_argument("-o", "--output", default="dist/MembraneWing.fmu", help="FMU path (default: dist/MembraneWing.fmu)")
    args = ap.parse_args(argv)
    try:
        path = build(args.case, args.output)
    except (BuildError, CaseError) as exc:
        print(f"build_fmu: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1 if isinstance(exc, BuildError) else 2
    print(f"built and validated {path}")
    return 0
