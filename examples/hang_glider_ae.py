"""Hang-glider designer: lift curves of the Rogallo half wing against the aeroelastic
number (docs/guide.md, use case 3).

AE = Ed / (q c) measures how stiff the sail is against the air load. The sweep solves the
built-in hang glider (keel and leading-edge spar fixed, 6 % billow, trailing edge free)
for four AE and five angles of attack; a rigid sweep of the same cut shape is the AE ->
infinity limit.

    python examples/hang_glider_ae.py [--out DIR]     # default DIR: out/hang_glider_ae

Equivalent commands (what this script runs, through membrane_core.cli):

    membrane-wing sweep hang-glider --set material.aeroelastic_number=300,1000,10000,100000 \\
        --set flow.alpha_deg=5:25:5 --csv DIR/hang_glider_ae.csv --plot DIR/hang_glider_ae.png
    membrane-wing sweep hang-glider --rigid --set flow.alpha_deg=5:25:5 --csv DIR/hang_glider_rigid.csv
    membrane-wing solve hang-glider --rigid --set flow.alpha_deg=15 --json -

Checks (non-zero exit if one fails): every point converges; the rigid sweep and a rigid
solve agree exactly at alpha 15; CL rises with alpha; at every
alpha a more flexible sail lifts less (the free trailing edge lifts and washes the wing
out) and every membrane CL lies below the rigid one; and the lift lost to flexibility,
CL_rigid - CL(AE), falls like AE^(-1/3) - the scaling of a tension-dominated membrane,
whose deflection goes as (q/Ed)^(1/3) - within 15 % per decade between AE = 1e3 and 1e5
at alpha 5 to 15 deg. At 20 and 25 deg the wrinkled part of the sail grows with AE (at
25 deg from 64 % of the area at AE 1e3 to 76 % at 1e5, against 61-66 % at 5 deg), so the
sail is no longer the taut membrane the scaling is for; those ratios are printed, not
checked (measured 2.54 and 2.63 for 1e4-1e5, against 2.154; 2.44 at 15 deg).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
from pathlib import Path

import numpy as np

from membrane_core import cli
from membrane_core.sweep import read_csv

AE = (300.0, 1000.0, 10000.0, 100000.0)
ALPHA = (5.0, 10.0, 15.0, 20.0, 25.0)


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"hang_glider_ae: check failed: {what}")


def rigid_cl(alpha: float) -> float:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):              # --json - writes the result object to stdout
        rc = cli.main(["solve", "hang-glider", "--rigid", "--set", f"flow.alpha_deg={alpha:g}", "--json", "-"])
    check(rc == 0, f"rigid solve at alpha {alpha} exited with {rc}")
    return float(json.loads(buf.getvalue())["CL"])


def run(out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    csv_path, plot = out / "hang_glider_ae.csv", out / "hang_glider_ae.png"
    rc = cli.main(["sweep", "hang-glider", "--set", "material.aeroelastic_number=" + ",".join(f"{a:g}" for a in AE),
                   "--set", "flow.alpha_deg=5:25:5", "--csv", str(csv_path), "--plot", str(plot), "--no-progress"])
    check(rc == 0, f"the sweep exited with {rc}")
    _, rows = read_csv(csv_path)
    check(len(rows) == len(AE) * len(ALPHA) and all(r["status"] == "converged" for r in rows),
          f"{len(AE) * len(ALPHA)} converged points, got {[r['status'] for r in rows]}")
    cl = np.array([float(r["CL"]) for r in rows]).reshape(len(AE), len(ALPHA))
    ae_out = np.array([float(r["aeroelastic_number"]) for r in rows]).reshape(len(AE), len(ALPHA))
    check(np.allclose(ae_out, np.array(AE)[:, None], rtol=1e-9), f"the solves ran at the swept AE: {ae_out[:, 0]}")
    rigid_csv = out / "hang_glider_rigid.csv"
    rc = cli.main(["sweep", "hang-glider", "--rigid", "--set", "flow.alpha_deg=5:25:5", "--csv", str(rigid_csv),
                   "--no-progress"])
    check(rc == 0, f"the rigid sweep exited with {rc}")
    _, rrows = read_csv(rigid_csv)
    check(all(r["status"] == "converged" for r in rrows), "the rigid sweep solved every point")
    rigid = np.array([float(r["CL"]) for r in rrows])
    check(rigid_cl(15.0) == rigid[ALPHA.index(15.0)], "the rigid sweep and a rigid solve agree at alpha 15")
    print(f"{'alpha':>6} " + " ".join(f"{'AE ' + format(a, 'g'):>10}" for a in AE) + f" {'rigid':>10}")
    for j, a in enumerate(ALPHA):
        print(f"{a:6.1f} " + " ".join(f"{cl[i, j]:10.4f}" for i in range(len(AE))) + f" {rigid[j]:10.4f}")
    check(bool(np.all(np.diff(cl, axis=1) > 0)) and bool(np.all(np.diff(rigid) > 0)), "CL rises with alpha")
    check(bool(np.all(np.diff(cl, axis=0) > 0)), "a stiffer sail lifts more at every alpha")
    check(bool(np.all(cl < rigid[None, :])), "every membrane CL is below the rigid one")
    loss = rigid[None, :] - cl                                   # (AE, alpha)
    per_decade = loss[1] / loss[2], loss[2] / loss[3]            # 1e3 -> 1e4, 1e4 -> 1e5
    expected = 10.0 ** (1.0 / 3.0)
    for k, r in enumerate(per_decade):
        print(f"lift loss ratio per decade of AE ({'1e3-1e4' if k == 0 else '1e4-1e5'}): "
              + ", ".join(f"{v:.3f}" for v in r) + f"  (AE^-1/3: {expected:.3f})")
        taut = np.asarray(ALPHA) <= 15.0        # see the module docstring
        check(bool(np.all(np.abs(r[taut] / expected - 1.0) < 0.15)), f"lift loss scales like AE^-1/3: {r}")
    check(plot.stat().st_size > 10_000, f"{plot} is written")
    print(f"wrote {csv_path}, {plot}")
    return {"cl": cl, "rigid": rigid, "per_decade": per_decade}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/hang_glider_ae", help="output folder (default: out/hang_glider_ae)")
    run(Path(ap.parse_args(argv).out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
