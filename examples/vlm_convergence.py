"""Mesh convergence of the rigid triangular vortex lattice, uniform vs cosine grading.

Rectangular half wing, aspect ratio 8, alpha = 2 deg, divisions (3k, 8k). Prints the lift
slope, near-field and Trefftz CDi/CL^2 per mesh, the observed order of the lift slope
(fit of successive changes against element count), and writes docs/img/vlm_convergence.png.

    python examples/vlm_convergence.py [--out PATH] [--levels 4]

Checks (non-zero exit if one fails): the observed order of the lift slope lies in
0.38 +- 0.1 for both gradings (the paper expects 0.5; docs/vlm.md explains the 0.38), and
the Richardson limit is within 1 % of AVL's 0.07997/deg for the same wing (optvl 2.5,
12 x 150 per half; docs/vlm.md).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.aero.flow import wing_axes, wing_onset
from membrane_core.io.mesh import planform

RECT = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 4.0, 0.0], [0.0, 4.0, 0.0]]
AVL_CLA = 0.07997          # 1/deg, AVL 3.x core (optvl 2.5) on this wing, docs/vlm.md


def check(ok: bool, what: str) -> None:
    if not ok:
        raise SystemExit(f"vlm_convergence: check failed: {what}")


def study(grading: str, levels: int) -> dict[str, np.ndarray]:
    onset = wing_onset(1.0, 2.0)
    drag_dir, lift_dir = wing_axes(onset.reference_velocity)
    rows = []
    for k in 2 ** np.arange(levels):
        mesh = planform(RECT, (3 * k, 8 * k), grading=grading)
        sol = vlm.solve(lattice_mod.build_lattice(mesh, "trailing_edge", symmetry="y=0"), mesh.nodes, onset, 1.0)
        qs = 0.5 * mesh.areas.sum()
        cl = sol.force @ lift_dir / qs
        rows.append((mesh.n_elements, cl / 2.0, sol.force @ drag_dir / qs / cl**2, sol.trefftz_drag / qs / cl**2))
    n, cla, near, far = map(np.array, zip(*rows))
    order = -np.polyfit(np.log(n[:-1]), np.log(np.abs(np.diff(cla))), 1)[0]
    # Richardson limit from the two finest meshes with the observed order
    r = (n[-1] / n[-2]) ** order
    limit = (r * cla[-1] - cla[-2]) / (r - 1)
    return {"n": n, "cla": cla, "near": near, "far": far, "order": order, "limit": limit}


def main(argv=None) -> dict[str, dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs/img/vlm_convergence.png"))
    ap.add_argument("--levels", type=int, default=4, help="mesh levels, at least 3")
    args = ap.parse_args(argv)
    if args.levels < 3:
        ap.error("--levels must be at least 3 (an order needs two successive changes)")
    results = {g: study(g, args.levels) for g in ("uniform", "cosine")}
    for g, r in results.items():
        print(f"{g}: observed order of lift slope p = {r['order']:.2f} (error ~ N^-p), "
              f"Richardson limit {r['limit']:.5f}/deg")
        for row in zip(r["n"], r["cla"], r["near"], r["far"]):
            print("  N = %5d  CLa = %.5f/deg  CDi/CL^2 near = %.4f  Trefftz = %.4f" % row)
    for g, r in results.items():
        check(abs(r["order"] - 0.38) <= 0.1, f"{g}: order {r['order']:.3f} outside 0.38 +- 0.1")
        check(abs(r["limit"] / AVL_CLA - 1.0) <= 0.01,
              f"{g}: Richardson limit {r['limit']:.5f}/deg vs AVL {AVL_CLA}/deg (more than 1 % apart)")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = results["uniform"]["limit"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for (g, r), mark in zip(results.items(), "os"):
        ax1.loglog(r["n"], np.abs(r["cla"] - ref) / ref * 100, mark + "-",
                   label=f"{g} (p = {r['order']:.2f})")
        ax2.semilogx(r["n"], r["near"], mark + "-", label=f"near field, {g}")
        ax2.semilogx(r["n"], r["far"], mark + "--", label=f"Trefftz, {g}")
    n = results["uniform"]["n"]
    ax1.loglog(n, 2.0 * (n / n[0]) ** -0.5, "k:", label="N^-1/2 (paper)")
    ax1.set_xlabel("elements N (half wing)")
    ax1.set_ylabel("|CLa - CLa(limit, uniform)| / CLa [%]")
    ax1.set_title("Lift slope, rectangular wing AR 8")
    ax1.legend()
    ax2.set_xlabel("elements N (half wing)")
    ax2.set_ylabel("CDi / CL^2 [-]")
    ax2.set_title("Induced drag factor")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
