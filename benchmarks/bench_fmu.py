"""MembraneWing.fmu driven by fmpy: start-up, step times, FMI-layer overhead, a 100-step
co-simulation and resident memory over a long run.

Meshes: the built-in mainsail (divisions = [40]) and a small copy (divisions = [6]);
--divisions adds copies of other sizes to sections 1-3.
Each measurement runs in its own Python process (this script re-invoked with --worker),
so imports, the FMU's solver-worker start-up and the numba kernel-cache load are counted
and one measurement cannot warm the next.

1. instantiate + initialise: FMU2Slave instantiate .. exitInitializationMode (the first
   equilibrium, at the start values: from the one the build shipped in resources/start.json,
   0 Newton iterations) in a fresh process, with the on-disk numba cache as found (normally
   warm) and with an empty cache (XDG_CACHE_HOME pointed at an empty folder);
2. the first doStep after initialisation (AWA +1 deg: inputs not seen before) and the
   median warm doStep over alternating AWA -1/+1 deg changes (each returns to the inputs
   of the equilibrium before the last, which the FMU's predictor starts from: no Newton
   iteration; the residual check and the stability test remain);
3. FMI-layer overhead: each warm doStep (setReal + doStep + getReal of all outputs) is
   paired with the same step taken in this process by membrane_core.fmi.step on a model
   of its own (same inputs, same warm start, the code the solver worker runs), so the
   difference is the native layer plus the socket round trip to the worker;
4. a 100-step fmpy.simulate_fmu run (AWA 30 -> 60 deg, AWS gusting 7-9 m/s);
5. VmRSS of the master process and of the solver worker after 100 and 2000 steps on the
   small mesh.

    python benchmarks/bench_fmu.py [--quick] [--memory-steps 2000] [--repeats 3] [--divisions 20 32]
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the FMU's solver worker runs one BLAS thread (fmu_src/MembraneWing.py); so does the
# in-process step it is paired with, so that the pair differs by the FMI layer alone
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
MAINSAIL = ROOT / "membrane_core" / "cases" / "mainsail.toml"

TARGET_INIT_S = 5.0
TARGET_WARM_S = 0.3
TARGET_OVERHEAD = 0.05
TARGET_GROWTH_MB = 2.0    # "no growth": under 2 MB between step 100 and step 2000 (~1 kB/step)


# ---------------------------------------------------------------------------- helpers
def rss_mb(pid: int | str = "self") -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return math.nan


def child_pids() -> list[int]:
    """Processes this one started (the FMU's solver workers)."""
    out = []
    for task in Path("/proc/self/task").iterdir():
        out += [int(p) for p in (task / "children").read_text().split()]
    return out


def kernel_cache_dir(env: dict | None = None) -> Path:
    """The content-addressed numba cache folder membrane_core/aero/kernels.py uses (see its docstring)."""
    env = os.environ if env is None else env
    if env.get("NUMBA_CACHE_DIR"):
        return Path(env["NUMBA_CACHE_DIR"])
    digest = hashlib.sha256((ROOT / "membrane_core" / "aero" / "kernels.py").read_bytes()).hexdigest()[:20]
    root = Path(env.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "membrane-wing" / "numba"
    return root / digest


def cache_state(env: dict | None = None) -> str:
    d = kernel_cache_dir(env)
    n = len(list(d.glob("*.nbi"))) if d.is_dir() else 0
    return f"warm ({n} index files)" if n else "cold (empty)"


def open_slave(fmu: str, unzip: str | None = None, name: str = "wing"):
    """fmpy FMU2Slave for an FMU; returns (slave, vr, md, unzipdir, times) with the time of
    each phase in seconds."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    t = {}
    t0 = time.perf_counter()
    md = read_model_description(fmu)
    unzip = unzip or extract(fmu)
    t["read+extract"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate()
    t["instantiate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    t["initialise"] = time.perf_counter() - t0
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return slave, vr, md, unzip, t


def real_outputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


# ---------------------------------------------------------------------------- workers
def worker_init(args) -> dict:
    """Fresh process: import fmpy, read + extract, instantiate, initialise."""
    t_start = time.perf_counter()
    import fmpy  # noqa: F401
    from fmpy.fmi2 import FMU2Slave  # noqa: F401
    t_import = time.perf_counter() - t_start
    slave, vr, md, unzip, t = open_slave(args.fmu)
    converged = bool(slave.getBoolean([vr["converged"]])[0])
    iterations = int(slave.getInteger([vr["iterations"]])[0])
    total = time.perf_counter() - t_start
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return {"import_fmpy": t_import, **t, "instantiate+initialise": t["instantiate"] + t["initialise"],
            "total_in_process": total, "converged": converged, "iterations": iterations}


def worker_steps(args) -> dict:
    """First step, warm steps and the paired in-process membrane_core.fmi.step."""
    slave, vr, md, unzip, t = open_slave(args.fmu)
    resources = Path(unzip) / "resources"
    sys.path.insert(0, str(resources))   # the FMU's own membrane_core
    from membrane_core import fmi as fmi_mod

    model = fmi_mod.load_model(resources)
    assert fmi_mod.initialise(model).ok   # the first equilibrium, untimed
    names = real_outputs(md)
    refs = [vr[n] for n in names]
    iters_ref = vr["iterations"]

    def fmu_step(k, awa):
        t0 = time.perf_counter()
        slave.setReal([vr["AWA"]], [awa])
        slave.doStep(float(k), 1.0)
        out = slave.getReal(refs)
        dt = time.perf_counter() - t0
        return dt, dict(zip(names, out)), int(slave.getInteger([iters_ref])[0]), \
            bool(slave.getBoolean([vr["converged"]])[0])

    def direct(awa):
        t0 = time.perf_counter()
        model.values["AWA"] = awa
        fmi_mod.step(model)
        out = {n: model.values[n] for n in names}
        return time.perf_counter() - t0, out

    # 2a. first doStep after initialisation, AWA +1 deg
    awa0 = float(model.values["AWA"])
    first_dt, _, first_it, first_ok = fmu_step(0, awa0 + 1.0)
    direct(awa0 + 1.0)

    # 2b/3. warm steps alternating -1/+1 deg, each FMU step paired with the direct one
    fmu_dt, direct_dt, its, rel_diff, all_ok = [], [], [], [], first_ok
    for k in range(1, args.warm_steps + 1):
        awa = awa0 if k % 2 else awa0 + 1.0
        if k % 2:          # alternate the order so neither side always runs second
            dt_f, got, it, ok = fmu_step(k, awa)
            dt_d, want = direct(awa)
        else:
            dt_d, want = direct(awa)
            dt_f, got, it, ok = fmu_step(k, awa)
        fmu_dt.append(dt_f)
        direct_dt.append(dt_d)
        its.append(it)
        all_ok = all_ok and ok
        rel_diff.append(abs(got["drive"] - want["drive"]) / max(abs(want["drive"]), 1e-12))
    slave.terminate()
    slave.freeInstance()
    null = null_steps(args.fmu, unzip, 40)
    shutil.rmtree(unzip, ignore_errors=True)
    ratios = [f / d for f, d in zip(fmu_dt, direct_dt)]
    layer = [f - d for f, d in zip(fmu_dt, direct_dt)]
    return {"first_step": first_dt, "first_iterations": first_it,
            "warm_median": statistics.median(fmu_dt), "warm_min": min(fmu_dt), "warm_max": max(fmu_dt),
            "direct_median": statistics.median(direct_dt),
            "overhead_paired": statistics.median(ratios) - 1.0,
            "overhead_of_medians": statistics.median(fmu_dt) / statistics.median(direct_dt) - 1.0,
            "layer_median_s": statistics.median(layer),
            "layer_fraction": statistics.median([l / f for l, f in zip(layer, fmu_dt)]),
            "warm_iterations": statistics.median(its), "converged": all_ok,
            "max_rel_diff_drive": max(rel_diff), "n": len(fmu_dt),
            "null_step_median_s": statistics.median(null), "null_fraction": statistics.median(null) /
            statistics.median(fmu_dt)}


def null_steps(fmu: str, unzip: str, n: int) -> list[float]:
    """The FMI layer alone: setReal + doStep + getReal of all outputs for steps the worker
    refuses at once (strict = true, AWS = 0: discarded before any solve), so each is the
    native layer, the socket round trip and the worker's decoding of the inputs."""
    from fmpy import read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    refs = [vr[n] for n in real_outputs(md)]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="null")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setBoolean([vr["strict"]], [True])
    slave.exitInitializationMode()
    times = []
    for k in range(n):
        t0 = time.perf_counter()
        slave.setReal([vr["AWS"], vr["AWA"]], [0.0, 35.0 + k % 2])
        try:
            slave.doStep(0.0, 1.0)
        except FMICallException as exc:
            assert exc.status == 2   # fmi2Discard
        slave.getReal(refs)
        times.append(time.perf_counter() - t0)
    slave.terminate()
    slave.freeInstance()
    return times


def worker_sim(args) -> dict:
    """fmpy.simulate_fmu, 100 communication steps of 1 s, AWA 30 -> 60 deg, AWS 8 +- 1 m/s."""
    import numpy as np
    from fmpy import simulate_fmu

    n = args.sim_steps
    tt = np.linspace(0.0, float(n), n + 1)
    signal = np.array(list(zip(tt, 30.0 + 30.0 * tt / n, 8.0 + np.sin(2 * np.pi * tt / 20.0))),
                      dtype=[("time", np.float64), ("AWA", np.float64), ("AWS", np.float64)])
    marks = {}

    def call_logger(text):
        if "fmi2ExitInitializationMode" in text and "init" not in marks:
            marks["init"] = time.perf_counter()

    step_times = []
    t0 = time.perf_counter()
    res = simulate_fmu(args.fmu, start_time=0.0, stop_time=float(n), output_interval=1.0, input=signal,
                       output=["drive", "side", "converged", "iterations"], fmi_call_logger=call_logger,
                       step_finished=lambda t, rec: step_times.append(time.perf_counter()) or True)
    wall = time.perf_counter() - t0
    stepping = step_times[-1] - marks["init"]
    durations = np.diff([marks["init"], *step_times])
    return {"wall": wall, "before_steps": marks["init"] - t0, "stepping": stepping, "steps": len(step_times),
            "step_median": float(np.median(durations)), "step_max": float(durations.max()),
            "all_converged": bool(np.all(res["converged"])), "iterations_median": float(np.median(res["iterations"])),
            "drive_first": float(res["drive"][0]), "drive_last": float(res["drive"][-1])}


def worker_memory(args) -> dict:
    """RSS over a long run of small AWA changes (35 +- 1.5 deg, period 40 steps)."""
    slave, vr, md, unzip, t = open_slave(args.fmu)
    refs = [vr[n] for n in real_outputs(md)]
    marks = sorted({1, 10, 100, *range(250, args.memory_steps + 1, 250), args.memory_steps})
    samples, worker, failures = {}, {}, 0
    (pid,) = child_pids()
    gc.collect()
    samples[0], worker[0] = rss_mb(), rss_mb(pid)
    t0 = time.perf_counter()
    for k in range(1, args.memory_steps + 1):
        slave.setReal([vr["AWA"]], [35.0 + 1.5 * math.sin(2 * math.pi * k / 40.0)])
        slave.doStep(float(k - 1), 1.0)
        slave.getReal(refs)
        failures += not slave.getBoolean([vr["converged"]])[0]
        if k in marks:
            gc.collect()
            samples[k], worker[k] = rss_mb(), rss_mb(pid)
    wall = time.perf_counter() - t0
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return {"rss": samples, "worker_rss": worker, "wall": wall, "not_converged": failures, "steps": args.memory_steps}


WORKERS = {"init": worker_init, "steps": worker_steps, "sim": worker_sim, "memory": worker_memory}


def run_worker(kind: str, fmu: Path, args, env: dict | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind, "--fmu", str(fmu),
           "--warm-steps", str(args.warm_steps), "--sim-steps", str(args.sim_steps),
           "--memory-steps", str(args.memory_steps)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(ROOT))
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"worker {kind} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    data["process_wall"] = wall
    return data


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.1f} {b:.1f} {c:.1f}"


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


