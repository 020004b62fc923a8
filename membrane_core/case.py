"""Case files (TOML, version 1): schema, strict parsing, --set overrides, built-in cases.

Every user-facing mistake becomes a CaseError whose message names the file and key and
says what to do; the CLI prints it on one line and exits with status 2.
"""
from __future__ import annotations

import copy
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np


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
             "reference_area": "pos", "reference_chord": "pos", "pressure_method": "str"},
    "flow": {"speed": "nonneg", "alpha_deg": "num", "beta_deg": "num", "rho": "pos",
             "aws": "nonneg", "awa_deg": "num", "heel_deg": "num", "tws": "nonneg", "twa_deg": "num",
             "boat_speed": "nonneg", "reference_height": "pos", "gradient_exponent": "nonneg"},
    "material": {"E": "pos", "nu": "num", "thickness": "num", "Ed": "pos", "aeroelastic_number": "pos",
                 "wrinkling": "bool", "prestress": "nonneg", "orthotropic": "table"},
    "load": {"pressure": "num"},
    "solver": {"tolerance": "pos", "max_iterations": "posint", "aero_stiffness": "str",
               "load_steps": "posint", "line_search": "bool"},
}
_ARRAYS: dict[str, dict[str, str]] = {
    "restraint": {"set": "str", "type": "str", "direction": "vec3", "normal": "vec3",
                  "displacement": "vec3", "force": "vec3", "name": "str", "radius": "nonneg"},
    "reinforcement": {"set": "str", "factor": "pos", "radius": "nonneg", "name": "str"},
    "cable": {"set": "str", "EA": "pos", "prestress": "nonneg", "rest_length_factor": "pos", "name": "str"},
}
_ORTHO = {"E1": "pos", "E2": "pos", "nu12": "num", "G12": "pos", "fibre_direction": "vec3", "thickness": "pos"}
_SET_KEYS = {"nearest", "line", "box", "boundary", "nodes", "path", "union", "tol"}
RESTRAINT_TYPES = ("fixed", "slide_line", "slide_plane", "displacement", "force")
AERO_STIFFNESS = ("none", "follower", "full")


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


@dataclass(frozen=True)
class ReinforcementSpec:
    """A patch of sail cloth `factor` times as stiff: the elements whose centroid lies within
    `radius` m of the set's nodes (radius 0: the elements touching the set)."""
    set: str
    factor: float
    radius: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class CableSpec:
    set: str
    EA: float
    prestress: float = 0.0
    rest_length_factor: float = 1.0
    name: str = ""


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
    reinforcements: tuple[ReinforcementSpec, ...] = ()


# ----------------------------------------------------------------------------- loading

