"""Sail designer: a trim study of the built-in mainsail (docs/guide.md, use case 1).

How do sheet tension and apparent wind angle trade drive against heel? The sheet pulls the
clew down (restraint 3, the clew's prescribed displacement, z component): a clew raised
5 cm is an eased sheet (slack leech, more twist), lowered 5 cm a hard one. The sweep runs
one coupled solve per point, warm-started along the sheet settings, then the hardest-
sheeted point is solved again for the sail picture.

    python examples/trim_study.py [--out DIR]      # default DIR: out/trim_study

Equivalent commands (what this script runs, through membrane_core.cli):

    membrane-wing sweep mainsail --set flow.aws=8 --set flow.awa_deg=30,40 \\
        --set restraint.3.displacement.2=0.05:-0.05:-0.025 --csv DIR/trim_study.csv --plot DIR/trim_study.png
    membrane-wing solve mainsail --set flow.aws=8 --set flow.awa_deg=30 \\
        --set restraint.3.displacement.2=-0.05 --plot DIR/trim_sail.png --json DIR/trim_sail.json

The script checks what sail trim says should happen and exits non-zero if it does not:
a harder sheet (clew lower) closes the leech, so CL, drive, heel moment and the centre of
effort all rise and the sail deflects less; the clew takes more load; the drive and side
forces are the lift and drag resolved on the apparent wind; the centre of effort stays
below 4/(3 pi) of the luff above the tack (an elliptic load on the sail and its mirror
image in the water) and above a fifth of it (a twisted-off head puts it below the area
centroid at a third).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from membrane_core import cli
from membrane_core.sweep import read_csv

SHEET = "restraint.3.displacement.2"
AWA = "flow.awa_deg"
TACK_Z, LUFF = 1.8, 13.0          # mainsail.toml: tack height and luff length P, m


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"trim_study: check failed: {what}")


def run(out: Path, divisions: int | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    csv_path, plot = out / "trim_study.csv", out / "trim_study.png"
    mesh = [] if divisions is None else ["--set", f"mesh.divisions=[{divisions}]"]
    rc = cli.main(["sweep", "mainsail", *mesh, "--set", "flow.aws=8", "--set", f"{AWA}=30,40",
                   "--set", f"{SHEET}=0.05:-0.05:-0.025", "--csv", str(csv_path), "--plot", str(plot),
                   "--no-progress"])
    check(rc == 0, f"the sweep exited with {rc}")
    _, rows = read_csv(csv_path)
    check(len(rows) == 10 and all(r["status"] == "converged" for r in rows),
          f"10 converged points, got {[r['status'] for r in rows]}")
    f = {k: [float(r[k]) for r in rows] for k in ("CL", "CDi", "drive", "side", "heel_moment", "ce_height",
                                                 "max_displacement", "dynamic_pressure", "reference_area",
                                                 SHEET, AWA)}
    clew = [math.dist((0, 0, 0), [float(r[f"reaction.clew.{a}"]) for a in "xyz"]) for r in rows]
    print(f"{'AWA':>4} {'clew dz':>8} {'CL':>7} {'drive N':>8} {'heel N.m':>9} {'CE m':>6} {'clew N':>7} {'defl m':>7}")
    for i in range(len(rows)):
        print(f"{f[AWA][i]:4.0f} {f[SHEET][i]:8.3f} {f['CL'][i]:7.4f} {f['drive'][i]:8.1f} {f['heel_moment'][i]:9.1f} "
              f"{f['ce_height'][i]:6.3f} {clew[i]:7.0f} {f['max_displacement'][i]:7.3f}")
    for start in (0, 5):                         # each AWA line, sheet from eased to hard
        line = range(start, start + 5)
        for key in ("CL", "drive", "heel_moment", "ce_height"):
            v = [f[key][i] for i in line]
            check(all(b > a for a, b in zip(v, v[1:])), f"{key} rises as the sheet comes in: {v}")
        d = [f["max_displacement"][i] for i in line]
        check(all(b < a for a, b in zip(d, d[1:])), f"the sail deflects less as the sheet comes in: {d}")
        c = [clew[i] for i in line]
        check(all(b > a for a, b in zip(c, c[1:])), f"the clew load rises as the sheet comes in: {c}")
    for i in range(len(rows)):
        qa = f["dynamic_pressure"][i] * f["reference_area"][i]
        b = math.radians(f[AWA][i])
        drive = qa * (f["CL"][i] * math.sin(b) - f["CDi"][i] * math.cos(b))
        side = qa * (f["CL"][i] * math.cos(b) + f["CDi"][i] * math.sin(b))
        check(abs(drive - f["drive"][i]) <= 1e-6 * qa and abs(side - f["side"][i]) <= 1e-6 * qa,
              f"drive/side = lift and drag resolved on the apparent wind at point {i}")
        rel = (f["ce_height"][i] - TACK_Z) / LUFF
        check(0.2 < rel < 4 / (3 * math.pi), f"CE at {rel:.3f} of the luff (point {i})")
    sail_plot, sail_json = out / "trim_sail.png", out / "trim_sail.json"
    rc = cli.main(["solve", "mainsail", *mesh, "--set", "flow.aws=8", "--set", f"{AWA}=30", "--set", f"{SHEET}=-0.05",
                   "--plot", str(sail_plot), "--json", str(sail_json)])
    check(rc == 0, f"the solve exited with {rc}")
    sail = json.loads(sail_json.read_text())
    check(abs(sail["CL"] - f["CL"][4]) <= 1e-6 * abs(f["CL"][4]),
          f"the solve repeats the sweep's point: CL {sail['CL']} vs {f['CL'][4]}")
    for p in (plot, sail_plot):
        check(p.stat().st_size > 10_000, f"{p} is written")
    print(f"wrote {csv_path}, {plot}, {sail_plot}")
    return {"rows": rows, "sail": sail}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/trim_study", help="output folder (default: out/trim_study)")
    ap.add_argument("--divisions", type=int,
                    help="mesh divisions (default: the case's own, 1600 elements; 10 runs in seconds, "
                         "forces about 15 % low)")
    args = ap.parse_args(argv)
    run(Path(args.out), args.divisions)
    return 0


if __name__ == "__main__":
    sys.exit(main())
