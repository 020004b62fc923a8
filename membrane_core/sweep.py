"""Parameter sweeps: one coupled solve per point of a Cartesian grid, to a CSV (docs/sweep.md).

The grid is the Cartesian product of the swept axes in the order given, the last axis
varying fastest. The points that differ only in the last axis form a *line* (optionally
cut into segments of at most ``segment`` points). Along a line each solve is warm-started
from the solved shape of the previous point; the first point of a line starts from the
unloaded shape. The chain depends only on the grid, so an in-process sweep, a dask sweep
(one chain of dependent tasks per line) and a resumed sweep do the same arithmetic and
write byte-identical CSVs.

Rows are written and flushed as soon as a point is solved (in completion order); when the
sweep ends the file is rewritten in grid order. ``resume=True`` keeps the rows already in
the CSV and solves the rest; a partly solved chain continues from the warm start saved
after its last written point (``<csv>.warm/``, removed when the sweep completes), or is
re-solved from its start when none was saved (only the missing rows are added).
"""
from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import math
import os
import sys
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

from .case import CaseError, CaseText, build_mesh, load_case, parse_value
from .mesh import MeshError
from .structure import StructureError

USER_ERRORS = (CaseError, MeshError, StructureError)
#: exit status of a sweep cut short by its dask cluster (workers lost or never there); the
#: rows solved so far are kept and --resume continues
EXIT_CLUSTER_FAILED = 4
#: seconds a dask sweep waits with no worker before it gives up (--worker-timeout)
WORKER_TIMEOUT = 60.0


class ClusterError(RuntimeError):
    """The dask cluster stopped solving (workers died or left); one line."""
MAX_POINTS = 1_000_000
STATUS_COLUMNS = ("status", "reason")
#: Newton iterations a point's predicted start gets before its solve starts afresh
WARM_START_ITERATIONS = 20
_AXES = ("x", "y", "z")

__all__ = ["parse_grid", "run_sweep", "grid_points", "read_csv", "write_vpp_table", "main"]


# ----------------------------------------------------------------------------- grid
def _number(text: str, item: str) -> int | float:
    t = text.strip()
    try:
        v = int(t)
    except ValueError:
        try:
            v = float(t)
        except ValueError:
            raise CaseError(f"--set {item!r}: {t!r} is not a number") from None
    if not math.isfinite(v):
        raise CaseError(f"--set {item!r}: {t!r} is not a finite number")
    return v


def _range(item: str, text: str) -> list[int | float]:
    parts = text.split(":")
    if len(parts) != 3 or not all(p.strip() for p in parts):
        raise CaseError(f"--set {item!r}: a range is START:STOP:STEP, e.g. flow.alpha_deg=0:10:2")
    start, stop, step = (_number(p, item) for p in parts)
    if step == 0:
        raise CaseError(f"--set {item!r}: STEP must not be zero")
    span = (stop - start) / step
    if span < -1e-9:
        raise CaseError(f"--set {item!r}: STEP {step} does not go from {start} towards {stop}")
    if not span < MAX_POINTS:             # also a step so small that the count overflows
        raise CaseError(f"--set {item!r}: {span:.3g} values is too many (at most {MAX_POINTS})")
    n = int(math.floor(span + 1e-9)) + 1   # inclusive stop, with float tolerance
    if n > MAX_POINTS:
        raise CaseError(f"--set {item!r}: {n} values is too many (at most {MAX_POINTS})")
    if all(isinstance(v, int) for v in (start, stop, step)):
        return [start + i * step for i in range(n)]
    # start + i * step (no accumulation), cleaned of representation noise: 0.1 * 3 -> 0.3
    return [float(f"{start + i * step:.12g}") for i in range(n)]


