"""Case files (TOML, version 1; version 2, a rig of several sails: io/rig.py): schema, strict
parsing, --set overrides, built-in cases.

Every user-facing mistake becomes a CaseError whose message names the file and key and
says what to do; the CLI prints it on one line and exits with status 2.
"""
from __future__ import annotations

import copy
import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .battens_spec import BattenSpec, parse_battens
from .design import DesignSpec, parse_design
from .viscous_spec import ViscousSpec, parse_viscous


class CaseError(ValueError):
    """An invalid case file or override."""


# ----------------------------------------------------------------------------- schema
# Each table maps key -> kind. Kinds: "num", "pos" (> 0), "nonneg", "int", "posint",
# "bool", "str", "vec3", "points", "ints", "table" (free-form, checked later).
_TOP = {"name": "str", "frame": "str", "description": "str", "version": "posint"}
_TABLES: dict[str, dict[str, str]] = {
    "mesh": {"generator": "str", "corners": "points", "divisions": "ints", "grading": "str",
             "span_grading": "str", "layout": "str", "camber": "num", "twist_deg": "num", "file": "str"},
    "aero": {"enabled": "bool", "trailing_edge": "str", "symmetry": "str", "water_plane_z": "num",
             "reference_area": "pos", "reference_chord": "pos", "pressure_method": "str", "lattice": "str",
             "wake": "str"},
    "flow": {"speed": "nonneg", "alpha_deg": "num", "beta_deg": "num", "rho": "pos",
             "aws": "nonneg", "awa_deg": "num", "heel_deg": "num", "tws": "nonneg", "twa_deg": "num",
             "boat_speed": "nonneg", "reference_height": "pos", "gradient_exponent": "nonneg"},
    "material": {"E": "pos", "nu": "num", "thickness": "num", "Ed": "pos", "aeroelastic_number": "pos",
                 "wrinkling": "bool", "prestress": "nonneg", "orthotropic": "table", "bending": "nonneg"},
    "load": {"pressure": "num"},
    "solver": {"tolerance": "pos", "max_iterations": "posint", "aero_stiffness": "str",
               "load_steps": "posint", "line_search": "bool", "memory_limit_gb": "pos", "stability": "bool",
               "sequencing": "str"},
}
_ARRAYS: dict[str, dict[str, str]] = {
    "restraint": {"set": "str", "type": "str", "direction": "vec3", "normal": "vec3",
                  "displacement": "vec3", "force": "vec3", "name": "str", "radius": "nonneg", "bend": "vec3"},
    "reinforcement": {"set": "str", "factor": "pos", "radius": "nonneg", "name": "str", "bending": "nonneg"},
    "cable": {"set": "str", "EA": "pos", "prestress": "nonneg", "rest_length_factor": "pos", "name": "str",
              "sliding": "bool"},
}
_ORTHO = {"E1": "pos", "E2": "pos", "nu12": "num", "G12": "pos", "fibre_direction": "vec3", "thickness": "pos",
          "units": "str"}
#: |heel| from this angle on has the mast in or below the water plane (the FMU refuses it too)
MAX_HEEL_DEG = 90.0
_SET_KEYS = {"nearest", "line", "box", "boundary", "nodes", "path", "union", "tol"}
RESTRAINT_TYPES = ("fixed", "slide_line", "slide_plane", "displacement", "force")
AERO_STIFFNESS = ("none", "follower", "full")
SEQUENCING = ("fallback", "first", "off")   # where the coarse-mesh guess goes among the starts from flat


@dataclass(frozen=True)
class MeshSpec:
    generator: str | None = "quad"
    corners: tuple[tuple[float, float, float], ...] = ()
    divisions: tuple[int, ...] = (4, 8)
    grading: str = "uniform"
    span_grading: str | None = None
    layout: str = "uniform"
    camber: float = 0.0
    twist_deg: float = 0.0
    file: Path | None = None


@dataclass(frozen=True)
class AeroSpec:
    enabled: bool = True
    trailing_edge: str = "trailing_edge"
    symmetry: str | None = None          # "y=0" style mirror plane, or None
    water_plane_z: float | None = None
    reference_area: float | None = None
    reference_chord: float | None = None
    lattice: str = "quarter-chord"       # aero/lattice.LATTICES: "quarter-chord" (default), "swept" or "paper"
    wake: str = "straight"               # "straight" legs along the onset or "relaxed" (aero/wake.py)


