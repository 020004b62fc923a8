"""Beyond the paper: the free-TE swept wing at small incidence (continuation, load steps, tangent spectrum)."""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..solve import coupled
from ..solve.aeroelastic import InfluenceCache
from ..analysis import build_aeroelastic, solve
from ..io.case_schema import Case
from ..io.case import load_case
from .common import LATTICE, Settings, _plt, _save

# ----------------------------------------------------------------------------- small incidence

def coupled_tangent(case: Case, x: np.ndarray) -> tuple[np.ndarray, float]:
    """Dense reduced coupled tangent (full aerodynamic stiffness) at shape x, and the
    relative residual there."""
    case = replace(case, solver=replace(case.solver, aero_stiffness="full"))
    model, _ = build_aeroelastic(case)
    st = model.structure
    rm = st.restraints
    q = rm.T.T @ (x - st.mesh.nodes - rm.prescribed).ravel()
    r, K, f = coupled.coupled_residual(model, 1.0, InfluenceCache())(q)
    K = K() if callable(K) else K
    K = K.toarray() if hasattr(K, "toarray") else np.asarray(K)
    return K, float(np.linalg.norm(r) / f)


def tangent_summary(K: np.ndarray) -> dict:
    w = np.linalg.eigvals(K)
    real = w[np.abs(w.imag) < 1e-9 * np.abs(w).max()].real
    return {"min_abs": w[np.argmin(np.abs(w))], "min_real_part": float(w.real.min()),
            "min_real_eig": float(real.min()) if real.size else float("nan"),
            "n_negative_real_part": int(np.sum(w.real < 0)), "max_abs": float(np.abs(w).max())}


def chord_fraction(mesh, points: np.ndarray) -> np.ndarray:
    """Local chordwise position (0 LE .. 1 TE) of planform points, from the reference LE
    and TE node sets interpolated in y."""
    le = mesh.nodes[mesh.node_sets["leading_edge"]]
    te = mesh.nodes[mesh.node_sets["trailing_edge"]]
    le, te = le[np.argsort(le[:, 1])], te[np.argsort(te[:, 1])]
    xl = np.interp(points[:, 1], le[:, 1], le[:, 0])
    xt = np.interp(points[:, 1], te[:, 1], te[:, 0])
    return (points[:, 0] - xl) / np.maximum(xt - xl, 1e-12)


def shape_diagnostics(r) -> dict:
    dp = r.fields["pressure_jump"] / r.dynamic_pressure
    mesh = r.mesh
    back = dp < 0
    xi = chord_fraction(mesh, mesh.centroids)
    te = mesh.node_sets["trailing_edge"]
    dz = r.nodes[te, 2] - mesh.nodes[te, 2]
    return {"min_dcp": float(dp.min()), "back_area": float(mesh.areas[back].sum() / mesh.areas.sum()),
            "back_xi": float(np.average(xi[back], weights=mesh.areas[back])) if back.any() else float("nan"),
            "te_dz_min": float(dz.min()), "te_dz_max": float(dz.max()), "wrinkled": r.wrinkled_fraction}


BISECT_DEG = 0.02       # resolution of the bisection towards the end of the free-TE branch


def _is_flat_sheet(r: dict) -> bool:
    """The unloaded flat sheet at alpha 0: an exact equilibrium, not a point of the lifting branch."""
    return r["alpha"] == 0 and abs(r.get("CL", np.nan)) < 1e-9


def fold_estimate(path: list[dict]) -> float:
    """alpha where the smallest real eigenvalue of the tangent would reach zero, from the
    last three converged points, assuming a fold: lambda^2 linear in alpha."""
    ok = [r for r in path if r["status"] == "converged" and np.isfinite(r.get("min_real_eig", np.nan))
          and not _is_flat_sheet(r)]
    ok = sorted(ok, key=lambda r: r["alpha"])[:3]
    if len(ok) < 3:
        return float("nan")
    a = np.array([r["alpha"] for r in ok])
    lam2 = np.array([r["min_real_eig"] for r in ok]) ** 2
    slope, icpt = np.polyfit(a, lam2, 1)
    return float(-icpt / slope) if slope > 0 else float("nan")


