"""The FMU session behind the solver worker (fmu_src/MembraneWing.py): its variable table
(the FMI contract), the state of one instance and what initialisation, a step, reset and
the FMU state do. The native FMI layer (native/) owns the calling sequence and the FMI
statuses of master mistakes; this module decides the outcome of a solve: ok, warning
(a kept step that did not reach equilibrium), discard (strict) or error (initialisation).

Names, units and signs of every variable are documented in README.md ("MembraneWing.fmu").
"""
from __future__ import annotations

import hashlib
import json
import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import cosim
from .io.case_schema import Case, CaseError
from .io.case_mesh import build_mesh
from .io.case import load_case
from .io.mesh import MeshError
from .structure.model import StructureError

CASE_FILE = "case.toml"
# The equilibrium at the FMU's start values, solved when the FMU is built (fmu_build.py):
# initialisation starts from it, so that on the default mesh it takes a residual check
# and the stability test instead of a solve from the flat sail (write_start, _read_start)
START_FILE = "start.json"
DEFAULT_MAX_ITERATIONS = 400   # a warm step takes 0-30; steps that failed took 737-1854
DEFAULT_MAX_STEP_TIME = 60.0   # s; a warm step of the built-in mainsail (1600 elements) takes about 2 s, a cold one 10-15 s

# unit name -> SI base-unit exponents (kg, m, s) and factor to SI
UNITS = {
    "m": ({"m": 1}, 1.0), "m/s": ({"m": 1, "s": -1}, 1.0), "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0), "N/m": ({"kg": 1, "s": -2}, 1.0),
    "kg/m3": ({"kg": 1, "m": -3}, 1.0), "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0), "s": ({"s": 1}, 1.0), "1": ({}, 1.0),
}


@dataclass(frozen=True)
class Variable:
    name: str
    type: str                 # Real | Integer | Boolean | String
    causality: str            # parameter | input | output
    variability: str          # fixed | continuous | discrete
    description: str
    start: Any
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    initial: str | None = None


@dataclass
class FmuModel:
    """Mutable state of one FMU instance: the case, current variable values, the last
    converged shape and the inputs it was reached for (both in the solved frame: a
    port-tack step is solved as its starboard mirror image)."""

    base: Case
    variables: list[Variable]
    values: dict[str, Any]
    x: np.ndarray | None = None
    last_inputs: cosim.Inputs | None = None
    step_index: int = 0
    starts: dict[str, Any] = field(default_factory=dict)
    wake: np.ndarray | None = None      # a relaxed wake's last chain offsets (the next step's start)
    before: tuple | None = None         # (inputs, shape) of the equilibrium before the last (the predictor's)
    start: tuple | None = None          # (inputs, shape) shipped in resources/start.json: initialisation's start
    start_note: str | None = None       # why a shipped start.json was not used


def _case_digest(resources: Path) -> str:
    return hashlib.sha256((resources / CASE_FILE).read_bytes()).hexdigest()


@dataclass(frozen=True)
class Outcome:
    """What a solve came to: status ok | warning | discard | error, and (level, text) messages."""

    status: str
    messages: tuple[tuple[str, str], ...] = ()

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "warning")


