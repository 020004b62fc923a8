"""Rigid vortex-lattice solve: time, peak memory and ratios against AeroSandbox and AVL.

Same planform (the Table 1 arrow wing), same machine, same run, equal unknown counts.
Ours is timed for assembly + LU solve + forces (`vlm.solve`), after one warm-up call so
the numba compile (reported separately, measured in a fresh process) is not counted.
Ours is the default quarter-chord lattice (its lattice map is built once, outside the
timing, like the topology); the paper lattice's full-wing time is printed beside it.
Peers: AeroSandbox's VortexLatticeMethod.run() and AVL (optvl) execute_run() with its
matrix cache cleared, both solving the full wing (they do not use the symmetry), so their
unknowns are 2 x n_chord x n_span. Ours is shown two ways: a full wing without images
(the same problem as the peers'), and a half wing with the y = 0 image (what our built-in
cases do; each unknown then costs twice the Biot-Savart work).

    python benchmarks/bench_vlm.py            # 250, 1000, 2000, 4000 unknowns
    python benchmarks/bench_vlm.py --quick    # 250, 1000 only
    python benchmarks/bench_vlm.py --sizes 2000       # the listed sizes only
"""
from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import peers  # noqa: E402

from membrane_core.aero import lattice as lattice_mod  # noqa: E402
from membrane_core.aero import vlm  # noqa: E402
from membrane_core.aero.flow import wing_axes, wing_onset  # noqa: E402
from membrane_core.io.mesh import mirrored, planform  # noqa: E402

SEMISPAN, ROOT = 2.25, 2.0
HALF = [[0.0, 0.0, 0.0], [ROOT, 0.0, 0.0], [SEMISPAN, SEMISPAN, 0.0], [SEMISPAN, SEMISPAN, 0.0]]
ALPHA = 4.0
# unknowns -> (our half-wing divisions N x 2N with N*2N ~ unknowns; peers' n_chord, n_span per half).
# Our full wing uses the half-size divisions of the next smaller row (N x 2N ~ unknowns / 2).
SIZES = {250: (11, 23, 5, 25), 1000: (22, 45, 10, 50), 2000: (32, 63, 10, 100), 4000: (45, 89, 10, 200)}
FULL = {250: (8, 16), 1000: (16, 31), 2000: (22, 45), 4000: (32, 63)}


def full_wing(n_chord: int, n_span_half: int):
    """The whole arrow wing (no image): the half-wing mesh and its mirror image."""
    return mirrored(planform(HALF, (n_chord, n_span_half)))


def rss_mb() -> float:
    return peers._rss_mb()[1] or float("nan")


def _release_free_heap() -> None:
    """Hand the heap freed by earlier solves back to the system (glibc malloc_trim), so the
    RSS growth of the timed solves is their own peak and not zero because they reuse it."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):   # not glibc: the growth may then read low
        pass


def time_ours(mesh, symmetry, kind="quarter-chord"):
    onset = wing_onset(1.0, ALPHA)
    lattice = lattice_mod.build_lattice(mesh, "trailing_edge", symmetry=symmetry, kind=kind,
                                        flow=onset.velocity(mesh.nodes))
    vlm.solve(lattice, mesh.nodes, onset, 1.0)  # warm-up (JIT already cached on disk)
    times = []
    _release_free_heap()
    peers._reset_hwm()
    before = peers._rss_mb()[0]
    for _ in range(3):
        t0 = time.perf_counter()
        sol = vlm.solve(lattice, mesh.nodes, onset, 1.0)
        times.append(time.perf_counter() - t0)
    peak = rss_mb() - before
    drag, lift = wing_axes(onset.reference_velocity)
    qs = 0.5 * mesh.areas.sum()
    cl = sol.force @ lift / qs
    return {"time_s": min(times), "peak_mem_mb": peak, "CL": cl, "CDi_trefftz": sol.trefftz_drag / qs}


def first_call_seconds() -> float:
    """Wall time of import + first rigid solve in a fresh interpreter (cache warm on disk)."""
    code = ("import time; t=time.perf_counter(); from membrane_core.analysis import solve_rigid;"
            "from membrane_core.io.case import load_case; solve_rigid(load_case('arrow-wing'));"
            "print(time.perf_counter()-t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", type=int, nargs="+", choices=sorted(SIZES), help="unknown counts to run")
    args = ap.parse_args()
    sizes = {k: v for k, v in SIZES.items() if (not args.quick or k <= 1000) and (not args.sizes or k in args.sizes)}
    print(f"versions: {peers.peer_versions()}")
    print(f"first call in a fresh process (import + JIT load + solve): {first_call_seconds():.2f} s")
    header = (f"{'unknowns':>8} | {'paper full':>10} {'ours full':>10} {'ours half':>10} | {'asb':>8} {'avl':>8} | "
              f"{'asb/full':>8} {'avl/full':>8} {'asb/half':>8} {'avl/half':>8} | "
              f"{'mem full':>8} {'mem half':>8} {'mem asb':>8} {'mem avl':>8} | "
              f"{'CL full':>7} {'CL half':>7} {'CL avl':>7}")
    print(header)
    print("-" * len(header))
    for n, (nc, ns, pc, ps) in sizes.items():
        half = planform(HALF, (nc, ns))
        full = full_wing(*FULL[n])
        paper_full = time_ours(full, None, "paper")
        ours_full = time_ours(full, None)
        ours_half = time_ours(half, "y=0")
        asb = peers.run_aerosandbox(HALF, pc, ps, ALPHA)
        avl = peers.run_avl(HALF, pc, ps, ALPHA)
        print(f"{n:>8} | {paper_full['time_s']:>9.3f}s {ours_full['time_s']:>9.3f}s {ours_half['time_s']:>9.3f}s | "
              f"{asb['time_s']:>7.3f}s {avl['time_s']:>7.3f}s | "
              f"{asb['time_s'] / ours_full['time_s']:>8.1f} {avl['time_s'] / ours_full['time_s']:>8.1f} "
              f"{asb['time_s'] / ours_half['time_s']:>8.1f} {avl['time_s'] / ours_half['time_s']:>8.1f} | "
              f"{ours_full['peak_mem_mb']:>7.0f}M {ours_half['peak_mem_mb']:>7.0f}M "
              f"{asb['peak_mem_mb']:>7.0f}M {avl['peak_mem_mb']:>7.0f}M | "
              f"{ours_full['CL']:>7.4f} {ours_half['CL']:>7.4f} {avl['CL']:>7.4f}   "
              f"(ours full {full.n_elements}, half {half.n_elements}, peers {asb['n_unknowns']}/{avl['n_unknowns']})",
              flush=True)
    print("ratios are peer time / our full-wing (no image) or half-wing (y = 0 image) time at equal unknowns; "
          "mem = peak RSS growth during the solve")


if __name__ == "__main__":
    main()
