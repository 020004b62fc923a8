"""Shared settings and helpers of the reproduction studies: what a run covers (QUICK, FULL),
the lattice the paper's figures use, order fits, figure saving."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.optimize


log = logging.getLogger(__name__)

RHO, SPEED = 1.225, 10.0
# Table 1 is the paper's own lattice (control points at the centroids, loops on the mesh),
# reproduced as such; every other study runs the program's default quarter-chord lattice
# (docs/vlm.md compares the two).
PAPER_LATTICE = "aero.lattice=paper"
LATTICE = "aero.lattice=quarter-chord"
# The built-in triangular sail is the mesh-converged variant of Fig. 1 (swept lattice, cloth
# bending, a 0.05 m clew ring, 2601 elements; triangular-sail.toml). The paper's sail has none of
# these: no bending, a point clew and the 36-element mesh (its lattice is LATTICE above).
PAPER_SAIL = ("material.bending=0", "restraint.1.radius=0", "mesh.divisions=[6]")
# The Newton-rate table (newton_rates.py) runs every built-in case with three tangents; the
# mainsail there keeps the 100-element mesh it was measured on (its 1600-element default
# is for converged forces, not for comparing the tangents' rates).
PAPER_CASE_OVERRIDES = {"triangular-sail": PAPER_SAIL, "mainsail": ("mesh.divisions=[10]",)}
Q_CASE = 0.5 * RHO * SPEED**2          # 61.25 Pa, the built-in cases' dynamic pressure


@dataclass(frozen=True)
class Settings:
    """What a run covers; QUICK and FULL below."""

    quick: bool
    table1: tuple[tuple[int, int], ...]
    fig2_n: tuple[int, ...]
    fig3_n: tuple[int, ...]
    fig4_n: tuple[int, ...]
    fig6_alpha: tuple[float, ...]
    fig6_free_min_alpha: float          # free-TE series stops here (its failures are costly)
    small_alpha_path: tuple[float, ...]
    small_alpha_flat: tuple[float, ...]
    small_alpha_load_steps: tuple[int, ...]
    convergence_cases: tuple[str, ...]
    planform_alpha: tuple[float, ...] = (15.0, 10.0, 5.0)   # Fig. 6 on two planforms (planforms.py)


QUICK = Settings(True, ((4, 8), (6, 10)), (4, 5, 6, 7), (4, 5, 6, 7, 8, 10), (4, 5, 6, 7, 8, 10),
                 (20, 12, 8, 4, 2), 2.0, (4, 2, 1), (2.0,), (), ())
FULL = Settings(False, ((4, 8), (6, 10), (8, 16), (12, 24)), (4, 5, 6, 7, 10, 14),
                (4, 5, 6, 7, 8, 10, 12, 14, 20, 28), (4, 5, 6, 7, 8, 10, 12, 14, 20, 28),
                tuple(float(a) for a in range(20, -1, -1)), 0.0,
                (4, 3, 2, 1.5, 1, 0.75, 0.5, 0.375, 0.25, 0.125, 0.0), (0.0, 0.5, 1.0, 2.0, 4.0), (4, 8), ())


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def fit_order(h: np.ndarray, f: np.ndarray) -> tuple[float, float, float]:
    """Fit f = f_inf + C h^p (least squares); returns (p, f_inf, C). p = 1 is the paper's
    'proportional to N^-1/2' (h = N^-1/2)."""
    h, f = np.asarray(h, float), np.asarray(f, float)
    slope = np.polyfit(h, f, 1)
    p0 = (float(slope[1]), float(slope[0]), 1.0)
    try:
        (a, b, p), _ = scipy.optimize.curve_fit(lambda t, a, b, p: a + b * t**p, h, f, p0=p0, maxfev=20000)
    except RuntimeError:
        return float("nan"), float("nan"), float("nan")
    return float(p), float(a), float(b)


def local_orders(h: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Order p from each consecutive triple (h need not be geometric): solves
    (f1 - f2)/(f2 - f3) = (h1^p - h2^p)/(h2^p - h3^p) for p."""
    out = []
    for i in range(len(h) - 2):
        h1, h2, h3 = h[i:i + 3]
        ratio = (f[i] - f[i + 1]) / (f[i + 1] - f[i + 2])
        g = (lambda p: (h1**p - h2**p) / (h2**p - h3**p) - ratio)
        try:
            out.append(scipy.optimize.brentq(g, 0.05, 6.0))
        except ValueError:
            out.append(float("nan"))
    return np.array(out)