def parse_grid(items: Iterable[str]) -> dict[str, list]:
    """Parse ``KEY=START:STOP:STEP`` (inclusive stop, float tolerance 1e-9 of a step) and
    ``KEY=v1,v2,v3`` items into an ordered ``{dotted key: [values]}``. Integer bounds give
    integers; list values are read like case-file values (numbers, booleans, strings).
    Raises CaseError with a one-line message on bad input."""
    grid: dict[str, list] = {}
    for item in items:
        if "=" not in item:
            raise CaseError(f"--set {item!r}: expected KEY=START:STOP:STEP or KEY=v1,v2,...")
        key, value = (s.strip() for s in item.split("=", 1))
        if not key or not all(key.split(".")):
            raise CaseError(f"--set {item!r}: bad key {key!r}")
        if key in grid:
            raise CaseError(f"--set {item!r}: {key} is swept twice")
        if not value:
            raise CaseError(f"--set {item!r}: no values")
        if ":" in value:
            values = _range(item, value)
        else:
            parts = [p.strip() for p in value.split(",")]
            if parts and parts[-1] == "" and len(parts) > 1:
                parts = parts[:-1]      # "KEY=5," is a one-value sweep
            if not all(parts):
                raise CaseError(f"--set {item!r}: empty value in the list")
            values = []
            for p in parts:
                v = parse_value(p)
                if isinstance(v, (list, dict)):
                    raise CaseError(f"--set {item!r}: a swept value must be a scalar, got {p!r}")
                if isinstance(v, float) and not math.isfinite(v):
                    raise CaseError(f"--set {item!r}: {p!r} is not a finite number")
                values.append(v)
            if len(set(map(_cell, values))) != len(values):
                raise CaseError(f"--set {item!r}: repeated value")
        grid[key] = values
    return grid


def is_sweep_item(item: str) -> bool:
    """True when a --set item sweeps (``K=a:b:c`` or ``K=a,b``); False for a fixed
    ``K=VALUE`` override (lists like ``mesh.divisions=[6,10]`` and quoted strings are fixed)."""
    if "=" not in item:
        return False
    value = item.split("=", 1)[1].strip()
    if value.startswith(("[", "{", '"', "'")):
        return False
    return ":" in value or "," in value


@dataclass(frozen=True)
class Point:
    index: int                    # position in grid order
    values: tuple                 # one value per swept key
    line: int                     # the warm-start chain it belongs to
    start: bool                   # first point of its chain (cold start)