@dataclass(frozen=True)
class FlowSpec:
    speed: float = 10.0
    alpha_deg: float = 5.0
    beta_deg: float = 0.0
    rho: float = 1.225
    aws: float | None = None
    awa_deg: float | None = None
    heel_deg: float = 0.0
    tws: float | None = None
    twa_deg: float | None = None
    boat_speed: float | None = None
    reference_height: float = 10.0
    gradient_exponent: float = 0.0


@dataclass(frozen=True)
class MaterialSpec:
    E: float | None = None
    nu: float = 0.3
    thickness: float | None = None
    Ed: float | None = None
    aeroelastic_number: float | None = None
    wrinkling: bool = True
    prestress: float = 0.0
    orthotropic: Mapping[str, Any] | None = None
    bending: float = 0.0           # cloth bending stiffness B, N m (structure/bending.py)


@dataclass(frozen=True)
class RestraintSpec:
    set: str
    type: str
    direction: tuple[float, float, float] | None = None
    normal: tuple[float, float, float] | None = None
    displacement: tuple[float, float, float] | None = None
    force: tuple[float, float, float] | None = None
    name: str = ""
    radius: float = 0.0   # > 0: the restraint acts on every node within this distance of the set (a ring or board)
    bend: tuple[float, float, float] | None = None   # slide_line: prescribed bend at mid-length (mast bend), m


@dataclass(frozen=True)
class ReinforcementSpec:
    """A patch of sail cloth `factor` times as stiff: the discs of `radius` m about the set's
    nodes, each element stiffened by the share of its area they cover (radius 0: the
    elements touching the set, whole)."""
    set: str
    factor: float = 1.0
    radius: float = 0.0
    name: str = ""
    bending: float = 0.0           # the patch's own bending stiffness, N m (a tabling, a batten pocket)


@dataclass(frozen=True)
class CableSpec:
    set: str
    EA: float
    prestress: float = 0.0
    rest_length_factor: float = 1.0
    name: str = ""
    sliding: bool = False          # one tension along the whole cable (runs free in its tabling)


@dataclass(frozen=True)
class LoadSpec:
    pressure: float = 0.0


@dataclass(frozen=True)
class SolverSpec:
    tolerance: float = 1e-8
    max_iterations: int = 50
    aero_stiffness: str = "follower"
    load_steps: int = 1
    line_search: bool = True
    memory_limit_gb: float | None = None   # None: MEMBRANE_WING_MEMORY_LIMIT_GB, else 75 % of RAM
    stability: bool = True   # the stability test of every converged coupled equilibrium
    sequencing: str = "fallback"   # the coarse-mesh guess from flat: after the tensioned guess, first, or off


@dataclass(frozen=True)
class Case:
    """A complete, validated case. `raw` is the merged TOML data it came from."""

    name: str
    frame: str
    description: str
    mesh: MeshSpec
    sets: Mapping[str, Mapping[str, Any]]
    aero: AeroSpec
    flow: FlowSpec
    material: MaterialSpec
    restraints: tuple[RestraintSpec, ...]
    cables: tuple[CableSpec, ...]
    load: LoadSpec
    solver: SolverSpec
    source: str = "<case>"
    base_dir: Path = field(default_factory=Path.cwd)
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)
    files: Mapping[str, bytes] = field(default_factory=dict, repr=False)   # shipped mesh files (CaseText)
    reinforcements: tuple[ReinforcementSpec, ...] = ()
    sails: tuple["Case", ...] = ()      # version 2: the rig's sails, each a version-1 case (io/rig.py)
    viscous: ViscousSpec = ViscousSpec()        # [viscous]: section polar, strips, windage (viscous_spec.py)
    design: DesignSpec | None = None            # [design]: the designed stress-free shape (design.py)
    battens: tuple[BattenSpec, ...] = ()        # [[batten]]: beams along node lines (battens_spec.py)


# ----------------------------------------------------------------------------- loading