def variables_for(case: Case) -> list[Variable]:
    boat = case.frame == "boat"
    inputs = cosim.default_inputs(case)
    # a rig: one stiffness per sail, `<sail>.Ed`
    out = [Variable(f"{s.name}.Ed", "Real", "parameter", "fixed",
                    f"membrane stiffness E * thickness of sail {s.name!r} (isotropic fabric)", default_ed(s), "N/m",
                    min=1e-6) for s in case.sails] or [
        Variable("Ed", "Real", "parameter", "fixed", "membrane stiffness E * thickness (isotropic fabric)",
                 default_ed(case), "N/m", min=1e-6)]
    out += [
        Variable("rho", "Real", "parameter", "fixed", "air density", case.flow.rho, "kg/m3", min=1e-6),
        Variable("strict", "Boolean", "parameter", "fixed",
                 "discard a step whose equilibrium does not converge (else keep the last outputs and go on)", False),
        Variable("results_dir", "String", "parameter", "fixed",
                 "folder for one VTU file per communication point (empty: none)", ""),
        Variable("max_iterations", "Integer", "parameter", "fixed",
                 "Newton iterations one step may spend, summed over its solves: no solve starts beyond it and "
                 "each is capped at what is left",
                 DEFAULT_MAX_ITERATIONS, min=1),
        Variable("max_step_time", "Real", "parameter", "fixed",
                 "wall time one step may take (0: no limit); then the step stops", DEFAULT_MAX_STEP_TIME, "s",
                 min=0.0),
        Variable("check_stability", "Boolean", "parameter", "fixed",
                 "test each equilibrium's static stability (false: skip the test, a faster step; stable is then "
                 "true)", bool(case.solver.stability)),
        Variable("AWS", "Real", "input", "continuous",
                 "apparent wind speed at the reference height" if boat else "onset flow speed", inputs.AWS, "m/s",
                 min=0.0),
        Variable("AWA", "Real", "input", "continuous",
                 "apparent wind angle from the bow, positive with wind over starboard" if boat
                 else "angle of attack (onset turned towards +z)", inputs.AWA, "deg",
                 min=cosim.AWA_RANGE[0], max=cosim.AWA_RANGE[1]),
        Variable("heel", "Real", "input", "continuous",
                 "heel angle, positive to port (rotates the rig about x)" if boat else "unused in the wing frame",
                 inputs.heel, "deg", min=cosim.HEEL_RANGE[0], max=cosim.HEEL_RANGE[1]),
    ]
    sail_names = {s.name for s in case.sails}
    for g, d in inputs.displacements.items():
        for axis, v in zip("xyz", d):
            out.append(Variable(f"{g}.d{axis}", "Real", "input", "continuous",
                                f"prescribed displacement of restraint group {g!r} along {axis}", float(v), "m"))
    units = {"lift": "N", "drag": "N", "Fx": "N", "Fy": "N", "Fz": "N", "Mx": "N.m", "My": "N.m", "Mz": "N.m",
             "CL": "1", "CDi": "1", "drag_viscous": "N", "drag_total": "N", "CD_total": "1", "drive_total": "N",
             "drive": "N", "side": "N", "heel_moment": "N.m", "ce_height": "m",
             "stress_max": "N/m", "stress_min": "N/m", "wrinkled_fraction": "1", "residual": "1"}
    text = {"lift": "lift, perpendicular to the onset", "drag": "induced drag along the onset (near field)",
            "Fx": "aerodynamic force along x", "Fy": "aerodynamic force along y", "Fz": "aerodynamic force along z",
            "Mx": "aerodynamic moment about x through the origin", "My": "moment about y through the origin",
            "Mz": "moment about z through the origin", "CL": "lift coefficient on the reference area",
            "CDi": "induced-drag coefficient (near field)", "drive": "drive force, positive forward",
            "drag_viscous": "profile drag of the sail's strips and windage of the rig, along the apparent wind",
            "drag_total": "induced plus viscous drag", "CD_total": "total drag coefficient on the reference area",
            "drive_total": "drive force with the viscous drag, positive forward",
            "side": "side force, positive to port", "heel_moment": "heeling moment about the x axis at the "
            "waterline, positive heeling to port", "ce_height": "centre-of-effort height heel_moment / side",
            "stress_max": "major principal membrane stress exceeded on 1 % of the sail's area",
            "stress_min": "minor principal membrane stress below which 1 % of the area lies",
            "wrinkled_fraction": "wrinkled area / total area",
            "residual": "relative force residual of the last equilibrium"}
    names = list(cosim.outputs(case))
    for name in names:
        if "." in name and name.split(".", 1)[0] in sail_names and name.split(".", 1)[1] in units:
            sail, what = name.split(".", 1)
            unit = units[what]
            desc = (f"lift coefficient of sail {sail!r} on its own area" if what == "CL"
                    else f"{text[what]}: the share of sail {sail!r} in the total")
        elif "." in name:
            group, what = name.rsplit(".", 1)
            unit = "N"
            desc = (f"tension of cable {group!r} (largest over its elements)" if what == "tension"
                    else f"force the restraint group {group!r} exerts on the membrane, {what[1]} component")
        else:
            unit, desc = units[name], text[name]
        out.append(Variable(name, "Real", "output", "continuous", desc, math.nan, unit, initial="calculated"))
    out.append(Variable("converged", "Boolean", "output", "discrete",
                        "the last communication point reached equilibrium", False, initial="calculated"))
    out.append(Variable("stable", "Boolean", "output", "discrete",
                        "the last converged equilibrium is stable (true where the solver does not tell)", True,
                        initial="calculated"))
    out.append(Variable("separated", "Boolean", "output", "discrete",
                        "some strip of the last converged equilibrium has its section lift beyond the polar's "
                        "attached range (the flow has stalled there)", False, initial="calculated"))
    out.append(Variable("iterations", "Integer", "output", "discrete",
                        "Newton iterations of the last communication point", 0, initial="calculated"))
    return out


