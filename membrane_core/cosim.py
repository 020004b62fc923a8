"""Co-simulation semantics behind MembraneWing.fmu (membrane_core.fmi and the solver
worker in fmu_src/ only map FMI variables to these functions).

Each communication point is the quasi-static equilibrium for the inputs at the end of the
step, warm-started from the previous shape, or first from the line through the last two
shapes when the inputs move along their last change, ahead or back (secant_start). A large input
jump is crossed by internal continuation (the inputs are interpolated in sub-steps). The variable names produced
here are the FMU's contract (README, "MembraneWing.fmu").
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from .aero.flow import heel_rotation
from .analysis import solve
from .io.case_schema import Case
from .io.results import Result

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Inputs:
    """AWS [m/s]; AWA [deg] (wing frame: angle of attack); heel [deg] (boat frame);
    displacements: restraint group -> (dx, dy, dz) [m] of a prescribed-displacement group."""

    AWS: float
    AWA: float
    heel: float = 0.0
    displacements: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)


def displacement_groups(case: Case) -> list[str]:
    """Names of the prescribed-displacement restraint groups (FMU inputs G.dx, G.dy, G.dz)."""
    return [r.name or r.set for r in case.restraints if r.type == "displacement"]


def reaction_groups(case: Case) -> list[str]:
    out = []
    for r in case.restraints:
        name = r.name or r.set
        if r.type != "force" and name not in out:
            out.append(name)
    return out


def cable_names(case: Case) -> list[str]:
    return [c.name or c.set for c in case.cables]


def default_inputs(case: Case) -> Inputs:
    f = case.flow
    disp = {r.name or r.set: tuple(r.displacement or (0.0, 0.0, 0.0)) for r in case.restraints
            if r.type == "displacement"}
    if case.frame == "boat":
        return Inputs(AWS=f.aws if f.aws is not None else 0.0, AWA=f.awa_deg or 0.0, heel=f.heel_deg,
                      displacements=disp)
    return Inputs(AWS=f.speed, AWA=f.alpha_deg, displacements=disp)


# accepted input ranges (the FMU declares the same min/max in modelDescription.xml)
AWA_RANGE = (-180.0, 180.0)    # deg
HEEL_RANGE = (-89.0, 89.0)     # deg: at 90 deg the rig lies in the water plane


def check_inputs(inputs: Inputs) -> str | None:
    """A one-line reason, naming the input, when the inputs cannot be solved, else None."""
    for name, value in (("AWS", inputs.AWS), ("AWA", inputs.AWA), ("heel", inputs.heel)):
        if not math.isfinite(value):
            return f"input {name} = {value} is not a finite number"
    if inputs.AWS < 0:
        return f"input AWS = {inputs.AWS:g} m/s must not be negative"
    if inputs.AWS == 0:
        return "input AWS = 0 m/s: without wind nothing holds the sail's shape (no equilibrium)"
    if not AWA_RANGE[0] <= inputs.AWA <= AWA_RANGE[1]:
        return f"input AWA = {inputs.AWA:g} deg must lie within [{AWA_RANGE[0]:g}, {AWA_RANGE[1]:g}]"
    if not HEEL_RANGE[0] <= inputs.heel <= HEEL_RANGE[1]:
        return f"input heel = {inputs.heel:g} deg must lie within [{HEEL_RANGE[0]:g}, {HEEL_RANGE[1]:g}]"
    for group, d in inputs.displacements.items():
        for axis, v in zip("xyz", d):
            if not math.isfinite(v):
                return f"input {group}.d{axis} = {v} is not a finite number"
    return None


def is_port_tack(base: Case, inputs: Inputs) -> bool:
    """Boat frame, wind over port (AWA < 0)."""
    return base.frame == "boat" and inputs.AWA < 0


def mirrored(inputs: Inputs) -> Inputs:
    """The inputs mirrored about the boat's centreplane (y -> -y): AWA and heel change sign
    and so do the restraint displacements along y. A port-tack case is solved as the
    starboard-tack mirror image of itself: the rig set on the other side."""
    return Inputs(AWS=inputs.AWS, AWA=-inputs.AWA, heel=-inputs.heel,
                  displacements={g: (d[0], -d[1], d[2]) for g, d in inputs.displacements.items()})


def mirrored_outputs(values: Mapping[str, float]) -> dict[str, float]:
    """Outputs mirrored about the centreplane y = 0: force components along y change sign
    (Fy, side, every restraint group's G.Fy), and so do the moments about x and z (a moment
    is a pseudo-vector: under y -> -y, Mx = y Fz - z Fy and Mz = x Fy - y Fx change sign,
    My does not); heel_moment = -Mx follows Mx. Lift and CL do not: lift points to
    leeward on either tack (flow.boat_axes), so a drawing sail has the same positive lift
    mirrored. Drag, drive, ce_height, tensions and stresses are unchanged."""
    flips = {"Fy", "Mx", "Mz", "side", "heel_moment"}
    return {k: (-v if (k in flips or k.rsplit(".", 1)[-1] in ("Fy", "side", "heel_moment")) else v)
            for k, v in values.items()}


def case_for(base: Case, inputs: Inputs, *, Ed: float | None = None, rho: float | None = None,
             sail_Ed: Mapping[str, float] | None = None, stability: bool | None = None) -> Case:
    """The base case with the FMU's parameters and inputs applied (a rig: sail_Ed, each
    sail's Ed by name; stability: [solver] stability, the test of each equilibrium)."""
    flow = base.flow
    if base.frame == "boat":
        flow = replace(flow, aws=inputs.AWS, awa_deg=inputs.AWA, heel_deg=inputs.heel, tws=None)
    else:
        flow = replace(flow, speed=inputs.AWS, alpha_deg=inputs.AWA)
    if rho is not None:
        flow = replace(flow, rho=rho)
    material = base.material
    if Ed is not None:
        material = replace(material, Ed=Ed, E=None, thickness=None, aeroelastic_number=None)
    restraints = tuple(
        replace(r, displacement=tuple(float(v) for v in inputs.displacements.get(r.name or r.set, r.displacement)))
        if r.type == "displacement" else r for r in base.restraints)
    sails = tuple(replace(s, material=replace(s.material, Ed=sail_Ed[s.name], E=None, thickness=None))
                  if sail_Ed and s.name in sail_Ed else s for s in base.sails)
    solver = base.solver if stability is None else replace(base.solver, stability=bool(stability))
    return replace(base, flow=flow, material=material, restraints=restraints, sails=sails, solver=solver)


