"""Case files version 2: a rig of several sails ([[sail]] tables) sharing one flow.

A version-2 file holds the shared tables of a version-1 file ([aero] without its
trailing edge, [flow], [load], [solver]) and one [[sail]] table per membrane surface with
its own name, [sail.mesh], [sail.sets], [sail.material], [[sail.restraint]],
[[sail.cable]], [[sail.reinforcement]] and trailing edge. Each sail is checked as a
version-1 case of its own (the same keys, kinds and messages), then the rig is composed:

- one Case whose `sails` holds the per-sail Cases in file order;
- its restraints, cables and reinforcements are the sails' own, with set and report
  names prefixed by the sail name (`jib.clew`), so one structural model and one lattice
  of the combined mesh (io/rigmesh.py) solve the whole rig monolithically.
"""
from __future__ import annotations

import copy
import re
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

from .case_parse import parse_sail_case, unknown_key
from .case_schema import Case, CaseError, MeshSpec

#: keys of a [[sail]] table: its own version-1 tables plus a few [aero] keys
SAIL_KEYS = {"name", "description", "trailing_edge", "reference_area", "reference_chord",
             "mesh", "sets", "material", "restraint", "cable", "reinforcement"}
#: top-level keys of a version-2 file
RIG_KEYS = {"name", "frame", "description", "version", "aero", "flow", "load", "solver", "sail"}
#: the combined mesh's union of every sail's trailing edge (io/rigmesh.py)
RIG_TRAILING_EDGE = "trailing_edge"
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
# a triangle that only stands in for a mesh while the shared tables are checked
_PLACEHOLDER_MESH = {"generator": "triangle", "corners": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
                     "divisions": [1]}


def parse_rig(data: Mapping[str, Any], source: str, base_dir: Path | None) -> Case:
    """A version-2 case (TOML data) -> the rig's Case. Raises CaseError (one line)."""
    for k in data:
        if k not in RIG_KEYS:
            if k in SAIL_KEYS:
                raise CaseError(f"{source}: [{k}] at the top level of a version-2 case; in version 2 each sail "
                                f"has its own: write it as [sail.{k}] (or [[sail.{k}]]) under its [[sail]]")
            raise unknown_key(source, "the top level", k, RIG_KEYS)
    aero = dict(data.get("aero", {})) if isinstance(data.get("aero", {}), dict) else data.get("aero")
    if isinstance(aero, dict) and "trailing_edge" in aero:
        raise CaseError(f"{source}: [aero] trailing_edge in a version-2 case; each sail names its own: "
                        "give trailing_edge = \"...\" in its [[sail]] table")
    shared = {k: copy.deepcopy(v) for k, v in data.items() if k not in ("sail", "version")}
    # the shared tables alone, checked once, so that their messages do not name a sail
    base = parse_sail_case({**shared, "mesh": _PLACEHOLDER_MESH}, source=source, base_dir=base_dir)
    sails_raw = data.get("sail")
    if isinstance(sails_raw, dict):
        raise CaseError(f"{source}: write [[sail]] (an array of tables, one per sail), not [sail]")
    if not sails_raw or not isinstance(sails_raw, list) or not all(isinstance(s, dict) for s in sails_raw):
        raise CaseError(f"{source}: a version-2 case needs one [[sail]] table per sail (name, mesh, material, "
                        "restraints)")
    names: dict[str, int] = {}
    sails = []
    for i, raw in enumerate(sails_raw):
        name = _sail_name(raw, i, source, names)
        sails.append(_parse_sail(raw, name, i, shared, source, base_dir))
    for sail in sails:
        _check_foreign_sets(sail, [s.name for s in sails], source)
    return compose(base, tuple(sails), data, source, base_dir)


def _sail_name(raw: Mapping, i: int, source: str, seen: dict[str, int]) -> str:
    if "name" not in raw:
        raise CaseError(f"{source}: [[sail]] {i} needs name = \"...\" (e.g. \"main\", \"jib\")")
    name = raw["name"]
    if not isinstance(name, str) or not _NAME.match(name) or name == RIG_TRAILING_EDGE:
        raise CaseError(f"{source}: [[sail]] {i} name = {name!r}: use letters, digits, '_' or '-', starting "
                        f"with a letter (not {RIG_TRAILING_EDGE!r}); it prefixes the sail's outputs (main.lift)")
    if name in seen:
        raise CaseError(f"{source}: [[sail]] {seen[name]} and {i} are both named {name!r}; give each sail a "
                        "distinct name")
    seen[name] = i
    return name


