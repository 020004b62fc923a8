"""The VPP co-simulation (examples/vpp_cosim) with and without the sail's stability test.

Builds YachtModel.fmu and MembraneWing.fmu of this tree into a temporary folder (next to
a copy of OspSystemStructure.xml), then runs examples/vpp_cosim/run_vpp.py until the boat
speed settles, with the sail FMU's check_stability = true (its default) and = false
(`--no-stability-check`), alternated `--repeats` times, each run in a fresh process.
Prints the wall time of each run, the steady state it reached, and the ratio of the
median wall times; the two steady states should agree to the digits printed.

    python benchmarks/bench_vpp.py [--case mainsail] [--repeats 1]
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "vpp_cosim"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"vpp_cosim_{name}", EXAMPLE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def worker(system: str, case: str, check: bool) -> dict:
    argv = ["--system", system, "--case", case, "--quiet"] + ([] if check else ["--no-stability-check"])
    final = _load("run_vpp").main(argv)
    return {k: final[k] for k in ("V", "V_kn", "heel", "sail_drive", "resistance", "steps", "wall_time", "settled")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="mainsail", help="sail case built into MembraneWing.fmu (default mainsail)")
    ap.add_argument("--repeats", type=int, default=1, help="runs of each variant, alternated (default 1)")
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        system, case, check = args.worker
        print(json.dumps(worker(system, case, check == "true")))
        return
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory(prefix="bench_vpp_") as tmp:
        system = Path(tmp) / "OspSystemStructure.xml"
        shutil.copy2(EXAMPLE / "OspSystemStructure.xml", system)
        _load("build").build_all(Path(tmp) / "build", case=args.case, force=True)
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        runs: dict[bool, list[dict]] = {True: [], False: []}
        print(f"{'check_stability':>15} | {'wall':>7} {'steps':>5} | {'V [m/s]':>9} {'heel':>7} {'drive':>8} "
              f"{'resist.':>8} | settled")
        for _ in range(args.repeats):
            for check in (True, False):
                cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(system), args.case,
                       "true" if check else "false"]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tmp)
                if out.returncode != 0:
                    raise SystemExit(f"the run with check_stability = {check} failed:\n{out.stderr[-3000:]}")
                r = json.loads(out.stdout.strip().splitlines()[-1])
                runs[check].append(r)
                print(f"{str(check).lower():>15} | {r['wall_time']:6.1f}s {r['steps']:>5} | {r['V']:9.5f} "
                      f"{r['heel']:7.3f} {r['sail_drive']:8.2f} {r['resistance']:8.2f} | {r['settled']}", flush=True)
    with_test = statistics.median(r["wall_time"] for r in runs[True])
    without = statistics.median(r["wall_time"] for r in runs[False])
    dv = max(abs(a["V"] - b["V"]) for a, b in zip(runs[True], runs[False]))
    print(f"median wall time {with_test:.1f} s with the test, {without:.1f} s without: {with_test / without:.2f}x; "
          f"largest difference in the steady boat speed {dv:.1e} m/s")
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