def tearing(base: Case, result: Result, limit: float = 0.2) -> str | None:
    """A reason when the solved state is not physical: a principal strain beyond
    `limit` (20 %: sail fabric tears long before)."""
    strain = result.fields.get("principal_strain")
    if strain is not None and float(np.max(strain)) > limit:
        return f"the sail would tear: principal strain {float(np.max(strain)):.3g} exceeds {limit:g}"
    return None


# The predictor's test of direction measures input changes in these units: 1 m/s of AWS,
# 1 deg of AWA and heel, 1 cm of a restraint displacement.
_INPUT_SCALE = {"AWS": 1.0, "AWA": 1.0, "heel": 1.0, "displacement": 0.01}
SECANT_ALIGNMENT = 0.05   # the new input change may differ from s times the last by this fraction
SECANT_REACH = 2.0        # at most this many times the last change beyond the last two equilibria


def _input_vector(inputs: Inputs, groups: list[str]) -> np.ndarray:
    d = [c / _INPUT_SCALE["displacement"] for g in groups for c in inputs.displacements.get(g, (0.0, 0.0, 0.0))]
    return np.array([inputs.AWS / _INPUT_SCALE["AWS"], inputs.AWA / _INPUT_SCALE["AWA"],
                     inputs.heel / _INPUT_SCALE["heel"], *d])


