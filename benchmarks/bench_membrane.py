"""Clamped circular membrane under uniform pressure: this code vs CalculiX side by side.

Reference: Hencky's (1915) series solution of the Foppl membrane equations (re-derived by
Fichter 1997, NASA TP-3658), w0 = K(nu) a (p a / E t)^(1/3); K(0.3) = 0.6534 computed by the
series in tests/test_structure_physics.py. Both codes mesh the same structured polar
triangulation (rings of 6k nodes) and start from the flat sheet.

CalculiX (ccx, `apt-get install -y calculix-ccx`): M3D3 membrane elements, NLGEOM, three
steps - a thermal prestress (strain 1e-4) that gives the flat sheet out-of-plane
stiffness, the pressure (consistent nodal loads p A/3 along z: a dead load), then the
prestress removed, so the final state is the same stress-free-reference problem. (With a prestress strain of 1e-7 ccx's Newton
cut back until it gave up.) ccx runs single-threaded (OMP_NUM_THREADS=1), like ours.

Run:  .venv/bin/python benchmarks/bench_membrane.py   (prints a table)
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_structure_physics import disc, hencky_coefficient  # noqa: E402

from membrane_core.io.case_schema import RestraintSpec, SolverSpec  # noqa: E402
from membrane_core.structure.materials import Isotropic  # noqa: E402
from membrane_core.structure.model import build_model  # noqa: E402
from membrane_core.solve.structural import solve_structure

A, E, T, NU = 1.0, 1.0e6, 1.0e-3, 0.3
LOAD = 1e-4                      # p a / (E t)
P = LOAD * E * T / A             # Pa


def ours(mesh):
    t0 = time.perf_counter()
    model = build_model(mesh, Isotropic(Ed=E * T, nu=NU), [RestraintSpec(set="rim", type="fixed")],
                        pressure=P, solver=SolverSpec(tolerance=1e-8, max_iterations=60))
    res = solve_structure(model)
    dt = time.perf_counter() - t0
    return abs(res.displacement[0, 2]), dt, res.iterations, res.status


def calculix(mesh, workdir: Path):
    ccx = shutil.which("ccx")
    if ccx is None:
        return None
    nodes, tri = mesh.nodes, mesh.triangles
    # *DLOAD P on M3D3 had no effect in ccx 2.20 here (zero displacement), so the pressure is
    # applied as its consistent nodal loads p A / 3 along z (a dead load, not a follower)
    nodal_load = np.bincount(tri.ravel(), weights=np.repeat(P * mesh.areas / 3, 3), minlength=len(nodes))
    lines = ["*NODE, NSET=NALL"]
    lines += [f"{i + 1}, {x:.12e}, {y:.12e}, {z:.12e}" for i, (x, y, z) in enumerate(nodes)]  # ccx: <= 20 chars a field
    lines.append("*ELEMENT, TYPE=M3D3, ELSET=EALL")
    lines += [f"{k + 1}, {a + 1}, {b + 1}, {c + 1}" for k, (a, b, c) in enumerate(tri)]
    lines.append("*NSET, NSET=RIM")
    rim = mesh.node_sets["rim"] + 1
    lines += [", ".join(str(v) for v in rim[i:i + 12]) for i in range(0, len(rim), 12)]
    lines += ["*NSET, NSET=CENTRE", "1",
              "*MATERIAL, NAME=FILM", "*ELASTIC", f"{E:.6e}, {NU}", "*EXPANSION", "1.0",
              "*MEMBRANE SECTION, ELSET=EALL, MATERIAL=FILM", f"{T:.6e}",
              "*BOUNDARY", "RIM, 1, 3",
              "*INITIAL CONDITIONS, TYPE=TEMPERATURE", "NALL, 0.0",
              # step 1: thermal prestress (strain 1e-4); step 2: the pressure
              "*STEP, NLGEOM, INC=500", "*STATIC", "1.0, 1.0",
              "*TEMPERATURE", "NALL, -1.0e-4",
              "*END STEP",
              "*STEP, NLGEOM, INC=500", "*STATIC", "0.05, 1.0, 1e-8, 0.25",
              "*CLOAD"] + [f"{i + 1}, 3, {f:.12e}" for i, f in enumerate(nodal_load) if f] + [
              "*END STEP",
              # step 3: remove the prestress; the final state is the stress-free-reference problem
              "*STEP, NLGEOM, INC=500", "*STATIC", "0.05, 1.0, 1e-8, 0.25",
              "*TEMPERATURE", "NALL, 0.0",
              "*NODE PRINT, NSET=CENTRE", "U",
              "*END STEP"]
    (workdir / "disc.inp").write_text("\n".join(lines) + "\n")
    t0 = time.perf_counter()
    proc = subprocess.run([ccx, "-i", "disc"], cwd=workdir, capture_output=True, text=True,
                          env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    dt = time.perf_counter() - t0
    dat = (workdir / "disc.dat")
    if proc.returncode != 0 or not dat.exists():
        return float("nan"), dt, "ccx failed: " + proc.stdout[-200:].replace("\n", " ")
    text = dat.read_text()
    rows = re.findall(r"^\s*1\s+(\S+)\s+(\S+)\s+(\S+)\s*$", text, re.M)
    if not rows:
        return float("nan"), dt, "no displacement in disc.dat"
    return abs(float(rows[-1][2])), dt, "ok"


def main():
    exact = hencky_coefficient(NU) * A * LOAD ** (1 / 3)
    have_ccx = shutil.which("ccx") is not None
    if not have_ccx:
        print("CalculiX (ccx) is not installed: apt-get install -y calculix-ccx; timing this code only")
    print(f"Hencky w0 = {exact:.6e} m (K = {hencky_coefficient(NU):.5f}, p a/(E t) = {LOAD:g})")
    print(f"{'rings':>5} {'nodes':>6} {'elems':>6} | {'ours err %':>10} {'ours s':>7} {'it':>3} | "
          f"{'ccx err %':>9} {'ccx s':>7} | {'ccx/ours time':>13}")
    for rings in (8, 16, 32):
        mesh = disc(rings, A)
        w, dt, it, status = ours(mesh)
        row = f"{rings:>5} {mesh.n_nodes:>6} {mesh.n_elements:>6} | {100 * (w / exact - 1):>+10.3f} {dt:>7.2f} {it:>3} |"
        if have_ccx:
            with tempfile.TemporaryDirectory() as tmp:
                wc, dtc, note = calculix(mesh, Path(tmp))
            row += f" {100 * (wc / exact - 1):>+9.3f} {dtc:>7.2f} | {dtc / dt:>13.2f}"
            if note != "ok":
                row += f"  ({note})"
        else:
            row += f" {'-':>9} {'-':>7} | {'-':>13}"
        print(row, flush=True)


if __name__ == "__main__":
    main()