def default_ed(case: Case) -> float:
    """Ed of the case, N/m (from Ed, E * thickness or the aeroelastic number)."""
    from .analysis import material_for

    m = material_for(case, build_mesh(case)).material
    if m.Ed is not None:
        return float(m.Ed)
    if m.E is not None and m.thickness is not None:
        return float(m.E * m.thickness)
    raise CaseError(f"{case.source}: the FMU needs an isotropic material with Ed, E and thickness, or an "
                    "aeroelastic number")


def load_model(resources: str | Path) -> FmuModel:
    case = load_case(Path(resources) / CASE_FILE)
    variables = variables_for(case)
    values = {v.name: v.start for v in variables}
    model = FmuModel(base=case, variables=variables, values=values, starts=dict(values))
    model.start, model.start_note = _read_start(Path(resources), model)
    return model


def write_start(resources: str | Path, model: FmuModel) -> None:
    """Write the model's last equilibrium (its inputs and shape, in the solved frame) to
    resources/START_FILE, tied to the case file by its SHA-256."""
    resources = Path(resources)
    data = {"case_sha256": _case_digest(resources), "inputs": _inputs_data(model.last_inputs),
            "x": np.asarray(model.x).tolist()}
    (resources / START_FILE).write_text(json.dumps(data, allow_nan=False))


def _read_start(resources: Path, model: FmuModel) -> tuple[tuple | None, str | None]:
    """(start, None) from resources/START_FILE; (None, None) when there is none; (None, why)
    when it does not fit this FMU's case (initialisation then starts from the flat sail)."""
    path = resources / START_FILE
    if not path.is_file():
        return None, None
    try:
        data = json.loads(path.read_text())
        if data["case_sha256"] != _case_digest(resources):
            return None, f"resources/{START_FILE} was solved for another {CASE_FILE}"
        return (_inputs_from(data["inputs"]), _fitting_shape(data["x"], build_mesh(model.base).n_nodes)), None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        return None, f"resources/{START_FILE} cannot be read ({exc})"


def current_inputs(model: FmuModel) -> cosim.Inputs:
    v = model.values
    groups = cosim.displacement_groups(model.base)
    return cosim.Inputs(AWS=float(v["AWS"]), AWA=float(v["AWA"]), heel=float(v["heel"]),
                        displacements={g: (float(v[f"{g}.dx"]), float(v[f"{g}.dy"]), float(v[f"{g}.dz"]))
                                       for g in groups})


def _check_parameters(model: FmuModel) -> str | None:
    v = model.values
    stiffness = ["Ed"] if "Ed" in v else [f"{s.name}.Ed" for s in model.base.sails]
    for name, unit in [(k, "N/m") for k in stiffness] + [("rho", "kg/m3")]:
        value = float(v[name])
        if not (math.isfinite(value) and value > 0):
            return f"parameter {name} = {value} {unit} must be a positive number"
    if int(v["max_iterations"]) < 1:
        return f"parameter max_iterations = {v['max_iterations']} must be at least 1"
    limit = float(v["max_step_time"])
    if not (math.isfinite(limit) and limit >= 0):
        return f"parameter max_step_time = {limit} s must be a number >= 0 (0: no limit)"
    return None


def _results_dir_problem(model: FmuModel) -> str | None:
    folder = str(model.values.get("results_dir") or "")
    if not folder:
        return None
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        probe = Path(folder) / ".membrane_wing_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        return f"parameter results_dir = {folder!r} cannot be written ({exc.strerror or exc}): give a writable folder"
    return None