def grid_points(grid: Mapping[str, Sequence], segment: int | None = None) -> list[Point]:
    """The grid in order (last axis fastest), each point tagged with its warm-start chain."""
    if not grid:
        raise CaseError("sweep: give at least one --set KEY=START:STOP:STEP (or KEY=v1,v2,...)")
    axes = [list(v) for v in grid.values()]
    if any(not a for a in axes):
        raise CaseError("sweep: an axis has no values")
    total = math.prod(len(a) for a in axes)
    if total > MAX_POINTS:
        raise CaseError(f"sweep: {total} points is too many (at most {MAX_POINTS})")
    n_last = len(axes[-1])
    seg = n_last if not segment else max(1, int(segment))
    out = []
    for i, values in enumerate(itertools.product(*axes)):
        k = i % n_last
        out.append(Point(i, tuple(values), line=(i // n_last) * (-(-n_last // seg)) + k // seg, start=k % seg == 0))
    return out


# ----------------------------------------------------------------------------- one point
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


def _override(key: str, value: Any) -> str:
    if isinstance(value, bool):
        return f"{key}={'true' if value else 'false'}"
    if isinstance(value, (int, float)):
        return f"{key}={value!r}"
    return f"{key}={_toml_string(str(value))}"


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def flatten_result(data: Mapping[str, Any]) -> dict[str, str]:
    """The scalars of a solve's JSON as CSV cells: vectors -> ``force.x`` ..., reactions ->
    ``reaction.<group>.x`` ..., other tables -> ``<table>.<key>``; ``status`` and ``reason``
    are left for the end of the row."""
    out: dict[str, str] = {}
    for key, v in data.items():
        if key in STATUS_COLUMNS:
            continue
        if key == "warnings":
            out[key] = _cell("; ".join(v or ()))
        elif key == "reactions":
            for group, f in (v or {}).items():
                for ax, t in zip(_AXES, f or (None,) * 3):
                    out[f"reaction.{group}.{ax}"] = _cell(t)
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


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def solve_point(case: str | CaseText, overrides: Sequence[str], keys: Sequence[str], point: Point, prev=None,
                vtu: bool = False, rigid: bool = False):
    """Solve one grid point. ``prev`` is the return value of the previous point of the
    same chain (None at the start of a chain). Returns ``(index, row, warm, vtu_bytes)``
    where row is the CSV cells of the point, warm the chain's last (up to) two converged
    shapes as ((last-axis value, node positions), ...) to start the next point from, and
    vtu_bytes the point's VTU file when ``vtu`` is set and the solve produced a shape (else
    None; the bytes travel back to the client, so a remote worker needs no shared folder).
    ``rigid`` freezes the shape (as `solve --rigid`; no warm start is needed). Never raises
    for a failing point."""
    from threadpoolctl import threadpool_limits

    from .analysis import solve

    warm = () if point.start or prev is None else tuple(prev[2] or ())
    vtu_bytes = None
    row = {k: _cell(v) for k, v in zip(keys, point.values)}
    items = list(overrides) + [_override(k, v) for k, v in zip(keys, point.values)]
    try:
        c = load_case(case, items)
        if warm and any(x.shape != (build_mesh(c).n_nodes, 3) for _, x in warm):
            warm = ()       # a swept mesh key: the neighbours' shapes do not fit
        # one BLAS thread per solve wherever it runs: dask workers start with one, and the
        # same thread count gives the same rounding, so every backend writes the same bytes
        with threadpool_limits(limits=1, user_api="blas"):
            result = solve(c, rigid=True) if rigid else \
                solve(c, x0=predict(warm, point.values[-1]), warm_iterations=WARM_START_ITERATIONS)
        data = result.to_json()
        row.update(flatten_result(data))
        row["status"] = data.get("status") or ""
        row["reason"] = _cell(data.get("reason") or "")
        if result.status == "converged":
            from .validity import flow_warnings

            row["warnings"] = _cell("; ".join(flow_warnings(c, result)))
            warm = (warm + ((point.values[-1], result.nodes),))[-2:]
        if vtu:
            vtu_bytes = _vtu_bytes(result)
    except USER_ERRORS as exc:
        row["status"], row["reason"] = "invalid", _one_line(exc)
    except Exception as exc:  # noqa: BLE001 - a failing point is recorded, the sweep goes on
        row["status"], row["reason"] = "error", f"{type(exc).__name__}: {_one_line(exc)}"
    return point.index, row, warm, vtu_bytes


def predict(warm: Sequence[tuple[Any, Any]], value: Any):
    """The starting shape for the point at last-axis ``value`` from the chain's last two
    converged points ((v0, x0), (v1, x1)): the secant (linear) extrapolation
    x1 + (x1 - x0)(v - v1)/(v1 - v0) along the sweep; the last shape alone when there is
    one, or the values are not numbers; None (a fresh start) when there is none. On the
    mainsail's AWA sweeps the secant start needs 5-13 Newton iterations where the
    neighbour's shape needs 12-52 (docs/benchmarks.md)."""
    if not warm:
        return None
    v1, x1 = warm[-1]
    if len(warm) < 2:
        return x1
    v0, x0 = warm[-2]
    nums = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (v0, v1, value))
    if not nums or v1 == v0:
        return x1
    return x1 + (x1 - x0) * ((float(value) - float(v1)) / (float(v1) - float(v0)))


def _vtu_bytes(result) -> bytes:
    import tempfile

    from .export import write_result_vtu

    with tempfile.TemporaryDirectory(prefix="membrane-sweep-") as tmp:
        f = Path(tmp) / "point.vtu"
        write_result_vtu(f, result)
        return f.read_bytes()


def vtu_name(index: int) -> str:
    """File name of grid point ``index`` (0-based, the CSV's data-row order) in --vtu-dir."""
    return f"point_{index:05d}.vtu"


def write_pvd(vtu_dir: Path, points: Sequence[Point], keys: Sequence[str]) -> Path | None:
    """A ParaView collection (sweep.pvd) of the points' VTU files present in ``vtu_dir``,
    one "timestep" per grid point (its index), so ParaView's time slider steps through the
    sweep. Returns its path, or None when there is no file."""
    lines = []
    for p in points:
        if (vtu_dir / vtu_name(p.index)).is_file():
            what = ", ".join(f"{k}={_cell(v)}" for k, v in zip(keys, p.values))
            lines.append(f'    <DataSet timestep="{p.index}" part="0" file="{vtu_name(p.index)}"/>'
                         f'  <!-- {what.replace("--", "- -")} -->')
    if not lines:
        return None
    path = vtu_dir / "sweep.pvd"
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    + "\n".join(lines) + "\n  </Collection>\n</VTKFile>\n")
    return path


# ----------------------------------------------------------------------------- CSV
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


# ----------------------------------------------------------------------------- progress
class _Progress:
    def __init__(self, total: int, done: int, mode):
        self.total, self.done, self.start_done = total, done, done
        self.t0 = time.monotonic()
        self.callback = mode if callable(mode) else None
        self.bar = (sys.stderr.isatty() if mode is None else bool(mode)) and self.callback is None
        self._last = 0.0
        self.show(force=True)

    def step(self, row) -> None:
        self.done += 1
        if self.callback is not None:
            self.callback(self.done, self.total, row)
        self.show(force=self.done == self.total)

    def show(self, force=False) -> None:
        if not self.bar:
            return
        now = time.monotonic()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        frac = self.done / self.total if self.total else 1.0
        n = self.done - self.start_done
        elapsed = now - self.t0
        eta = elapsed / n * (self.total - self.done) if n else None
        width = 28
        fill = int(round(width * frac))
        text = (f"\rsweep [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} {100 * frac:3.0f}%"
                f"  elapsed {_hms(elapsed)}  ETA {_hms(eta) if eta is not None else '--:--'} ")
        sys.stderr.write(text)
        sys.stderr.flush()

    def close(self) -> None:
        if self.bar:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    h, r = divmod(s, 3600)
    m, s = divmod(r, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


# ----------------------------------------------------------------------------- sweep
def _validate(case: str | CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence]) -> None:
    """Fail fast (CaseError) on a bad case, fixed override or swept key: the case must load
    with the fixed overrides, and each axis must have at least one value that loads."""
    load_case(case, list(overrides))
    for key, values in grid.items():
        first = None
        for v in values:
            try:
                load_case(case, list(overrides) + [_override(key, v)])
                break
            except CaseError as exc:
                first = first or exc
        else:
            raise first  # type: ignore[misc]
        # the key must exist in the schema: an unknown key fails for every value above


def run_sweep(case: str | CaseText, grid: Mapping[str, Sequence], csv_path: str | os.PathLike, *,
              overrides: Sequence[str] = (), workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, progress=None, segment: int | None = None,
              vtu_dir: str | os.PathLike | None = None, rigid: bool = False,
              worker_timeout: float = WORKER_TIMEOUT) -> Path:
    """Solve every point of ``grid`` ({dotted key: values}, e.g. from parse_grid) for
    ``case`` (a case file or built-in name) with fixed ``overrides`` ("KEY=VALUE"), writing
    one CSV row per point to ``csv_path`` (see docs/sweep.md). ``workers`` starts a
    dask.distributed LocalCluster of that many single-threaded worker processes;
    ``scheduler`` connects to a running dask scheduler (address or scheduler-file path);
    neither solves in this process. ``resume`` keeps the rows already in the CSV.
    ``progress``: None = a bar on stderr when it is a TTY, True/False to force, or a
    callable(done, total, row). ``segment`` cuts each line into warm-start chains of at
    most that many points (more parallelism for few long lines). ``vtu_dir``: also write a
    VTU file per solved point there (point_NNNNN.vtu, NNNNN = the row's grid index) and a
    ParaView collection sweep.pvd. ``rigid``: solve the shape frozen (pure aerodynamics).
    The case file is read once here and its text travels with every task (a worker
    solves these bytes, whatever its working directory or machine); its relative paths
    (a mesh file) start from the case file's absolute folder. ``worker_timeout``: seconds
    a dask sweep may have no worker before ClusterError.
    The sweep's identity (case text hash, fixed overrides, grid, rigid) is stored in
    ``<csv>.sweep.json``; ``resume`` refuses a CSV whose identity differs.
    Returns the CSV path.
    Raises CaseError on bad input, ClusterError when dask workers die or leave (the rows
    written so far are kept); KeyboardInterrupt leaves the rows written so far."""
    if workers is not None and scheduler is not None:
        raise CaseError("sweep: give either workers or scheduler, not both")
    if workers is not None and int(workers) < 1:
        raise CaseError(f"sweep: workers = {workers} must be at least 1")
    grid = {k: list(v) for k, v in grid.items()}
    keys = list(grid)
    for k in keys:
        if any(o.split("=", 1)[0].strip() == k for o in overrides):
            raise CaseError(f"sweep: {k} is both swept and fixed by --set")
    points = grid_points(grid, segment)
    case = case if isinstance(case, CaseText) else CaseText.read(case)
    _validate(case, overrides, grid)
    case = case.with_files(_mesh_files(case, overrides, grid))
    path = Path(csv_path)
    header = sweep_header(case, overrides, grid, rigid)
    order = {tuple(_cell(v) for v in p.values): p.index for p in points}
    if len(order) != len(points):
        raise CaseError("sweep: two grid points have the same values")

    done_rows: list[dict[str, str]] = []
    if resume and path.exists():
        columns, done_rows = read_csv(path)
        if columns and columns[: len(keys)] != keys:
            raise CaseError(f"--resume: {path} has columns {columns[:len(keys)]}, not the swept keys {keys}")
        for row in done_rows:
            if tuple(row.get(k, "") for k in keys) not in order:
                vals = ", ".join(f"{k}={row.get(k, '')}" for k in keys)
                raise CaseError(f"--resume: {path} has a point ({vals}) that is not in this grid; use another --csv")
        if done_rows:
            _check_header(path, header)
    elif not resume and path.exists() and path.is_dir():
        raise CaseError(f"--csv {path}: is a directory")
    vtu_path = None
    if vtu_dir is not None:
        vtu_path = Path(vtu_dir)
        try:
            vtu_path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CaseError(f"--vtu-dir {vtu_path}: cannot create it ({exc.strerror or exc})") from None
        if not os.access(vtu_path, os.W_OK):
            raise CaseError(f"--vtu-dir {vtu_path}: not writable")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        sink = _CsvSink(path, keys, done_rows)
        _header_path(path).write_text(json.dumps(header, indent=1) + "\n")
    except OSError as exc:
        raise CaseError(f"--csv {path}: cannot write it ({exc.strerror or exc})") from None

    done = {order[tuple(r.get(k, "") for k in keys)] for r in done_rows}
    warm_store = _WarmStore(path)
    if not resume:
        warm_store.clear()
    # chains still to run, each with the state it starts from: after the last point whose
    # warm start was saved (rows are written before their warm start, so that point and the
    # ones before it are in the CSV), else from the chain's start; points re-solved on the
    # way (done but not saved) rebuild the chain and are not written again
    chains: dict[int, list[Point]] = {}
    for p in points:
        chains.setdefault(p.line, []).append(p)
    todo: list[tuple[list[Point], Any]] = []
    for line, chain in chains.items():
        missing = [j for j, p in enumerate(chain) if p.index not in done]
        if not missing:
            continue
        first, prev = 0, None
        saved = warm_store.load(line) if resume else None
        if saved is not None:
            where = {p.index: j for j, p in enumerate(chain)}
            j = where.get(saved[0])
            if j is not None and j < missing[0]:
                first, prev = j + 1, saved
        todo.append((chain[first: missing[-1] + 1], prev))

    line_of = {p.index: p.line for p in points}
    bar = _Progress(len(points), len(done), progress)
    try:
        emit = _make_emit(sink, done, bar, warm_store, line_of, vtu_path)
        want_vtu = vtu_path is not None
        if workers is None and scheduler is None:
            for chain, prev in todo:
                for p in chain:
                    prev = solve_point(case, overrides, keys, p, prev, want_vtu, rigid)
                    emit(prev)
        else:
            if workers is not None and len(todo) < int(workers):
                # chains are the unit of parallel work: say so instead of idling workers
                print(f"membrane-wing: note: {len(todo)} warm-start chain(s) for {workers} workers, so "
                      f"{int(workers) - len(todo)} will idle; --segment K cuts the lines of the last axis "
                      f"into chains of K points (docs/sweep.md)", file=sys.stderr)
            _run_dask(case, overrides, keys, todo, emit, workers, scheduler, want_vtu, rigid, worker_timeout)
        sink.finish(order)
        warm_store.clear()
        if vtu_path is not None:
            write_pvd(vtu_path, points, keys)
    finally:
        sink.close()
        bar.close()
    return path


def _mesh_files(case: CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence]) -> list[str]:
    """The mesh files the sweep's points may read: the case's, a fixed mesh.file and the
    swept values of mesh.file."""
    import tomllib

    names = []
    try:
        f = tomllib.loads(case.text).get("mesh", {}).get("file")
    except (tomllib.TOMLDecodeError, AttributeError, RecursionError):
        f = None
    names += [f] if isinstance(f, str) else []
    for o in overrides:
        k, _, v = o.partition("=")
        if k.strip() == "mesh.file":
            names.append(str(parse_value(v.strip())))
    names += [str(v) for v in grid.get("mesh.file", [])]
    return names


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
        raise CaseError(f"--resume: {f} is unreadable ({_one_line(exc)}); use another --csv") from None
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


