"""The sweep's files: CSV cells and rows, the CSV written row by row (and widened, and
put in grid order at the end), the header file ``<csv>.sweep.json`` that --resume checks,
and the warm starts saved for --resume (``<csv>.warm/``). docs/sweep.md."""
from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .io.case_schema import CaseError
from .io.case import CaseText
from .io.outputs import one_line

STATUS_COLUMNS = ("status", "reason")
_AXES = ("x", "y", "z")


def _cell(v: Any) -> str:
    """CSV text of a value: floats by repr (shortest round-trip), booleans lower case,
    None / non-finite as an empty cell."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(float(v)) if math.isfinite(v) else ""
    if isinstance(v, int):
        return str(int(v))
    return " ".join(str(v).split())


def flatten_result(data: Mapping[str, Any]) -> dict[str, str]:
    """The scalars of a solve's JSON as CSV cells: vectors -> ``force.x`` ..., reactions ->
    ``reaction.<group>.x`` ..., a rig's sails -> ``sails.<name>.<key>[.x]``, other tables ->
    ``<table>.<key>``; ``status`` and ``reason``
    are left for the end of the row."""
    out: dict[str, str] = {}
    for key, v in data.items():
        if key in STATUS_COLUMNS or key == "strips":     # per-strip values: JSON only
            continue
        if key == "sections":                               # sections.<i>.camber ...
            for i, sec in enumerate(v or ()):
                for k, t in sec.items():
                    out[f"{key}.{i}.{k}"] = _cell(t)
            continue
        if key == "warnings":
            out[key] = _cell("; ".join(v or ()))
        elif key == "reactions":
            for group, f in (v or {}).items():
                for ax, t in zip(_AXES, f or (None,) * 3):
                    out[f"reaction.{group}.{ax}"] = _cell(t)
        elif key == "sails":
            for name, entry in (v or {}).items():       # a rig: sails.<name>.<key>[.x]
                out.update(_nested(f"sails.{name}", entry))
        elif isinstance(v, dict):
            for k, t in v.items():
                out[f"{key}.{k}"] = _cell(t)
        elif isinstance(v, (list, tuple)):
            names = _AXES if len(v) == 3 else [str(i) for i in range(len(v))]
            for ax, t in zip(names, v):
                out[f"{key}.{ax}"] = _cell(t)
        elif key in ("force", "moment") and v is None:
            for ax in _AXES:
                out[f"{key}.{ax}"] = ""
        else:
            out[key] = _cell(v)
    return out


def _nested(prefix: str, v: Any) -> dict[str, str]:
    """A nested table as dotted cells: vectors of 3 by x/y/z, tables by their keys."""
    if isinstance(v, dict):
        out = {}
        for k, t in v.items():
            out.update(_nested(f"{prefix}.{k}", t))
        return out
    if isinstance(v, (list, tuple)):
        names = _AXES if len(v) == 3 else [str(i) for i in range(len(v))]
        return {f"{prefix}.{ax}": _cell(t) for ax, t in zip(names, v)}
    return {prefix: _cell(v)}


def _columns(keys: Sequence[str], rows: Iterable[Mapping[str, str]]) -> list[str]:
    cols = list(keys)
    seen = set(cols) | set(STATUS_COLUMNS)
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols + list(STATUS_COLUMNS)


def _format_rows(columns: Sequence[str], rows: Iterable[Mapping[str, str]], header: bool) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    if header:
        w.writerow(columns)
    for row in rows:
        w.writerow([row.get(c, "") for c in columns])
    return buf.getvalue()


def read_csv(path: str | os.PathLike) -> tuple[list[str], list[dict[str, str]]]:
    """(columns, rows) of a sweep CSV; an incomplete last line (a killed writer) is dropped."""
    text = Path(path).read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    if not text.strip():
        return [], []
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
        rows = [dict(zip(header, r)) for r in reader if len(r) == len(header)]
    except csv.Error as exc:
        raise CaseError(f"--resume: {path} is not a sweep CSV ({exc})") from None
    return header, rows


class _CsvSink:
    """Append rows to the CSV, flushing each; widens the header (rewriting the file) when
    a row brings new columns."""

    def __init__(self, path: Path, keys: Sequence[str], rows: list[dict[str, str]]):
        self.path, self.keys, self.rows = path, list(keys), list(rows)
        self.columns = _columns(self.keys, self.rows)
        self._rewrite(self.rows)

    def _rewrite(self, rows) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(_format_rows(self.columns, rows, header=True))
        os.replace(tmp, self.path)
        self.fh = open(self.path, "a", newline="")

    def add(self, row: dict[str, str]) -> None:
        self.rows.append(row)
        if any(k not in self.columns for k in row):
            self.fh.close()
            self.columns = _columns(self.keys, self.rows)
            self._rewrite(self.rows)
        else:
            self.fh.write(_format_rows(self.columns, [row], header=False))
            self.fh.flush()

    def finish(self, order: Mapping[tuple, int]) -> None:
        """Rewrite the file in grid order (a row per point, the first if repeated)."""
        self.fh.close()
        best: dict[int, dict[str, str]] = {}
        for row in self.rows:
            i = order.get(tuple(row.get(k, "") for k in self.keys))
            if i is not None and i not in best:
                best[i] = row
        rows = [best[i] for i in sorted(best)]
        self.columns = _columns(self.keys, rows)
        self._rewrite(rows)
        self.fh.close()

    def close(self) -> None:
        if not self.fh.closed:
            self.fh.close()


def _header_path(csv_path: Path) -> Path:
    return csv_path.with_name(csv_path.name + ".sweep.json")


def sweep_header(case: CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence], rigid: bool) -> dict:
    """What makes a sweep's rows comparable: the case (source and a hash of its text, and
    of the mesh files it ships), the fixed overrides, the grid and the rigid flag. Stored next to the CSV as
    ``<csv>.sweep.json`` (a side file keeps the CSV a plain table for any reader)."""
    import hashlib

    return {"membrane_wing_sweep": 1, "case": case.source,
            "case_sha256": hashlib.sha256(case.text.encode()).hexdigest(),
            "files_sha256": {k: hashlib.sha256(v).hexdigest() for k, v in sorted(case.files.items())},
            "fixed": [" ".join(o.split()) for o in overrides],
            "grid": {k: [_cell(v) for v in vals] for k, vals in grid.items()}, "rigid": bool(rigid)}


def _check_header(path: Path, header: dict) -> None:
    """--resume only onto the rows of the same sweep."""
    f = _header_path(path)
    try:
        old = json.loads(f.read_text())
    except FileNotFoundError:
        raise CaseError(f"--resume: {path} has no {f.name} (the sweep's case, fixed --set and grid), so its rows "
                        "cannot be checked against this sweep; use another --csv") from None
    except (OSError, ValueError) as exc:
        raise CaseError(f"--resume: {f} is unreadable ({one_line(exc)}); use another --csv") from None
    # the case is compared by its text (the same file reached by another path is the same case)
    what = {"case_sha256": "the case file's contents", "files_sha256": "the mesh files' contents",
            "fixed": "the fixed --set overrides",
            "grid": "the grid", "rigid": "--rigid"}
    for key, text in what.items():
        if old.get(key) != header[key]:
            differs = (f"other {text[4:]}" if key.endswith("sha256") else
                       f"{text} {old.get(key)!r}, this sweep has {header[key]!r}")
            raise CaseError(f"--resume: {path} was written with {differs}; resume with the same case, mesh and "
                            "--set options, or use another --csv")


class _WarmStore:
    """The warm start after the last written point of each chain, next to the CSV
    (``<csv>.warm/<chain>.npz``), so that --resume continues a chain where it stopped with
    the very same starting shape. Removed when the sweep completes."""

    def __init__(self, csv_path: Path):
        self.dir = csv_path.with_name(csv_path.name + ".warm")

    def save(self, line: int, index: int, warm) -> None:
        import numpy as np

        self.dir.mkdir(exist_ok=True)
        tmp = self.dir / f"{line}.tmp.npz"
        warm = tuple(warm or ())
        np.savez(tmp, index=np.int64(index),
                 values=np.array([json.dumps(v) for v, _ in warm], dtype=str),
                 shapes=np.array([np.asarray(x, dtype=float) for _, x in warm]) if warm else np.zeros((0, 0, 3)))
        os.replace(tmp, self.dir / f"{line}.npz")

    def load(self, line: int):
        import numpy as np

        f = self.dir / f"{line}.npz"
        try:
            with np.load(f) as z:
                warm = tuple((json.loads(str(v)), x.copy()) for v, x in zip(z["values"], z["shapes"]))
                return int(z["index"]), None, warm
        except (OSError, KeyError, ValueError):
            return None

    def clear(self) -> None:
        if self.dir.is_dir():
            for f in self.dir.iterdir():
                if f.suffix == ".npz":
                    f.unlink()
            try:
                self.dir.rmdir()
            except OSError:
                pass