def secant_start(before: tuple[Inputs, np.ndarray], previous: Inputs, x_previous: np.ndarray,
                 inputs: Inputs) -> np.ndarray | None:
    """A start for `inputs` on the line through the last two equilibria in input space:
    x_previous + s (x_previous - x_before), when the new input change is s times the last
    one (within SECANT_ALIGNMENT of it in the units of _INPUT_SCALE) and the new inputs lie
    at most SECANT_REACH times the last change beyond either end: 0 < s <= SECANT_REACH
    extrapolates ahead, -1 <= s < 0 interpolates back between the two (s = -1 is the
    equilibrium before, as when a VPP's iterations go back and forth), and
    -1 - SECANT_REACH <= s < -1 extrapolates beyond it. None otherwise - a turn, a
    standstill or a long jump starts from x_previous as before. The start is only tried
    first: the solve converges on the true residual from it or moves on to x_previous.
    before: (inputs, shape (n, 3) m) of the equilibrium before `previous`."""
    inputs_before, x_before = before
    groups = sorted(set(inputs.displacements) | set(previous.displacements) | set(inputs_before.displacements))
    last = _input_vector(previous, groups) - _input_vector(inputs_before, groups)
    new = _input_vector(inputs, groups) - _input_vector(previous, groups)
    size = float(last @ last)
    if size == 0.0 or not np.any(new) or np.shape(x_before) != np.shape(x_previous):
        return None
    s = float(new @ last) / size
    if not (0.0 < s <= SECANT_REACH or -1.0 - SECANT_REACH <= s < 0.0) \
            or np.linalg.norm(new - s * last) > SECANT_ALIGNMENT * np.linalg.norm(new):
        return None
    return x_previous + s * (x_previous - x_before)


def heeled(base: Case, x: np.ndarray, from_deg: float, to_deg: float) -> np.ndarray:
    """Shape x (n, 3) m of the rig at heel from_deg, turned rigidly to heel to_deg (boat
    frame: the rig heels about the x axis through the origin, analysis.rig_for); a start
    for a solve at the new heel that keeps the sail's shape relative to its supports."""
    if base.frame != "boat" or from_deg == to_deg:
        return x
    return np.asarray(x) @ heel_rotation(to_deg - from_deg).T


class StepBudgetExceeded(Exception):
    """A step used up its Newton-iteration or wall-time budget."""


def equilibrium(base: Case, inputs: Inputs, previous: Inputs | None, x0: np.ndarray | None, *,
                Ed: float | None = None, rho: float | None = None, sail_Ed: Mapping[str, float] | None = None,
                wake0: np.ndarray | None = None, max_substeps: int = 8,
                max_iterations: int | None = None, deadline: float | None = None,
                before: tuple[Inputs, np.ndarray] | None = None, stability: bool | None = None) -> Result:
    """The quasi-static equilibrium for `inputs`, warm-started from shape x0 (reached for
    `previous`). With `before`, the (inputs, shape) of the equilibrium before that, a start
    on the line through the two (secant_start) is tried first when the inputs move along
    that line, ahead or back. When the direct warm solve fails, the inputs are interpolated
    from `previous` in 2, 4, ... sub-steps. Returns the last result (check .converged).

    Budget: `max_iterations` caps the Newton iterations of each solve at what is left of
    the step's total, and no further solve starts once the total reaches it or the clock
    (time.monotonic()) passes `deadline`: the first result is returned then, not converged,
    with the reason naming the budget and `iterations` the step's total. stability: the
    FMU's check_stability, [solver] stability of every solve (None: the case's)."""
    spent = 0

    wake = wake0        # a relaxed wake's start: the last converged solve's wake

    def run(step_inputs: Inputs, x, predicted=None, x_heel=None):
        nonlocal spent, wake
        if x is not None and x_heel is not None:          # the start turned with the rig
            x = heeled(base, x, x_heel, step_inputs.heel)
        if deadline is not None and time.monotonic() > deadline:
            raise StepBudgetExceeded("the step's wall-time budget (max_step_time) is used up")
        case = case_for(base, step_inputs, Ed=Ed, rho=rho, sail_Ed=sail_Ed, stability=stability)
        if max_iterations is not None:
            left = max_iterations - spent
            if left <= 0:
                raise StepBudgetExceeded(f"the step's budget of max_iterations = {max_iterations} Newton "
                                         "iterations is used up")
            case = replace(case, solver=replace(case.solver, max_iterations=min(case.solver.max_iterations, left)))
        res = solve(case, x0=x, wake0=wake, predicted=predicted)
        spent += res.iterations
        if res.converged:
            wake = res.fields.get("wake")
        return res

    start = x0 if x0 is None or previous is None else heeled(base, x0, previous.heel, inputs.heel)
    predicted = None
    if before is not None and previous is not None and start is not None and wake0 is None:
        # both shapes turned to the new heel first: the secant extrapolates the shape, not the rig's tilt
        predicted = secant_start((before[0], heeled(base, before[1], before[0].heel, inputs.heel)), previous,
                                 start, inputs)
    result = run(inputs, start, predicted)
    if result.converged or previous is None or x0 is None:
        return result
    try:
        return _continuation(inputs, previous, x0, result, run, max_substeps)
    except StepBudgetExceeded as exc:
        return replace(result, status="not_converged", iterations=spent, reason=str(exc))


