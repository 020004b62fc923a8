"""The mainsail's leech hook, from the structure alone (docs/convergence.md, "Why the mainsail drifted").

Takes the aerodynamic pressure of one coupled solve of the mainsail (at --source
divisions), freezes it as a function of chord fraction and height, and solves the
structure alone under it on each mesh of --divisions. Prints per mesh: the sail's volume
(displacement normal to the sail plane integrated over the area), the slope of the last
element row at mid height relative to the chord, and the drive the rigid lattice gives on
that frozen-pressure shape. With --step-cost it times instead a cold coupled solve and
three warm steps of +1, +1, -1 degree AWA per mesh (the FMU's step). With --former the
sail is the one the study was first made on: the built-in mainsail without its designed
mould, battens and corner rings (a flat-cut sail with point corners).

    python examples/leech_hook.py --divisions 10 20 40 [--former] [--set material.bending=0 ...]
    python examples/leech_hook.py --step-cost --divisions 10 20 28
"""
from __future__ import annotations

import argparse
import time
import tomllib

import numpy as np
from matplotlib.tri import LinearTriInterpolator, Triangulation
from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

from membrane_core import analysis
from membrane_core.aero import vlm
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import CaseText, case_from_data, load_case
from membrane_core.solve.structural import solve_structure
from membrane_core.structure.from_case import build_structure

TACK = np.array([0.0, 0.0, 1.8])          # the built-in mainsail's corners (mainsail.toml)
CLEW = np.array([-4.3467, 1.1647, 1.8])
LUFF, FOOT = 13.0, 4.5
BOOM = (CLEW - TACK) / np.linalg.norm(CLEW - TACK)
NORMAL = np.cross(BOOM, [0.0, 0.0, 1.0])  # normal of the flat sail's plane


def sail_coordinates(X: np.ndarray) -> np.ndarray:
    """Reference points (..., 3) -> (chord fraction from the luff, height above the tack)."""
    s, z = (X - TACK) @ BOOM, X[..., 2] - TACK[2]
    return np.stack([s / (FOOT * (1 - z / LUFF) + 1e-12), z], -1)


def mainsail(overrides: list[str], former: bool = False):
    """The built-in mainsail with overrides; former: without its [design] mould, its
    [[batten]]s and the radius of its corner restraints, the sail the study began with."""
    if not former:
        return load_case("mainsail", overrides)
    text = CaseText.read("mainsail")
    data = tomllib.loads(text.text)
    data.pop("design", None)
    data.pop("batten", None)
    for r in data.get("restraint", []):
        r.pop("radius", None)
    return case_from_data(data, overrides, "mainsail (former: no mould, battens or corner rings)", text.base_dir)


def frozen_pressure(source: int, overrides: list[str], former: bool = False):
    r = analysis.solve(mainsail([f"mesh.divisions=[{source}]", *overrides], former))
    at = sail_coordinates(r.mesh.centroids)
    lin, near = LinearNDInterpolator(at, r.fields["pressure_jump"]), NearestNDInterpolator(at, r.fields["pressure_jump"])

    def pressure(points):
        p = lin(points)
        p[np.isnan(p)] = near(points[np.isnan(p)])
        return p
    return pressure


def hook(d: int, pressure, overrides: list[str], former: bool = False) -> dict:
    case = mainsail([f"mesh.divisions=[{d}]", "aero.enabled=false", "solver.load_steps=4",
                     "solver.max_iterations=200", *overrides], former)
    mesh = build_mesh(case)
    res = solve_structure(build_structure(case, mesh), pressure=pressure(sail_coordinates(mesh.centroids)))
    u = res.positions - mesh.nodes
    volume = float(((u[mesh.triangles].mean(axis=1) @ NORMAL) * mesh.areas).sum())
    w = LinearTriInterpolator(Triangulation((mesh.nodes - TACK) @ BOOM, mesh.nodes[:, 2] - TACK[2], mesh.triangles),
                              u @ NORMAL)
    # the leech at mid height, from the mesh's own leech nodes: the designed sail is cambered,
    # so its leech projects a little inside FOOT (1 - z / LUFF) on the boom line
    leech = mesh.nodes[mesh.node_sets["leech"]]
    ls, lz = (leech - TACK) @ BOOM, leech[:, 2] - TACK[2]
    z = 0.5 * LUFF
    chord = float(np.interp(z, *(a[np.argsort(lz)] for a in (lz, ls))))
    h = chord / (d / 2)                                   # chordwise element size at mid height
    slope = (float(w(chord * (1 - 1e-9), z)) - float(w(chord - 0.5 * h, z))) / (0.5 * h)
    rigid = mainsail([f"mesh.divisions=[{d}]", *overrides], former)
    onset = analysis.onset_for(rigid)
    sol = vlm.solve(analysis.lattice_for(rigid, mesh, onset), res.positions, onset, rigid.flow.rho)
    return {"elements": mesh.n_elements, "status": res.status, "volume": volume, "leech_slope": slope,
            "drive": analysis.boat_outputs(sol.force, sol.moment)["drive"]}


def step_cost(d: int, overrides: list[str], former: bool = False) -> str:
    t0 = time.perf_counter()
    r = analysis.solve(mainsail([f"mesh.divisions=[{d}]", *overrides], former))
    out = [f"{r.mesh.n_elements} elements: cold {time.perf_counter() - t0:.2f} s ({r.iterations} it)"]
    x = r.nodes
    for awa in (36.0, 37.0, 36.0):
        t0 = time.perf_counter()
        r = analysis.solve(mainsail([f"mesh.divisions=[{d}]", f"flow.awa_deg={awa}", *overrides], former), x0=x)
        out.append(f"AWA {awa:g}: {time.perf_counter() - t0:.2f} s ({r.iterations} it)")
        x = r.nodes
    return ", ".join(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--divisions", type=int, nargs="+", default=[10, 20, 40])
    ap.add_argument("--source", type=int, default=20, help="mesh of the coupled solve whose pressure is frozen")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--step-cost", action="store_true")
    ap.add_argument("--former", action="store_true", help="the sail without mould, battens and corner rings")
    args = ap.parse_args(argv)
    if args.step_cost:
        for d in args.divisions:
            print(step_cost(d, args.overrides, args.former), flush=True)
        return
    pressure = frozen_pressure(args.source, args.overrides, args.former)
    for d in args.divisions:
        row = hook(d, pressure, args.overrides, args.former)
        print(f"{row['elements']:5d} elements {row['status']}: volume {row['volume']:.4f} m^3, leech-row slope "
              f"{row['leech_slope']:+.3f}, rigid-lattice drive {row['drive']:.1f} N", flush=True)


if __name__ == "__main__":
    main()
