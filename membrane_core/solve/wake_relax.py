"""The relaxed-wake solve: fixed-point passes on the wake shape around the solve of the
sail with the wake held (aero/wake.py).

Pass 0 solves with the straight wake (as chains). Each pass then moves the wake along the
velocity of the last solution and solves again, warm-started from the last shape (rigid:
the lattice alone). Stopping rule: a pass ends the relaxation when

- its update moves no chain point within one reference chord of the trailing edge by more
  than TOLERANCE_CHORDS (1 %) of a chord (the far end of the chains, where the tip vortices roll
  up, settles slowly and acts on the sail little), and
- the total aerodynamic force changed by less than FORCE_TOLERANCE of its size since the
  previous pass.

The solution of the last solve is returned with the wake it was solved with. After
MAX_PASSES passes the result is returned with a warning naming the last moves.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..aero import vlm
from ..aero import wake as wake_mod
from .aeroelastic import AeroelasticModel
from .coupled import CoupledResult, solve_coupled

TOLERANCE_CHORDS = 1e-2
FORCE_TOLERANCE = 1e-4
MAX_PASSES = 20


@dataclass(frozen=True)
class WakeRelaxation:
    """passes: wake updates made; change: the last update's largest move of a chain point
    within one chord of the trailing edge, m; force_change: the last relative change of the
    total force; settled: the stopping rule held."""

    passes: int
    change: float
    force_change: float
    settled: bool

    def warnings(self, chord: float) -> tuple[str, ...]:
        if self.settled:
            return ()
        return (f"the relaxed wake did not settle in {self.passes} passes: the last pass moved its first chord "
                f"by {self.change:.3g} m (tolerance {TOLERANCE_CHORDS * chord:.3g} m) and the force by "
                f"{self.force_change:.2g} (relative, tolerance {FORCE_TOLERANCE:g})",)


class _Rule:
    """The stopping rule's bookkeeping across passes."""

    def __init__(self, lattice: vlm.Lattice, chord: float):
        w = lattice.wake
        self.near = np.arange(w.segments + 1) * w.step <= chord * (1.0 + 1e-9)
        self.tol = TOLERANCE_CHORDS * chord
        self.passes, self.change, self.force_change, self.force = 0, np.inf, np.inf, None

    def update(self, moves: np.ndarray, force: np.ndarray) -> bool:
        self.passes += 1
        self.change = float(moves[self.near].max())
        if self.force is not None:
            self.force_change = float(np.linalg.norm(force - self.force) / max(np.linalg.norm(force), 1e-300))
        self.force = np.asarray(force, float).copy()
        return self.settled

    @property
    def settled(self) -> bool:
        return self.change <= self.tol and self.force_change <= FORCE_TOLERANCE

    def result(self) -> "WakeRelaxation":
        return WakeRelaxation(self.passes, self.change, self.force_change, self.settled)


def _leg_core(lattice: vlm.Lattice, xv: np.ndarray) -> float:
    """The wake legs' core radius (m): vlm.LEG_CORE of the mean trailing-edge side."""
    sides = np.linalg.norm(xv[lattice.te_sides[:, 1]] - xv[lattice.te_sides[:, 0]], axis=1)
    return vlm.LEG_CORE * float(sides.mean())


def with_straight_wake(lattice: vlm.Lattice, x: np.ndarray, onset, chord: float) -> vlm.Lattice:
    """The lattice with the straight wake as chains (the relaxation's start)."""
    xv = lattice.lattice_nodes(x)
    return replace(lattice, wake=wake_mod.straight_wake(lattice, xv, onset, chord, _leg_core(lattice, xv)))


def _update(lattice: vlm.Lattice, x: np.ndarray, onset, sol: vlm.VLMSolution):
    def velocity(points):
        return onset.velocity(points) + vlm.induced_at(lattice, x, onset, sol, points)
    w, moves = wake_mod.relaxed(lattice, lattice.lattice_nodes(x), velocity)
    return replace(lattice, wake=w), moves


def relax_rigid(lattice: vlm.Lattice, x: np.ndarray, onset, rho: float, chord: float):
    """(solution, lattice with the wake it was solved with, WakeRelaxation) on the fixed
    shape x (n, 3) m."""
    lat = with_straight_wake(lattice, x, onset, chord)
    rule = _Rule(lat, chord)
    sol = vlm.solve(lat, x, onset, rho)
    while rule.passes < MAX_PASSES:
        lat, moves = _update(lat, x, onset, sol)
        sol = vlm.solve(lat, x, onset, rho)
        if rule.update(moves, sol.force):
            break
    return sol, lat, rule.result()


def relax_coupled(model: AeroelasticModel, chord: float, x0: np.ndarray | None = None,
                  warm_iterations: int | None = None, wake0: np.ndarray | None = None
                  ) -> tuple[CoupledResult, AeroelasticModel, WakeRelaxation, int]:
    """(last coupled result, its model (the lattice with the wake it was solved with),
    WakeRelaxation, total Newton iterations). The first solve uses the straight legs, or
    with a warm start x0 and wake0 (t, K+1, 3), the chain offsets of a neighbouring solve
    (Result.fields["wake"]), that wake."""
    start = None
    if x0 is not None and wake0 is not None:
        straight = with_straight_wake(model.lattice, np.asarray(x0, float), model.onset, chord)
        if np.shape(wake0) == straight.wake.offsets.shape:
            start = replace(straight, wake=replace(straight.wake, offsets=np.asarray(wake0, float)))
    if start is None:
        out = solve_coupled(model, x0, warm_iterations=warm_iterations)
        total = out.iterations
        if not out.converged:
            return out, model, WakeRelaxation(0, float("nan"), float("nan"), False), total
        m = replace(model, lattice=with_straight_wake(model.lattice, out.structure.positions, model.onset, chord))
    else:
        m = replace(model, lattice=start)
        out = solve_coupled(m, x0, warm_iterations=warm_iterations)
        total = out.iterations
        if not out.converged:
            return out, m, WakeRelaxation(0, float("nan"), float("nan"), False), total
    rule = _Rule(m.lattice, chord)
    while rule.passes < MAX_PASSES:
        lat, moves = _update(m.lattice, out.structure.positions, m.onset, out.aero)
        m = replace(m, lattice=lat)
        out = solve_coupled(m, out.structure.positions, warm_iterations=warm_iterations)
        total += out.iterations
        if not out.converged or rule.update(moves, out.aero.force):
            break
    return out, m, rule.result(), total
