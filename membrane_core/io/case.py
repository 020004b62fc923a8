"""Case files (TOML, version 1; version 2, a rig of several sails: io/rig.py): loading,
--set overrides, built-in cases. The schema is in case_schema.py, the parsing of one sail
in case_parse.py, the mesh a case describes in case_mesh.py.

Every user-facing mistake becomes a CaseError whose message names the file and key and
says what to do; the CLI prints it on one line and exits with status 2.
"""
from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from .case_parse import parse_sail_case
from .case_schema import Case, CaseError
from .rig import parse_rig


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


def parse_case(data: Mapping[str, Any], source: str = "<case>", base_dir: Path | None = None) -> Case:
    """Validate TOML data against the schema and build a Case: version 1 (one sail,
    case_parse.py) or version 2 (a rig, rig.py)."""
    if data.get("version") == 2 and not isinstance(data.get("version"), bool):
        return parse_rig(data, source, base_dir)
    return parse_sail_case(data, source, base_dir)
