"""Velocity prediction by co-simulation: YachtModel.fmu + MembraneWing.fmu in libcosim (libcosimpy).

    python examples/vpp_cosim/run_vpp.py [--case CASE] [--system OspSystemStructure.xml]
                                         [--tol 2e-4] [--window 5] [--t-max 300] [--quiet]
                                         [--no-stability-check]

Builds the FMUs into build/ next to the system structure file when they are missing
(build.py), loads OspSystemStructure.xml with CosimExecution.from_osp_config_file and steps
it one base step at a time until the boat speed settles: |V(t) - V(t - window steps)| < tol
(and the sail equilibrium converged), or t >= t_max. Prints a table of the history and the
final steady state; main() returns the final values as a dict. --no-stability-check sets
the sail FMU's parameter check_stability to false: no stability test of each equilibrium
(its output `stable` then stays true), a faster run.
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load_build():
    """build.py of this folder (loaded by path: a module named `build` may be installed)."""
    spec = importlib.util.spec_from_file_location("vpp_cosim_build", HERE / "build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


build_all = _load_build().build_all

SYSTEM = HERE / "OspSystemStructure.xml"
YACHT_OUT = ["V", "V_kn", "heel", "AWS", "AWA", "resistance", "righting_moment", "acceleration", "drive",
             "heel_moment"]
SAIL_OUT = ["drive_total", "side", "heel_moment", "lift", "drag"]     # drive with the viscous drag
KNOT = 1852.0 / 3600.0


def run(system: str | Path = SYSTEM, case: str = "mainsail", tol: float = 2e-4, window: int = 5,
        t_max: float = 300.0, quiet: bool = False, check_stability: bool = True) -> dict:
    """Run the co-simulation described by `system` until the boat speed settles; return the final state."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    system = Path(system).resolve()
    build_all(system.parent / "build", case=case)  # the sources in the file are build/*.fmu
    log_output_level(CosimLogLevel.WARNING)
    started = time.perf_counter()
    execution = CosimExecution.from_osp_config_file(str(system))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    yacht = execution.slave_index_from_instance_name("YachtModel")
    sail = execution.slave_index_from_instance_name("MembraneWing")
    yref = {v.name.decode(): v.reference for v in execution.slave_variables(yacht)}
    sref = {v.name.decode(): v.reference for v in execution.slave_variables(sail)}
    if not check_stability and not execution.boolean_initial_value(sail, sref["check_stability"], False):
        raise RuntimeError(f"libcosim refused check_stability = false: {get_last_error_message()}")

    def sample() -> dict:
        y = dict(zip(YACHT_OUT, observer.last_real_values(yacht, [yref[n] for n in YACHT_OUT])))
        s = dict(zip(SAIL_OUT, observer.last_real_values(sail, [sref[n] for n in SAIL_OUT])))
        row = {"t": execution.status().current_time * 1e-9, **y,
               "sail_drive": s["drive_total"], "side": s["side"], "sail_heel_moment": s["heel_moment"],
               "lift": s["lift"], "drag": s["drag"],
               "converged": bool(observer.last_boolean_values(sail, [sref["converged"]])[0])}
        return row

    header = (f"{'t [s]':>7} {'V [kn]':>8} {'V [m/s]':>9} {'heel':>7} {'AWA':>7} {'AWS':>7} {'drive':>8} "
              f"{'resist.':>8} {'heel_mom':>9} {'RM':>9}")
    if not quiet:
        print(header)
    history = []
    settled = False
    while True:
        if not execution.step():
            raise RuntimeError(f"libcosim step failed at t = {execution.status().current_time * 1e-9:g} s: "
                               f"{get_last_error_message()}")
        row = sample()
        history.append(row)
        if not quiet:
            print(f"{row['t']:7.1f} {row['V_kn']:8.4f} {row['V']:9.5f} {row['heel']:7.3f} {row['AWA']:7.3f} "
                  f"{row['AWS']:7.3f} {row['sail_drive']:8.2f} {row['resistance']:8.2f} "
                  f"{row['sail_heel_moment']:9.1f} {row['righting_moment']:9.1f}"
                  + ("" if row["converged"] else "  (sail not converged)"))
        if len(history) > window and row["converged"]:
            if abs(row["V"] - history[-1 - window]["V"]) < tol:
                settled = True
                break
        if row["t"] >= t_max - 1e-9:
            break
    elapsed = time.perf_counter() - started
    final = dict(history[-1])
    final.update(settled=settled, steps=len(history), wall_time=elapsed,
                 dV_window=abs(history[-1]["V"] - history[-1 - window]["V"]) if len(history) > window else math.nan,
                 history=history)
    if not quiet:
        print()
        print("steady state" if settled else f"NOT settled by t = {final['t']:g} s (|dV| over {window} steps "
              f"{final['dV_window']:.2e} m/s >= {tol:g})")
        print(f"  V          {final['V']:.4f} m/s = {final['V_kn']:.3f} kn")
        print(f"  heel       {final['heel']:.3f} deg")
        print(f"  AWS, AWA   {final['AWS']:.3f} m/s, {final['AWA']:.3f} deg")
        print(f"  drive      {final['sail_drive']:.2f} N   resistance {final['resistance']:.2f} N "
              f"(difference {100 * (final['sail_drive'] - final['resistance']) / final['sail_drive']:+.3f} %)")
        print(f"  heel_moment {final['sail_heel_moment']:.1f} N.m   righting moment {final['righting_moment']:.1f} N.m")
        print(f"  side force {final['side']:.1f} N, lift {final['lift']:.1f} N, drag {final['drag']:.1f} N")
        print(f"  {len(history)} steps to t = {final['t']:g} s in {elapsed:.1f} s wall time")
    return final


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", default=str(SYSTEM), help="OSP system structure file (default: the one here)")
    ap.add_argument("--case", default="mainsail", help="sail case used when MembraneWing.fmu must be built")
    ap.add_argument("--tol", type=float, default=2e-4, help="settled when |dV| over the window < tol [m/s]")
    ap.add_argument("--window", type=int, default=5, help="window in steps for the settling test")
    ap.add_argument("--t-max", type=float, default=300.0, help="longest simulated time [s]")
    ap.add_argument("--quiet", action="store_true", help="print nothing")
    ap.add_argument("--no-stability-check", action="store_true",
                    help="skip the sail's stability test of each equilibrium (FMU parameter check_stability)")
    args = ap.parse_args(argv)
    return run(args.system, case=args.case, tol=args.tol, window=args.window, t_max=args.t_max, quiet=args.quiet,
               check_stability=not args.no_stability_check)


if __name__ == "__main__":
    result = main()
    sys.exit(0 if result["settled"] else 1)
