"""Triangular vortex lattice (Jackson & Christie 1987, sec. II "Pressure Prediction").

Each triangle carries a closed vortex loop of strength Gamma along its sides; an interior
side carries the difference of its two loops. Control points are the centroids. Kutta
condition: the trailing-edge sides carry no vorticity; the loops of trailing-edge elements
close through semi-infinite wake legs leaving the trailing-edge nodes along the local
onset flow. Mirror images model a symmetry plane (half wing) or the water surface (sail).

Forces: Kutta-Joukowski on every bound segment with the local velocity at its midpoint
(onset plus induced, the segment's own singular part excluded). An interior segment's
force is shared equally by its two elements; free boundary segment (leading edge,
tip) gives its element the normal part of its force and keeps the in-plane part (suction)
as an edge force. Pressure jump of an element = its normal force / area.

Three lattices (`Lattice.kind`, docs/vlm.md):
  paper          the loops on the mesh itself, control points at the centroids.
  quarter-chord  the loops on lattice nodes x_v = W x, a fixed linear map of the mesh
                 nodes: every node moves a fifth of its downstream edge downstream
                 (trailing-edge nodes extrapolate a fifth of their upstream edge), the
                 triangular form of the 1/4-3/4 rule (_CHORD_SHIFT); nodes on free side edges (tips, a
                 sail's foot) move a quarter of the edge-normal spacing inwards (the
                 quarter-panel tip inset, Hough, J. Aircraft 10(5), 1973); control points
                 sit in the middle of the element's cross-flow extent; the near-field drag
                 is brought to the Trefftz drag by the leading-edge suction (see `loads`).
                 Loads reach the mesh through W^T (virtual work: the work of the lattice
                 loads on a lattice displacement W du equals that of the mesh loads on du).
  swept          the quarter-chord lattice with each control point a quarter (instead of
                 the centroid's third) of the way from the element's most cross-flow side
                 to the opposite vertex and a shift of an eighth: measured more accurate
                 on swept and pointed planforms (sails, arrow wings), less on straight
                 ones (docs/vlm.md).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from . import kernels
from . import wake as wake_mod
from .lattice import Lattice, images_of
from ..structure.loads import pressure_forces
from ..io.mesh import MeshError

# Where a mapped lattice's control point lies along the median from the element's most
# cross-flow side to the opposite vertex, before it is centred across the flow (1/3 is the
# centroid). Chosen by measurement (docs/vlm.md, "Control points"), not derived.
_CONTROL_FRACTION = {"quarter-chord": 1.0 / 3.0, "swept": 0.25}
# Pivot ratio min |u_ii| / max |u_ii| of the influence LU below which the condition is estimated.
_PIVOT_SCREEN = 1e-8
SINGLE_PIVOT_RATIO = 1e-3   # Factors.single: the smallest LU pivot at least this fraction of the largest
# Smallest barycentric coordinate a shifted control point may have (keeps it inside slivers).
_CP_MARGIN = 0.05
# Vortex cores of the quarter-chord lattice (kernels._segment_at): a bound segment's radius is
# 1 % of its length, a wake leg's 10 % of the mean length of the trailing-edge sides at its
# node. A control point of the segment's own elements is at least 4 core radii away (the
# velocity changes by < 0.2 %); a wake passing through another surface stays bounded.
SEGMENT_CORE = 0.01
LEG_CORE = 0.1


@dataclass(frozen=True, eq=False)
class VLMSolution:
    """Loads on one shape. Units: N, N.m, Pa, m^2/s. Geometry arrays (control points,
    normals, areas, midpoint velocities) are those of the lattice nodes."""

    gamma: np.ndarray            # (m,) loop strengths
    segment_strength: np.ndarray  # (s,) bound segment strengths
    segment_force: np.ndarray     # (s, 3)
    pressure_jump: np.ndarray    # (m,) normal force / area, positive along +normal
    edge_force: np.ndarray       # (s, 3) in-plane force on free boundary segments (zero elsewhere)
    force: np.ndarray            # (3,) total (near field)
    moment: np.ndarray           # (3,) about the origin
    trefftz_drag: float          # far-field induced drag, N
    control_points: np.ndarray   # (m, 3)
    normals: np.ndarray          # (m, 3)
    areas: np.ndarray            # (m,)
    midpoint_velocity: np.ndarray  # (s, 3) local velocity at the bound-segment midpoints, m/s
    factors: tuple | None = None   # LU factors of the influence matrix (for derivatives)
    lattice_nodes: np.ndarray | None = None  # (n, 3) m, where the loops lie
    near_field_drag: float = float("nan")   # N, before the suction correction (= drag of `force` without it)


def leg_starts(lattice: Lattice, xv: np.ndarray) -> np.ndarray:
    """(t, 3) m: where the semi-infinite legs start: the trailing-edge lattice nodes, or the
    ends of a relaxed wake's chains."""
    p = xv[lattice.te_nodes]
    return p if lattice.wake is None else p + lattice.wake.offsets[:, -1]