def _parse_sail(raw: Mapping, name: str, i: int, shared: Mapping, source: str, base_dir: Path | None) -> Case:
    """One [[sail]] table as a version-1 case with the shared tables (its messages start
    with `file: [[sail]] i ('name')`)."""
    where = f"{source}: [[sail]] {i} ({name!r})"
    for k in raw:
        if k not in SAIL_KEYS:
            raise unknown_key(source, f"[[sail]] {i} ({name!r})", k, SAIL_KEYS)
    if "mesh" not in raw:
        raise CaseError(f"{where}: needs [sail.mesh] (generator with corners, or file)")
    mat = raw.get("material", {})
    if isinstance(mat, dict) and "aeroelastic_number" in mat:
        raise CaseError(f"{where}: [material] aeroelastic_number is not available for a sail of a rig (whose "
                        "chord would it use?); give Ed (N/m) or E and thickness")
    v1 = {k: copy.deepcopy(v) for k, v in shared.items()}
    v1["name"] = name
    if "description" in raw:
        v1["description"] = raw["description"]
    aero = dict(v1.get("aero", {}))
    for k in ("trailing_edge", "reference_area", "reference_chord"):
        if k in raw:
            aero[k] = raw[k]
        else:
            aero.pop(k, None)     # a shared reference area/chord is the rig's, not each sail's
    v1["aero"] = aero
    for k in ("mesh", "sets", "material", "restraint", "cable", "reinforcement"):
        if k in raw:
            v1[k] = copy.deepcopy(raw[k])
    return parse_sail_case(v1, source=where, base_dir=base_dir)


def _check_foreign_sets(sail: Case, names: list[str], source: str) -> None:
    """A restraint, cable or reinforcement may only name its own sail's sets; `jib.clew` in
    the main's table is refused with a message saying where it belongs."""
    own = set(sail.sets)
    for table, entries in (("restraint", sail.restraints), ("cable", sail.cables),
                           ("reinforcement", sail.reinforcements)):
        for k, e in enumerate(entries):
            head = e.set.split(".", 1)[0]
            if "." in e.set and head in names and e.set not in own:
                raise CaseError(f"{source}: [[sail]] {sail.name!r} [[{table}]] {k} names set {e.set!r} of sail "
                                f"{head!r}; a sail's {table}s act on its own sets: move it to the [[sail]] "
                                f"named {head!r} as set = {e.set.split('.', 1)[1]!r}")


def _prefixed(entries, sail: str):
    return tuple(replace(e, set=f"{sail}.{e.set}", name=f"{sail}.{e.name or e.set}") for e in entries)


def compose(base: Case, sails: tuple[Case, ...], data: Mapping, source: str, base_dir: Path | None) -> Case:
    """The rig's Case: shared tables from `base`, the sails' restraints, cables and
    reinforcements prefixed with the sail names, the union trailing edge."""
    wrinkling = {s.material.wrinkling for s in sails}
    if len(wrinkling) > 1:
        raise CaseError(f"{source}: some sails have [material] wrinkling = true and others false; the rig's "
                        "membrane model takes one wrinkling setting: give the same in every sail")
    kinds = {bool(s.material.orthotropic) for s in sails}
    if len(kinds) > 1:
        raise CaseError(f"{source}: some sails are orthotropic and others isotropic; the rig's membrane model "
                        "takes one kind: give every sail an orthotropic table (E1 = E2 for an isotropic cloth)")
    restraints = sum((_prefixed(s.restraints, s.name) for s in sails), ())
    cables = sum((_prefixed(s.cables, s.name) for s in sails), ())
    reinforcements = sum((_prefixed(s.reinforcements, s.name) for s in sails), ())
    return replace(base, mesh=MeshSpec(generator=None), sets={}, material=sails[0].material,
                   aero=replace(base.aero, trailing_edge=RIG_TRAILING_EDGE), restraints=restraints,
                   cables=cables, reinforcements=reinforcements, sails=sails, raw=copy.deepcopy(dict(data)),
                   base_dir=base_dir or Path.cwd(), name=data.get("name", Path(source).stem))


def with_sails(case: Case, names) -> Case:
    """The rig with only the named sails (file order kept): a sail alone in the same flow,
    to measure what the others do to it."""
    names = list(names)
    unknown = [n for n in names if n not in {s.name for s in case.sails}]
    if unknown or not names:
        raise CaseError(f"{case.source}: no sail named {', '.join(map(repr, unknown)) or '(none given)'}; the "
                        f"rig's sails: {', '.join(s.name for s in case.sails)}")
    data = copy.deepcopy(dict(case.raw))
    data["sail"] = [s for s in data["sail"] if s.get("name") in names]
    return parse_rig(data, case.source, case.base_dir)
