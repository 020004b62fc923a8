"""Sail designer: the built-in mainsail's designed shape and its flying shape.

The mainsail's case file gives draft stripes (camber depth, draft position, twist at four
heights, docs/case-file.md#design). This script meshes it at 20 divisions, reads the
unloaded (moulded) shape and the loaded one at the case's wind (AWA 35 deg, 8 m/s) at
25, 50 and 75 % of the luff, prints both and draws the sections.

    python examples/sail_design.py [--out DIR]        # default DIR: out/sail_design

Equivalent command for the numbers: membrane-wing solve mainsail --set mesh.divisions=[20] --json -
(the `sections` key).

Checks (exit non-zero on failure): the solve converges from the stress-free mould; the
unloaded sections return the stripes' own camber and draft (linear interpolation of the
case's stripes) within 0.1 % and 0.5 % of the chord; the loaded sail still bulges to
leeward (camber > 0) and twists off (chord angle grows with height).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from membrane_core import load_case
from membrane_core.analysis import solve
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.design import stripe_values
from membrane_core.io.sections import section_points, sections

DIVISIONS = 20


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"sail_design: check failed: {what}")


def run(out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    case = load_case("mainsail", [f"mesh.divisions=[{DIVISIONS}]"])
    mesh = build_mesh(case)
    design = sections(mesh, mesh.nodes, frame="boat")
    r = solve(case)
    check(r.converged, f"the designed mainsail converges from its mould ({r.status}: {r.reason})")
    heights = np.array([s["height_fraction"] for s in design])
    camber, draft, twist = stripe_values(case.design.stripes, heights)
    print(f"designed mainsail, {DIVISIONS} divisions ({r.mesh.n_elements} elements), AWA {case.flow.awa_deg:g} deg, "
          f"AWS {case.flow.aws:g} m/s: CL {r.CL:.3f}, CDi {r.CDi:.4f}, CD_total {r.CD_total:.4f}, "
          f"separated {r.separated}")
    print("height  stripes camber/draft   unloaded camber/draft   flying camber/draft/chord angle")
    for k, (d, f) in enumerate(zip(design, r.sections)):
        print(f"  {d['height_fraction']:.2f}   {camber[k]:.4f} / {draft[k]:.3f}       {d['camber']:.4f} / "
              f"{d['draft']:.3f}          {f['camber']:.4f} / {f['draft']:.3f} / {f['chord_angle_deg']:.2f} deg")
        check(abs(d["camber"] - camber[k]) < 1e-3, f"unloaded camber at {d['height_fraction']} is the stripes'")
        check(abs(d["draft"] - draft[k]) < 5e-3, f"unloaded draft at {d['height_fraction']} is the stripes'")
        check(f["camber"] > 0, f"the loaded section at {f['height_fraction']} bulges to leeward")
    angles = [f["chord_angle_deg"] for f in r.sections]
    check(all(b > a for a, b in zip(angles, angles[1:])), "the loaded sail twists off with height")
    (out / "sail_design.json").write_text(json.dumps({"design": list(design), "flying": r.to_json()["sections"],
                                                      "CL": r.CL, "CD_total": r.CD_total}, indent=2))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), sharey=True)
    for ax, d, f in zip(axes, design, r.sections):
        for nodes, style, label in ((mesh.nodes, "--", "designed (unloaded)"), (r.nodes, "-", "flying")):
            x, y = section_points(mesh, nodes, d["height_fraction"], frame="boat")[:2]
            ax.plot(x, y, style, marker=".", label=label)
        ax.set_title(f"{100 * d['height_fraction']:.0f} % height: camber {100 * f['camber']:.1f} %, "
                     f"draft {100 * f['draft']:.0f} %", fontsize=9)
        ax.set_xlabel("chord fraction")
        ax.set_ylim(-0.01, 0.16)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("depth / chord (to leeward)")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"built-in mainsail, AWA {case.flow.awa_deg:g} deg, AWS {case.flow.aws:g} m/s: sections "
                 "(each scaled by its own chord)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "sail_sections.png", dpi=110)
    print(f"wrote {out / 'sail_sections.png'} and {out / 'sail_design.json'}")
    return {"design": design, "flying": r.sections}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/sail_design"))
    run(ap.parse_args(argv).out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
