"""The sparse factors of the lattice part D A^-1 B of the coupled tangent (aero_tangent.py):
B = d(rhs)/dx, the no-penetration right-hand side's change as the element normals turn, and
D = d f_aero / d Gamma, the nodal lattice loads' change with the loop strengths at frozen
midpoint velocities. Where their entries sit is fixed by the lattice's topology
(JacobianPattern, found once); their values follow the shape (jacobian_values).

Shapes: n mesh nodes, m lattice elements, s lattice segments, k free dofs. `model` is an
aeroelastic.AeroelasticModel (lattice, onset, rho), `sol` the vlm.VLMSolution on the shape.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from ..aero import vlm

if TYPE_CHECKING:
    from .aeroelastic import AeroelasticModel


def element_velocity(lattice: vlm.Lattice, sol: vlm.VLMSolution) -> np.ndarray:
    """(m, 3) m/s: the mean of the local velocities at the midpoints of each element's
    segments, standing in for the velocity at its control point in B (a product of the
    solution already made, where the control-point velocities cost one more Biot-Savart
    pass over the lattice). On the sheet both are the mean of the two faces' velocities;
    they differ by O(h) and enter only the tangent, not the residual."""
    m = lattice.n_elements
    e = lattice.seg_elem.T.ravel()                  # both sides of every segment
    has = e >= 0
    v = np.concatenate([sol.midpoint_velocity] * 2)[has]
    total = np.stack([np.bincount(e[has], weights=v[:, c], minlength=m) for c in range(3)], axis=1)
    count = np.bincount(e[has], minlength=m).astype(float)
    return total / np.maximum(count, 1.0)[:, None]


def lattice_jacobian_factors(model: "AeroelasticModel", x: np.ndarray, sol: vlm.VLMSolution,
                             T: sp.spmatrix | None = None) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """The sparse factors D (3n, m) and B (m, 3n) of the lattice part D A^-1 B
    (aero_jacobian_lattice_part); with T: T^T D (k, m) and B T (m, k)."""
    lat = model.lattice
    m, n = lat.n_elements, x.shape[0]
    pat = jacobian_pattern(lat)
    b_vals, d_vals = jacobian_values(model, sol, pat)
    B = sp.csr_matrix((b_vals, (pat.b_rows, pat.b_cols)), shape=(m, 3 * n))
    D = sp.csr_matrix((d_vals, (pat.d_rows, pat.d_cols)), shape=(3 * n, m))
    W = lat.dof_map           # lattice coordinates = W @ mesh coordinates
    if W is not None:
        T = W if T is None else (W @ T).tocsr()
    if T is not None:
        B = (B @ T).tocsr()
        D = (T.T @ D).tocsr()
    return D, B


@dataclass(frozen=True, eq=False)
class JacobianPattern:
    """Where the entries of B (m, 3n) and D (3n, m) sit (lattice_jacobian_factors), fixed
    by the lattice's topology: b_rows, b_cols and d_rows, d_cols in the order of
    jacobian_values; the selections below say which segment, element and loop each D
    entry comes from."""

    b_rows: np.ndarray
    b_cols: np.ndarray
    d_rows: np.ndarray
    d_cols: np.ndarray
    sides: tuple          # per element side k (0, 1): (segments with an element there, those elements)
    loops: tuple          # per (k, kk): (ok, sign[ok], ok & free) over sides[k]'s segments


_JACOBIAN_PATTERNS: dict = {}   # id(lattice topology arrays) -> (arrays, JacobianPattern)


def jacobian_pattern(lat: vlm.Lattice) -> JacobianPattern:
    """The JacobianPattern of a lattice's topology, built once per topology (the lattices
    of one mesh in other flows, lattice.with_flow, share it)."""
    key = (id(lat.triangles), id(lat.seg_elem), id(lat.seg_nodes))
    hit = _JACOBIAN_PATTERNS.get(key)
    if hit is not None and hit[0][0] is lat.triangles and hit[0][1] is lat.seg_elem and hit[0][2] is lat.seg_nodes:
        return hit[1]
    tri = lat.triangles
    m = lat.n_elements
    b_rows = np.concatenate([np.arange(m)] * 9)
    b_cols = np.concatenate([3 * tri[:, j] + k for j in range(3) for k in range(3)])
    rows, cols, sides, loops = [], [], [], []
    for k in range(2):                     # element e receiving the segment's normal force
        e = lat.seg_elem[:, k]
        s_idx = np.flatnonzero(e >= 0)
        e = e[s_idx]
        sides.append((s_idx, e))
        free = lat.seg_free[s_idx]
        for kk in range(2):                # loop j whose strength feeds the segment
            j = lat.seg_elem[s_idx, kk]
            ok = j >= 0
            okf = ok & free
            loops.append((ok, lat.seg_sign[s_idx, kk][ok], okf))
            for corner in range(3):        # P_e n_e / 3 on each node of e
                node = tri[e[ok], corner]
                for c in range(3):
                    rows.append(3 * node + c)
                    cols.append(j[ok])
            for end in range(2):           # in-plane part of free segments, half to each end
                node = lat.seg_nodes[s_idx[okf], end]
                for c in range(3):
                    rows.append(3 * node + c)
                    cols.append(j[okf])
    pat = JacobianPattern(b_rows=b_rows, b_cols=b_cols, d_rows=np.concatenate(rows), d_cols=np.concatenate(cols),
                          sides=tuple(sides), loops=tuple(loops))
    _JACOBIAN_PATTERNS.clear()             # one topology at a time: the solve's own
    _JACOBIAN_PATTERNS[key] = ((lat.triangles, lat.seg_elem, lat.seg_nodes), pat)
    return pat


def jacobian_values(model: "AeroelasticModel", sol: vlm.VLMSolution,
                    pat: JacobianPattern) -> tuple[np.ndarray, np.ndarray]:
    """The values of B and D at pat's entries (lattice_jacobian_factors)."""
    lat = model.lattice
    tri = lat.triangles
    nrm, area = sol.normals, sol.areas
    xv = sol.lattice_nodes
    # B: d rhs_i / d x_j = -V_i^T (I - n n^T) [e_j]x / |c|, |c| = 2 A, V_i the total
    # velocity at the control point: the induced part turns with the normal as well
    v_cp = element_velocity(lat, sol)
    proj = v_cp - np.einsum("ij,ij->i", v_cp, nrm)[:, None] * nrm          # (I - n n^T) V
    p = xv[tri]
    sides = [p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]]
    # V^T (I - nn^T) [e]x u = proj . (e x u) = (proj x e) . u
    g_b = [-np.cross(proj, sides[j]) / (2.0 * area[:, None]) for j in range(3)]
    b_vals = np.concatenate([g_b[j][:, k] for j in range(3) for k in range(3)])
    # D: d f_node / d Gamma (sparse). Segment force F_s = gamma_s g_s, g_s = rho V_s x l_s.
    a, b = xv[lat.seg_nodes[:, 0]], xv[lat.seg_nodes[:, 1]]
    g = model.rho * np.cross(sol.midpoint_velocity, b - a)                  # (s, 3)
    share = np.where(lat.seg_free, 1.0, 0.5)
    vals = []
    for k in range(2):
        s_idx, e = pat.sides[k]
        gs, ne = g[s_idx], nrm[e]
        gdotn = np.einsum("ij,ij->i", gs, ne)
        gn = gdotn * share[s_idx]
        gin = gs - gdotn[:, None] * ne
        for kk in range(2):
            ok, sign, okf = pat.loops[2 * k + kk]
            normal = [sign * gn[ok] * ne[ok, c] / 3.0 for c in range(3)]
            vals.extend(normal * 3)        # the same on each corner of e
            in_plane = [0.5 * lat.seg_sign[s_idx[okf], kk] * gin[okf, c] for c in range(3)]
            vals.extend(in_plane * 2)      # the same at both ends
    return b_vals, np.concatenate(vals)
