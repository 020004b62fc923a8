"""Relaxed (force-free) wake: each wake leg a chain of straight vortex segments that
follows the local flow, then a semi-infinite tail along the onset flow.

The paper (Jackson & Christie 1987, sec. II) sheds straight wake legs along the onset
flow and names force-free wakes as what interacting sails need. Here a leg leaving
trailing-edge node i is the chain p_i0 = x_i, p_i1, ..., p_iK of K segments of equal
length h (together `LENGTH_CHORDS` reference chords), carrying the leg's strength, and a
semi-infinite leg from p_iK along the onset there. The chain's shape is stored as offsets
from its trailing-edge lattice node, so it moves with the sail during a Newton solve and
is held fixed within one (the coupled tangent does not differentiate the wake).

Relaxation (fixed point, `relaxed`): with the velocity V = onset + induced (bound
vortices, chains and tails, images included) at the chain points of the current wake,
each chain is marched again from its node, p'_k+1 = p'_k + h V_k+1/2 / |V_k+1/2| with
V_k+1/2 the mean of V at p_k and p_k+1, and the new wake is old + RELAXATION (new - old).
The chain segments have the wake legs' vortex core (vlm.LEG_CORE of the mean
trailing-edge side), so a chain passing next to another sail's panel or another chain
stays bounded. The stopping rule is in solve/wake_relax.py.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels

WAKE_KINDS = ("straight", "relaxed")
#: segments per wake chain, and the chain's length in reference chords (beyond it the
#: semi-infinite tail along the onset flow)
SEGMENTS = 10
LENGTH_CHORDS = 2.0
#: fraction of the update taken per pass (under-relaxation of the fixed point)
RELAXATION = 0.7


@dataclass(frozen=True, eq=False)
class Wake:
    """offsets (t, K+1, 3) m: chain points relative to their trailing-edge lattice node
    (offsets[:, 0] = 0), one chain per lattice.te_nodes entry; step h m; core: the chain
    segments' core radius as a fraction of h."""

    offsets: np.ndarray
    step: float
    core: float

    @property
    def segments(self) -> int:
        return int(self.offsets.shape[1] - 1)


def chain_points(lattice, xv: np.ndarray) -> np.ndarray:
    """(t, K+1, 3) m: the chain points for lattice nodes xv (n, 3)."""
    return xv[lattice.te_nodes][:, None, :] + lattice.wake.offsets


def straight_wake(lattice, xv: np.ndarray, onset, chord: float, leg_core: float) -> Wake:
    """The straight wake as chains: K equal segments along the onset at each trailing-edge
    node, LENGTH_CHORDS * chord long. leg_core: the legs' core radius, m."""
    v = onset.velocity(xv[lattice.te_nodes])
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    h = LENGTH_CHORDS * chord / SEGMENTS
    k = np.arange(SEGMENTS + 1, dtype=float)
    return Wake(offsets=h * k[None, :, None] * u[:, None, :], step=h, core=leg_core / h)


def _chain_segments(lattice, xv: np.ndarray):
    """All chain segments: the chain points with their mirror images (c, P, 3) and each
    copy's sense (c,) (lattice.Lattice.mirror_copies), the segments' ends (S, 2) and the leg
    each belongs to (S,)."""
    p = chain_points(lattice, xv)
    t, k1, _ = p.shape
    base = (np.arange(t)[:, None] * k1 + np.arange(k1 - 1)[None, :]).ravel()
    ends = np.column_stack([base, base + 1])
    leg = np.repeat(np.arange(t), k1 - 1)
    nodes, sense = lattice.mirror_copies(p.reshape(-1, 3))
    return nodes, sense, ends, leg


def chain_influence(lattice, xv: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(m, m) 1/m: normal velocity at points (m, 3) along normals per unit loop strength
    through the chains (the tails are vlm's wake legs)."""
    nodes, sense, E, leg = _chain_segments(lattice, xv)
    none = np.zeros((len(sense), 0, 3))
    with kernels.threads_for(len(points) * len(sense) * len(E)):
        return kernels.influence_matrix(points, normals, nodes, E, lattice.leg_elem[leg], lattice.leg_sign[leg],
                                        none, none, np.zeros((0, 2), np.int64), np.zeros((0, 2)), sense,
                                        lattice.wake.core, np.zeros(0))


def chain_induced(lattice, xv: np.ndarray, points: np.ndarray, leg_gamma: np.ndarray) -> np.ndarray:
    """(p, 3) m/s induced at points (p, 3) by the chains with leg strengths leg_gamma (t,)."""
    nodes, sense, E, leg = _chain_segments(lattice, xv)
    none = np.zeros((len(sense), 0, 3))
    with kernels.threads_for(len(points) * len(sense) * len(E)):
        return kernels.induced_velocity(points, nodes, E, leg_gamma[leg], none, none, np.zeros(0), sense,
                                        lattice.wake.core, np.zeros(0))


def relaxed(lattice, xv: np.ndarray, velocity) -> tuple[Wake, np.ndarray]:
    """One fixed-point pass: the wake marched along velocity(points (p, 3)) -> (p, 3) m/s
    at the current chain points, under-relaxed. Returns (new wake, the largest move of
    each chain point index (K+1,), m)."""
    w = lattice.wake
    p = chain_points(lattice, xv)
    t, k1, _ = p.shape
    v = velocity(p.reshape(-1, 3)).reshape(t, k1, 3)
    mean = 0.5 * (v[:, 1:] + v[:, :-1])
    u = mean / np.linalg.norm(mean, axis=2, keepdims=True)
    marched = np.concatenate([np.zeros((t, 1, 3)), np.cumsum(w.step * u, axis=1)], axis=1)
    new = w.offsets + RELAXATION * (marched - w.offsets)
    return Wake(new, w.step, w.core), np.linalg.norm(new - w.offsets, axis=2).max(axis=0)
