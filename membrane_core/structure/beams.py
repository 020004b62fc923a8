"""Battens: bending stiffness EI along a line of membrane nodes (rotation-free beams).

The membrane nodes carry no rotations, so a batten's bending lives on its node triples
(a, b, c): with edge vectors e1 = x_b - x_a, e2 = x_c - x_b, unit d1, d2 and the cosine
of the turning angle c = d1 . d2 (phi = acos c), each interior node stores

    E = k (1 - cos(phi - phi0)) = k (1 - c cos phi0 - s sin phi0),   s = |d1 x d2|,
    k = EI / l,  l = (|E1| + |E2|) / 2 (reference lengths),

the discrete form of the bending energy int EI kappa^2 / 2 ds (kappa = phi / l; for small
turning angles E = EI (phi - phi0)^2 / (2 l)), as in the rotation-free shell and rod
elements of Onate & Zarate (IJNME 47, 2000) and the discrete elastic rods of Bergou et
al. (ACM TOG 27, 2008). E depends on c alone, so rigid motions of any size cost nothing
and the turning itself is exact: large rotations need no linearisation. phi0 is the
reference shape's turning angle (a batten in a moulded sail is stress-free in the mould);
phi is unsigned, so a pre-bent batten must not be bent through straight (s -> 0).

Derivatives (g1 = dc/de1 = (d2 - c d1)/L1, g2 = dc/de2 = (d1 - c d2)/L2):
    d2c/de1 de1 = -(d1 g1^T + g1 d1^T)/L1 - c P1/L1^2,   P1 = I - d1 d1^T,
    d2c/de1 de2 = P1 P2 / (L1 L2),                        (and 1 <-> 2),
    f = E'(c) grad c,   K = E'(c) hess c + E''(c) grad c grad c^T,
    E'(c) = -k (cos phi0 - c sin phi0 / s),   E''(c) = k sin phi0 / s^3,
with x -> e by e1 = x_b - x_a, e2 = x_c - x_b. An optional axial stiffness EA (N) adds a
linear bar on each batten segment (tension and compression): the batten's own length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .membrane import element_dofs

#: s below this is "straight" for a pre-bent triple (the unsigned angle's limit)
_STRAIGHT = 1e-12

#: (6, 9) the edge vectors (e1, e2) = (x_b - x_a, x_c - x_b) of a triple from its nodes (a, b, c)
_EDGES = np.kron(np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]]), np.eye(3))


@dataclass(frozen=True, eq=False)
class Beams:
    """All batten elements of a model.

    triples (b, 3) node indices (consecutive nodes along a batten); k (b,) N.m, EI / l;
    phi0 (b,) rad rest turning angle; bars (s, 2) segments; EA (s,) N; L0 (s,) m;
    beam (b,) and bar_beam (s,) index into names; EI (k,) per batten (N.m^2).
    """

    triples: np.ndarray
    k: np.ndarray
    phi0: np.ndarray
    bars: np.ndarray
    EA: np.ndarray
    L0: np.ndarray
    beam: np.ndarray
    bar_beam: np.ndarray
    names: tuple[str, ...]
    EI: np.ndarray

    @property
    def n_elements(self) -> int:
        return int(len(self.triples))


def no_beams() -> Beams:
    z = np.zeros(0)
    zi = np.zeros(0, np.int64)
    return Beams(np.zeros((0, 3), np.int64), z, z, np.zeros((0, 2), np.int64), z, z, zi, zi, (), z)


def make_beams(nodes: np.ndarray, groups: list[tuple]) -> Beams:
    """groups: (name, node line (k,) int in order along the batten, EI N.m^2, EA N) per batten;
    the reference shape `nodes` (n, 3) m is stress-free."""
    if not groups:
        return no_beams()
    triples, k, phi0, bars, EA, L0, beam, bar_beam = [], [], [], [], [], [], [], []
    for i, (_, line, ei, ea) in enumerate(groups):
        line = np.asarray(line, np.int64)
        seg = np.stack([line[:-1], line[1:]], axis=1)
        lengths = np.linalg.norm(nodes[seg[:, 1]] - nodes[seg[:, 0]], axis=1)
        t = np.stack([line[:-2], line[1:-1], line[2:]], axis=1)
        triples.append(t)
        k.append(ei / (0.5 * (lengths[:-1] + lengths[1:])))
        d1 = (nodes[t[:, 1]] - nodes[t[:, 0]]) / lengths[:-1, None]
        d2 = (nodes[t[:, 2]] - nodes[t[:, 1]]) / lengths[1:, None]
        phi0.append(np.arccos(np.clip((d1 * d2).sum(axis=1), -1.0, 1.0)))
        bars.append(seg)
        EA.append(np.full(len(seg), float(ea)))
        L0.append(lengths)
        beam.append(np.full(len(t), i))
        bar_beam.append(np.full(len(seg), i))
    return Beams(triples=np.vstack(triples), k=np.concatenate(k), phi0=np.concatenate(phi0), bars=np.vstack(bars),
                 EA=np.concatenate(EA), L0=np.concatenate(L0), beam=np.concatenate(beam),
                 bar_beam=np.concatenate(bar_beam), names=tuple(g[0] for g in groups),
                 EI=np.array([float(g[2]) for g in groups]))


def bending_response(beams: Beams, x: np.ndarray, tangent: bool = True):
    """x (n, 3) m -> forces (b, 3, 3) N (internal: dE/dx on nodes a, b, c), stiffness
    (b, 9, 9) N/m or None, turning angle phi (b,) rad."""
    t = beams.triples
    e1, e2 = x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 1]]
    L1, L2 = np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1)
    d1, d2 = e1 / L1[:, None], e2 / L2[:, None]
    c = np.clip((d1 * d2).sum(axis=1), -1.0, 1.0)
    s = np.linalg.norm(np.cross(d1, d2), axis=1)
    cos0, sin0 = np.cos(beams.phi0), np.sin(beams.phi0)
    bent = sin0 > 0
    s_safe = np.where(bent, np.maximum(s, _STRAIGHT), 1.0)
    dE = -beams.k * (cos0 - np.where(bent, c * sin0 / s_safe, 0.0))              # E'(c)
    g1 = (d2 - c[:, None] * d1) / L1[:, None]
    g2 = (d1 - c[:, None] * d2) / L2[:, None]
    ge = np.concatenate([g1, g2], axis=1)                                        # (b, 6)
    fe = dE[:, None] * ge
    f = np.stack([-fe[:, :3], fe[:, :3] - fe[:, 3:], fe[:, 3:]], axis=1)       # B^T fe
    phi = np.arccos(c)
    if not tangent:
        return f, None, phi
    eye = np.eye(3)
    P1 = eye - np.einsum("bi,bj->bij", d1, d1)
    P2 = eye - np.einsum("bi,bj->bij", d2, d2)
    out = lambda a, b: np.einsum("bi,bj->bij", a, b)  # noqa: E731
    H11 = -(out(d1, g1) + out(g1, d1)) / L1[:, None, None] - (c / L1**2)[:, None, None] * P1
    H22 = -(out(d2, g2) + out(g2, d2)) / L2[:, None, None] - (c / L2**2)[:, None, None] * P2
    H12 = np.einsum("bij,bjk->bik", P1, P2) / (L1 * L2)[:, None, None]
    He = np.block([[H11, H12], [np.transpose(H12, (0, 2, 1)), H22]])           # (b, 6, 6)
    d2E = np.where(bent, beams.k * sin0 / s_safe**3, 0.0)
    Ke = dE[:, None, None] * He + d2E[:, None, None] * out(ge, ge)
    return f, _EDGES.T @ Ke @ _EDGES, phi


def bar_response(beams: Beams, x: np.ndarray, tangent: bool = True):
    """Axial bars: forces (s, 2, 3) N, stiffness (s, 6, 6) N/m or None, axial force (s,) N."""
    d = x[beams.bars[:, 1]] - x[beams.bars[:, 0]]
    L = np.linalg.norm(d, axis=1)
    t = d / L[:, None]
    N = beams.EA * (L - beams.L0) / beams.L0
    f = np.stack([-N[:, None] * t, N[:, None] * t], axis=1)
    if not tangent:
        return f, None, N
    tt = np.einsum("si,sj->sij", t, t)
    k = (beams.EA / beams.L0)[:, None, None] * tt + (N / L)[:, None, None] * (np.eye(3) - tt)
    return f, np.block([[k, -k], [-k, k]]), N


def beam_terms(beams: Beams, x: np.ndarray, tangent: bool = True) -> tuple[np.ndarray, tuple | None]:
    """The battens' internal force (3n,) N and element stiffness blocks at positions x
    (n, 3) m: (bending (b, 9, 9) on beams.triples, bars (s, 6, 6) on beams.bars) N/m, or
    None without tangent; zero force and empty blocks without battens."""
    n3 = 3 * len(x)
    if beams.n_elements == 0 and len(beams.bars) == 0:
        return np.zeros(n3), ((np.zeros((0, 9, 9)), np.zeros((0, 6, 6))) if tangent else None)
    fb, Kb, _ = bending_response(beams, x, tangent)
    fa, Ka, _ = bar_response(beams, x, tangent)
    dofs = np.concatenate([element_dofs(beams.triples).ravel(), element_dofs(beams.bars).ravel()])
    f = np.bincount(dofs, weights=np.concatenate([fb.ravel(), fa.ravel()]), minlength=n3)
    return f, ((Kb, Ka) if tangent else None)


def bending_moments(beams: Beams, x: np.ndarray) -> dict[str, float]:
    """Largest bending moment |M| = EI |phi - phi0| / l (N.m) of each batten at x (n, 3) m."""
    _, _, phi = bending_response(beams, x, tangent=False)
    M = beams.k * np.abs(phi - beams.phi0)
    return {name: float(M[beams.beam == i].max()) if np.any(beams.beam == i) else 0.0
            for i, name in enumerate(beams.names)}


def node_line(nodes: np.ndarray, edges: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """The mesh nodes of a batten from the node nearest `start` (3,) m to the node nearest
    `end`: the shortest path along mesh edges (edges (e, 2), lengths on `nodes` (n, 3)),
    in order. On a generated planform a batten between two nodes of one row follows it."""
    from scipy.sparse.csgraph import dijkstra

    a = int(np.argmin(np.linalg.norm(nodes - np.asarray(start, float), axis=1)))
    b = int(np.argmin(np.linalg.norm(nodes - np.asarray(end, float), axis=1)))
    w = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    n = len(nodes)
    G = sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([edges[:, 0], edges[:, 1]]),
                                                  np.concatenate([edges[:, 1], edges[:, 0]]))), shape=(n, n))
    _, pred = dijkstra(G, indices=a, return_predecessors=True)
    path = [b]
    while path[-1] != a:
        p = int(pred[path[-1]])
        if p < 0:
            raise ValueError(f"no path of mesh edges from node {a} to node {b}")
        path.append(p)
    return np.array(path[::-1], np.int64)