def builtin_cases() -> dict[str, str]:
    """Built-in case names -> one-line description."""
    out = {}
    for entry in sorted(resources.files("membrane_core.cases").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = str(data.get("description", ""))
    return out


@dataclass(frozen=True)
class CaseText:
    """A case file's text with its name for messages and the folder its relative paths
    start from: what a sweep ships to its workers, so that a worker on another machine
    (or in another working directory) solves the very same case."""

    text: str
    source: str
    base_dir: Path
    files: Mapping[str, bytes] = field(default_factory=dict, repr=False)

    @classmethod
    def read(cls, case: str | Path) -> "CaseText":
        """A case file (its folder made absolute) or a built-in case name."""
        return cls(*_read(case))

    def with_files(self, names) -> "CaseText":
        """This text plus the bytes of the named files (mesh files, relative to base_dir or
        absolute) that exist here: a worker without them solves these bytes."""
        files = dict(self.files)
        for name in names:
            p = Path(name) if Path(name).is_absolute() else self.base_dir / name
            if str(name) not in files and p.is_file():
                try:
                    files[str(name)] = p.read_bytes()
                except OSError:
                    pass       # build_mesh reports it where the file is needed
        return CaseText(self.text, self.source, self.base_dir, files)


def load_case(case: str | Path | CaseText, overrides: list[str] | tuple[str, ...] = ()) -> Case:
    """Load a case file path, a built-in case name or a CaseText, apply KEY=VALUE
    overrides, validate."""
    text, source, base = (case.text, case.source, case.base_dir) if isinstance(case, CaseText) else _read(case)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: not valid TOML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise CaseError(f"{source}: arrays or tables nested too deeply for TOML to read; a case file needs "
                        f"at most {MAX_DEPTH} levels") from None
    _check_depth(data, source)
    case_ = case_from_data(data, overrides, source, base)
    return replace(case_, files=case.files) if isinstance(case, CaseText) and case.files else case_


def case_from_data(data: dict, overrides: list[str] | tuple[str, ...] = (), source: str = "<case>",
                   base_dir: Path | None = None) -> Case:
    """A case from its TOML data as read (changed in place): apply KEY=VALUE overrides as
    load_case does, validate."""
    for item in overrides:
        apply_override(data, item, source)
        _replace_stiffness(data, item)
    return parse_case(data, source=source, base_dir=base_dir)


# one membrane stiffness at a time: Ed (N/m), E with thickness, or the aeroelastic number
_STIFFNESS_KEYS = {"Ed": ("E", "thickness", "aeroelastic_number", "orthotropic"),
                   "E": ("Ed", "aeroelastic_number", "orthotropic"),
                   "aeroelastic_number": ("Ed", "E", "thickness", "orthotropic"),
                   "orthotropic": ("Ed", "E", "aeroelastic_number", "nu")}


def _replace_stiffness(data: dict, item: str) -> None:
    """An override of one way of giving the stiffness replaces the case's other ways, so
    `--set material.aeroelastic_number=300` on a case that gives Ed sweeps AE instead of
    being silently outranked by Ed."""
    key = item.split("=", 1)[0].strip()
    parts = key.split(".")
    if len(parts) == 2 and parts[0] == "material" and parts[1] in _STIFFNESS_KEYS:
        mat = data.get("material")
        if isinstance(mat, dict):
            for other in _STIFFNESS_KEYS[parts[1]]:
                mat.pop(other, None)


#: deepest nesting of arrays/tables a case file or --set value may have (a case needs 4)
MAX_DEPTH = 16


def _check_depth(value: Any, source: str, where: str = "", depth: int = 0) -> None:
    if depth > MAX_DEPTH:
        raise CaseError(f"{source}: {where or 'a value'} is nested more than {MAX_DEPTH} levels deep; "
                        "a case file needs at most 4")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_depth(v, source, f"{where}.{k}" if where else str(k), depth + 1)
    elif isinstance(value, list):
        for v in value:
            _check_depth(v, source, where, depth + 1)


def _read(case: str | Path) -> tuple[str, str, Path]:
    p = Path(case)
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise CaseError(f"{p}: case file not found" if not p.is_dir() else f"{p}: is a folder, not a case file")
        try:
            # utf-8-sig: a byte-order mark (Windows editors write one) is not part of the TOML
            return p.read_bytes().decode("utf-8-sig"), str(p), p.resolve().parent
        except UnicodeDecodeError as exc:
            raise CaseError(f"{p}: not UTF-8 text (byte {exc.start}); save the case file as UTF-8") from None
        except OSError as exc:
            raise CaseError(f"{p}: cannot read it ({exc.strerror or exc})") from None
    name = str(case)
    res = resources.files("membrane_core.cases") / f"{name}.toml"
    if not res.is_file():
        known = list(builtin_cases())
        hint = difflib.get_close_matches(name, known, n=1)
        tail = f"; did you mean {hint[0]!r}?" if hint else f"; built-in cases: {', '.join(known)}"
        raise CaseError(f"{name!r} is neither a case file nor a built-in case{tail}")
    return res.read_text(), f"{name}.toml", Path.cwd()


def parse_value(text: str) -> Any:
    """Parse an override value the way TOML would (numbers, booleans, lists, quoted
    strings); anything else is taken as a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise CaseError(f"--set value {text[:40]!r}...: nested too deeply (at most {MAX_DEPTH} levels)") from None


def apply_override(data: dict, item: str, source: str = "--set") -> None:
    """Apply one KEY=VALUE override in place. KEY is a dotted path; integer parts index
    arrays of tables (restraint.0.displacement)."""
    if "=" not in item:
        raise CaseError(f"--set {item!r}: expected KEY=VALUE, e.g. --set flow.alpha_deg=5")
    key, value = item.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise CaseError(f"--set {item!r}: empty part in key {key!r}")
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise CaseError(f"--set {key}: {where!r} must index 0..{len(node) - 1}")
            node = node[int(part)]
        elif isinstance(node, dict):
            if part.isdigit():
                raise CaseError(f"--set {key}: {'.'.join(parts[:depth]) or 'the case'!r} is a table, not an array "
                                f"of tables, so it has no entry {part}")
            if part not in node:
                if depth + 1 < len(parts) - 1 and parts[depth + 1].isdigit():
                    raise CaseError(f"--set {key}: the case has no [[{where}]] entries; --set changes entries "
                                    f"that exist, so add [[{where}]] to the case file")
                node[part] = {}
            node = node[part]
        else:
            raise CaseError(f"--set {key}: {'.'.join(parts[:depth])!r} is a value, not a table")
        if not isinstance(node, (dict, list)):
            raise CaseError(f"--set {key}: {where!r} is a value, not a table")
    last = parts[-1]
    parsed = parse_value(value.strip())
    _check_depth(parsed, f"--set {key}", "the value", len(parts))
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise CaseError(f"--set {key}: index must be 0..{len(node) - 1}")
        node[int(last)] = parsed
    else:
        node[last] = parsed


def _unknown(source: str, where: str, key: str, allowed) -> CaseError:
    hint = difflib.get_close_matches(key, list(allowed), n=1)
    tail = f"; did you mean {hint[0]!r}?" if hint else f"; allowed: {', '.join(sorted(allowed))}"
    return CaseError(f"{source}: unknown key {key!r} in {where}{tail}")


def _check(source: str, where: str, key: str, kind: str, v: Any) -> Any:
    bad = CaseError(f"{source}: {where}.{key} = {v!r} is not {_KIND_TEXT[kind]}")
    is_num = isinstance(v, (int, float)) and not isinstance(v, bool)
    if kind in ("num", "pos", "nonneg"):
        if not is_num or not math.isfinite(v):
            raise bad
        if (kind == "pos" and v <= 0) or (kind == "nonneg" and v < 0):
            raise bad
        return float(v)
    if kind in ("int", "posint"):
        if not isinstance(v, int) or isinstance(v, bool) or (kind == "posint" and v < 1):
            raise bad
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise bad
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise bad
        return v
    if kind == "vec3":
        if not (isinstance(v, list) and len(v) == 3 and all(_finite(t) for t in v)):
            raise bad
        return tuple(float(t) for t in v)
    if kind == "points":
        if not (isinstance(v, list) and v and all(isinstance(p, list) and len(p) == 3
                                                   and all(_finite(t) for t in p) for p in v)):
            raise bad
        return tuple(tuple(float(t) for t in p) for p in v)
    if kind == "ints":
        if not (isinstance(v, list) and v and all(isinstance(t, int) and not isinstance(t, bool) and t > 0
                                                   for t in v)):
            raise bad
        return tuple(v)
    if kind == "table":
        if not isinstance(v, dict):
            raise bad
        return v
    raise AssertionError(kind)


def _finite(t) -> bool:
    return isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)


_KIND_TEXT = {
    "num": "a finite number", "pos": "a positive number", "nonneg": "a non-negative number",
    "int": "an integer", "posint": "a positive integer", "bool": "true or false", "str": "a string",
    "vec3": "a vector [x, y, z] of finite numbers", "points": "a list of points [[x, y, z], ...]",
    "ints": "a list of positive integers", "table": "a table",
}


def _table(data: Mapping, name: str, source: str) -> dict[str, Any]:
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        raise CaseError(f"{source}: [{name}] must be a table")
    schema = _TABLES[name]
    out = {}
    for k, v in raw.items():
        if k not in schema:
            raise _unknown(source, f"[{name}]", k, schema)
        out[k] = _check(source, f"[{name}]", k, schema[k], v)
    return out


def parse_case(data: Mapping[str, Any], source: str = "<case>", base_dir: Path | None = None) -> Case:
    """Validate TOML data against the schema and build a Case (version 2, a rig: io/rig.py)."""
    if data.get("version") == 2 and not isinstance(data.get("version"), bool):
        from .rig import parse_rig
        return parse_rig(data, source, base_dir)
    allowed = set(_TOP) | set(_TABLES) | set(_ARRAYS) | {"sets", "viscous", "design", "batten"}
    for k in data:
        if k not in allowed:
            raise _unknown(source, "the top level", k, allowed)
    top = {k: _check(source, "case", k, kind, data[k]) for k, kind in _TOP.items() if k in data}
    if top.get("version", 1) != 1:
        raise CaseError(f"{source}: version = {top['version']} is not supported (this program reads versions 1 "
                        "and 2)")
    frame = top.get("frame", "wing")
    if frame not in ("wing", "boat"):
        raise CaseError(f"{source}: frame = {frame!r}; use 'wing' or 'boat'")

    mesh_t = _table(data, "mesh", source)
    if "file" in mesh_t and "generator" in mesh_t:
        raise CaseError(f"{source}: [mesh] give either generator or file, not both")
    if "file" in mesh_t:
        mesh = MeshSpec(generator=None, file=Path(mesh_t.pop("file")), **{
            k: v for k, v in mesh_t.items() if k not in ("corners", "divisions")})
    else:
        gen = mesh_t.get("generator", "quad")
        if gen not in ("quad", "triangle"):
            raise CaseError(f"{source}: [mesh] generator = {gen!r}; use 'quad', 'triangle' or give file")
        need = 4 if gen == "quad" else 3
        if "corners" not in mesh_t:
            raise CaseError(f"{source}: [mesh] needs corners ({need} points) or file")
        if len(mesh_t["corners"]) != need:
            raise CaseError(f"{source}: [mesh] generator {gen!r} needs {need} corners, got {len(mesh_t['corners'])}")
        if len(mesh_t.get("divisions", (1, 1))) > 2:
            raise CaseError(f"{source}: [mesh] divisions must be [N] or [N, M]")
        mesh = MeshSpec(**mesh_t)
    for key, choices in (("grading", ("uniform", "cosine")), ("span_grading", ("uniform", "cosine")),
                         ("layout", ("uniform", "structured"))):
        v = getattr(mesh, key)
        if v is not None and v not in choices:
            raise CaseError(f"{source}: [mesh] {key} = {v!r}; use one of {', '.join(choices)}")

    sets_raw = data.get("sets", {})
    if not isinstance(sets_raw, dict):
        raise CaseError(f"{source}: [sets] must be a table of name = {{ selector = ... }}")
    sets = {}
    for name, spec in sets_raw.items():
        if not isinstance(spec, dict):
            raise CaseError(f"{source}: [sets] {name} must be an inline table, e.g. {{ nearest = [0, 0, 0] }}")
        for k in spec:
            if k not in _SET_KEYS:
                raise _unknown(source, f"[sets] {name}", k, _SET_KEYS)
        if "tol" in spec:
            _check(source, f"[sets] {name}", "tol", "pos", spec["tol"])
        sets[name] = dict(spec)

    aero_t = _table(data, "aero", source)
    aero_t.pop("pressure_method", None)
    sym = aero_t.get("symmetry")
    if sym is not None and sym.replace(" ", "") not in ("y=0", "z=0", "x=0"):
        raise CaseError(f"{source}: [aero] symmetry = {sym!r}; use 'y=0' (other planes: 'x=0', 'z=0')")
    kind = aero_t.get("lattice", AeroSpec.lattice)
    if kind not in ("quarter-chord", "swept", "paper"):
        raise CaseError(f"{source}: [aero] lattice = {kind!r}; use 'quarter-chord' (the default), 'swept' "
                        f"(swept and pointed planforms) or 'paper'")
    if aero_t.get("wake", "straight") not in ("straight", "relaxed"):
        raise CaseError(f"{source}: [aero] wake = {aero_t['wake']!r}; use 'straight' (the default) or 'relaxed'")
    aero = AeroSpec(**aero_t)

    flow_t = _table(data, "flow", source)
    flow = FlowSpec(**flow_t)
    if abs(flow.heel_deg) >= MAX_HEEL_DEG:
        raise CaseError(f"{source}: [flow] heel_deg = {flow.heel_deg:g} puts the mast at or below the water; "
                        f"use -{MAX_HEEL_DEG:g} < heel_deg < {MAX_HEEL_DEG:g}")
    if frame == "boat" and flow.aws is None and flow.tws is None:
        raise CaseError(f"{source}: a boat-frame case needs [flow] aws (apparent) or tws (true wind)")

    mat_t = _table(data, "material", source)
    if "orthotropic" in mat_t:
        mat_t["orthotropic"] = _orthotropic(mat_t, source)
    if mat_t.get("thickness") is not None and mat_t["thickness"] <= 0:
        raise CaseError(f"{source}: [material] thickness = {mat_t['thickness']} must be positive")
    if "nu" in mat_t and not -1.0 < mat_t["nu"] <= 0.5:
        raise CaseError(f"{source}: [material] nu = {mat_t['nu']!r} is outside -1 < nu <= 0.5 (0.5 is "
                        "incompressible); give a Poisson ratio in that range")
    given = [k for k in ("Ed", "E", "aeroelastic_number") if mat_t.get(k) is not None]
    if len(given) > 1:
        raise CaseError(f"{source}: [material] gives {' and '.join(given)}; give one stiffness: Ed (N/m), "
                        f"E with thickness, or aeroelastic_number")
    material = MaterialSpec(**mat_t)

    restraints = tuple(_array_entry(data, "restraint", i, e, source, RestraintSpec)
                       for i, e in enumerate(_array(data, "restraint", source)))
    _unique_names(source, "restraint", restraints)
    for i, r in enumerate(restraints):
        where = f"{source}: [[restraint]] {i} (set {r.set!r})"
        if r.type not in RESTRAINT_TYPES:
            raise CaseError(f"{where}: type {r.type!r}; use one of {', '.join(RESTRAINT_TYPES)}")
        needs = {"slide_line": "direction", "slide_plane": "normal", "displacement": "displacement",
                 "force": "force"}.get(r.type)
        if needs and getattr(r, needs) is None:
            raise CaseError(f"{where}: type {r.type!r} needs {needs} = [x, y, z]")
        if r.bend is not None and r.type != "slide_line":
            raise CaseError(f"{where}: bend = [...] bends a slide_line (a mast); type {r.type!r} has none")
    cables = tuple(_array_entry(data, "cable", i, e, source, CableSpec)
                   for i, e in enumerate(_array(data, "cable", source)))
    _unique_names(source, "cable", cables)
    load = LoadSpec(**_table(data, "load", source))
    solver = SolverSpec(**_table(data, "solver", source))
    if solver.aero_stiffness not in AERO_STIFFNESS:
        raise CaseError(f"{source}: [solver] aero_stiffness = {solver.aero_stiffness!r}; "
                        f"use one of {', '.join(AERO_STIFFNESS)}")
    if solver.sequencing not in SEQUENCING:
        raise CaseError(f"{source}: [solver] sequencing = {solver.sequencing!r}; use one of {', '.join(SEQUENCING)}")
    return Case(name=top.get("name", Path(source).stem), frame=frame, description=top.get("description", ""),
                mesh=mesh, sets=sets, aero=aero, flow=flow, material=material, restraints=restraints,
                cables=cables, load=load, solver=solver, source=source,
                base_dir=base_dir or Path.cwd(), raw=copy.deepcopy(dict(data)),
                reinforcements=_reinforcements(data, source),
                viscous=parse_viscous(data.get("viscous"), f"{source}: [viscous]", CaseError),
                design=parse_design(data.get("design"), f"{source}: [design]", CaseError, mesh.file is not None),
                battens=parse_battens(data.get("batten"), source, CaseError))




def _reinforcements(data: Mapping, source: str) -> tuple[ReinforcementSpec, ...]:
    """[[reinforcement]] entries: set required, and a factor or a bending stiffness."""
    out = tuple(_array_entry(data, "reinforcement", i, e, source, ReinforcementSpec)
                for i, e in enumerate(_array(data, "reinforcement", source)))
    for i, r in enumerate(out):
        if "factor" not in _array(data, "reinforcement", source)[i] and r.bending == 0:
            raise CaseError(f"{source}: [[reinforcement]] {i} (set {r.set!r}) needs factor (a stiffness "
                            "multiplier) or bending (N m), or both")
    return out


def _orthotropic(mat_t: dict, source: str) -> dict:
    """The checked [material.orthotropic] table. Its moduli need a stated unit: with a
    thickness (m) they are Pa; with units = "N/m" they are stress resultants. A second
    stiffness (E, Ed, aeroelastic_number, nu) beside it would be ignored, so it is refused."""
    o = dict(mat_t["orthotropic"])
    for k, v in o.items():
        if k not in _ORTHO:
            raise _unknown(source, "[material.orthotropic]", k, _ORTHO)
        o[k] = _check(source, "[material.orthotropic]", k, _ORTHO[k], v)
    missing = [k for k in ("E1", "E2", "nu12", "G12") if k not in o]
    if missing:
        raise CaseError(f"{source}: [material.orthotropic] needs {', '.join(missing)}")
    other = [k for k in ("E", "Ed", "aeroelastic_number", "nu") if mat_t.get(k) is not None]
    if other:
        raise CaseError(f"{source}: [material] gives {' and '.join(other)} as well as orthotropic, which would be "
                        "ignored; an orthotropic sheet takes its stiffness from E1, E2, nu12, G12 only")
    thickness = o.get("thickness", mat_t.get("thickness"))
    units = o.pop("units", None)
    if units not in (None, "Pa", "N/m"):
        raise CaseError(f"{source}: [material.orthotropic] units = {units!r}; use 'Pa' (with thickness) or 'N/m'")
    if units == "N/m" and thickness is not None:
        raise CaseError(f"{source}: [material.orthotropic] units = 'N/m' with a thickness; moduli with a thickness "
                        "are in Pa: drop one of the two")
    if units != "N/m" and thickness is None:
        raise CaseError(f"{source}: [material.orthotropic] has no thickness, so E1, E2 and G12 would be read as "
                        "N/m; give thickness (m, moduli in Pa) or units = \"N/m\" (moduli times thickness)")
    return o


def _unique_names(source: str, table: str, entries) -> None:
    """Each restraint/cable reports under its name (default: its set); two under one name
    would add their reactions or tensions together."""
    seen: dict[str, int] = {}
    for i, e in enumerate(entries):
        name = e.name or e.set
        if name in seen:
            raise CaseError(f"{source}: [[{table}]] {seen[name]} and {i} both report as {name!r}; give each a "
                            "distinct name = \"...\"")
        seen[name] = i


def _array(data: Mapping, name: str, source: str) -> list:
    v = data.get(name, [])
    if isinstance(v, dict):
        raise CaseError(f"{source}: write [[{name}]] (an array of tables), not [{name}]")
    if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
        raise CaseError(f"{source}: [[{name}]] must be an array of tables")
    return v


def _array_entry(data, name, i, entry, source, cls):
    schema = _ARRAYS[name]
    out = {}
    for k, v in entry.items():
        if k not in schema:
            raise _unknown(source, f"[[{name}]] {i}", k, schema)
        out[k] = _check(source, f"[[{name}]] {i}", k, schema[k], v)
    for req in ("set",) + {"restraint": ("type",), "reinforcement": ()}.get(name, ("EA",)):
        if req not in out:
            raise CaseError(f"{source}: [[{name}]] {i} needs {req} = ...")
    return cls(**out)


def build_mesh(case: Case):
    """The case's mesh with its named sets (generator sets, then [sets] in file order).
    Refuses (CaseError) a mesh whose solve would not fit the memory limit, before
    generating it, and restraints that contradict each other at a node."""
    from .memory import check_memory, estimated_elements
    from .mesh import MeshError, planform
    from .meshfile import read_mesh
    from .selectors import select

    if case.sails:
        from .rigmesh import rig_mesh
        return rig_mesh(case)
    ms = case.mesh
    try:
        if ms.file is not None:
            path = ms.file if ms.file.is_absolute() else case.base_dir / ms.file
            mesh = read_mesh(_shipped(case, path))
        else:
            check_memory(case, estimated_elements(ms))
            mesh = planform(ms.corners, ms.divisions, grading=ms.grading, span_grading=ms.span_grading,
                            layout=ms.layout, camber=ms.camber, twist_deg=ms.twist_deg)
            if case.design is not None:
                mesh = _designed(case, mesh)
        check_memory(case, mesh.n_elements)
        known = dict(mesh.node_sets)
        for name, spec in case.sets.items():
            known[name] = select(mesh, name, spec, known)
        mesh = mesh.with_sets(known)
    except MeshError as exc:
        raise CaseError(f"{case.source}: {exc}") from None
    check_restraints(case, mesh)
    return mesh


def _designed(case: Case, mesh):
    from .design import apply_design
    from .meshfile import read_mesh

    def mould(name: Path):
        return read_mesh(_shipped_file(case, name))
    return apply_design(mesh, case.mesh.corners, case.design, mould, source=f"{case.source}: [design]",
                        frame=case.frame)


def _shipped_file(case: Case, name: Path) -> Path:
    path = name if name.is_absolute() else case.base_dir / name
    return _shipped(case, path, name)


def _shipped(case: Case, path: Path, name: Path | None = None) -> Path:
    """The mesh file to read: `path` itself, unless the case came with the file's bytes
    (a sweep task) and this machine has another file there or none; then a private copy
    of the shipped bytes, in a cache folder named by their hash."""
    data = case.files.get(str(case.mesh.file if name is None else name))
    if data is None:
        return path
    try:
        if path.is_file() and path.read_bytes() == data:
            return path
    except OSError:
        pass
    import hashlib
    import tempfile

    folder = Path(tempfile.gettempdir()) / "membrane-wing-files" / hashlib.sha256(data).hexdigest()[:16]
    copy_ = folder / path.name
    if not copy_.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{path.name}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, copy_)
    return copy_


# ----------------------------------------------------------------------------- restraints
def check_restraints(case: Case, mesh) -> None:
    """Refuse restraints that contradict each other at a node: a node in a fixed set and in
    a displacement set (it would move), or a force on a node that a fixed or displacement
    restraint holds (the force would vanish into the reaction). Sets not in the mesh are
    left for the structural model to report."""
    obj = case.mesh.file is not None and case.mesh.file.suffix.lower() == ".obj"

    def node(i: int) -> str:
        return f"node {i}" + (f" (OBJ vertex {i + 1})" if obj else "")

    def what(k: int) -> str:
        r = case.restraints[k]
        return f"[[restraint]] {k} ({r.type} on set {r.set!r})"

    held: dict[int, int] = {}      # node -> first restraint holding all three directions
    for k, r in enumerate(case.restraints):
        if r.type in ("fixed", "displacement") and r.set in mesh.node_sets:
            for i in mesh.node_sets[r.set].tolist():
                j = held.setdefault(i, k)
                other = case.restraints[j]
                if j != k and {other.type, r.type} == {"fixed", "displacement"}:
                    raise CaseError(f"{case.source}: {node(i)} is in {what(j)} and in {what(k)}: a node cannot "
                                    "be fixed and displaced at once; take it out of one set")
    for k, r in enumerate(case.restraints):
        if r.type == "force" and r.set in mesh.node_sets:
            for i in mesh.node_sets[r.set].tolist():
                if i in held:
                    raise CaseError(f"{case.source}: {node(i)} is in {what(k)} and in {what(held[i])}, which "
                                    "holds it, so the force would go into the reaction; take it out of one set")


def reference_values(case: Case, mesh) -> tuple[float, float]:
    """(reference area m^2, reference chord m): from [aero] or the mesh's projected
    planform (projection on the plane normal to the mean element normal) and its largest
    chord along the onset direction. A rig: the sum of its sails' areas and the largest
    sail chord (io/rigmesh.py)."""
    if case.sails:
        from .rigmesh import rig_reference
        return rig_reference(case, mesh)
    n = (mesh.normals * mesh.areas[:, None]).sum(axis=0)
    n_hat = n / np.linalg.norm(n)
    area = case.aero.reference_area or float(abs((mesh.normals @ n_hat) * mesh.areas).sum())
    chord = case.aero.reference_chord
    if chord is None and case.mesh.corners:
        c = np.asarray(case.mesh.corners)
        c = np.vstack([c, c[2]]) if len(c) == 3 else c
        chord = float(max(np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[3])))
    if chord is None:
        # the largest distance from a leading-edge node (any boundary node when the mesh
        # names no leading edge, as a mesh file) to its nearest trailing-edge node
        le = mesh.nodes[mesh.node_sets.get("leading_edge", mesh.boundary_nodes)]
        te_set = mesh.node_sets.get(case.aero.trailing_edge, mesh.node_sets.get("trailing_edge"))
        if te_set is not None:
            te = mesh.nodes[te_set]
            chord = float(np.max(np.linalg.norm(le[:, None, :] - te[None, :, :], axis=2).min(axis=1)))
        if not chord or not math.isfinite(chord):
            raise CaseError(f"{case.source}: cannot tell the reference chord from the mesh (no leading and "
                            "trailing edge to measure); give [aero] reference_chord = ... (m)")
    return float(area), float(chord)
