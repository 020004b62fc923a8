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

This module runs the sweep and the command; one point's solve is in sweep_point.py, the
grid in sweep_grid.py, the CSV, header and warm-start files in sweep_store.py, the dask
backend in sweep_dask.py and the VPP table in vpp_table.py (their public names are
re-exported here).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from .io.case_schema import CaseError
from .io.case import CaseText, load_case, parse_value
from .sweep_dask import WORKER_TIMEOUT, ClusterError, run_on_dask
from .sweep_grid import MAX_POINTS, Point, grid_points, is_sweep_item, parse_grid
from .io.outputs import check_output_path, one_line
from .sweep_store import (STATUS_COLUMNS, _cell, _check_header, _CsvSink, _header_path, _WarmStore,
                          flatten_result, read_csv, sweep_header)
from .sweep_point import USER_ERRORS, override_item, solve_point, vtu_name, write_pvd
from .vpp_table import VPP_COLUMNS, check_vpp, write_vpp_table

#: exit status of a sweep cut short by its dask cluster (workers lost or never there); the
#: rows solved so far are kept and --resume continues
EXIT_CLUSTER_FAILED = 4

__all__ = ["parse_grid", "run_sweep", "grid_points", "read_csv", "write_vpp_table", "main", "solve_point",
           "ClusterError", "MAX_POINTS", "STATUS_COLUMNS", "VPP_COLUMNS", "WORKER_TIMEOUT", "Point",
           "is_sweep_item", "flatten_result", "check_vpp", "sweep_header"]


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
                load_case(case, list(overrides) + [override_item(key, v)])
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
            run_on_dask(case, overrides, keys, todo, emit, workers, scheduler, want_vtu, rigid, worker_timeout,
                        task=solve_point)
        sink.finish(order)
        warm_store.clear()
        if vtu_path is not None:
            write_pvd(vtu_path, points, keys)
    finally:
        sink.close()
        bar.close()
    return path


def _mesh_files(case: CaseText, overrides: Sequence[str], grid: Mapping[str, Sequence]) -> list[str]:
    """The mesh files the sweep's points may read: the case's (and its [design] mould), a
    fixed mesh.file and the swept values of mesh.file."""
    import tomllib

    names = []
    try:
        data = tomllib.loads(case.text)
        f = data.get("mesh", {}).get("file")
        mould = data.get("design", {}).get("mould")     # a [design] mould is read like a mesh file
    except (tomllib.TOMLDecodeError, AttributeError, RecursionError):
        f = mould = None
    names += [t for t in (f, mould) if isinstance(t, str)]
    for o in overrides:
        k, _, v = o.partition("=")
        if k.strip() == "mesh.file":
            names.append(str(parse_value(v.strip())))
    names += [str(v) for v in grid.get("mesh.file", [])]
    return names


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
        print(f"membrane-wing: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except ClusterError as exc:
        print(f"membrane-wing: error: {one_line(exc)} (rows in {args.csv})", file=sys.stderr)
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
