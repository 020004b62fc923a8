"""Tension-only cable elements (bolt ropes, leech lines, wires) along named boundary edges.

Each boundary edge of the cable's node set is a two-node bar with
  L0 = rest_length_factor * |X_b - X_a|,  T_trial = P + EA (L - L0) / L0   (N)
  T = T_trial if T_trial > 0 (taut) else eps T_trial (slack, eps = materials.RESIDUAL_STIFFNESS)
  f_b = -f_a = T t,  t = (x_b - x_a) / L
  K_bb = (dT/dL) t t^T + (T / L) (I - t t^T)   (material + geometric), K_aa = K_bb = -K_ab.
T is continuous at the slack transition; the tangent jumps there (as it must).

A sliding cable (a leech line running free in its tabling, tied at its ends) carries one
tension along its whole length: with L and L0 the sums of its bars' current and rest
lengths, T_trial = P + EA (L - L0) / L0 on every bar. Its material stiffness couples all
its bars, (dT/dL) g g^T with g = dL/dx (g has -t on a bar's first node and +t on its
second); the bar blocks hold the bar-by-bar part of it and `sliding_blocks` the rest, one
block per sliding cable over the dofs of all its bars.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .materials import RESIDUAL_STIFFNESS


@dataclass(frozen=True, eq=False)
class Cables:
    """All cable elements of a model.

    edges (c, 2) node indices; rest_length (c,) m; EA (c,) N; prestress (c,) N;
    cable (c,) int index into names; names: one per cable spec (reported group);
    sliding (k,) bool per cable spec: one tension along the whole cable.
    """

    edges: np.ndarray
    rest_length: np.ndarray
    EA: np.ndarray
    prestress: np.ndarray
    cable: np.ndarray
    names: tuple[str, ...]
    sliding: np.ndarray

    @property
    def n_elements(self) -> int:
        return int(len(self.edges))


def no_cables() -> Cables:
    return Cables(np.zeros((0, 2), np.int64), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), (),
                  np.zeros(0, bool))


def make_cables(nodes: np.ndarray, groups: list[tuple]) -> Cables:
    """groups: (name, edges (k, 2), EA N, prestress N, rest_length_factor[, sliding]) per cable."""
    if not groups:
        return no_cables()
    edges = np.vstack([g[1] for g in groups]).astype(np.int64)
    count = [len(g[1]) for g in groups]
    rep = lambda i: np.repeat([float(g[i]) for g in groups], count)  # noqa: E731
    L_ref = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    return Cables(edges=edges, rest_length=rep(4) * L_ref, EA=rep(2), prestress=rep(3),
                  cable=np.repeat(np.arange(len(groups)), count), names=tuple(g[0] for g in groups),
                  sliding=np.array([bool(g[5]) if len(g) > 5 else False for g in groups]))


def _strain_measure(cables: Cables, L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per bar: the length L (c,) m and rest length L0 (c,) m that set its tension - its
    own, or for a bar of a sliding cable the sums over the whole cable."""
    if not cables.sliding.any():
        return L, cables.rest_length
    k = len(cables.names)
    total = np.bincount(cables.cable, weights=L, minlength=k)
    total0 = np.bincount(cables.cable, weights=cables.rest_length, minlength=k)
    slide = cables.sliding[cables.cable]
    return np.where(slide, total[cables.cable], L), np.where(slide, total0[cables.cable], cables.rest_length)


def cable_response(cables: Cables, x: np.ndarray, tangent: bool = True):
    """x (n, 3) m -> forces (c, 2, 3) N, stiffness (c, 6, 6) N/m or None, tension (c,) N, taut (c,) bool."""
    d = x[cables.edges[:, 1]] - x[cables.edges[:, 0]]
    L = np.linalg.norm(d, axis=1)
    t = d / L[:, None]
    Ls, L0 = _strain_measure(cables, L)
    trial = cables.prestress + cables.EA * (Ls - L0) / L0
    taut = trial > 0.0
    scale = np.where(taut, 1.0, RESIDUAL_STIFFNESS)
    T = scale * trial
    forces = np.stack([-T[:, None] * t, T[:, None] * t], 1)
    K = None
    if tangent:
        tt = np.einsum("ci,cj->cij", t, t)
        k = (scale * cables.EA / L0)[:, None, None] * tt + (T / L)[:, None, None] * (np.eye(3) - tt)
        K = np.block([[k, -k], [-k, k]]) if len(k) else np.zeros((0, 6, 6))
    return forces, K, T, taut


def sliding_bars(cables: Cables) -> list[np.ndarray]:
    """The bars (b,) of each sliding cable, in the order of sliding_blocks."""
    return [np.flatnonzero(cables.cable == c) for c in np.flatnonzero(cables.sliding)]


def sliding_blocks(cables: Cables, x: np.ndarray) -> list[np.ndarray]:
    """The part of the sliding cables' material stiffness (dT/dL) g g^T that couples
    different bars (the bar blocks of cable_response hold the rest): per sliding cable of
    b bars (sliding_bars) a (6 b, 6 b) block, N/m, on the dofs of its bars taken bar by bar
    as in element_dofs (a node shared by two bars appears twice; its entries add)."""
    if not cables.sliding.any():
        return []
    d = x[cables.edges[:, 1]] - x[cables.edges[:, 0]]
    L = np.linalg.norm(d, axis=1)
    t = d / L[:, None]
    Ls, L0 = _strain_measure(cables, L)
    taut = cables.prestress + cables.EA * (Ls - L0) / L0 > 0.0
    stiff = np.where(taut, 1.0, RESIDUAL_STIFFNESS) * cables.EA / L0         # dT/dL per bar
    out = []
    for bars in sliding_bars(cables):
        b = len(bars)
        g = np.concatenate([-t[bars], t[bars]], axis=1).ravel()                 # (6 b,) dL/dx bar by bar
        full = stiff[bars[0]] * np.multiply.outer(g, g)
        full.reshape(b, 6, b, 6)[np.arange(b), :, np.arange(b), :] = 0.0        # in the bar blocks
        out.append(full)
    return out


def cable_tensions(cables: Cables, tension: np.ndarray) -> dict[str, float]:
    """Max tension (N) per named cable."""
    out = {}
    for i, name in enumerate(cables.names):
        sel = tension[cables.cable == i]
        out[name] = max(out.get(name, 0.0), float(sel.max()) if sel.size else 0.0)
    return out
