"""Newton convergence of every built-in case under each aerodynamic tangent."""
from __future__ import annotations

import logging
import time

import numpy as np

from ..solve import coupled
from ..analysis import build_aeroelastic
from ..io.case import builtin_cases, load_case
from .common import LATTICE, PAPER_CASE_OVERRIDES, Settings

log = logging.getLogger(__name__)

def tail_iterations(history, drop: float = 1e-3) -> int:
    """Iterations from the first residual below `drop` of the first one to the last: the
    part of a solve the tangent decides (before it, the path from flat depends on the
    globalisation: ramp, pseudo-time, line search)."""
    h = np.asarray(history, float)
    if len(h) == 0 or not (h < drop * h[0]).any():
        return len(h)
    return int(len(h) - 1 - np.argmax(h < drop * h[0]))


def rate_estimates(history) -> list[float]:
    """Order estimates log(r_{k+1}/r_k) / log(r_k/r_{k-1}) over the last three steps (2 =
    quadratic, 1 = linear); repeated residuals (rejected pseudo-time steps) are skipped."""
    h = [v for i, v in enumerate(history) if i == 0 or v != history[i - 1]]
    h = np.array([v for v in h if v > 0])
    if len(h) < 3:
        return []
    lr = np.diff(np.log(h))
    est = lr[1:] / lr[:-1]
    return [float(v) for v in est[-3:]]


def study_convergence(s: Settings, rigid: bool = False) -> list[dict]:
    # the paper's single-surface cases (a rig's Newton rate is in docs/rig.md)
    names = s.convergence_cases or tuple(n for n in builtin_cases()
                                         if n != "rectangular-wing" and not load_case(n).sails)
    rows = []
    for name in names:
        for kind in ("none", "follower", "full"):
            t0 = time.perf_counter()
            paper = PAPER_CASE_OVERRIDES.get(name, ())
            model, _ = build_aeroelastic(load_case(name, [LATTICE, *paper, f"solver.aero_stiffness={kind}"]))
            out = coupled.solve_coupled(model, frozen_lattice=False)   # Newton's rate with this tangent
            wall = time.perf_counter() - t0
            hist = list(out.residual_history)
            rates = rate_estimates(hist)
            ratios = [hist[i + 1] / hist[i] for i in range(max(0, len(hist) - 4), len(hist) - 1) if hist[i] > 0]
            best = max(rates[-2:]) if rates else float("nan")
            kind_rate = "quadratic" if best >= 1.6 else "superlinear" if best >= 1.35 else "linear"
            rows.append({"case": name, "kind": kind, "status": out.status, "iterations": out.iterations,
                         "load_steps": out.load_steps, "residual": hist[-1] if hist else float("nan"),
                         "time": wall, "rates": rates, "ratios": ratios[-3:], "rate": kind_rate,
                         "tail_iterations": tail_iterations(hist)})
    return rows