def _solve(model: FmuModel, inputs: cosim.Inputs, budgeted: bool):
    """(result, None) or (None, reason). A budgeted step stops between solves at the budget
    (cosim.equilibrium) and, in the main thread, inside a solve by an alarm signal."""
    v = model.values
    limit = float(v["max_step_time"]) if budgeted else 0.0
    previous, x0 = (model.last_inputs, model.x) if model.x is not None or model.start is None else model.start
    try:
        with _alarm(limit):
            return cosim.equilibrium(model.base, inputs, previous, x0,
                                     Ed=float(v["Ed"]) if "Ed" in v else None, rho=float(v["rho"]),
                                     sail_Ed={s.name: float(v[f"{s.name}.Ed"]) for s in model.base.sails},
                                     wake0=model.wake, before=model.before, stability=bool(v["check_stability"]),
                                     max_iterations=int(v["max_iterations"]) if budgeted else None,
                                     deadline=time.monotonic() + limit if limit > 0 else None), None
    except cosim.StepBudgetExceeded:
        return None, f"the step took longer than max_step_time = {limit:g} s"
    except (CaseError, MeshError, StructureError) as exc:
        return None, str(exc)


@contextmanager
def _alarm(seconds: float):
    """Raise cosim.StepBudgetExceeded after `seconds` of wall time (0: never). Signals reach
    only the main thread; elsewhere the limit is checked between solves only."""
    if seconds <= 0 or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise cosim.StepBudgetExceeded("wall time")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _advance(model: FmuModel, cold: bool) -> Outcome:
    """Initialisation (cold) or one step. Nothing changes unless the outcome is ok or warning."""
    inputs = current_inputs(model)
    problem = cosim.check_inputs(inputs) or _check_parameters(model) or (_results_dir_problem(model) if cold else None)
    if problem:
        return _not_solved(model, problem, cold, iterations=0)
    port = cosim.is_port_tack(model.base, inputs)
    solved_inputs = cosim.mirrored(inputs) if port else inputs
    result, problem = _solve(model, solved_inputs, budgeted=not cold)
    if problem:
        return _not_solved(model, f"inputs {_describe(inputs)}: {problem}", cold, iterations=0)
    if not result.converged:
        return _not_solved(model, f"no equilibrium for inputs {_describe(inputs)}: {result.reason}", cold,
                           iterations=int(result.iterations))
    torn = cosim.tearing(model.base, result)
    if torn:
        return _not_solved(model, f"inputs {_describe(inputs)}: {torn}", cold, iterations=int(result.iterations))
    values = cosim.outputs(model.base, result)
    if port:
        values = cosim.mirrored_outputs(values)
    problem = _write_vtu(model, mirror_result(result) if port else result, model.step_index + 1)
    if problem:
        return _not_solved(model, problem, cold, iterations=int(result.iterations))
    model.before = None if model.x is None or model.last_inputs is None else (model.last_inputs, model.x)
    model.x, model.last_inputs, model.wake = result.nodes, solved_inputs, result.fields.get("wake")
    model.values.update(values)
    stable = getattr(result, "stable", None)   # None: the solver does not tell
    model.values.update(converged=True, iterations=int(result.iterations), stable=stable is not False,
                        separated=bool(getattr(result, "separated", False)))
    model.step_index += 1
    if stable is False:
        return Outcome("warning", (("warning", f"inputs {_describe(inputs)}: the equilibrium is unstable (a luffing "
                                               "sail); outputs are of that shape, stable = false"),))
    return Outcome("ok")


def _not_solved(model: FmuModel, text: str, cold: bool, iterations: int) -> Outcome:
    """Initialisation: error. A step: discard with strict = true (nothing changes), else a
    warning with the last converged outputs kept and converged = false."""
    if cold:
        return Outcome("error", (("error", f"{text}; initialisation failed"),))
    if model.values["strict"]:
        return Outcome("discard", (("error", f"{text}; step discarded (strict = true): outputs and state "
                                             "unchanged"),))
    model.values.update(converged=False, iterations=iterations)
    return Outcome("warning", (("warning", f"{text}; outputs keep the last converged values (converged = false)"),))


def _describe(inputs: cosim.Inputs) -> str:
    d = "".join(f", {g} d=({v[0]:g}, {v[1]:g}, {v[2]:g})" for g, v in inputs.displacements.items())
    return f"AWS {inputs.AWS:g} m/s, AWA {inputs.AWA:g} deg, heel {inputs.heel:g} deg{d}"