def _continuation(inputs, previous, x0, result, run, max_substeps):
    """Interpolate the inputs from `previous` in 2, 4, ... sub-steps (run(inputs, x) solves one)."""
    n = 2
    while n <= max_substeps:
        x, x_heel, ok = x0, previous.heel, True
        for k in range(1, n + 1):
            t = k / n
            mid = Inputs(AWS=previous.AWS + t * (inputs.AWS - previous.AWS),
                         AWA=previous.AWA + t * (inputs.AWA - previous.AWA),
                         heel=previous.heel + t * (inputs.heel - previous.heel),
                         displacements={g: tuple(np.add(previous.displacements.get(g, (0, 0, 0)),
                                                        t * np.subtract(d, previous.displacements.get(g, (0, 0, 0)))))
                                        for g, d in inputs.displacements.items()})
            result = run(mid, x, x_heel=x_heel)
            if not result.converged:
                ok = False
                break
            x, x_heel = result.nodes, mid.heel
        if ok:
            return result
        n *= 2
    return result


#: per-sail outputs of a rig, `<sail>.<key>` (boat frame: and the boat-frame keys)
SAIL_OUTPUTS = ("lift", "drag", "CL")
SAIL_BOAT_OUTPUTS = ("drive", "side", "heel_moment", "ce_height")


def outputs(base: Case, result: Result | None = None) -> dict[str, float]:
    """FMU output values by name (SI units); all NaN when result is None (the names only)."""
    nan3 = (math.nan,) * 3
    get = (lambda name, default=None: default) if result is None else \
        (lambda name, default=None: getattr(result, name) if getattr(result, name) is not None else default)
    f, m = get("force", nan3), get("moment", nan3)
    out = {"lift": get("lift"), "drag": get("drag"), "Fx": f[0], "Fy": f[1], "Fz": f[2],
           "Mx": m[0], "My": m[1], "Mz": m[2], "CL": get("CL"), "CDi": get("CDi"),
           "drag_viscous": get("drag_viscous", math.nan), "drag_total": get("drag_total", math.nan),
           "CD_total": get("CD_total", math.nan)}
    if base.frame == "boat":
        extra = get("extra", {})
        out.update({k: extra.get(k, math.nan) for k in ("drive", "side", "heel_moment", "ce_height", "drive_total")})
    reactions, tension, stress = get("reactions", {}), get("cable_tension", {}), get("stress", {})
    for g in reaction_groups(base):
        r = reactions.get(g, nan3)
        out.update({f"{g}.Fx": r[0], f"{g}.Fy": r[1], f"{g}.Fz": r[2]})
    for cable in cable_names(base):
        out[f"{cable}.tension"] = tension.get(cable, math.nan)
    sails = get("sails", {})
    for sail in base.sails:          # a rig: each sail's share (sail_results.py)
        s = sails.get(sail.name, {})
        keys = SAIL_OUTPUTS + (SAIL_BOAT_OUTPUTS if base.frame == "boat" else ())
        out.update({f"{sail.name}.{k}": s.get(k, math.nan) for k in keys})
    # area-weighted percentiles: they settle with the mesh, the single-element extremes
    # at a point-held corner do not (docs/structure.md)
    out.update({"stress_max": stress.get("max_principal_p99", math.nan),
                "stress_min": stress.get("min_principal_p01", math.nan),
                "wrinkled_fraction": get("wrinkled_fraction", math.nan),
                "residual": get("residual", math.nan)})
    return {k: float(v) if v is not None else math.nan for k, v in out.items()}
