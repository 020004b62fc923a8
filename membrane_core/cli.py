"""The membrane-wing command. Exit status: 0 converged, 2 bad input (one line on stderr),
3 ran but did not converge (the JSON is still written, with status and reason), 130
interrupted (README: Exit codes)."""
from __future__ import annotations

import argparse
import json
import logging
import sys

from . import __version__
from .io.case_schema import CaseError
from .io.case import builtin_cases, load_case
from .io.mesh import MeshError
from .io.outputs import check_output_path, one_line
from .structure.model import StructureError

log = logging.getLogger(__name__)
USER_ERRORS = (CaseError, MeshError, StructureError)
EXIT_OK, EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, like every other input error
        self.exit(EXIT_BAD_INPUT, f"membrane-wing: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="membrane-wing", description="Aeroelastic analysis of membrane wings.",
                                epilog="exit status: 0 converged, 2 bad input, 3 ran but did not converge "
                                       "(JSON still written), 4 sweep lost its dask workers, 130 interrupted")
    p.add_argument("--version", action="version", version=f"membrane-wing {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("cases", help="list the built-in cases")
    s = sub.add_parser("solve", help="solve one case")
    s.add_argument("case", help="a case file (.toml) or a built-in case name")
    s.add_argument("--rigid", action="store_true", help="freeze the shape (pure aerodynamics)")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a case-file key by its dotted path (repeatable)")
    s.add_argument("--json", metavar="PATH",
                   help="write the result as JSON ('-' for stdout; keys in docs/results.md)")
    s.add_argument("--vtu", metavar="PATH", help="write the loaded mesh for ParaView")
    s.add_argument("--plot", metavar="PATH",
                   help="write a figure (.png/.pdf/.svg): pressure map, principal stresses, loaded vs unloaded shape")
    sub.add_parser("sweep", add_help=False,
                   help="one solve per grid point: sweep CASE --set KEY=START:STOP:STEP ... --csv PATH "
                        "[--workers N | --scheduler ADDRESS] [--resume] [--rigid] [--vpp PATH] [--plot PATH] "
                        "[--vtu-dir DIR] [--worker-timeout S] (docs/sweep.md)")
    b = sub.add_parser("build-fmu", help="build and validate MembraneWing.fmu (same as python build_fmu.py)")
    b.add_argument("case", nargs="?", default="mainsail", help="case file or built-in case (default: mainsail)")
    b.add_argument("-o", "--output", default="dist/MembraneWing.fmu", help="FMU path")
    return p




def main(argv: list[str] | None = None) -> int:
    args_list = sys.argv[1:] if argv is None else list(argv)
    if args_list[:1] == ["sweep"]:  # the sweep parses its own options (membrane_core.sweep)
        from .sweep import main as sweep_main

        return sweep_main(args_list[1:])
    parser = _parser()
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:  # argparse already printed a one-line usage error
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="membrane-wing: %(levelname)s: %(message)s")
    try:
        if args.command == "cases":
            for name, text in builtin_cases().items():
                print(f"{name:24s} {text}")
            return 0
        if args.command == "solve":
            return _solve(args)
        if args.command == "build-fmu":
            from .fmu_build import main as build_main
            return build_main(["--case", args.case, "-o", args.output])
    except USER_ERRORS as exc:
        print(f"membrane-wing: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print("membrane-wing: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _solve(args) -> int:
    import numpy as np

    from .analysis import solve

    case = load_case(args.case, args.overrides)
    # every output path is checked before the solve, not found unwritable after it
    if args.json and args.json != "-":
        check_output_path("--json", args.json)
    if args.vtu:
        check_output_path("--vtu", args.vtu, suffix=".vtu")
    if args.plot:
        from .plots import check_figure_path

        _for_option("--plot", check_figure_path, args.plot)
    with np.errstate(all="ignore"):      # a diverging solve reports its status, not numpy's warnings
        result = solve(case, rigid=args.rigid)      # carries its validity warnings
    data = result.to_json()
    if args.json == "-":
        json.dump(data, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif args.json:
        try:
            with open(args.json, "w") as fh:
                json.dump(data, fh, indent=2)
        except OSError as exc:
            raise CaseError(f"--json {args.json}: cannot write it ({exc.strerror or exc})") from None
    if args.vtu:
        from .io.export import write_result_vtu

        _for_option("--vtu", write_result_vtu, args.vtu, result)
    if args.plot:
        from .plots import plot_result

        _for_option("--plot", plot_result, result, args.plot)
    if args.json != "-":
        _summary(data)
        for what in ("vtu", "plot"):
            if getattr(args, what):
                print(f"{what:26s} {getattr(args, what)}")
    for w in result.warnings:
        print(f"membrane-wing: warning: {w}", file=sys.stderr)
    if result.status == "invalid":
        print(f"membrane-wing: error: {case.source}: {one_line(Exception(result.reason or 'invalid case'))}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if result.status != "converged":
        print(f"membrane-wing: not converged: {case.source}: {one_line(Exception(result.reason or result.status))}"
              f"; the numbers are those of the last iterate, not a solution (exit status {EXIT_NOT_CONVERGED})",
              file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def _for_option(option: str, fn, *args):
    """fn(*args), its ValueError (a path that cannot be written) turned into the one-line
    CaseError of the command-line option that named the path."""
    try:
        return fn(*args)
    except ValueError as exc:
        raise CaseError(f"{option}: {exc}") from None


def _summary(d: dict) -> None:
    """A short human-readable table of the main scalars (keys that are null are left out)."""
    rows = [("case", "case"), ("status", "status"), ("iterations", "iterations"), ("residual", "residual"),
            ("elements", "n_elements"), ("CL", "CL"), ("CDi (near field)", "CDi"), ("CDi (Trefftz)", "CDi_trefftz"),
            ("CD viscous", "CD_viscous"), ("CD total", "CD_total"),
            ("lift [N]", "lift"), ("drag [N]", "drag"), ("drag total [N]", "drag_total"), ("drive [N]", "drive"),
            ("drive total [N]", "drive_total"), ("side [N]", "side"), ("separated", "separated"),
            ("heel moment [N.m]", "heel_moment"), ("CE height [m]", "ce_height"),
            ("max displacement [m]", "max_displacement"), ("wrinkled fraction", "wrinkled_fraction"),
            ("slack fraction", "slack_fraction")]
    for label, key in rows:
        v = d.get(key)
        if v is not None:
            print(f"{label:26s} {v:.6g}" if isinstance(v, float) else f"{label:26s} {v}")
    if d.get("stress"):
        print(f"{'stress [N/m]':26s} max {d['stress']['max_principal']:.4g}, min {d['stress']['min_principal']:.4g}")
    for group, f in (d.get("reactions") or {}).items():
        print(f"{'reaction ' + group + ' [N]':26s} [{f[0]:.4g}, {f[1]:.4g}, {f[2]:.4g}]")
    for name, t in (d.get("cable_tension") or {}).items():
        print(f"{'tension ' + name + ' [N]':26s} {t:.4g}")
    for name, sail in (d.get("sails") or {}).items():       # a rig: one line per sail
        parts = [f"{k} {sail[k]:.4g}" for k in ("CL", "lift", "drive", "side", "ce_height") if sail.get(k) is not None]
        print(f"{'sail ' + name:26s} {', '.join(parts)}")
    for name, m in (d.get("batten_moment") or {}).items():
        print(f"{'moment ' + name + ' [N.m]':26s} {m:.4g}")
    for s in d.get("sections") or ():
        print(f"{'section %.0f %%' % (100 * s['height_fraction']):26s} camber {s['camber']:.3f}, draft "
              f"{s['draft']:.3f}, chord angle {s['chord_angle_deg']:.1f} deg")
    if d.get("status") != "converged" and d.get("reason"):
        print(f"{'reason':26s} {d['reason']}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
