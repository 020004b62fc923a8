"""VPP engineer: the mainsail's sail-force table (docs/guide.md, use case 2).

A grid of apparent wind speeds and upwind apparent wind angles, solved on a local dask
cluster of two workers, written as the CSV of every solve, a plot of the lift curves and
polars, and the sail-force table a VPP reads (docs/sweep.md, "Sail-force table").

    python examples/vpp_polar.py [--out DIR] [--workers N]    # default DIR: out/vpp_polar

Equivalent command (what this script runs, through membrane_core.cli):

    membrane-wing sweep mainsail --set flow.aws=6,9,12 --set flow.awa_deg=20:45:5 \\
        --workers 2 --csv DIR/vpp_sweep.csv --vpp DIR/vpp_table.csv --plot DIR/vpp_polar.png

The flow model is inviscid and attached (no stall, no profile drag): the table covers
upwind angles with the built-in sheeting (boom 15 deg off the centreline), where the sail
works attached; a VPP adds its own viscous drag and depowering model.

Checks (non-zero exit if one fails): every point converges; the table's coefficients are
the documented ones - CX = CL sin(AWA) - CD cos(AWA), CY = CL cos(AWA) + CD sin(AWA),
CH = CY and heel_arm = ce_height upright - within 1e-9; the drive coefficient is positive
upwind; CL rises with AWA at every wind speed; and at fixed sheeting the sail opens under
load (the leech stretches, the head twists off), so CL falls as the wind rises.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from membrane_core import cli
from membrane_core.sweep import read_csv

AWS = (6, 9, 12)
AWA = (20, 25, 30, 35, 40, 45)


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"vpp_polar: check failed: {what}")


def run(out: Path, workers: int = 2, divisions: int | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    csv_path, table, plot = out / "vpp_sweep.csv", out / "vpp_table.csv", out / "vpp_polar.png"
    mesh = [] if divisions is None else ["--set", f"mesh.divisions=[{divisions}]"]
    argv = ["sweep", "mainsail", *mesh, "--set", "flow.aws=" + ",".join(map(str, AWS)), "--set", "flow.awa_deg=20:45:5",
            "--csv", str(csv_path), "--vpp", str(table), "--plot", str(plot), "--no-progress"]
    if workers > 1:
        argv += ["--workers", str(workers)]
    rc = cli.main(argv)
    check(rc == 0, f"the sweep exited with {rc}")
    _, rows = read_csv(table)
    check(len(rows) == len(AWS) * len(AWA), f"{len(AWS) * len(AWA)} table rows, got {len(rows)}")
    check(all(r["status"] == "converged" for r in rows), f"all converged: {[r['status'] for r in rows]}")
    t = [{k: (v == "true" if k == "separated" else float(v)) for k, v in r.items() if k != "status"} for r in rows]
    check([(r["aws"], r["awa_deg"]) for r in t] == [(s, a) for s in AWS for a in AWA], "sorted by AWS, then AWA")
    print(f"{'AWS':>4} {'AWA':>4} {'CL':>7} {'CD':>7} {'CX':>7} {'CY':>7} {'CE m':>6}")
    for r in t:
        print(f"{r['aws']:4.0f} {r['awa_deg']:4.0f} {r['CL']:7.4f} {r['CD']:7.4f} {r['CX']:7.4f} {r['CY']:7.4f} "
              f"{r['ce_height']:6.3f}")
        b = math.radians(r["awa_deg"])
        check(abs(r["CX"] - (r["CL"] * math.sin(b) - r["CD"] * math.cos(b))) < 1e-9, f"CX formula at {r}")
        check(abs(r["CY"] - (r["CL"] * math.cos(b) + r["CD"] * math.sin(b))) < 1e-9, f"CY formula at {r}")
        check(abs(r["CH"] - r["CY"]) < 1e-9 and abs(r["heel_arm"] - r["ce_height"]) < 1e-9, f"upright CH, arm at {r}")
        check(r["CX"] > 0, f"positive drive upwind at {r}")
        check(abs(r["CD_total"] - r["CD"] - r["CD_viscous"]) < 1e-9, f"CD_total = CD + CD_viscous at {r}")
        check(r["CX_total"] < r["CX"], f"viscous drag costs drive at {r}")
        check(abs(r["dynamic_pressure"] - 0.5 * 1.225 * r["aws"] ** 2) < 1e-9 * r["dynamic_pressure"], "q")
    cl = {(r["aws"], r["awa_deg"]): r["CL"] for r in t}
    for s in AWS:
        v = [cl[s, a] for a in AWA]
        check(all(b > a for a, b in zip(v, v[1:])), f"CL rises with AWA at {s} m/s: {v}")
    for a in AWA:
        v = [cl[s, a] for s in AWS]
        check(all(b < a_ for a_, b in zip(v, v[1:])), f"CL falls with AWS at AWA {a}: {v}")
    check(plot.stat().st_size > 10_000, f"{plot} is written")
    print(f"wrote {csv_path}, {table}, {plot}")
    return {"table": t}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/vpp_polar", help="output folder (default: out/vpp_polar)")
    ap.add_argument("--workers", type=int, default=2, help="dask workers (1: in-process)")
    ap.add_argument("--divisions", type=int,
                    help="mesh divisions (default: the case's own, 1600 elements; 10 runs in seconds, "
                         "forces about 15 % low)")
    a = ap.parse_args(argv)
    run(Path(a.out), a.workers, a.divisions)
    return 0


if __name__ == "__main__":
    sys.exit(main())