def _make_emit(sink: _CsvSink, done: set, bar: _Progress, warm_store: _WarmStore, line_of,
               vtu_dir: Path | None) -> Callable:
    def emit(result) -> None:
        index, row, warm, vtu_bytes = result
        if index not in done:
            done.add(index)
            if vtu_dir is not None and vtu_bytes is not None:
                tmp = vtu_dir / (vtu_name(index) + ".tmp")
                tmp.write_bytes(vtu_bytes)
                os.replace(tmp, vtu_dir / vtu_name(index))
            sink.add(row)
            bar.step(row)
        warm_store.save(line_of[index], index, warm)
    return emit


def _run_dask(case, overrides, keys, todo, emit, workers, scheduler, want_vtu=False, rigid=False,
              worker_timeout: float = WORKER_TIMEOUT, task: Callable = None) -> None:
    """Solve the chains on dask: ``task`` (default solve_point) per point, each depending
    on the previous point of its chain; results go to ``emit`` as they complete."""
    task = task or solve_point
    try:
        from distributed import Client, LocalCluster, wait
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise CaseError("--workers/--scheduler need dask.distributed: pip install 'membrane-wing[dist]'") from None
    import logging

    cluster = None
    try:
        if workers is not None:
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
        else:
            try:
                if os.path.isfile(scheduler):
                    client = Client(scheduler_file=scheduler, timeout="20s")
                else:
                    client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise CaseError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)})") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    futures = []
    token = uuid.uuid4().hex[:12]
    where = f"--scheduler {scheduler}" if scheduler else f"the local cluster of {workers} workers"
    try:
        for chain, prev in todo:
            for p in chain:
                prev = client.submit(task, case, list(overrides), keys, p, prev, want_vtu, rigid, pure=False,
                                     key=f"membrane-sweep-{token}-{p.index}")
                futures.append(prev)
        index_of = {f.key: int(f.key.rsplit("-", 1)[1]) for f in futures}
        pending = set(futures)
        idle_since = None
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for fut in sorted(done, key=lambda f: index_of[f.key]):
                try:
                    emit(fut.result())
                except KilledWorker as exc:
                    raise ClusterError(f"{where}: a worker died while solving grid point {index_of[fut.key]}, "
                                       f"and dask gave up after its retries ({_one_line(exc)}); out of memory? the "
                                       "rows solved so far are kept: continue with --resume") from None
                except (FutureCancelledError, OSError) as exc:
                    raise ClusterError(f"{where}: lost grid point {index_of[fut.key]} ({type(exc).__name__}: "
                                       f"{_one_line(exc)}); the rows solved so far are kept: continue with "
                                       "--resume") from None
                fut.release()
            if done:
                idle_since = None
                continue
            try:
                n_workers = len(client.scheduler_info().get("workers", {}))
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"{where}: lost the scheduler ({type(exc).__name__}: {_one_line(exc)}), with "
                                   f"{len(pending)} points still to solve; continue with --resume") from None
            if n_workers:
                idle_since = None
            elif idle_since is None:
                idle_since = time.monotonic()
            elif time.monotonic() - idle_since > worker_timeout:
                raise ClusterError(f"{where}: no dask worker for {worker_timeout:g} s, with {len(pending)} points "
                                   "still to solve; start workers (dask worker ADDRESS) and continue with --resume, "
                                   "or raise --worker-timeout")
    finally:  # closing the client releases (and so cancels) the tasks still pending
        futures.clear()
        client.close()
        if cluster is not None:
            cluster.close()


