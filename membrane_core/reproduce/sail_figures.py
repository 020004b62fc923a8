"""Figs 2-4 of the paper: the triangular sail's trailing edge, clew force and lift against the mesh."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..analysis import solve, solve_rigid
from ..io.case_schema import Case
from ..io.case import load_case
from .common import LATTICE, PAPER_SAIL, Q_CASE, Settings, _plt, _save, fit_order, local_orders

# ----------------------------------------------------------------------------- Figs 2-4

def sail_case(n: int, overrides: tuple[str, ...] = ()) -> Case:
    return load_case("triangular-sail", [LATTICE, *PAPER_SAIL, f"mesh.divisions=[{n}]", *overrides])


def uniform_pressure_case(n: int) -> Case:
    """Structure only, uniform follower pressure cp = 1 (p = q), Ed = AE q c (c = 1 m)."""
    c = sail_case(n)
    ed = c.material.aeroelastic_number * Q_CASE * 1.0
    return replace(c, material=replace(c.material, aeroelastic_number=None, Ed=ed),
                   aero=replace(c.aero, enabled=False), load=replace(c.load, pressure=Q_CASE))


def study_fig2(s: Settings) -> list[dict]:
    out = []
    for n in s.fig2_n:
        r = solve(sail_case(n))
        te = r.mesh.node_sets["trailing_edge"]
        y = r.mesh.nodes[te, 1]
        order = np.argsort(y)
        span = r.mesh.nodes[:, 1].max()
        z = (r.nodes[te, 2] - r.mesh.nodes[te, 2])[order] / r.reference_chord
        out.append({"n": n, "elements": r.mesh.n_elements, "eta": y[order] / span, "z": z, "status": r.status,
                    "iterations": r.iterations})
    return out


def study_fig3_fig4(s: Settings) -> dict:
    uni, aero, rows3, rows4 = [], [], [], []
    for n in s.fig3_n:
        ru = solve(uniform_pressure_case(n))
        ra = solve(sail_case(n))
        qc2 = ra.dynamic_pressure * ra.reference_chord**2
        uni.append(ru.reactions["clew"][0] / (Q_CASE * 1.0**2))
        aero.append(ra.reactions["clew"][0] / qc2)
        rows3.append({"n": n, "N": n * n, "uniform": uni[-1], "aero": aero[-1],
                      "status": (ru.status, ra.status), "iterations": (ru.iterations, ra.iterations)})
    rig, el = [], []
    for n in s.fig4_n:
        rr = solve_rigid(sail_case(n))
        re = solve(sail_case(n))
        rig.append(rr.CL)
        el.append(re.CL)
        rows4.append({"n": n, "N": n * n, "rigid": rr.CL, "elastic": re.CL, "status": re.status})
    h3 = 1.0 / np.array(s.fig3_n, float)
    h4 = 1.0 / np.array(s.fig4_n, float)
    paper_range = np.array(s.fig3_n) <= 7
    lin = {}
    for key, f in (("uniform", np.array(uni)), ("aero", np.array(aero))):
        c = np.polyfit(h3[paper_range], f[paper_range], 1)
        lin[key] = float(np.abs(np.polyval(c, h3[paper_range]) - f[paper_range]).max() / np.abs(f).max())
    return {"rows3": rows3, "rows4": rows4, "h3": h3, "h4": h4,
            "fit_uniform": fit_order(h3, uni), "fit_aero": fit_order(h3, aero),
            "local_uniform": local_orders(h3, np.array(uni)), "local_aero": local_orders(h3, np.array(aero)),
            "fit_rigid": fit_order(h4, rig), "fit_elastic": fit_order(h4, el), "linear_misfit_4_7": lin}


def plot_fig2(rows: list[dict], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    markers = "so^Dvx+*"
    for i, r in enumerate(rows):
        ax.plot(r["eta"], r["z"], marker=markers[i % len(markers)], ms=4, label=f"{r['elements']} elements")
    ax.set_xlabel("spanwise position y/s [-]")
    ax.set_ylabel("lateral displacement z/c [-]")
    ax.set_title("Fig. 2: trailing edge BC of the triangular sail (AE 1e3, alpha 20 deg)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def _plot_against_element_size(d: dict, fig: str, series, ylabel: str, title: str, path: Path) -> Path:
    """Values of each series against h = N^-1/2 with their fitted F_inf + C h^p."""
    plt = _plt()
    _, ax = plt.subplots(figsize=(6.5, 4.5))
    h = d[f"h{fig}"]
    hh = np.linspace(0.0, h.max(), 100)
    for key, mk, label in series:
        p, a, b = d[f"fit_{key}"]
        ax.plot(h, [r[key] for r in d[f"rows{fig}"]], mk, label=label)
        ax.plot(hh, a + b * hh**p, "--", lw=1, label=f"fit F_inf + C h^p, p = {p:.2f}, limit {a:.3f}")
    ax.set_xlabel("element size N^-1/2 [-]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(ax.figure, path)


def plot_fig3(d: dict, path: Path) -> Path:
    return _plot_against_element_size(
        d, "3", (("uniform", "^", "uniform pressure cp = 1"), ("aero", "s", "aerodynamic pressure")),
        "clew reaction F_x / (q c^2) [-]", "Fig. 3: x force restraining the clew B", path)


def plot_fig4(d: dict, path: Path) -> Path:
    return _plot_against_element_size(
        d, "4", (("rigid", "D", "rigid surface"), ("elastic", "s", "elastic surface (AE 1e3)")),
        "lift coefficient CL [-]", "Fig. 4: CL of the triangular sail, alpha 20 deg", path)
