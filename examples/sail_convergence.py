"""Mesh convergence of a coupled sail: forces, restraint loads, cable tension, wrinkling, stresses.

Solves one case (default: the built-in mainsail) from flat at a sequence of meshes
(`mesh.divisions = [d]`), appends one JSON line per mesh to a log (a rerun skips the
meshes already there, so a long study can be stopped and resumed), and prints the
markdown table of docs/convergence.md: each output per mesh, the observed order p of its
successive changes (fitted against the element count N: |change| ~ N^-p) and the
Richardson limit from the two finest meshes with that order.

    python examples/sail_convergence.py --case mainsail --divisions 10 14 20 28 40 50 \
        --log docs/convergence/mainsail.jsonl [--set KEY=VALUE ...] [--rigid] [--table-only]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from membrane_core import analysis
from membrane_core.io.case import load_case


def outputs(result) -> dict[str, float]:
    """The scalar outputs of a converged solve that a VPP or a sailmaker reads."""
    out = {"CL": result.CL, "lift": result.lift, "drag": result.drag}
    out.update({k: result.extra[k] for k in ("drive", "side", "heel_moment") if k in result.extra})
    for name, r in (result.reactions or {}).items():
        out[f"{name}.force"] = float(np.linalg.norm(r))
    for name, t in (result.cable_tension or {}).items():
        out[f"{name}.tension"] = t
    if result.stress is not None:                       # a rigid solve has no structure
        out["wrinkled_fraction"] = result.wrinkled_fraction
        for k in ("max_principal_p95", "max_principal_p99", "max_principal"):
            out[f"stress.{k}"] = result.stress[k]
    return {k: float(v) for k, v in out.items()}


def run(case: str, divisions: list[int], overrides: list[str], log: Path, rigid: bool = False) -> None:
    done = {row["divisions"] for row in read(log)}
    log.parent.mkdir(parents=True, exist_ok=True)
    for d in divisions:
        if d in done:
            continue
        t0 = time.perf_counter()
        r = analysis.solve(load_case(case, [f"mesh.divisions=[{d}]", *overrides]), rigid=rigid)
        row = {"divisions": d, "elements": r.mesh.n_elements, "status": r.status, "iterations": r.iterations,
               "seconds": round(time.perf_counter() - t0, 1), "overrides": overrides, "rigid": rigid,
               "outputs": outputs(r) if r.converged else {}}
        with log.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"{case} d={d} N={row['elements']} {r.status} {r.iterations} it {row['seconds']} s", file=sys.stderr,
              flush=True)


def read(log: Path) -> list[dict]:
    if not log.exists():
        return []
    return sorted((json.loads(line) for line in log.read_text().splitlines() if line.strip()),
                  key=lambda row: row["elements"])


MIN_ORDER = 0.25


def order_and_limit(n: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Observed order p (|dv/d ln N| ~ N^-p: each change divided by the log of its mesh ratio,
    placed at the geometric mean of its two meshes, least squares over all changes) and the
    Richardson limit of the two finest meshes with it; nan where the changes change sign
    or vanish (no asymptotic range), and no limit for p < MIN_ORDER (changes that do not
    shrink: a logarithmic drift has no finite limit to extrapolate to)."""
    dv = np.diff(v)
    if len(dv) < 2 or np.any(dv == 0) or not (np.all(dv > 0) or np.all(dv < 0)):
        return math.nan, math.nan
    rate = np.abs(dv) / np.log(n[1:] / n[:-1])
    p = -np.polyfit(0.5 * np.log(n[1:] * n[:-1]), np.log(rate), 1)[0]
    if p < MIN_ORDER:
        return float(p), math.nan
    r = (n[-1] / n[-2]) ** p
    return float(p), float(v[-1] + (v[-1] - v[-2]) / (r - 1.0))


def table(rows: list[dict]) -> str:
    rows = [r for r in rows if r["outputs"]]
    n = np.array([r["elements"] for r in rows], float)
    keys = list(rows[0]["outputs"]) if rows else []
    head = "| output | " + " | ".join(f"{int(k)}" for k in n) + " | order p | limit | coarsest vs limit | last change |"
    lines = [head, "|---|" + "---:|" * (len(n) + 4)]
    for key in keys:
        v = np.array([r["outputs"].get(key, math.nan) for r in rows])
        p, lim = order_and_limit(n, v)
        fmt = (lambda x: f"{x:.4f}") if abs(v).max() < 10 else (lambda x: f"{x:.1f}")
        coarse = f"{100 * (v[0] / lim - 1):+.2f} %" if math.isfinite(lim) and lim else "–"
        last = f"{100 * (v[-1] / v[-2] - 1):+.2f} %" if len(v) > 1 and v[-2] else "–"
        lines.append(f"| {key} | " + " | ".join(fmt(x) for x in v) +
                     f" | {p:.2f} | {fmt(lim) if math.isfinite(lim) else '–'} | {coarse} | {last} |")
    lines.append("| Newton iterations | " + " | ".join(str(r["iterations"]) for r in rows) + " | | | | |")
    lines.append("| wall time, s | " + " | ".join(str(r["seconds"]) for r in rows) + " | | | | |")
    return "\n".join(lines)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="mainsail")
    ap.add_argument("--divisions", type=int, nargs="+", default=[10, 14, 20, 28, 40, 50])
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--log", type=Path, required=True, help="JSON-lines file, one line per mesh (resumable)")
    ap.add_argument("--rigid", action="store_true", help="freeze the flat shape (pure aerodynamics, no structure)")
    ap.add_argument("--table-only", action="store_true", help="print the table of the log, solve nothing")
    args = ap.parse_args(argv)
    if not args.table_only:
        run(args.case, args.divisions, args.overrides, args.log, args.rigid)
    text = table(read(args.log))
    print(text)
    return text


if __name__ == "__main__":
    main()