# ----------------------------------------------------------------------------- VPP table
VPP_COLUMNS = ("aws", "heel_deg", "awa_deg", "CL", "CD", "CX", "CY", "CH", "ce_height", "heel_arm",
               "reference_area", "dynamic_pressure", "status")


def check_vpp(case: str | CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence]) -> None:
    c = load_case(case, list(overrides))
    if c.frame != "boat":
        raise CaseError(f"--vpp needs a boat-frame case; {c.source} has frame = {c.frame!r}")
    if c.flow.tws is not None:
        raise CaseError("--vpp tabulates apparent wind: the case must give flow.aws/awa_deg, not tws/twa_deg")
    if "flow.awa_deg" not in grid:
        raise CaseError("--vpp needs a sweep of the apparent wind angle: --set flow.awa_deg=START:STOP:STEP")


def write_vpp_table(csv_path, vpp_path, case: str | CaseText, overrides: Sequence[str] = (),
                    keys: Sequence[str] = ()) -> Path:
    """Write the sail-force table (docs/sweep.md) from a finished boat-frame sweep CSV."""
    import numpy as np

    from .flow import heel_rotation

    _, rows = read_csv(csv_path)
    base = load_case(case, list(overrides))
    out = []
    for row in rows:
        items = list(overrides) + [f"{k}={row[k]}" for k in keys if k in row]
        try:
            flow = load_case(case, items).flow
        except CaseError:
            flow = base.flow
        num = {}
        for k in ("CL", "CDi", "drive", "side", "heel_moment", "ce_height", "reference_area", "dynamic_pressure",
                  "force.y", "force.z"):
            v = row.get(k, "")
            num[k] = float(v) if v not in ("", None) else float("nan")
        qa = num["dynamic_pressure"] * num["reference_area"]
        h = float(flow.heel_deg or 0.0)
        n = heel_rotation(h) @ np.array([0.0, 1.0, 0.0])
        f_heel = num["force.y"] * n[1] + num["force.z"] * n[2]
        ok = math.isfinite(f_heel) and abs(f_heel) > 1e-12
        out.append({
            "aws": _cell(float(flow.aws)), "heel_deg": _cell(h), "awa_deg": _cell(float(flow.awa_deg or 0.0)),
            "CL": _cell(num["CL"]), "CD": _cell(num["CDi"]),
            "CX": _cell(num["drive"] / qa), "CY": _cell(num["side"] / qa), "CH": _cell(f_heel / qa),
            "ce_height": _cell(num["ce_height"]),
            "heel_arm": _cell(num["heel_moment"] / f_heel if ok else float("nan")),
            "reference_area": _cell(num["reference_area"]), "dynamic_pressure": _cell(num["dynamic_pressure"]),
            "status": row.get("status", ""),
            "_sort": (float(flow.aws), h, float(flow.awa_deg or 0.0)),
        })
    out.sort(key=lambda r: r["_sort"])
    path = Path(vpp_path)
    try:
        path.write_text(_format_rows(VPP_COLUMNS, out, header=True))
    except OSError as exc:
        raise CaseError(f"--vpp {path}: cannot write it ({exc.strerror or exc})") from None
    return path