def _leg_copies(lattice: Lattice, xv: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wake legs and their images: starts (1 + images, t, 3) m and unit directions
    (1 + images, t, 3), in the copies of Lattice.mirror_copies."""
    p, _ = lattice.mirror_copies(leg_starts(lattice, xv))
    u = np.stack([direction] + [direction * np.asarray(mi.scale) for mi in lattice.mirrors])
    return p, u


def _cores(lattice: Lattice, xv: np.ndarray) -> tuple[float, np.ndarray]:
    """Kernel core arguments: the segments' relative radius and the legs' radii (t,) m
    (those of every copy); no cores (zeros) for the paper lattice."""
    if lattice.kind == "paper":
        return 0.0, np.zeros(len(lattice.te_nodes))
    sides = np.linalg.norm(xv[lattice.te_sides[:, 1]] - xv[lattice.te_sides[:, 0]], axis=1)
    total = np.zeros(len(xv))
    count = np.zeros(len(xv))
    for k in range(2):
        np.add.at(total, lattice.te_sides[:, k], sides)
        np.add.at(count, lattice.te_sides[:, k], 1.0)
    mean = total[lattice.te_nodes] / np.maximum(count[lattice.te_nodes], 1.0)
    return SEGMENT_CORE, LEG_CORE * mean


def wake_directions(lattice: Lattice, xv: np.ndarray, onset) -> np.ndarray:
    """Unit directions (t, 3) of the wake legs: the onset flow where they start."""
    v = onset.velocity(leg_starts(lattice, xv))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def element_geometry(triangles: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroids (m, 3) m, unit normals (m, 3), areas (m,) m^2."""
    p = x[triangles]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    return p.mean(axis=1), cross / (2.0 * area[:, None]), area


def control_points(lattice: Lattice, xv: np.ndarray, onset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Control points (m, 3) m, unit normals (m, 3) and areas (m,) m^2 of the elements on
    lattice nodes xv. Paper lattice: the centroids. Mapped lattices: the point a fraction
    f (_CONTROL_FRACTION; 1/3 is the centroid) of the way from the midpoint of the
    element's most cross-flow side to the opposite vertex, moved along that side until it
    sits in the middle of the element's cross-flow extent (the alternate triangles of a
    strip then share the strip's mid line instead of sitting at 1/3 and 2/3 of it; moving
    along that side, not straight across the flow, keeps the distance to a swept leading
    edge), kept inside the element with all barycentric coordinates >= 0.05."""
    cp, nrm, area = element_geometry(lattice.triangles, xv)
    if lattice.kind == "paper":
        return cp, nrm, area
    f = _CONTROL_FRACTION[lattice.kind]
    p = xv[lattice.triangles]
    v = onset.velocity(cp)
    t = v - np.einsum("ij,ij->i", v, nrm)[:, None] * nrm
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    s = np.cross(nrm, t)                                          # in-plane, across the flow
    sides = np.stack([p[:, 2] - p[:, 1], p[:, 0] - p[:, 2], p[:, 1] - p[:, 0]], axis=1)   # side k opposite vertex k
    across = np.abs(np.einsum("ikj,ij->ik", sides, s)) / np.linalg.norm(sides, axis=2)
    k = np.argmax(across, axis=1)
    rows = np.arange(len(cp))
    lam = np.full((len(cp), 3), 0.5 * (1.0 - f))                  # barycentric coordinates of the base point
    lam[rows, k] = f
    base = np.einsum("ik,ikj->ij", lam, p)
    ps = np.einsum("ikj,ij->ik", p - base[:, None, :], s)
    ds = 0.5 * (ps.max(axis=1) + ps.min(axis=1))
    bound = sides[rows, k]
    bound /= np.linalg.norm(bound, axis=1, keepdims=True)
    shift = (ds / np.einsum("ij,ij->i", bound, s))[:, None] * bound
    # barycentric coordinate i changes by shift . g_i, g_i = n x (side opposite i) / 2A
    rate = np.einsum("ij,ikj->ik", shift, np.cross(nrm[:, None, :], sides)) / (2.0 * area[:, None])
    room = (lam - _CP_MARGIN) / np.maximum(-rate, 1e-300)
    tau = np.minimum(1.0, np.where(rate < 0, room, np.inf).min(axis=1))
    return base + tau[:, None] * shift, nrm, area


@dataclass(frozen=True, eq=False)
class _Vortices:
    """The lattice's vortices on one shape as the kernels take them: lattice nodes with
    their images (c, n, 3) m and each copy's sense (c,) (Lattice.mirror_copies), wake legs' starts
    and unit directions (c, t, 3), the segments' relative core radius and the legs' radii
    (t,) m (_cores)."""

    nodes: np.ndarray
    sense: np.ndarray
    leg_p: np.ndarray
    leg_u: np.ndarray
    core: float
    leg_core: np.ndarray


def _vortices(lattice: Lattice, xv: np.ndarray, onset) -> _Vortices:
    nodes, sense = lattice.mirror_copies(xv)
    leg_p, leg_u = _leg_copies(lattice, xv, wake_directions(lattice, xv, onset))
    return _Vortices(nodes, sense, leg_p, leg_u, *_cores(lattice, xv))


def _work(lattice: Lattice, vort: _Vortices, points: np.ndarray) -> int:
    """Point-vortex evaluations of one kernel call (kernels.threads_for)."""
    return len(points) * len(vort.sense) * (len(lattice.seg_nodes) + len(lattice.te_nodes))


def _influence(lattice: Lattice, xv: np.ndarray, cp: np.ndarray, nrm: np.ndarray, vort: _Vortices) -> np.ndarray:
    with kernels.threads_for(_work(lattice, vort, cp)):
        aic = kernels.influence_matrix(cp, nrm, vort.nodes, lattice.seg_nodes, lattice.seg_elem, lattice.seg_sign,
                                       vort.leg_p, vort.leg_u, lattice.leg_elem, lattice.leg_sign, vort.sense,
                                       vort.core, vort.leg_core)
    return aic if lattice.wake is None else aic + wake_mod.chain_influence(lattice, xv, cp, nrm)


def _induced(lattice: Lattice, xv: np.ndarray, vort: _Vortices, points: np.ndarray, seg_gamma: np.ndarray,
             leg_gamma: np.ndarray) -> np.ndarray:
    with kernels.threads_for(_work(lattice, vort, points)):
        v = kernels.induced_velocity(points, vort.nodes, lattice.seg_nodes, seg_gamma, vort.leg_p, vort.leg_u,
                                     leg_gamma, vort.sense, vort.core, vort.leg_core)
    return v if lattice.wake is None else v + wake_mod.chain_induced(lattice, xv, points, leg_gamma)


@dataclass(frozen=True, eq=False)
class Shape:
    """The lattice on one shape, computed once for the influence matrix, the right-hand
    side and the loads: lattice nodes xv (v, 3) m, control_points() (cp, normals, areas)
    and the vortex copies (_Vortices)."""

    xv: np.ndarray
    geometry: tuple
    vortices: _Vortices


def shape(lattice: Lattice, x: np.ndarray, onset) -> Shape:
    """Shape of the lattice on mesh node positions x (n, 3) m in the given onset."""
    xv = lattice.lattice_nodes(x)
    return Shape(xv, control_points(lattice, xv, onset), _vortices(lattice, xv, onset))


def influence(lattice: Lattice, x: np.ndarray, onset, *, on: Shape | None = None) -> np.ndarray:
    """Aerodynamic influence matrix (m, m), 1/m, for mesh node positions x (n, 3) m:
    normal velocity at control point i per unit loop strength of element j, images and
    wake included. on: shape(lattice, x, onset), when already computed."""
    on = shape(lattice, x, onset) if on is None else on
    cp, nrm, _ = on.geometry
    return _influence(lattice, on.xv, cp, nrm, on.vortices)


def rhs(lattice: Lattice, x: np.ndarray, onset, *, on: Shape | None = None) -> np.ndarray:
    """No-penetration right-hand side (m,) m/s: minus the onset's normal component at the
    control points, for mesh node positions x (on: as influence())."""
    cp, nrm, _ = control_points(lattice, lattice.lattice_nodes(x), onset) if on is None else on.geometry
    return _no_penetration(onset, cp, nrm)


def _no_penetration(onset, cp: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """rhs() at given control points cp and unit normals nrm (m, 3)."""
    return -np.einsum("ij,ij->i", onset.velocity(cp), nrm)


def solve(lattice: Lattice, x: np.ndarray, onset, rho: float) -> VLMSolution:
    """Solve the lattice on mesh node positions x (n, 3) m in the given onset (m/s), air
    density rho (kg/m^3), and compute loads. The loop strengths come from a single-
    precision LU refined in double precision (refined_solve); a matrix too ill-conditioned
    for that takes the double-precision LU with its singularity test, both on one BLAS
    thread (kernels.one_blas_thread), as in the coupled solve. The solution carries no
    factors (a rigid solve needs no derivatives; the coupled solve factors its own).
    The geometry (lattice nodes, control points, vortex copies) is computed once and
    shared by the influence matrix, the right-hand side and the loads."""
    on = shape(lattice, x, onset)
    aic = influence(lattice, x, onset, on=on)
    b = rhs(lattice, x, onset, on=on)
    with kernels.one_blas_thread():
        gamma = refined_solve(aic, b)
        if gamma is None:
            gamma = scipy.linalg.lu_solve(factor(aic, overwrite=True), b, check_finite=False)
    return loads(lattice, x, onset, rho, gamma, on=on)


def _checked_norm(aic: np.ndarray, norm: str) -> float:
    """The 1-norm ('1') or infinity norm ('I') of the influence matrix by LAPACK dlange,
    which is NaN or inf when an entry is, so it doubles as the finiteness test (a MeshError).
    A row-major matrix is read as its column-major transpose, whose norms swap, so no copy
    is made."""
    swapped = {"1": "I", "I": "1"}[norm]
    value = float(scipy.linalg.lapack.dlange(norm, aic) if aic.flags.f_contiguous
                  else scipy.linalg.lapack.dlange(swapped, aic.T))
    if not np.isfinite(value):
        raise MeshError("the influence matrix has non-finite entries: a control point lies on a vortex line "
                        "(overlapping or folded elements)")
    return value


# Mixed-precision refinement (the scheme of LAPACK's dsgesv): stop when the residual is
# below sqrt(m) eps ||A|| ||x|| (infinity norms), give up after this many corrections.
_REFINE_STEPS = 10


def refined_solve(aic: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """x (m,) with aic x = b to double-precision backward error, from the LU of aic in
    single precision (half the time of the double-precision LU at 2000 unknowns) and
    residuals in double precision; None when the corrections do not converge (the matrix
    is too ill-conditioned for single precision: condition ~1e7 or more). A MeshError for
    non-finite entries, as factor()."""
    norm_inf = _checked_norm(aic, "I")
    lu32, piv, info = scipy.linalg.lapack.sgetrf(np.asfortranarray(aic, dtype=np.float32), overwrite_a=True)
    if info != 0:
        return None
    limit = np.sqrt(len(b)) * np.finfo(float).eps * norm_inf

    def correction(r):
        return scipy.linalg.lapack.sgetrs(lu32, piv, r.astype(np.float32))[0].astype(float)
    xs = correction(b)
    for _ in range(_REFINE_STEPS):
        r = b - aic @ xs
        if np.abs(r).max() <= limit * np.abs(xs).max():
            return xs
        xs = xs + correction(r)
    return None


class Factors(tuple):
    """LU factors (lu, piv) of an influence matrix, as scipy.linalg.lu_solve takes them, with
    their single-precision copy made once on demand (single()): the coupled tangent's
    products use it (aero_tangent.LatticeTangent.matvec)."""

    def single(self) -> tuple | None:
        """(lu32, piv), or None when the pivots spread more than SINGLE_PIVOT_RATIO (a
        condition of ~1e5 or more, where single precision would lose the digits that
        matter; the sails' influence matrices have pivot ratios 0.2-0.5, conditions 16-104)."""
        if getattr(self, "_single", None) is None:
            d = np.abs(np.diagonal(self[0]))
            ok = d.size and d.min() >= SINGLE_PIVOT_RATIO * d.max()
            self._single = (self[0].astype(np.float32, order="F"), self[1]) if ok else False
        return self._single or None


def factor(aic: np.ndarray, *, overwrite: bool = False) -> Factors:
    """LU factors of the influence matrix; a MeshError when it is (numerically) singular, as
    happens when elements overlap or coincide, instead of a silently wrong answer. With
    overwrite=True the factors take aic's memory (influence() returns it column-major, so
    LAPACK then needs no copy) and aic must not be used again."""
    norm1 = _checked_norm(aic, "1")
    with warnings.catch_warnings():     # an exactly singular matrix is reported below, as a MeshError
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        lu, piv = kernels.lu_factor(aic, overwrite_a=overwrite)
    # the condition estimate (dgecon, a few triangular solves: ~10 % of the LU at 2000
    # unknowns) only when a pivot is small: on influence matrices the pivot ratio has been
    # within a factor 100 of the reciprocal condition (coincident plates: 2e-17 / 2e-19,
    # 3e-11 / 6e-13), so the screen leaves a margin of 1000 before the 1e-13 limit
    diag = np.abs(np.diagonal(lu))
    if diag.min() > _PIVOT_SCREEN * diag.max():
        return Factors((lu, piv))
    rcond, info = scipy.linalg.lapack.dgecon(lu, norm1, norm="1")
    if info != 0 or not rcond > 1e-13:
        raise MeshError(f"the influence matrix is singular (reciprocal condition {rcond:.1e}): the mesh has "
                        "overlapping, coincident or folded elements")
    return Factors((lu, piv))


def loads(lattice: Lattice, x: np.ndarray, onset, rho: float, gamma: np.ndarray, *, factors=None,
          on: Shape | None = None) -> VLMSolution:
    """Segment forces, pressure jumps, totals and Trefftz drag for loop strengths gamma on
    mesh node positions x.

    Quarter-chord lattice: the near-field drag of the triangular loops falls short of the
    Trefftz drag by a fraction that does not vanish with refinement (docs/vlm.md); the
    difference is added along the drag direction to the free segments that carry
    leading-edge suction, in proportion to their suction, so that the force the membrane
    feels has the far-field induced drag. `near_field_drag` keeps the uncorrected value.
    on: shape(lattice, x, onset), when already computed."""
    on = shape(lattice, x, onset) if on is None else on
    return _loads(lattice, on.xv, on.geometry, on.vortices, onset, rho, gamma, factors)


def _loads(lattice: Lattice, xv: np.ndarray, geometry: tuple, vort: _Vortices, onset, rho: float,
           gamma: np.ndarray, factors=None) -> VLMSolution:
    """loads() on lattice nodes xv with their control_points() and _vortices() given."""
    cp, normals, areas = geometry
    g_pad = np.append(gamma, 0.0)  # element -1 -> strength 0
    seg_gamma = (lattice.seg_sign * g_pad[lattice.seg_elem]).sum(axis=1)
    leg_gamma = (lattice.leg_sign * g_pad[lattice.leg_elem]).sum(axis=1)
    a, b = xv[lattice.seg_nodes[:, 0]], xv[lattice.seg_nodes[:, 1]]
    mid = 0.5 * (a + b)
    induced = _induced(lattice, xv, vort, mid, seg_gamma, leg_gamma)
    vel = onset.velocity(mid) + induced
    f_seg = rho * seg_gamma[:, None] * np.cross(vel, b - a)

    # An interior segment's force is shared by its two elements. A free boundary segment
    # (leading edge, tip) gives its element the normal part of its force; the in-plane
    # rest (leading-edge suction, side-edge force) is an edge force carried by the edge.
    share = np.where(lattice.seg_free, 1.0, 0.5)
    fn = np.zeros(lattice.n_elements)
    edge_force = np.zeros_like(f_seg)
    for k in range(2):
        e = lattice.seg_elem[:, k]
        has = e >= 0
        normal_part = np.einsum("ij,ij->i", f_seg[has], normals[e[has]])
        np.add.at(fn, e[has], share[has] * normal_part)
        free = has & lattice.seg_free
        edge_force[free] = f_seg[free] - normal_part[lattice.seg_free[has]][:, None] * normals[e[free]]
    drag_t = trefftz_drag(lattice, xv, onset, rho, gamma, leg_gamma)
    vref = onset.reference_velocity
    d = vref / np.linalg.norm(vref)
    near = float(f_seg.sum(axis=0) @ d)
    if lattice.kind != "paper":
        suction = np.where(lattice.seg_free, np.maximum(0.0, -(edge_force @ d)), 0.0)
        if suction.sum() > 0:
            extra = np.outer((drag_t - near) * suction / suction.sum(), d)
            edge_force = edge_force + extra
            f_seg = f_seg + extra
    pressure_jump = fn / areas
    force = f_seg.sum(axis=0)
    moment = np.cross(mid, f_seg).sum(axis=0)
    return VLMSolution(gamma, seg_gamma, f_seg, pressure_jump, edge_force, force, moment, drag_t, cp, normals,
                       areas, vel, factors, xv, near)


def nodal_forces(lattice: Lattice, sol: VLMSolution) -> np.ndarray:
    """Mesh nodal forces (n, 3) N of a solution: each element's normal force in thirds on
    its lattice nodes, each free segment's edge force in halves on its two, then to the
    mesh through W^T (rows of W sum to one, so the total is kept). The in-plane part of
    interior segments' forces, a fraction of a per cent of the total, is not carried."""
    xv = sol.lattice_nodes
    f = np.zeros_like(xv)
    fe, _ = pressure_forces(lattice.triangles, xv, sol.pressure_jump, tangent=False)   # (m, 3, 3)
    np.add.at(f, lattice.triangles.ravel(), fe.reshape(-1, 3))
    free = lattice.seg_free
    for k in range(2):
        np.add.at(f, lattice.seg_nodes[free, k], 0.5 * sol.edge_force[free])
    return lattice.to_mesh(f)


def induced_at(lattice: Lattice, x: np.ndarray, onset, sol: VLMSolution, points: np.ndarray) -> np.ndarray:
    """Velocity (p, 3) m/s induced at points (p, 3) by the solved lattice (images and wake)
    on mesh node positions x."""
    xv = lattice.lattice_nodes(x)
    g_pad = np.append(sol.gamma, 0.0)
    leg_gamma = (lattice.leg_sign * g_pad[lattice.leg_elem]).sum(axis=1)
    return _induced(lattice, xv, _vortices(lattice, xv, onset), points, sol.segment_strength, leg_gamma)


def trefftz_drag(lattice: Lattice, xv: np.ndarray, onset, rho: float, gamma: np.ndarray,
                 leg_gamma: np.ndarray) -> float:
    """Far-field induced drag, N: the sum of trefftz_strip_drag."""
    return float(np.sum(trefftz_strip_drag(lattice, xv, onset, rho, gamma, leg_gamma)))


def trefftz_strip_drag(lattice: Lattice, xv: np.ndarray, onset, rho: float, gamma: np.ndarray,
                       leg_gamma: np.ndarray) -> np.ndarray:
    """Far-field induced drag of each trailing-edge strip (k,), N: the wake legs seen far
    downstream as 2-D point vortices in the plane normal to the reference onset; each
    trailing-edge side is a strip of the
    wake sheet carrying its loop's potential jump. D = rho/2 sum_k G_k (w(m_k) x l_k).V
    with w the 2-D induced velocity at the strip midpoint (Katz & Plotkin 2001, 12.3)."""
    vref = onset.reference_velocity
    d = vref / np.linalg.norm(vref)
    # the wake as shed (also for a relaxed wake: its rolled-up far end bunches the strips
    # and the 2-D sum over them loses accuracy)
    p = xv[lattice.te_nodes]
    P, G = [p], [leg_gamma]
    for mi, ip in images_of(p, lattice.mirrors):
        P.append(ip)
        G.append(-leg_gamma if mi.odd else leg_gamma)
    P, G = np.vstack(P), np.concatenate(G)
    a, b = xv[lattice.te_sides[:, 0]], xv[lattice.te_sides[:, 1]]
    mid = 0.5 * (a + b)
    r = mid[:, None, :] - P[None, :, :]
    r -= (r @ d)[..., None] * d               # perpendicular to the wake direction
    r2 = np.einsum("ijk,ijk->ij", r, r)
    w = (G[None, :, None] * np.cross(d, r)) / (2.0 * np.pi * r2[..., None])
    w = w.sum(axis=1)
    lvec = a - b  # the horseshoe's bound part runs from b back to a through the element
    return 0.5 * rho * gamma[lattice.te_elem] * (np.cross(w, lvec) @ d)
