"""AVL reference for the slot arrangement of two flat plates (tests/test_rig_slot.py).

Two rectangular flat plates, half span 3 m each (mirrored about y = 0), alpha 4 deg,
wing frame (x downstream, z up):
  rear  plate: leading edge x = 0,    z = 0,   chord 1.0 m;
  front plate: leading edge x = -0.4, z = 0.1, chord 0.6 m (ahead of the rear plate and
  0.1 m to its suction side; its trailing edge at x = 0.2 overlaps a fifth of the rear chord).
Each plate is also solved alone. AVL (optvl's OVLSolver, `YDUPLICATE 0.0`, cosine
chordwise spacing, uniform spanwise) is refined spanwise until the per-plate CL settles
(it converges slowly spanwise, the front plate's trailing legs passing 0.1 m above the
rear plate; chordwise refinement changes < 1e-4); the finest run the AVL limits allow
(NVMAX 5000 vortices, 500 strips) is the reference.

    python benchmarks/avl_slot.py            # prints the table, writes benchmarks/avl_slot.json

CL of each plate is AVL's `CL surf` (on the plate's own area), the total CL on the sum
of the two areas.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import peers  # noqa: E402

ALPHA_DEG = 4.0
HALF_SPAN = 3.0
PLATES = {"rear": (0.0, 0.0, 1.0), "front": (-0.4, 0.1, 0.6)}   # x_le, z, chord (m)
N_CHORD = {"rear": 10, "front": 6}
SPANWISE = (32, 64, 96, 120)
OUT = Path(__file__).with_name("avl_slot.json")


def geometry(names, n_span: int) -> str:
    area = sum(2 * HALF_SPAN * PLATES[n][2] for n in names)
    lines = ["slot plates", "0.0", "0 0 0.0", f"{area} 1.0 {2 * HALF_SPAN}", "0 0 0", "#"]
    for n in names:
        x, z, c = PLATES[n]
        lines += ["SURFACE", n, f"{N_CHORD[n]} 1.0 {n_span} 0.0", "YDUPLICATE", "0.0",
                  "SECTION", f"{x} 0.0 {z} {c} 0.0", "SECTION", f"{x} {HALF_SPAN} {z} {c} 0.0", ""]
    return "\n".join(lines)


def run(names, n_span: int) -> dict:
    solver, _ = peers.avl_solver(geometry(names, n_span))
    solver.set_variable("alpha", ALPHA_DEG)
    solver.set_variable("beta", 0.0)
    solver.execute_run()
    surf = solver.get_surface_forces()
    out = {n: float(surf[n]["CL surf"]) for n in names}
    out["total"] = float(solver.get_total_forces()["CL"])
    return out


def main() -> dict:
    table = {}
    for n_span in SPANWISE:
        row = {"slot": run(("rear", "front"), n_span), "rear_alone": run(("rear",), n_span)["rear"],
               "front_alone": run(("front",), n_span)["front"]}
        table[n_span] = row
        s = row["slot"]
        print(f"n_span {n_span:4d}: slot total {s['total']:.5f} rear {s['rear']:.5f} front {s['front']:.5f}; "
              f"alone rear {row['rear_alone']:.5f} front {row['front_alone']:.5f}", flush=True)
        peers.clear_avl_cache()
    finest = table[SPANWISE[-1]]
    ref = {"source": "AVL via optvl (benchmarks/avl_slot.py)", "alpha_deg": ALPHA_DEG, "half_span": HALF_SPAN,
           "plates": PLATES, "n_chord": N_CHORD, "n_span": SPANWISE[-1],
           "CL_total": finest["slot"]["total"], "CL_rear": finest["slot"]["rear"],
           "CL_front": finest["slot"]["front"], "CL_rear_alone": finest["rear_alone"],
           "CL_front_alone": finest["front_alone"], "optvl": peers.peer_versions()["optvl"],
           "refinement": {str(k): v for k, v in table.items()}}
    OUT.write_text(json.dumps(ref, indent=1) + "\n")
    return ref


if __name__ == "__main__":
    main()