# ---------------------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", choices=sorted(WORKERS), help=argparse.SUPPRESS)
    ap.add_argument("--fmu", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and steps (smoke run)")
    ap.add_argument("--repeats", type=int, default=3, help="fresh-process start-ups per mesh (default 3)")
    ap.add_argument("--warm-steps", type=int, default=12, help="warm +-1 deg steps (default 12)")
    ap.add_argument("--sim-steps", type=int, default=100, help="simulate_fmu communication steps (default 100)")
    ap.add_argument("--memory-steps", type=int, default=2000, help="steps of the memory run (default 2000)")
    ap.add_argument("--divisions", type=int, nargs="*", default=[],
                    help="more copies of the mainsail with these divisions, in sections 1-3 (e.g. 20 32: "
                         "the 400- and 1024-element meshes)")
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(WORKERS[args.worker](args)))
        return
    if args.quick:
        args.repeats, args.warm_steps, args.sim_steps, args.memory_steps = 1, 4, 10, 200

    from membrane_core.fmu_build import build

    tmp = Path(tempfile.mkdtemp(prefix="bench_fmu_"))
    small_case = tmp / "mainsail-small.toml"
    text = MAINSAIL.read_text()
    assert "divisions = [40]" in text
    small_case.write_text(text.replace("divisions = [40]", "divisions = [6]"))
    cases = [("mainsail", "mainsail"), ("small", str(small_case))]
    standard = ("mainsail", "small")         # sections 4-5 and the single-thread rows run on these
    for d in args.divisions:
        copy = tmp / f"mainsail-d{d}.toml"
        copy.write_text(text.replace("divisions = [40]", f"divisions = [{d}]"))
        cases.append((f"d{d}", str(copy)))
    meshes = {}
    for label, case in cases:
        t0 = time.perf_counter()
        path = build(case, tmp / f"MembraneWing-{label}.fmu")
        meshes[label] = {"fmu": path, "build_s": time.perf_counter() - t0}
    from membrane_core.io.case_mesh import build_mesh
    from membrane_core.io.case import load_case
    for label, case in cases:
        m = build_mesh(load_case(case))
        meshes[label].update(nodes=m.n_nodes, elements=m.n_elements)

    print(f"MembraneWing.fmu benchmark — {os.cpu_count()} cores, Python {sys.version.split()[0]}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}")
    print(f"{load()} at the start (other jobs on the machine slow every figure)")
    print(f"numba kernel cache {kernel_cache_dir()}: {cache_state()} before the first run")
    for label, m in meshes.items():
        print(f"  {label:8s}: {m['nodes']} nodes, {m['elements']} elements; FMU built in {m['build_s']:.1f} s")

    # 1. start-up in fresh processes
    print("\n1. instantiate + initialise (fresh process; includes the first equilibrium, from the shipped start)")
    print(f"{'mesh':>8} {'numba cache':>22} | {'import fmpy':>11} {'read+extr':>9} {'instantiate':>11} "
          f"{'initialise':>10} {'inst+init':>9} {'process':>8} | {'iter':>4}")
    startup = {}
    for label, m in meshes.items():
        runs = []
        for rep in range(args.repeats):
            state = cache_state()
            r = run_worker("init", m["fmu"], args)
            runs.append(r)
            print(f"{label:>8} {state:>22} | {r['import_fmpy']:>10.2f}s {r['read+extract']:>8.2f}s "
                  f"{r['instantiate']:>10.2f}s {r['initialise']:>9.2f}s {r['instantiate+initialise']:>8.2f}s "
                  f"{r['process_wall']:>7.2f}s | {r['iterations']:>4}", flush=True)
        with tempfile.TemporaryDirectory(prefix="bench_fmu_cold_cache_") as empty:
            env = {**os.environ, "XDG_CACHE_HOME": empty}
            env.pop("NUMBA_CACHE_DIR", None)
            state = cache_state(env)
            cold = run_worker("init", m["fmu"], args, env=env)
        print(f"{label:>8} {state:>22} | {cold['import_fmpy']:>10.2f}s {cold['read+extract']:>8.2f}s "
              f"{cold['instantiate']:>10.2f}s {cold['initialise']:>9.2f}s {cold['instantiate+initialise']:>8.2f}s "
              f"{cold['process_wall']:>7.2f}s | {cold['iterations']:>4}", flush=True)
        startup[label] = {"warm": statistics.median(r["instantiate+initialise"] for r in runs),
                          "warm_max": max(r["instantiate+initialise"] for r in runs),
                          "cold": cold["instantiate+initialise"], "runs": runs, "cold_run": cold}

    # 2 + 3. steps and overhead
    print(f"\n[{load()}]", end="")
    print(f"\n2./3. first step and warm steps (AWA alternating -1/+1 deg, {args.warm_steps} steps), "
          "FMU vs the same step in this process (membrane_core.fmi.step)")
    print(f"{'mesh':>13} | {'first step':>10} {'iter':>4} | {'warm med':>8} {'min':>6} {'max':>6} {'iter':>4} | "
          f"{'direct med':>10} | {'paired ovh':>10} {'ovh of med':>10} | {'layer/step':>10} {'layer':>8} | "
          f"{'drive diff':>10} | {'null step':>9}   (/1thr: NUMBA_NUM_THREADS=OPENBLAS_NUM_THREADS=1)")
    steps = {}
    single = {**os.environ, "NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    for label, env in [(k, None) for k in meshes] + [(f"{k}/1thr", single) for k in standard]:
        m = meshes[label.split("/")[0]]
        r = run_worker("steps", m["fmu"], args, env=env)
        steps[label] = r
        print(f"{label:>13} | {r['first_step']:>9.3f}s {r['first_iterations']:>4} | {r['warm_median']:>7.3f}s "
              f"{r['warm_min']:>5.3f}s {r['warm_max']:>5.3f}s {r['warm_iterations']:>4.0f} | "
              f"{r['direct_median']:>9.3f}s | {100 * r['overhead_paired']:>+9.1f}% {100 * r['overhead_of_medians']:>+9.1f}% | "
              f"{100 * r['layer_fraction']:>9.2f}% {1e3 * r['layer_median_s']:>6.2f}ms | "
              f"{r['max_rel_diff_drive']:>10.1e} | "
              f"{1e3 * r['null_step_median_s']:>7.2f}ms"
              + ("" if r["converged"] else "  (a step did not converge)"), flush=True)

    # 4. simulate_fmu
    print(f"\n[{load()}]", end="")
    print(f"\n4. fmpy.simulate_fmu, {args.sim_steps} steps of 1 s, AWA 30 -> 60 deg, AWS 8 +- 1 m/s "
          "(fresh process; fmpy imported before timing)")
    print(f"{'mesh':>8} | {'wall':>7} {'to init':>7} {'stepping':>8} {'per step':>8} {'max step':>8} | "
          f"{'iter':>4} {'converged':>9} | {'drive 0 -> end':>16}")
    sims = {}
    for label in standard:
        m = meshes[label]
        r = run_worker("sim", m["fmu"], args)
        sims[label] = r
        print(f"{label:>8} | {r['wall']:>6.1f}s {r['before_steps']:>6.2f}s {r['stepping']:>7.1f}s "
              f"{r['step_median']:>7.3f}s {r['step_max']:>7.3f}s | {r['iterations_median']:>4.0f} "
              f"{'all' if r['all_converged'] else 'NOT all':>9} | {r['drive_first']:>6.0f} -> {r['drive_last']:>5.0f} N",
              flush=True)

    # 5. memory
    print(f"\n[{load()}]", end="")
    print(f"\n5. resident memory, small mesh, {args.memory_steps} steps (AWA 35 +- 1.5 deg)")
    mem = run_worker("memory", meshes["small"]["fmu"], args)
    host_rss = {int(k): v for k, v in mem["rss"].items()}
    rss = {int(k): v for k, v in mem["worker_rss"].items()}
    print("   step      : " + " ".join(f"{k:>6}" for k in rss))
    print("   worker MB : " + " ".join(f"{v:>6.1f}" for v in rss.values()))
    print("   master MB : " + " ".join(f"{v:>6.1f}" for v in host_rss.values()))
    last = args.memory_steps
    growth = rss[last] - rss[100]
    print(f"   master process: {host_rss[100]:.1f} -> {host_rss[last]:.1f} MB ({host_rss[last] - host_rss[100]:+.1f} MB)")
    print(f"   after 100: {rss[100]:.1f} MB, after {last}: {rss[last]:.1f} MB, growth {growth:+.1f} MB "
          f"({1024 * growth / (last - 100):+.2f} kB/step); {mem['wall']:.0f} s, "
          f"{mem['not_converged']} steps not converged")

    print(f"\n{load()} at the end")

    # targets
    d = "mainsail"
    print("\nTargets (default mainsail mesh unless noted)")
    print(f"  instantiate + initialise < {TARGET_INIT_S:g} s: {startup[d]['warm']:.2f} s with the numba cache warm "
          f"(max {startup[d]['warm_max']:.2f} s), {startup[d]['cold']:.2f} s with an empty cache -> "
          f"{verdict(startup[d]['warm'] < TARGET_INIT_S)} (warm cache), "
          f"{verdict(startup[d]['cold'] < TARGET_INIT_S)} (empty cache)")
    print(f"  warm step < {TARGET_WARM_S:g} s: {steps[d]['warm_median']:.3f} s median -> "
          f"{verdict(steps[d]['warm_median'] < TARGET_WARM_S)}")
    print(f"  FMU overhead < {100 * TARGET_OVERHEAD:g} % of a step: paired {100 * steps[d]['overhead_paired']:+.1f} %, "
          f"null step {1e3 * steps[d]['null_step_median_s']:.2f} ms = {100 * steps[d]['null_fraction']:.2f} % of the "
          f"warm step -> {verdict(steps[d]['null_fraction'] < TARGET_OVERHEAD)} (the paired figure carries the "
          "run-to-run noise of the machine)")
    print(f"  no memory growth (< {TARGET_GROWTH_MB:g} MB from step 100 to {last}, small mesh, solver worker): "
          f"{growth:+.1f} MB -> "
          f"{verdict(growth < TARGET_GROWTH_MB)}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
