"""Newton iterations of the coupled solve against mesh size: from flat and warm after
+-1 deg (AWA for the mainsail, alpha for the triangular sail), for the globalisation
variants of solve/coupled.py side by side in one process:

  old        Armijo line search on ||r||, plain Newton, no mesh sequencing (the earlier solver)
  natural    natural-monotonicity line search (newton.py), plain Newton
  frozen     natural + frozen-lattice outer iterations from the tensioned guess (lagged.py)
  sequenced  frozen + the coarse-mesh solution as the first start from flat
             (analysis.solve_coupled_case, sequencing "first")
  default    the case's [solver] sequencing (built-in: the tensioned guess first and the
             coarse-mesh solution only when it stalls; the triangular sail: "first")

Printed per mesh: iterations (from flat: all meshes of the sequence, and the finest
mesh's own in brackets), lattice solves on the finest mesh (influence matrices built)
with the LU factorisations among them after the slash, and wall time, with the machine's load average (a shared machine: compare the iteration and
lattice-solve counts, which do not depend on the load).

    python benchmarks/bench_newton.py [--case mainsail] [--divisions 10 16 20 32 50] [--old-max 32]
"""
from __future__ import annotations

import argparse
import os
import time

from membrane_core import analysis
from membrane_core.io.case import load_case

KEYS = {"mainsail": ("flow.awa_deg", 35.0), "triangular-sail": ("flow.alpha_deg", 20.0)}
VARIANTS = {
    "old": dict(sequencing="off", frozen_lattice=False, merit="residual"),
    "natural": dict(sequencing="off", frozen_lattice=False),
    "frozen": dict(sequencing="off"),
    "sequenced": dict(sequencing="first"),
    "default": dict(),
}


def fine_iterations(out) -> str:
    coarse = [int(s.split()[2]) for s in out.log if s.startswith("coarse meshes:")]
    return f"{out.iterations} ({out.iterations - coarse[0]})" if coarse else f"{out.iterations}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="mainsail", choices=sorted(KEYS))
    ap.add_argument("--divisions", type=int, nargs="+", default=[10, 16, 20, 32, 50])
    ap.add_argument("--old-max", type=int, default=32, help="largest divisions for the old and natural variants")
    ap.add_argument("--frozen-max", type=int, default=1000, help="largest divisions for the frozen variant")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args()
    key, base = KEYS[args.case]
    analysis.solve_coupled_case(load_case(args.case, ["mesh.divisions=[4]"]))     # kernels loaded
    print(f"{args.case}; load average at start {os.getloadavg()[0]:.1f}")
    print(f"{'elements':>8} {'variant':>9} | {'flat: iterations (finest)':>26} {'lat/LU':>7} {'time':>8} | "
          f"{'+1: it':>6} {'lat/LU':>6} {'time':>7} | {'-1: it':>6} {'lat/LU':>6} {'time':>7} | status")
    for d in args.divisions:
        opts = [f"mesh.divisions=[{d}]"]
        for name in args.variants:
            if (name in ("old", "natural") and d > args.old_max) or (name == "frozen" and d > args.frozen_max):
                continue
            kw = VARIANTS[name]
            case = load_case(args.case, opts)
            t0 = time.perf_counter()
            flat, _, mesh = analysis.solve_coupled_case(case, **kw)
            t_flat = time.perf_counter() - t0
            warm = []
            for s in (+1, -1):
                c = load_case(args.case, opts + [f"{key}={base + s}"])
                analysis.build_aeroelastic(c)
                t0 = time.perf_counter()
                w, _, _ = analysis.solve_coupled_case(c, flat.structure.positions,
                                                      **{k: v for k, v in kw.items() if k != "sequencing"})
                warm.append((w, time.perf_counter() - t0))
            status = ",".join(sorted({flat.status} | {w.status for w, _ in warm}))
            lat = lambda r: f"{r.lattice_solves}/{r.influence_builds}"  # noqa: E731
            print(f"{mesh.n_elements:>8} {name:>9} | {fine_iterations(flat):>26} {lat(flat):>7} "
                  f"{t_flat:>7.2f}s | " + " | ".join(f"{w.iterations:>6} {lat(w):>6} {t:>6.2f}s"
                                                      for w, t in warm) + f" | {status}", flush=True)
    print(f"load average at end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