def builtin_cases() -> dict[str, str]:
    """Built-in case names -> one-line description."""
    out = {}
    for entry in sorted(resources.files("membrane_core.cases").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = str(data.get("description", ""))
    return out


def load_case(case: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Case:
    """Load a case file path or a built-in case name, apply KEY=VALUE overrides, validate."""
    text, source, base = _read(case)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: not valid TOML ({exc})") from None
    for item in overrides:
        apply_override(data, item, source)
        _replace_stiffness(data, item)
    return parse_case(data, source=source, base_dir=base)


# one membrane stiffness at a time: Ed (N/m), E with thickness, or the aeroelastic number
_STIFFNESS_KEYS = {"Ed": ("E", "thickness", "aeroelastic_number"), "E": ("Ed", "aeroelastic_number"),
                   "aeroelastic_number": ("Ed", "E", "thickness")}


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


def _read(case: str | Path) -> tuple[str, str, Path]:
    p = Path(case)
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise CaseError(f"{p}: case file not found")
        try:
            return p.read_text(), str(p), p.resolve().parent
        except (OSError, UnicodeDecodeError) as exc:
            raise CaseError(f"{p}: cannot read it ({exc})") from None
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
            if part not in node:
                node[part] = {}
            node = node[part]
        else:
            raise CaseError(f"--set {key}: {'.'.join(parts[:depth])!r} is a value, not a table")
        if not isinstance(node, (dict, list)):
            raise CaseError(f"--set {key}: {where!r} is a value, not a table")
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise CaseError(f"--set {key}: index must be 0..{len(node) - 1}")
        node[int(last)] = parse_value(value.strip())
    else:
        node[last] = parse_value(value.strip())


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
    """Validate TOML data against the schema and build a Case."""
    allowed = set(_TOP) | set(_TABLES) | set(_ARRAYS) | {"sets"}
    for k in data:
        if k not in allowed:
            raise _unknown(source, "the top level", k, allowed)
    top = {k: _check(source, "case", k, kind, data[k]) for k, kind in _TOP.items() if k in data}
    if top.get("version", 1) != 1:
        raise CaseError(f"{source}: version = {top['version']} is not supported (this program reads version 1)")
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
    aero = AeroSpec(**aero_t)

    flow_t = _table(data, "flow", source)
    flow = FlowSpec(**flow_t)
    if frame == "boat" and flow.aws is None and flow.tws is None:
        raise CaseError(f"{source}: a boat-frame case needs [flow] aws (apparent) or tws (true wind)")

    mat_t = _table(data, "material", source)
    if "orthotropic" in mat_t:
        o = mat_t["orthotropic"]
        for k, v in o.items():
            if k not in _ORTHO:
                raise _unknown(source, "[material.orthotropic]", k, _ORTHO)
            o[k] = _check(source, "[material.orthotropic]", k, _ORTHO[k], v)
        missing = [k for k in ("E1", "E2", "nu12", "G12") if k not in o]
        if missing:
            raise CaseError(f"{source}: [material.orthotropic] needs {', '.join(missing)}")
    if mat_t.get("thickness") is not None and mat_t["thickness"] <= 0:
        raise CaseError(f"{source}: [material] thickness = {mat_t['thickness']} must be positive")
    given = [k for k in ("Ed", "E", "aeroelastic_number") if mat_t.get(k) is not None]
    if len(given) > 1:
        raise CaseError(f"{source}: [material] gives {' and '.join(given)}; give one stiffness: Ed (N/m), "
                        f"E with thickness, or aeroelastic_number")
    material = MaterialSpec(**mat_t)

    restraints = tuple(_array_entry(data, "restraint", i, e, source, RestraintSpec)
                       for i, e in enumerate(_array(data, "restraint", source)))
    for i, r in enumerate(restraints):
        where = f"{source}: [[restraint]] {i} (set {r.set!r})"
        if r.type not in RESTRAINT_TYPES:
            raise CaseError(f"{where}: type {r.type!r}; use one of {', '.join(RESTRAINT_TYPES)}")
        needs = {"slide_line": "direction", "slide_plane": "normal", "displacement": "displacement",
                 "force": "force"}.get(r.type)
        if needs and getattr(r, needs) is None:
            raise CaseError(f"{where}: type {r.type!r} needs {needs} = [x, y, z]")
    cables = tuple(_array_entry(data, "cable", i, e, source, CableSpec)
                   for i, e in enumerate(_array(data, "cable", source)))
    load = LoadSpec(**_table(data, "load", source))
    solver = SolverSpec(**_table(data, "solver", source))
    if solver.aero_stiffness not in AERO_STIFFNESS:
        raise CaseError(f"{source}: [solver] aero_stiffness = {solver.aero_stiffness!r}; "
                        f"use one of {', '.join(AERO_STIFFNESS)}")
    return Case(name=top.get("name", Path(source).stem), frame=frame, description=top.get("description", ""),
                mesh=mesh, sets=sets, aero=aero, flow=flow, material=material, restraints=restraints,
                cables=cables, load=load, solver=solver, source=source,
                base_dir=base_dir or Path.cwd(), raw=copy.deepcopy(dict(data)),
                reinforcements=_reinforcements(data, source))


def _reinforcements(data: Mapping, source: str) -> tuple[ReinforcementSpec, ...]:
    """[[reinforcement]] entries: set and factor required."""
    return tuple(_array_entry(data, "reinforcement", i, e, source, ReinforcementSpec)
                 for i, e in enumerate(_array(data, "reinforcement", source)))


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
    for req in ("set",) + {"restraint": ("type",), "reinforcement": ("factor",)}.get(name, ("EA",)):
        if req not in out:
            raise CaseError(f"{source}: [[{name}]] {i} needs {req} = ...")
    return cls(**out)


def build_mesh(case: Case):
    """The case's mesh with its named sets (generator sets, then [sets] in file order)."""
    from .mesh import MeshError, planform, read_mesh
    from .selectors import select

    ms = case.mesh
    try:
        if ms.file is not None:
            path = ms.file if ms.file.is_absolute() else case.base_dir / ms.file
            mesh = read_mesh(path)
        else:
            mesh = planform(ms.corners, ms.divisions, grading=ms.grading, span_grading=ms.span_grading,
                            layout=ms.layout, camber=ms.camber, twist_deg=ms.twist_deg)
        known = dict(mesh.node_sets)
        for name, spec in case.sets.items():
            known[name] = select(mesh, name, spec, known)
        return mesh.with_sets(known)
    except MeshError as exc:
        raise CaseError(f"{case.source}: {exc}") from None


def reference_values(case: Case, mesh) -> tuple[float, float]:
    """(reference area m^2, reference chord m): from [aero] or the mesh's projected
    planform (projection on the plane normal to the mean element normal) and its largest
    chord along the onset direction."""
    n = (mesh.normals * mesh.areas[:, None]).sum(axis=0)
    n_hat = n / np.linalg.norm(n)
    area = case.aero.reference_area or float(abs((mesh.normals @ n_hat) * mesh.areas).sum())
    chord = case.aero.reference_chord
    if chord is None and case.mesh.corners:
        c = np.asarray(case.mesh.corners)
        c = np.vstack([c, c[2]]) if len(c) == 3 else c
        chord = float(max(np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[3])))
    if chord is None:
        le = mesh.nodes[mesh.node_sets.get("leading_edge", mesh.boundary_nodes)]
        te = mesh.nodes[mesh.node_sets.get("trailing_edge", mesh.boundary_nodes)]
        chord = float(np.max(np.linalg.norm(le[:, None, :] - te[None, :, :], axis=2).min(axis=1)))
    return float(area), float(chord)
