"""Strict parsing of a version-1 case (one sail) against the schema (case_schema.py): every
mistake becomes a one-line CaseError naming the file and key and saying what to do.
A version-2 case (a rig) is parsed by rig.py, sail by sail with parse_sail_case; case.py
chooses between them.
"""
from __future__ import annotations

import copy
import difflib
import math
from pathlib import Path
from typing import Any, Mapping

from .battens_spec import parse_battens
from .case_schema import (AERO_STIFFNESS, ARRAY_KEYS, MAX_HEEL_DEG, ORTHOTROPIC_KEYS, RESTRAINT_TYPES, SEQUENCING,
                          SET_KEYS, TABLE_KEYS, TOP_KEYS, AeroSpec, CableSpec, Case, CaseError, FlowSpec, LoadSpec,
                          MaterialSpec, MeshSpec, ReinforcementSpec, RestraintSpec, SolverSpec)
from .design import parse_design
from .viscous_spec import parse_viscous


def unknown_key(source: str, where: str, key: str, allowed) -> CaseError:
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
    return _checked(source, f"[{name}]", raw, TABLE_KEYS[name])


def _checked(source: str, where: str, raw: Mapping, schema: Mapping[str, str]) -> dict[str, Any]:
    """The entries of table `raw` (at `where`), each key known to `schema` and its value of
    the kind the schema gives."""
    out = {}
    for k, v in raw.items():
        if k not in schema:
            raise unknown_key(source, where, k, schema)
        out[k] = _check(source, where, k, schema[k], v)
    return out


def parse_sail_case(data: Mapping[str, Any], source: str = "<case>", base_dir: Path | None = None) -> Case:
    """Validate version-1 TOML data (one sail) against the schema and build a Case."""
    allowed = set(TOP_KEYS) | set(TABLE_KEYS) | set(ARRAY_KEYS) | {"sets", "viscous", "design", "batten"}
    for k in data:
        if k not in allowed:
            raise unknown_key(source, "the top level", k, allowed)
    top = {k: _check(source, "case", k, kind, data[k]) for k, kind in TOP_KEYS.items() if k in data}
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
            if k not in SET_KEYS:
                raise unknown_key(source, f"[sets] {name}", k, SET_KEYS)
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
    o = _checked(source, "[material.orthotropic]", mat_t["orthotropic"], ORTHOTROPIC_KEYS)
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
    out = _checked(source, f"[[{name}]] {i}", entry, ARRAY_KEYS[name])
    for req in ("set",) + {"restraint": ("type",), "reinforcement": ()}.get(name, ("EA",)):
        if req not in out:
            raise CaseError(f"{source}: [[{name}]] {i} needs {req} = ...")
    return cls(**out)