def mirror_result(result):
    """The result's shape mirrored about the centreplane (y -> -y), for the VTU file."""
    flip = np.array([1.0, -1.0, 1.0])
    return replace(result, nodes=result.nodes * flip, mesh=replace(result.mesh, nodes=result.mesh.nodes * flip))


def _write_vtu(model: FmuModel, result, index: int) -> str | None:
    folder = str(model.values.get("results_dir") or "")
    if not folder:
        return None
    from .io.export import write_result_vtu
    path = Path(folder) / f"MembraneWing_{index:05d}.vtu"
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        write_result_vtu(path, result)
    except OSError as exc:
        return f"parameter results_dir: cannot write {path} ({exc.strerror or exc}): give a writable folder"
    return None


def initialise(model: FmuModel) -> Outcome:
    outcome = _advance(model, cold=True)
    if model.start_note:
        note = ("warning", f"{model.start_note}: ignored, the solve started from the flat sail")
        outcome = replace(outcome, messages=(note, *outcome.messages))
    return outcome


def step(model: FmuModel) -> Outcome:
    return _advance(model, cold=False)


def reset(model: FmuModel) -> None:
    model.values = dict(model.starts)
    model.x, model.last_inputs, model.step_index, model.wake, model.before = None, None, 0, None, None


def _inputs_data(inputs: cosim.Inputs | None) -> dict | None:
    return None if inputs is None else {"AWS": inputs.AWS, "AWA": inputs.AWA, "heel": inputs.heel,
                                        "displacements": {k: list(v) for k, v in inputs.displacements.items()}}


def _inputs_from(data: dict | None) -> cosim.Inputs | None:
    return None if data is None else cosim.Inputs(
        AWS=float(data["AWS"]), AWA=float(data["AWA"]), heel=float(data["heel"]),
        displacements={k: tuple(float(c) for c in v) for k, v in data["displacements"].items()})


def _fitting_shape(data, n: int) -> np.ndarray:
    """data as the positions (n, 3), m, of this FMU's n mesh nodes; ValueError when it does not fit."""
    x = np.asarray(data, float)
    if x.shape != (n, 3) or not np.all(np.isfinite(x)):
        raise ValueError(f"the shape has {x.shape} coordinates, this FMU's mesh needs ({n}, 3) finite ones")
    return x


def save_state(model: FmuModel) -> dict:
    """The solver state as plain JSON-able data (no pickle)."""
    before = None if model.before is None else {"inputs": _inputs_data(model.before[0]),
                                                "x": np.asarray(model.before[1]).tolist()}
    return {"x": None if model.x is None else model.x.tolist(), "step_index": model.step_index,
            "wake": None if model.wake is None else np.asarray(model.wake).tolist(),
            "last_inputs": _inputs_data(model.last_inputs), "before": before,
            "values": {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in model.values.items()}}


def restore_state(model: FmuModel, state: dict) -> None:
    """Restore a save_state() dictionary; ValueError (nothing changed) when it does not fit this FMU."""
    try:
        n = build_mesh(model.base).n_nodes

        def shape(data):
            return None if data is None else _fitting_shape(data, n)
        x = shape(state["x"])
        last = _inputs_from(state["last_inputs"])
        b = state.get("before")        # absent in a state saved before the predictor
        before = None if b is None or b["inputs"] is None or b["x"] is None else \
            (_inputs_from(b["inputs"]), shape(b["x"]))
        values = {k: (math.nan if v is None else v) for k, v in state["values"].items()}
        unknown = set(values) - set(model.values)
        if unknown:
            raise ValueError(f"unknown variables {sorted(unknown)}")
        step_index = int(state["step_index"])
        wake = state.get("wake")       # absent in a state saved without a relaxed wake
        wake = None if wake is None else np.asarray(wake, float)
        if wake is not None and (wake.ndim != 3 or wake.shape[2] != 3 or not np.all(np.isfinite(wake))):
            raise ValueError(f"the wake has {wake.shape} offsets, it needs (legs, points, 3) finite ones")
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"the state lacks or mistypes {exc}") from None
    model.x, model.last_inputs, model.step_index, model.wake, model.before = x, last, step_index, wake, before
    model.values.update(values)
