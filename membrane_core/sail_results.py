"""Per-sail results of a rig (JSON `sails.<name>`, docs/results.md).

The lattice's bound-segment forces are split by the sail their segment lies on (every
mesh edge belongs to one sail of the combined mesh), so the sails' forces and moments
add up to the rig's totals exactly (up to rounding); the Trefftz drag is a sum over
trailing-edge strips and is split the same way. Structural measures are those of the
sail's own elements, reactions and cables (names without the sail prefix).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .aero import vlm
from .io.case_schema import Case
from .io.case_mesh import reference_values
from .io.rigmesh import SailRange, sail_mesh, sail_ranges
from .structure.materials import SLACK, WRINKLED
from .structure.equilibrium import StructureResult, stress_measures


def sail_results(case: Case, mesh, lattice: vlm.Lattice, onset, sol: vlm.VLMSolution, *, q: float,
                 drag_dir: np.ndarray, lift_dir: np.ndarray,
                 structure: StructureResult | None = None) -> dict[str, dict[str, Any]]:
    """{sail name: {lift, drag, CL, CDi, CDi_trefftz, reference_area, force, moment,
    [drive, side, heel_moment, ce_height], [reactions, cable_tension, stress,
    wrinkled_fraction, slack_fraction]}}. Forces N, moments N.m about the origin, areas
    m^2; CL and CDi on the sail's own reference area, q the rig's dynamic pressure (Pa)."""
    xv = sol.lattice_nodes
    mid = 0.5 * (xv[lattice.seg_nodes[:, 0]] + xv[lattice.seg_nodes[:, 1]])
    seg_moment = np.cross(mid, sol.segment_force)
    g_pad = np.append(sol.gamma, 0.0)
    leg_gamma = (lattice.leg_sign * g_pad[lattice.leg_elem]).sum(axis=1)
    strips = vlm.trefftz_strip_drag(lattice, xv, onset, 1.0, sol.gamma, leg_gamma)
    strips = strips * (sol.trefftz_drag / strips.sum()) if strips.sum() else strips   # rho as in the solve
    out = {}
    for sail, r in zip(case.sails, sail_ranges(case, mesh)):
        on = (lattice.seg_nodes[:, 0] >= r.node_start) & (lattice.seg_nodes[:, 0] < r.node_stop)
        te_on = (lattice.te_sides[:, 0] >= r.node_start) & (lattice.te_sides[:, 0] < r.node_stop)
        force = sol.segment_force[on].sum(axis=0)
        moment = seg_moment[on].sum(axis=0)
        area, _ = reference_values(sail, sail_mesh(mesh, r))
        lift, drag = float(force @ lift_dir), float(force @ drag_dir)
        entry: dict[str, Any] = {"lift": lift, "drag": drag, "CL": lift / (q * area), "CDi": drag / (q * area),
                                 "CDi_trefftz": float(strips[te_on].sum()) / (q * area),
                                 "reference_area": area, "force": tuple(float(t) for t in force),
                                 "moment": tuple(float(t) for t in moment)}
        if case.frame == "boat":
            side, heel = float(force[1]), -float(moment[0])
            entry.update(drive=float(force[0]), side=side, heel_moment=heel,
                         ce_height=heel / side if abs(side) > 1e-12 * (abs(force[0]) + 1.0) else float("nan"))
        if structure is not None:
            entry.update(_structure(sail.name, r, structure, mesh.areas[r.elements]))
        out[sail.name] = entry
    return out


def _structure(name: str, r: SailRange, sr: StructureResult, area: np.ndarray) -> dict[str, Any]:
    """The sail's reactions and cable tensions (own names), stress measures (N/m) and
    wrinkled / slack area fractions over its elements r.elements (reference areas m^2)."""
    head = name + "."
    state = sr.state[r.elements]
    return {"reactions": {k[len(head):]: tuple(float(t) for t in v) for k, v in sr.reactions.items()
                          if k.startswith(head)},
            "cable_tension": {k[len(head):]: float(v) for k, v in sr.cable_tension.items() if k.startswith(head)},
            "stress": stress_measures(sr.principal_stress[r.elements], area),
            "wrinkled_fraction": float(area[state == WRINKLED].sum() / area.sum()),
            "slack_fraction": float(area[state == SLACK].sum() / area.sum())}
