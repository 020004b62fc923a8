"""Sweep throughput: a 48-point sweep of the built-in mainsail (AWS 6, 8, 10, 12 m/s x AWA
20..75 deg in 5 deg steps, 4 warm-start chains of 12 points) run

  1. in-process, warm-started along AWA (the default);
  2. on a local dask cluster of 2 single-threaded workers (`--workers 2`), same chains;
  3. in-process with every point started cold from the unloaded sail (`segment=1`),
     which measures what the warm start saves.

Prints wall time, points per second, speed-up of 2 over 1, Newton iterations per point
(mean, median, max) with and without warm starts, the fixed cost of starting the local
cluster, and checks that runs 1 and 2 wrote byte-identical CSVs. A first, untimed 2-point sweep compiles/loads the numba kernels.

    python benchmarks/bench_sweep.py [--divisions 10] [--out DIR]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from membrane_core.sweep import parse_grid, read_csv, run_sweep

GRID = ["flow.aws=6,8,10,12", "flow.awa_deg=20:75:5"]


def timed(label: str, path: Path, overrides, **kw) -> dict:
    t0 = time.perf_counter()
    run_sweep("mainsail", parse_grid(GRID), path, overrides=overrides, progress=False, **kw)
    wall = time.perf_counter() - t0
    _, rows = read_csv(path)
    its = [int(r["iterations"]) for r in rows if r["iterations"]]
    bad = sum(r["status"] != "converged" for r in rows)
    return {"label": label, "wall": wall, "points": len(rows), "bad": bad, "its": its, "path": path}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--divisions", type=int, default=10, help="mainsail mesh divisions (10: 100 elements)")
    ap.add_argument("--out", default=None, help="folder for the CSVs (default: a temporary folder)")
    a = ap.parse_args(argv)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    out.mkdir(parents=True, exist_ok=True)
    overrides = [f"mesh.divisions=[{a.divisions}]"]
    run_sweep("mainsail", parse_grid(["flow.awa_deg=30,35"]), out / "warmup.csv", overrides=overrides, progress=False)
    print(f"mainsail, {a.divisions * a.divisions} elements, 48 points, {os.cpu_count()} cores")
    runs = [timed("in-process, warm", out / "inproc.csv", overrides),
            timed("2 workers, warm", out / "workers2.csv", overrides, workers=2),
            timed("in-process, cold", out / "cold.csv", overrides, segment=1)]
    # the fixed cost of a local cluster: start 2 worker processes, import, solve 2 points
    t0 = time.perf_counter()
    run_sweep("mainsail", parse_grid(["flow.awa_deg=30,35"]), out / "overhead.csv", overrides=overrides,
              progress=False, workers=2, segment=1)
    overhead = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_sweep("mainsail", parse_grid(["flow.awa_deg=30,35"]), out / "overhead_inproc.csv", overrides=overrides,
              progress=False, segment=1)
    overhead -= (time.perf_counter() - t0) / 2          # the 2 points solved side by side
    print(f"{'run':20s} {'wall s':>7} {'pts/s':>6} {'it mean':>7} {'it med':>6} {'it max':>6} {'failed':>6}")
    for r in runs:
        its = r["its"]
        print(f"{r['label']:20s} {r['wall']:7.2f} {r['points'] / r['wall']:6.2f} {statistics.mean(its):7.2f} "
              f"{statistics.median(its):6.1f} {max(its):6d} {r['bad']:6d}")
    warm, dist, cold = runs
    print(f"speed-up, 2 workers over in-process: {warm['wall'] / dist['wall']:.2f}x; cluster start-up "
          f"{overhead:.2f} s, without it {warm['wall'] / max(dist['wall'] - overhead, 1e-9):.2f}x")
    print(f"warm start: {statistics.mean(cold['its']):.2f} -> {statistics.mean(warm['its']):.2f} iterations per "
          f"point ({1 - sum(warm['its']) / sum(cold['its']):.0%} fewer), wall {cold['wall']:.2f} -> "
          f"{warm['wall']:.2f} s ({cold['wall'] / warm['wall']:.2f}x)")
    same = warm["path"].read_bytes() == dist["path"].read_bytes()
    print(f"in-process and 2-worker CSVs byte-identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
