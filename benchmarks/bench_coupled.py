"""Coupled aeroelastic solves at production meshes: time, Newton iterations and peak
memory from the unloaded (flat) shape, warm re-solves after +1 and -1 deg of incidence
(AWA for the mainsail, alpha for the triangular sail), a warm quasi-static step through
the FMU's co-simulation layer (cosim.equilibrium, which rebuilds nothing when the model
cache holds the case; alternating +-1 deg from the last shape alone, the same alternation
and a settling sequence with the predictor as the FMU steps, and a ramp of +0.5 deg per
step with and without the predictor), and a scaling table with the fitted growth exponent and the time
of one dense LU of the reduced tangent's size as the floor it is compared with.

Each measurement runs in a fresh Python process (peak RSS is that process's). With
--compare TREE the same measurements run with the package from another source tree (e.g.
a checkout of the previous version) in the same run, and the ratios are printed.

    python benchmarks/bench_coupled.py [--quick] [--compare /path/to/other/tree] [--also KEY=VALUE]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = {"mainsail": ("flow.awa_deg", 35.0), "triangular-sail": ("flow.alpha_deg", 20.0)}


def peak_rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    return float("nan")


def worker(name: str, divisions: int, extra: list[str]) -> dict:
    """One mesh in this process: from flat, warm +1 and -1 deg, two cosim steps, LU floor;
    extra: case overrides (KEY=VALUE) applied to every solve."""
    import inspect

    import scipy.linalg

    from membrane_core import analysis, cosim
    from membrane_core.io.case import load_case
    from membrane_core.solve.coupled import solve_coupled

    key, base = CASES[name]
    opts = [f"mesh.divisions=[{divisions}]", *extra]
    blas = getattr(analysis, "one_blas_thread", None)   # absent in older trees: their default threads

    whole = getattr(analysis, "solve_coupled_case", None)   # with mesh sequencing; absent in older trees

    def timed_solve(extra, x0=None):
        case = load_case(name, opts + extra)
        model, mesh = analysis.build_aeroelastic(case)        # the model cache holds it: not timed
        t0 = time.perf_counter()
        if whole is not None:
            res = whole(case, x0)[0]
        elif blas is None:
            res = solve_coupled(model, x0)
        else:
            with blas():
                res = solve_coupled(model, x0)
        return time.perf_counter() - t0, res, model, mesh

    solve_coupled(analysis.build_aeroelastic(load_case(name, ["mesh.divisions=[4]"]))[0])   # kernels loaded
    if whole is not None:     # the coarse meshes' models are cached like the mesh's own
        c = load_case(name, opts)
        while c is not None and analysis.build_aeroelastic(c)[1].n_elements > analysis.SEQUENCE_MIN_ELEMENTS:
            c = analysis.coarse_case(c)
            analysis.build_aeroelastic(c)
    rss0 = peak_rss_mb()
    t_flat, flat, model, mesh = timed_solve([])
    rss = peak_rss_mb()
    t_up, up, _, _ = timed_solve([f"{key}={base + 1}"], flat.structure.positions)
    t_down, down, _, _ = timed_solve([f"{key}={base - 1}"], flat.structure.positions)
    floor = per_iteration_floor(model, up)
    k = model.structure.restraints.n_dof
    a = np.random.default_rng(0).standard_normal((k, k)) + k * np.eye(k)
    lu = []
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):     # the floor on the solve's one BLAS thread
        for _ in range(3):
            t0 = time.perf_counter()
            scipy.linalg.lu_factor(a, check_finite=False)
            lu.append(time.perf_counter() - t0)
    step = {}
    if name == "mainsail":
        case = load_case(name, opts)
        has_predictor = "before" in inspect.signature(cosim.equilibrium).parameters

        def walk(awas, predictor):
            # cosim steps through AWA values, each from the last equilibrium; with the
            # predictor the equilibrium before it is passed as well, as the FMU does
            prev, x, before, out = cosim.default_inputs(case), flat.structure.positions, None, []
            for awa in awas:
                inp = cosim.Inputs(AWS=prev.AWS, AWA=awa)
                kw = {"before": before} if predictor and has_predictor else {}
                t0 = time.perf_counter()
                r = cosim.equilibrium(case, inp, prev, x, **kw)
                out.append((time.perf_counter() - t0, int(r.iterations), bool(r.converged)))
                before, prev, x = (prev, x), inp, r.nodes
            return out
        alternating = (base + 1, base, base + 1, base)
        plain = walk(alternating, False)
        step = {"cosim_steps": [t for t, _, _ in plain], "cosim_converged": all(ok for _, _, ok in plain)}
        if has_predictor:
            # as the FMU steps: the alternation with its predictor (the back steps start on
            # the line through the last two equilibria, in a tree that has it), and a
            # settling sequence as a VPP's iterations make (steps 3-6 fall between the
            # last two equilibria)
            step["fmu_alternating"] = walk(alternating, True)
            step["fmu_settling"] = walk((base + 1, base + 0.4, base + 0.7, base + 0.55, base + 0.62, base + 0.59),
                                        True)
        # a ramp (AWA +0.5 deg per step), with and without the secant predictor
        # (cosim.secant_start), each from the cold equilibrium; a tree without it: neither
        for label, predictor in (("ramp_plain", False), ("ramp_secant", True)) if has_predictor else ():
            step[label] = [(t, it) for t, it, _ in walk([base + 0.5 * j for j in range(1, 7)], predictor)]
    return {"elements": mesh.n_elements, "dofs": k, "flat_s": t_flat, "flat_it": flat.iterations,
            "flat_status": flat.status, "up_s": t_up, "up_it": up.iterations, "down_s": t_down,
            "down_it": down.iterations, "warm_ok": bool(up.converged and down.converged),
            **{f"{k}_lattice": getattr(r, "lattice_solves", 0) or r.influence_builds
               for k, r in (("flat", flat), ("up", up), ("down", down))},
            **{f"{k}_lu": r.influence_builds for k, r in (("flat", flat), ("up", up), ("down", down))},
            "peak_mb": rss, "solve_growth_mb": rss - rss0, "lu_s": min(lu), **floor,
            "force": [float(v) for v in flat.aero.force], **step}


def per_iteration_floor(model, res) -> dict:
    """What every Newton iteration of a coupled solve must pay at least, timed on the
    equilibrium `res` (best of three, the solve's own threads): one lattice evaluation's
    Biot-Savart work and geometry (the influence matrix and the loads with their midpoint
    velocities; no LU), and one sparse LU of the reduced tangent's sparse part with its
    ordering known (as Newton's later factorisations have it). A warm step of n iterations
    evaluates the lattice n + 1 times and factorises at least n - 1 times (its last step
    may reuse the factorisation), so (n + 1) lattice + (n - 1) LU is its floor."""
    from membrane_core.aero import vlm
    from membrane_core.solve import coupled, sparse_lu
    st, lat = model.structure, model.lattice
    x = res.structure.positions
    q = st.restraints.T.T @ (x - st.mesh.nodes - st.restraints.prescribed).ravel()
    cache = getattr(coupled, "InfluenceCache", None) or coupled._InfluenceCache     # older trees: private
    J = coupled.coupled_residual(model, 1.0, cache())(q)[1]
    J = J() if callable(J) else J
    K = getattr(J, "K", J)
    sparse_lu.factor(K)                  # the ordering of this pattern, as in the solve
    t_lat, t_lu = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        on = vlm.shape(lat, x, model.onset)
        vlm.influence(lat, x, model.onset, on=on)
        vlm.loads(lat, x, model.onset, model.rho, res.aero.gamma, on=on)
        t_lat.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sparse_lu.factor(K)
        t_lu.append(time.perf_counter() - t0)
    return {"lattice_eval_s": min(t_lat), "sparse_lu_s": min(t_lu)}


def run(tree: Path, name: str, divisions: int, extra: list[str] = ()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", name, str(divisions), *extra]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(tree))
    if out.returncode != 0:
        raise RuntimeError(f"{name} {divisions} with {tree} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="no 4000-element mesh")
    ap.add_argument("--compare", type=Path, help="another source tree measured side by side (the old version)")
    ap.add_argument("--compare-max", type=int, default=32, help="largest divisions run with --compare")
    ap.add_argument("--also", action="append", default=[], metavar="KEY=VALUE",
                    help="a second row per mesh with this case override, in the same run "
                         "(e.g. solver.stability=false); repeatable, all applied to that row")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker[0], int(args.worker[1]), args.worker[2:])))
        return
    # 40 divisions: the built-in mainsail's own mesh (1600 elements, the FMU's default)
    plan = [("mainsail", 16), ("mainsail", 20), ("mainsail", 32), ("mainsail", 40), ("triangular-sail", 32)]
    if not args.quick:
        plan.append(("mainsail", 64))
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    print(f"{'case':>15} {'elem':>5} {'dofs':>5} {'tree':>4} | {'flat':>7} {'it/lat':>7} | {'+1 deg':>7} "
          f"{'it/lat':>7} {'-1 deg':>7} {'it/lat':>7} | {'cosim step median':>17} | {'peak MB':>7} | {'LU(dofs)':>8}")
    print("  (it/lat: Newton iterations / lattice solves of the fine mesh; from flat the iterations include the "
          "coarse meshes' of mesh sequencing)")
    if args.also:
        print(f"  (tree 'also': this tree with {' '.join(args.also)})")
    rows = {}
    for name, n in plan:
        trees = [("new", ROOT, [])] + ([("old", args.compare, [])] if args.compare and n <= args.compare_max else [])
        trees += [("also", ROOT, args.also)] if args.also else []
        for label, tree, extra in trees:
            r = run(tree, name, n, extra)
            rows[(name, n, label)] = r
            steps = r.get("cosim_steps")
            med = f"{np.median(steps):>16.3f}s" if steps else f"{'-':>17}"
            lat = lambda k: f"{r[k + '_it']:>3}/{r.get(k + '_lattice', '-'):<3}"  # noqa: E731
            print(f"{name:>15} {r['elements']:>5} {r['dofs']:>5} {label:>4} | {r['flat_s']:>6.2f}s {lat('flat')} | "
                  f"{r['up_s']:>6.2f}s {lat('up')} {r['down_s']:>6.2f}s {lat('down')} | {med} | "
                  f"{r['peak_mb']:>7.0f} | {r['lu_s']:>7.3f}s", flush=True)
            if "lattice_eval_s" in r:
                n_it = r["up_it"]
                fl = (n_it + 1) * r["lattice_eval_s"] + (n_it - 1) * r["sparse_lu_s"]
                print(f"{'':>15} per iteration at least: lattice evaluation {r['lattice_eval_s'] * 1e3:.1f} ms, "
                      f"sparse LU {r['sparse_lu_s'] * 1e3:.1f} ms; floor of the +1 deg step ({n_it} iterations) "
                      f"{fl:.3f} s", flush=True)
            for k, what in (("fmu_alternating", "alternating +-1 deg"), ("fmu_settling", "settling 36/35.4/35.7/...")):
                if k in r:
                    w = np.array(r[k])[1:]     # from the second step on the predictor has two equilibria
                    print(f"{'':>15} as the FMU steps (predictor on), {what}, steps 2-: "
                          f"{np.median(w[:, 0]):.3f} s median ({w[:, 1].astype(int).tolist()} iterations)", flush=True)
            if "ramp_plain" in r:
                # steps 3-6 of the ramp: the predictor has two equilibria behind it from step 2 on
                p, q = (np.array(r[k][2:]) for k in ("ramp_plain", "ramp_secant"))
                print(f"{'':>15} ramp AWA +0.5 deg/step, steps 3-6: warm start {np.median(p[:, 0]):.3f} s median "
                      f"({p[:, 1].tolist()} iterations), secant start {np.median(q[:, 0]):.3f} s "
                      f"({q[:, 1].tolist()} iterations)", flush=True)
        if (name, n, "old") in rows:
            new, old = rows[(name, n, "new")], rows[(name, n, "old")]
            rel = np.abs(np.subtract(new["force"], old["force"])).max() / np.abs(old["force"]).max()
            print(f"{'':>15} ratio old/new: from flat {old['flat_s'] / new['flat_s']:.2f}x, +1 deg "
                  f"{old['up_s'] / new['up_s']:.2f}x, -1 deg {old['down_s'] / new['down_s']:.2f}x; "
                  f"force difference {rel:.1e} of the force", flush=True)
    sizes = sorted({n for name, n, label in rows if name == "mainsail" and label == "new" and n not in (20, 40)})
    if len(sizes) >= 2:
        e = np.array([rows[("mainsail", n, "new")]["elements"] for n in sizes], float)
        t = np.array([rows[("mainsail", n, "new")]["flat_s"] for n in sizes])
        lu = np.array([rows[("mainsail", n, "new")]["lu_s"] for n in sizes])
        print("\nscaling, mainsail from flat:")
        for n, ei, ti, li in zip(sizes, e, t, lu):
            r = rows[("mainsail", n, "new")]
            print(f"  {int(ei):>5} elements: {ti:7.2f} s, {r['flat_it']} iterations, peak {r['peak_mb']:.0f} MB, "
                  f"one dense LU of {r['dofs']} dofs {li:.3f} s, solve / LU = {ti / li:.0f}")
        print(f"  fitted exponent: time ~ elements^{np.polyfit(np.log(e), np.log(t), 1)[0]:.2f} "
              f"(dense LU ~ elements^{np.polyfit(np.log(e), np.log(lu), 1)[0]:.2f})")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