def study_small_alpha(s: Settings) -> dict:
    name = "swept-wing-free-te"
    path: list[dict] = []

    def attempt(a: float, x0):
        """One continuation step to alpha = a from shape x0 (None: from flat)."""
        case = load_case(name, [LATTICE, f"flow.alpha_deg={a}", "solver.aero_stiffness=full"])
        t0 = time.perf_counter()
        model, _ = build_aeroelastic(case)
        out = coupled.solve_coupled(model, x0, load_steps=1, max_halvings=0) if x0 is not None else \
            coupled.solve_coupled(model)
        row = {"alpha": a, "status": out.status, "iterations": out.iterations,
               "time": time.perf_counter() - t0, "reason": out.reason}
        x = None
        if out.converged:
            r = solve(case, x0=out.structure.positions)     # a 0-iteration re-solve: a full Result
            K, _ = coupled_tangent(case, r.nodes)
            row.update(CL=r.CL, **tangent_summary(K), **shape_diagnostics(r))
            x = r.nodes
        path.append(row)
        return x

    # (i) continuation in alpha from above with the full tangent; the first failed step is
    # bisected down to BISECT_DEG, the lower targets then get one attempt each
    x0, last_ok, bisected = None, None, False
    for a in s.small_alpha_path:
        x = attempt(a, x0)
        if x is not None:
            x0, last_ok = x, a
            continue
        if bisected or last_ok is None:
            continue
        bisected, hi_fail = True, a
        while last_ok - hi_fail > BISECT_DEG:
            mid = 0.5 * (last_ok + hi_fail)
            x = attempt(mid, x0)
            if x is not None:
                x0, last_ok = x, mid
            else:
                hi_fail = mid
    # (ii) load stepping and (iii) plain solve, both from the flat sheet
    flat = []
    for a in s.small_alpha_flat:
        for steps in (1, *s.small_alpha_load_steps):
            case = load_case(name, [LATTICE, f"flow.alpha_deg={a}", "solver.aero_stiffness=full",
                                    "solver.max_iterations=40"])
            model, _ = build_aeroelastic(case)
            t0 = time.perf_counter()
            out = coupled.solve_coupled(model, None, load_steps=steps, max_halvings=2)
            cl = solve(case, x0=out.structure.positions).CL if out.converged else float("nan")
            flat.append({"alpha": a, "load_steps": steps, "status": out.status, "iterations": out.iterations,
                         "CL": cl, "time": time.perf_counter() - t0, "reason": out.reason,
                         "last_residual": out.residual_history[-1] if out.residual_history else float("nan")})
    # the flat sheet at alpha = 0: an exact equilibrium (no circulation, no load); its tangent
    case0 = load_case(name, [LATTICE, "flow.alpha_deg=0", "solver.aero_stiffness=full"])
    K0, rel0 = coupled_tangent(case0, build_aeroelastic(case0)[1].nodes)
    model0, _ = build_aeroelastic(case0)
    r0, _, f0 = coupled.coupled_residual(model0, 1.0, InfluenceCache())(np.zeros(model0.structure.restraints.n_dof))
    return {"path": path, "flat": flat, "fold_alpha": fold_estimate(path), "flat0": {**tangent_summary(K0), "residual": float(np.linalg.norm(r0)),
                                                   "f_ref": float(f0), "relative": rel0}}


def plot_small_alpha(d: dict, path: Path) -> Path:
    plt = _plt()
    ok = [r for r in d["path"] if r["status"] == "converged"]
    a = np.array([r["alpha"] for r in ok])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(a, [r["min_real_part"] for r in ok], "o-", label="smallest real part of any eigenvalue")
    ax1.plot(a, [r["min_real_eig"] for r in ok], "s--", label="smallest real eigenvalue")
    ax1.plot(a, [abs(r["min_abs"]) for r in ok], "^:", label="smallest |eigenvalue|")
    ax1.axhline(0.0, color="k", lw=0.8)
    ax1.set_xlabel("angle of attack alpha [deg]")
    ax1.set_ylabel("eigenvalue of the coupled tangent [N/m]")
    ax1.set_title("free-TE swept wing, AE 1e3: tangent along the branch")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.plot(a, [r["min_dcp"] for r in ok], "o-", label="min pressure jump / q")
    ax2.plot(a, [r["back_area"] for r in ok], "s-", label="backwinded area fraction (dp < 0)")
    ax2.plot(a, [10 * r["te_dz_max"] for r in ok], "^-", label="10 x max TE lift z [m]")
    ax2.plot(a, [r["CL"] for r in ok], "D-", label="CL")
    ax2.axhline(0.0, color="k", lw=0.8)
    failed = [r["alpha"] for r in d["path"] if r["status"] != "converged"]
    for f in failed:
        ax2.axvline(f, color="r", lw=0.8, ls=":")
    ax2.set_xlabel("angle of attack alpha [deg] (red dotted: no convergence)")
    ax2.set_ylabel("[-] (see legend)")
    ax2.set_title("loading along the continuation path")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    return _save(fig, path)