# ----------------------------------------------------------------------------- command
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, like every other input error
        self.exit(2, f"membrane-wing: error: {' '.join(message.split())} (see membrane-wing sweep --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="membrane-wing sweep",
        description="One coupled solve per point of a grid of case-file keys, to a CSV (docs/sweep.md).")
    p.add_argument("case", help="a case file (.toml) or a built-in case name")
    p.add_argument("--set", dest="items", action="append", default=[], metavar="KEY=START:STOP:STEP",
                   help="sweep a key over START..STOP (inclusive) or a list v1,v2,...; KEY=VALUE fixes a key "
                        "(repeatable)")
    p.add_argument("--csv", required=True, metavar="PATH", help="the CSV to write (one row per point)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N", help="solve on a local dask cluster of N worker processes")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="solve on a running dask scheduler (tcp://host:port or a scheduler file)")
    p.add_argument("--segment", type=int, metavar="K",
                   help="cut each line of the last axis into warm-start chains of at most K points")
    p.add_argument("--resume", action="store_true", help="keep the rows already in the CSV and solve the rest")
    p.add_argument("--vpp", metavar="PATH", help="also write a sail-force table for a VPP (boat frame)")
    p.add_argument("--rigid", action="store_true", help="freeze the shape (pure aerodynamics), as solve --rigid")
    p.add_argument("--plot", metavar="PATH",
                   help="also draw lift curves and polars (.png/.pdf/.svg), one line per series")
    p.add_argument("--vtu-dir", metavar="DIR", help="also write one VTU per point and sweep.pvd for ParaView")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    p.add_argument("--worker-timeout", type=float, default=WORKER_TIMEOUT, metavar="SECONDS",
                   help=f"with --workers/--scheduler: give up after this long without any worker "
                        f"(default {WORKER_TIMEOUT:g})")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``membrane-wing sweep`` (argv: the arguments after ``sweep``). Exit codes: 0 done
    (even with failing points, which are recorded), 2 bad input, 4 the dask cluster lost
    its workers (rows kept), 130 interrupted."""
    parser = _parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        sweep_items = [s for s in args.items if is_sweep_item(s)]
        fixed = [s for s in args.items if not is_sweep_item(s)]
        grid = parse_grid(sweep_items)
        if args.workers is not None and args.workers < 1:
            raise CaseError(f"--workers {args.workers}: must be at least 1")
        if args.segment is not None and args.segment < 1:
            raise CaseError(f"--segment {args.segment}: must be at least 1")
        if not (args.worker_timeout > 0 and math.isfinite(args.worker_timeout)):
            raise CaseError(f"--worker-timeout {args.worker_timeout:g}: must be a positive number of seconds")
        case = CaseText.read(args.case)     # read once: every point solves these bytes
        _check_outputs(args)
        if args.vpp:
            check_vpp(case, fixed, grid)
        if args.plot:
            _check_plot_path(args.plot)
        path = run_sweep(case, grid, args.csv, overrides=fixed, workers=args.workers,
                         scheduler=args.scheduler, resume=args.resume,
                         progress=False if args.no_progress else None, segment=args.segment,
                         vtu_dir=args.vtu_dir, rigid=args.rigid, worker_timeout=args.worker_timeout)
        if args.vpp:
            write_vpp_table(path, args.vpp, case, fixed, list(grid))
        if args.plot:
            from .plots import plot_sweep

            try:
                plot_sweep(path, args.plot)
            except ValueError as exc:
                raise CaseError(f"--plot: {exc}") from None
    except USER_ERRORS as exc:
        print(f"membrane-wing: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"membrane-wing: error: {_one_line(exc)} (rows in {args.csv})", file=sys.stderr)
        return EXIT_CLUSTER_FAILED
    except KeyboardInterrupt:
        print(f"membrane-wing: interrupted; the rows solved so far are in {args.csv} "
              f"(continue with --resume)", file=sys.stderr)
        return 130
    _, rows = read_csv(path)
    bad = [r for r in rows if r.get("status") != "converged"]
    print(f"{len(rows)} points -> {path}" + (f" ({len(bad)} not converged)" if bad else ""))
    for r in bad[:5]:                       # which ones and why, without opening the CSV
        where = ", ".join(f"{k}={r.get(k, '')}" for k in grid)
        reason = r.get("reason", "")
        print(f"  {r.get('status')}: {where}: {reason[:150] + ('...' if len(reason) > 150 else '')}")
    if len(bad) > 5:
        print(f"  ... and {len(bad) - 5} more (status and reason columns of {path})")
    if args.vpp:
        print(f"VPP table -> {args.vpp}")
    if args.plot:
        print(f"plot -> {args.plot}")
    if args.vtu_dir:
        print(f"VTU files -> {args.vtu_dir}/point_*.vtu, {args.vtu_dir}/sweep.pvd")
    return 0


def _check_outputs(args) -> None:
    """The output files must be distinct and writable before the first point is solved."""
    from .cli import check_output_path

    named = [(o, getattr(args, a)) for o, a in (("--csv", "csv"), ("--vpp", "vpp"), ("--plot", "plot"))
             if getattr(args, a)]
    seen: dict[Path, str] = {}
    for option, value in named:
        real = Path(value).resolve()
        if real in seen:
            raise CaseError(f"{option} {value}: is the same file as {seen[real]}; give each output its own path")
        seen[real] = option
    if args.vtu_dir and Path(args.vtu_dir).resolve() in seen:
        raise CaseError(f"--vtu-dir {args.vtu_dir}: is the path of {seen[Path(args.vtu_dir).resolve()]}")
    if args.vpp:
        check_output_path("--vpp", args.vpp)


def _check_plot_path(plot: str) -> None:
    """Fail before solving (not after an hour of sweep) on a plot path that cannot work."""
    from .plots import check_figure_path

    try:
        check_figure_path(plot)
    except ValueError as exc:
        raise CaseError(f"--plot: {exc}") from None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
