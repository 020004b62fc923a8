"""The structural model: membrane triangles + cables + restraints under follower pressure.

Unknowns q are the free nodal coordinates (restraints.py): x = x_ref + lambda u_presc + T q.
Residual r_x = f_int(x) - f_ext(x) (N, all 3n nodal dofs), reduced r_q = T^T r_x,
tangent K_q = T^T (K_membrane + K_cable - K_pressure) T. Lambda scales pressure, applied
forces and prescribed displacements (load stepping). The structure-only solve that uses
them is solve/structural.py.
"""
from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from .beams import Beams, beam_terms, bending_moments, make_beams, no_beams, node_line
from .bending import Bending, bending_forces, make_bending
from .cables import Cables, cable_response, cable_tensions, make_cables, sliding_bars, sliding_blocks
from ..io.case import Case, CableSpec, MaterialSpec, ReinforcementSpec, RestraintSpec, SolverSpec
from .loads import pressure_forces
from .materials import (SLACK, WRINKLED, ElementMaterial, Isotropic, MaterialError, Orthotropic,
                        element_material)
from .membrane import (ReferenceGeometry, SparsePattern, assemble_vector, element_dofs, membrane_response,
                       principal_strains, principal_stresses, reference_geometry)
from ..io.mesh import Mesh, MeshError
from .restraints import RestraintGroup, RestraintMap, make_restraints, reactions, removed_basis

if TYPE_CHECKING:
    import scipy.sparse as sp

    from ..solve.stability import Stability

log = logging.getLogger(__name__)

DEFAULT_REGULARIZATION = 1e-3  # initial pseudo-transient factor (newton.py); harmless once converged


class StructureError(ValueError):
    """An invalid structural model (one line: what, where, what to do)."""


@dataclass(frozen=True, eq=False)
class StructuralModel:
    """Everything a structural solve needs, fixed at build time.

    mesh: reference geometry x_ref = mesh.nodes (n, 3) m. reference: per-element CST data.
    material: per-element C (m, 3, 3) N/m etc. cables, restraints: see their modules.
    pressure: (m,) Pa, follower, along the element normal. pattern: CSR pattern over the
    3n nodal dofs (membrane/pressure blocks, then cable blocks) for element-block loads;
    the whole tangent is assembled on tangent_pattern.
    """

    mesh: Mesh
    reference: ReferenceGeometry
    material: ElementMaterial
    cables: Cables
    restraints: RestraintMap
    pressure: np.ndarray
    pattern: SparsePattern
    tolerance: float = 1e-8
    max_iterations: int = 50
    load_steps: int = 1
    line_search: bool = True
    regularization: float = DEFAULT_REGULARIZATION
    beams: Beams = field(default_factory=no_beams)      # battens (beams.py)
    bending: Bending | None = None     # cloth bending (bending.py); None: a pure membrane

    @property
    def n_dof(self) -> int:
        return self.restraints.n_dof

    @functools.cached_property
    def tangent_pattern(self) -> SparsePattern:
        """CSR pattern of the whole structural tangent (InternalForces.tangent), its blocks
        in this order: membrane elements, cable bars, one block per sliding cable over its
        bars (cables.sliding_blocks), batten triples and batten bars; the cloth bending's
        constant stiffness is its fixed part. Built on first use, so a model made with
        dataclasses.replace (battens added, cables swapped) gets its own."""
        cab = self.cables
        dofs = [element_dofs(self.mesh.triangles), element_dofs(cab.edges),
                *[element_dofs(cab.edges[bars]).reshape(1, -1) for bars in sliding_bars(cab)],
                element_dofs(self.beams.triples), element_dofs(self.beams.bars)]
        return SparsePattern.from_blocks(dofs, 3 * self.mesh.n_nodes,
                                         constant=None if self.bending is None else self.bending.K)


@dataclass(frozen=True, eq=False)
class StructureResult:
    """Outcome of solve_structure (SI units).

    positions, displacement (n, 3) m; q (ndof,) free coordinates (warm start);
    status "converged" | "not_converged"; reactions {group: (3,) N} = force each restraint
    exerts on the membrane; cable_tension {name: max N}; principal_stress (m, 2) Cauchy
    stress resultants in the current configuration, N/m (major first);
    principal_direction (m, 2, 3) current-configuration unit vectors; strain (m, 3)
    Green-Lagrange Voigt [E11, E22, 2E12] in the element reference frame;
    principal_strain (m, 2); state (m,) 0 taut / 1 wrinkled / 2 slack; wrinkled_fraction,
    slack_fraction by reference area; max_displacement m; stable: the equilibrium is
    statically stable (stability.py; None when not assessed, e.g. not converged);
    smallest_eigenvalue: real part of the tangent eigenvalue nearest zero with the smallest
    real part, N/m; stress_summary: the scalar stress measures of stress_measures(), N/m.
    """

    positions: np.ndarray
    displacement: np.ndarray
    q: np.ndarray
    converged: bool
    status: str
    reason: str
    iterations: int
    residual_history: tuple[float, ...]
    residual: float
    reactions: Mapping[str, np.ndarray]
    cable_tension: Mapping[str, float]
    principal_stress: np.ndarray
    principal_direction: np.ndarray
    strain: np.ndarray
    principal_strain: np.ndarray
    state: np.ndarray
    wrinkled_fraction: float
    slack_fraction: float
    max_displacement: float
    stable: bool | None = None
    smallest_eigenvalue: float | None = None
    stress_summary: Mapping[str, float] | None = None
    batten_moment: Mapping[str, float] | None = None    # largest bending moment per batten, N.m


# ------------------------------------------------------------------------- building

def material_from_spec(spec: MaterialSpec) -> Isotropic | Orthotropic:
    """Case [material] -> Isotropic or Orthotropic. Raises StructureError."""
    try:
        if spec.thickness is not None and spec.thickness <= 0:
            raise MaterialError(f"thickness = {spec.thickness:g} m must be positive")
        if spec.orthotropic:
            o = dict(spec.orthotropic)
            return Orthotropic(E1=o["E1"], E2=o["E2"], nu12=o["nu12"], G12=o["G12"],
                               thickness=o.get("thickness", spec.thickness),
                               fibre_direction=o.get("fibre_direction", (1.0, 0.0, 0.0)),
                               prestress=spec.prestress, wrinkling=spec.wrinkling)
        if spec.Ed is not None:
            return Isotropic(Ed=spec.Ed, nu=spec.nu, prestress=spec.prestress, wrinkling=spec.wrinkling)
        if spec.E is not None:
            return Isotropic.from_modulus(spec.E, spec.nu, spec.thickness, spec.prestress, spec.wrinkling)
    except (MaterialError, KeyError) as exc:
        raise StructureError(f"[material] {exc}") from None
    if spec.aeroelastic_number is not None:
        raise StructureError("[material] gives only aeroelastic_number; a structure-only solve needs Ed (N/m) "
                             "or E and thickness (AE = Ed/(q c) needs the flow's dynamic pressure q)")
    raise StructureError("[material] needs Ed (N/m), or E (Pa) and thickness (m)")


def _set_nodes(mesh: Mesh, name: str, where: str) -> np.ndarray:
    try:
        nodes = mesh.node_set(name)
    except MeshError as exc:
        raise StructureError(f"{where}: {exc}") from None
    if len(nodes) == 0:
        raise StructureError(f"{where}: node set {name!r} is empty")
    return np.asarray(nodes, np.int64)


def nodes_within(mesh: Mesh, nodes: np.ndarray, radius: float) -> np.ndarray:
    """The nodes (sorted) whose reference position lies within `radius` m of any of `nodes`."""
    d = np.linalg.norm(mesh.nodes[:, None, :] - mesh.nodes[nodes][None, :, :], axis=2).min(axis=1)
    return np.flatnonzero(d <= radius * (1.0 + 1e-12))


def restraint_groups(mesh: Mesh, specs: Sequence[RestraintSpec]) -> list[RestraintGroup]:
    """Restraint groups of the case; a restraint with radius > 0 holds every node within that
    distance of its set (a clew ring or a head board of finite size, not a point)."""
    groups = []
    for i, r in enumerate(specs):
        where = f"[[restraint]] {i} ({r.type} on set {r.set!r})"
        nodes = _set_nodes(mesh, r.set, where)
        if r.radius > 0:
            nodes = nodes_within(mesh, nodes, r.radius)
        try:
            removed = removed_basis(r.type, r.direction, r.normal)
        except ValueError as exc:
            raise StructureError(f"{where}: {exc}") from None
        value = {"displacement": r.displacement, "force": r.force}.get(r.type)
        if r.type in ("displacement", "force") and value is None:
            raise StructureError(f"{where}: needs {r.type} = [x, y, z]")
        groups.append(RestraintGroup(name=r.name or r.set, kind=r.type, nodes=nodes, removed=removed,
                                     value=None if value is None else np.asarray(value, float)))
    return groups


def reinforcement_factors(mesh: Mesh, specs: Sequence[ReinforcementSpec],
                          fractions: list[np.ndarray] | None = None) -> np.ndarray:
    """(m,) stiffness factor per element: the product over the patches of 1 + (factor - 1) f,
    f the fraction of the element's area the patch covers (patch_fractions, or given)."""
    factor = np.ones(mesh.n_elements)
    for r, f in zip(specs, patch_fractions(mesh, specs) if fractions is None else fractions):
        factor *= 1.0 + (r.factor - 1.0) * f
    return factor


def patch_bending(mesh: Mesh, specs: Sequence[ReinforcementSpec],
                  fractions: list[np.ndarray] | None = None) -> np.ndarray:
    """(m,) bending stiffness per element, N m: the sum over the patches of their `bending`
    times the fraction of the element they cover (patch_fractions, or given)."""
    B = np.zeros(mesh.n_elements)
    for r, f in zip(specs, patch_fractions(mesh, specs) if fractions is None else fractions):
        B += r.bending * f
    return B


def patch_fractions(mesh: Mesh, specs: Sequence[ReinforcementSpec]) -> list[np.ndarray]:
    """(m,) per patch: the fraction of each element's reference area that the patch covers.
    radius > 0: the patch is the union of the discs of that radius about the set's nodes, and
    an element partly inside gets its covered share (sampled at the centroids of a k x k
    subdivision of the element, k chosen so that the samples are at most an eighth of the radius
    apart), so a patch smaller than the elements still adds its own area's worth of
    stiffness instead of nothing or a whole element; radius 0: 1 on the elements touching
    the set. Raises StructureError for an empty patch."""
    out = []
    P = mesh.nodes[mesh.triangles]                                        # (m, 3, 3)
    size = np.linalg.norm(P - np.roll(P, 1, axis=1), axis=2).max(axis=1)  # longest side (m,)
    for i, r in enumerate(specs):
        nodes = _set_nodes(mesh, r.set, f"[[reinforcement]] {i} (set {r.set!r})")
        if r.radius <= 0:
            out.append(np.isin(mesh.triangles, nodes).any(axis=1).astype(float))
            continue
        centres = mesh.nodes[nodes]
        near = np.linalg.norm(P[:, :, None, :] - centres[None, None], axis=3).min(axis=(1, 2))
        fraction = np.zeros(mesh.n_elements)
        for e in np.flatnonzero(near <= r.radius + size):
            uv = _cell_centroids(int(min(96, max(8, np.ceil(8.0 * size[e] / r.radius)))))
            pts = P[e, 0] + uv[:, :1] * (P[e, 1] - P[e, 0]) + uv[:, 1:] * (P[e, 2] - P[e, 0])
            d = np.linalg.norm(pts[:, None, :] - centres[None], axis=2).min(axis=1)
            fraction[e] = np.count_nonzero(d <= r.radius) / len(uv)
        if not fraction.any():
            raise StructureError(f"[[reinforcement]] {i} (set {r.set!r}): no element lies within radius "
                                 f"{r.radius:g} m of the set; give a larger radius")
        out.append(fraction)
    return out


@functools.lru_cache(maxsize=None)
def _cell_centroids(k: int) -> np.ndarray:
    """(k^2, 2) barycentric (lambda_1, lambda_2) centroids of the k^2 equal-area cells of the
    k x k subdivision of a triangle: k(k+1)/2 upright cells, then k(k-1)/2 inverted ones."""
    a, b = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = a + b <= k - 1
    down = a + b <= k - 2
    uv = np.concatenate([np.stack([a[up] + 1 / 3, b[up] + 1 / 3], 1),
                         np.stack([a[down] + 2 / 3, b[down] + 2 / 3], 1)]) / k
    uv.setflags(write=False)
    return uv


def reinforced(mat: ElementMaterial, factor: np.ndarray) -> ElementMaterial:
    """The material with each element's stiffness scaled by factor (m,); the prestress (a
    stress) is unchanged, so its effective-strain shift C^-1 p scales by 1/factor."""
    return replace(mat, C=mat.C * factor[:, None, None], strain_offset=mat.strain_offset / factor[:, None],
                   Ed=mat.Ed * factor)


def build_model(mesh: Mesh, material: Isotropic | Orthotropic, restraints: Sequence[RestraintSpec],
                cables: Sequence[CableSpec] = (), pressure: float | np.ndarray = 0.0,
                solver: SolverSpec = SolverSpec(), regularization: float = DEFAULT_REGULARIZATION,
                check_rigid_modes: bool = True,
                reinforcements: Sequence[ReinforcementSpec] = (), bending: float = 0.0) -> StructuralModel:
    """Python-API builder (from_case.build_structure is the case-file front end); bending:
    the cloth's bending stiffness B, N m (a reinforcement patch multiplies it by its
    factor). Raises StructureError."""
    ref = reference_geometry(mesh.nodes, mesh.triangles)
    try:
        mat = element_material(material, ref.frames)
    except MaterialError as exc:
        raise StructureError(f"[material] {exc}") from None
    shares = patch_fractions(mesh, reinforcements) if reinforcements else None
    factor = reinforcement_factors(mesh, reinforcements, shares) if reinforcements else np.ones(mesh.n_elements)
    if reinforcements:
        mat = reinforced(mat, factor)
    B = bending * factor + (patch_bending(mesh, reinforcements, shares) if reinforcements else 0.0)
    cloth = make_bending(mesh.nodes, mesh.triangles, B) if np.any(B > 0) else None
    cable_groups = []
    for i, c in enumerate(cables):
        where = f"[[cable]] {i} (set {c.set!r})"
        _set_nodes(mesh, c.set, where)
        edges = mesh.set_edges(c.set)
        if len(edges) == 0:
            raise StructureError(f"{where}: the set has no boundary edges (a cable needs two adjacent "
                                 "boundary nodes)")
        cable_groups.append((c.name or c.set, edges, c.EA, c.prestress, c.rest_length_factor, c.sliding))
    cab = make_cables(mesh.nodes, cable_groups)
    try:
        rmap = make_restraints(mesh.n_nodes, restraint_groups(mesh, restraints))
    except ValueError as exc:
        if isinstance(exc, StructureError):
            raise
        raise StructureError(f"[[restraint]] {exc}") from None
    if check_rigid_modes:
        modes = unrestrained_rigid_modes(mesh.nodes, rmap, cab)
        if modes:
            raise StructureError(f"unrestrained rigid-body mode: {'; '.join(modes)}; add restraints "
                                 "(fixed, slide_line or slide_plane) that stop it")
    n = 3 * mesh.n_nodes
    pattern = SparsePattern.from_blocks([element_dofs(mesh.triangles), element_dofs(cab.edges)], n)
    p = np.broadcast_to(np.asarray(pressure, float), (mesh.n_elements,)).copy()
    return StructuralModel(mesh=mesh, reference=ref, material=mat, cables=cab, restraints=rmap, pressure=p,
                           pattern=pattern, tolerance=solver.tolerance, max_iterations=solver.max_iterations,
                           load_steps=solver.load_steps, line_search=solver.line_search,
                           regularization=regularization, bending=cloth)


def with_battens_and_bend(model: StructuralModel, case: Case) -> StructuralModel:
    """The model with the case's [[batten]] beams and the prescribed bend of its slide
    lines (a mast): each node of a bent slide_line moves perpendicular to the line by
    4 s (1 - s) bend, s its position between the set's end nodes (0 .. 1), a parabola with
    `bend` at mid-length (the luff curve a bent mast gives), ramped with the load factor."""
    mesh = model.mesh
    groups = []
    for i, b in enumerate(case.battens):
        try:
            line = node_line(mesh.nodes, mesh.edges, np.asarray(b.start), np.asarray(b.end))
        except ValueError as exc:
            raise StructureError(f"[[batten]] {i}: {exc}") from None
        if len(line) < 3:
            raise StructureError(f"[[batten]] {i} ({b.name}): from and to pick nodes {line.tolist()}, fewer than "
                                 "three; give end points farther apart (a batten bends at its interior nodes)")
        groups.append((b.name, line, b.EI, b.EA))
    out = replace(model, beams=make_beams(mesh.nodes, groups)) if groups else model
    bends = [(g, r) for g, r in zip(model.restraints.groups, case.restraints) if r.bend is not None]
    if not bends:
        return out
    presc = model.restraints.prescribed.copy()
    for g, r in bends:
        t = np.asarray(r.direction, float) / np.linalg.norm(r.direction)
        v = np.asarray(r.bend, float)
        v = v - (v @ t) * t                        # the slide stays free along the line
        pos = mesh.nodes[g.nodes] @ t
        s = (pos - pos.min()) / max(float(np.ptp(pos)), 1e-300)
        presc[g.nodes] += (4.0 * s * (1.0 - s))[:, None] * v
    return replace(out, restraints=replace(model.restraints, prescribed=presc))


# ------------------------------------------------------------------------- rigid modes

def rigid_modes(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Six rigid-body modes (n, 3, 6): translations x, y, z, rotations about x, y, z through
    the centroid (scaled by the RMS radius so all have comparable size); centroid; radius."""
    c = nodes.mean(axis=0)
    d = nodes - c
    L = float(np.sqrt((d**2).sum(axis=1).mean())) or 1.0
    phi = np.zeros((len(nodes), 3, 6))
    for k in range(3):
        phi[:, k, k] = 1.0
        axis = np.eye(3)[k]
        phi[:, :, 3 + k] = np.cross(axis, d) / L
    return phi, c, L


def _describe_rigid(coef: np.ndarray, centroid: np.ndarray, L: float) -> str:
    """Name the rigid mode with coefficients (6,) on the rigid_modes basis."""
    t, w = coef[:3], coef[3:] / L
    if np.linalg.norm(w) * L > 0.1 * np.linalg.norm(t):
        axis = w / np.linalg.norm(w)
        axis = axis if axis[np.argmax(np.abs(axis))] > 0 else -axis  # a line has no sign
        point = centroid + np.cross(w, t) / (w @ w)  # t = w x (c - p): axis point nearest the centroid
        return f"rotation about an axis along {_vec(axis)} through {_vec(point)}"
    return f"translation along {_vec(t / np.linalg.norm(t))}"


def _vec(v: np.ndarray) -> str:
    v = np.where(np.abs(v) < 1e-9, 0.0, v)
    for k, name in enumerate("xyz"):
        if abs(abs(v[k]) - 1.0) < 1e-9:
            return ("-" if v[k] < 0 else "") + name
    return "[" + ", ".join(f"{t:.3g}" for t in v) + "]"


def unrestrained_rigid_modes(nodes: np.ndarray, rmap: RestraintMap, cables: Cables | None = None) -> list[str]:
    """Rigid-body motions the restraints allow (names; empty when the model is held).

    Canonical modes (translations along x, y, z; rotations about axes through the centroid)
    are named first; any further free combination is described by its axis."""
    phi, c, L = rigid_modes(nodes)
    flat = phi.reshape(-1, 6)
    T = rmap.T
    removed = flat - T @ (T.T @ flat)  # the part of each mode a restraint forbids
    scale = np.linalg.norm(flat, axis=0).max()
    _, s, vt = np.linalg.svd(removed, full_matrices=False)
    null = vt[s < 1e-8 * scale]
    canonical = [k for k in range(6) if np.linalg.norm(removed[:, k]) < 1e-8 * scale]
    names = [_describe_rigid(np.eye(6)[k], c, L) for k in canonical]
    if len(null) > len(canonical):
        rest = null - (null[:, canonical] @ np.eye(6)[canonical]) if canonical else null
        u, sv, wt = np.linalg.svd(rest, full_matrices=False)
        names += [_describe_rigid(wt[k], c, L) for k in range(len(null) - len(canonical)) if sv[k] > 1e-6]
    return names


def mode_namer(model: StructuralModel):
    """Callable naming a null vector (ndof,) of the reduced tangent for newton()."""
    nodes = model.mesh.nodes
    phi, c, L = rigid_modes(nodes)
    flat = phi.reshape(-1, 6)
    Q, _ = np.linalg.qr(flat)
    R = np.linalg.lstsq(flat, Q, rcond=None)[0]  # coefficients of the orthonormal modes

    def name(v: np.ndarray) -> str:
        u = model.restraints.T @ v
        proj = Q.T @ u
        if np.linalg.norm(proj) > 0.9 * np.linalg.norm(u):
            return f"unrestrained rigid-body mode ({_describe_rigid(R @ proj, c, L)})"
        un = u.reshape(-1, 3)
        k = int(np.argmax(np.linalg.norm(un, axis=1)))
        d = un[k] / np.linalg.norm(un[k])
        return (f"zero-stiffness mechanism, largest at node {k} along {_vec(d)} (a flat stress-free membrane "
                "has no out-of-plane stiffness: use regularisation, prestress or load steps)")
    return name


# ------------------------------------------------------------------------- residual

@dataclass(frozen=True, eq=False)
class _State:
    x: np.ndarray
    r_x: np.ndarray
    f_ref: float
    membrane: object
    cable_tension: np.ndarray


@dataclass(frozen=True, eq=False)
class InternalForces:
    """The structure's internal nodal forces at one shape: f (3n,) N from membrane, cables,
    battens (beams.py) and cloth bending (bending.py), the membrane response and the cable
    tensions (N) they came from, and - when computed with the tangent - tangent(),
    their sparse stiffness (3n, 3n) N/m."""

    f: np.ndarray
    membrane: object
    cable_tension: np.ndarray
    _parts: tuple

    def tangent(self, membrane_minus: np.ndarray | None = None) -> sp.csr_matrix:
        """The stiffness; membrane_minus (m, 9, 9) N/m is subtracted from the element
        blocks before they are assembled (the pressure's load stiffness)."""
        model, x, Kc, Kb = self._parts
        Km = self.membrane.stiffness if membrane_minus is None else self.membrane.stiffness - membrane_minus
        sliding = [k[None] for k in sliding_blocks(model.cables, x)]
        return model.tangent_pattern.assemble([Km, Kc, *sliding, *Kb])


def internal_forces(model: StructuralModel, x: np.ndarray, tangent: bool = True) -> InternalForces:
    """The internal forces of the model at positions x (n, 3) m: the one definition the
    structure-only residual, the coupled residual and the frozen-lattice iterations share."""
    n3 = 3 * model.mesh.n_nodes
    resp = membrane_response(model.reference, model.material, x, tangent)
    fc, Kc, tension, _ = cable_response(model.cables, x, tangent)
    fb, Kb = beam_terms(model.beams, x, tangent)
    f = (assemble_vector(element_dofs(model.mesh.triangles), resp.forces, n3)
         + assemble_vector(element_dofs(model.cables.edges), fc, n3) + fb)
    if model.bending is not None:
        f = f + bending_forces(model.bending, x, model.mesh.nodes)
    return InternalForces(f=f, membrane=resp, cable_tension=tension, _parts=(model, x, Kc, Kb))


def full_residual(model: StructuralModel, x: np.ndarray, pressure: np.ndarray, load_factor: float = 1.0,
                  tangent: bool = True, extra_force: np.ndarray | None = None):
    """Residual f_int - f_ext over all 3n dofs (N), its tangent (CSR, N/m) and the state.

    x (n, 3) m; pressure (m,) Pa (already scaled by the load factor); applied forces are
    scaled by load_factor.
    """
    n3 = 3 * model.mesh.n_nodes
    internal = internal_forces(model, x, tangent)
    fp, Kp = pressure_forces(model.mesh.triangles, x, pressure, tangent)
    f_ext = assemble_vector(element_dofs(model.mesh.triangles), fp, n3) + load_factor * model.restraints.applied_force.ravel()
    if extra_force is not None:  # e.g. the lattice's edge forces in a coupled solve
        f_ext = f_ext + np.asarray(extra_force, float).ravel()
    r_x = internal.f - f_ext
    K = internal.tangent(membrane_minus=Kp) if tangent else None
    f_ref = max(float(np.linalg.norm(f_ext)), float(np.linalg.norm(internal.f)))
    return r_x, K, _State(x=x, r_x=r_x, f_ref=f_ref, membrane=internal.membrane, cable_tension=internal.cable_tension)


def reduced_residual(model: StructuralModel, pressure: np.ndarray, load_factor: float = 1.0):
    """residual_and_tangent(q) -> (r_q, K_q, f_ref) for newton()."""
    T = model.restraints.T
    TT = T.T.tocsr()
    x_ref = model.mesh.nodes

    def fun(q):
        x = model.restraints.positions(x_ref, q, load_factor)
        r_x, K, st = full_residual(model, x, load_factor * pressure, load_factor)
        return TT @ r_x, (TT @ K @ T).tocsr(), st.f_ref
    return fun


def structure_result(model: StructuralModel, x: np.ndarray, q: np.ndarray, *, pressure: np.ndarray,
                     load_factor: float = 1.0, extra_force: np.ndarray | None = None, converged: bool,
                     status: str, reason: str, iterations: int, history: list[float],
                     stability: Stability | None = None) -> StructureResult:
    """Stresses, states, reactions and cable tensions at positions x under the given
    pressure (m,) Pa and extra nodal forces (n, 3) N (the coupled solve's edge forces)."""
    r_x, _, st = full_residual(model, x, pressure, load_factor, tangent=False, extra_force=extra_force)
    resp = st.membrane
    sig, dirs = principal_stresses(resp, model.reference)
    area = model.reference.area
    u = x - model.mesh.nodes
    return StructureResult(
        positions=x, displacement=u, q=q, converged=converged, status=status, reason=reason,
        iterations=iterations, residual_history=tuple(history), residual=history[-1] if history else float("nan"),
        reactions=reactions(model.restraints, r_x.reshape(-1, 3), load_factor),
        cable_tension=cable_tensions(model.cables, st.cable_tension),
        principal_stress=sig, principal_direction=dirs, strain=resp.strain,
        principal_strain=principal_strains(resp.strain), state=resp.state,
        wrinkled_fraction=float(area[resp.state == WRINKLED].sum() / area.sum()),
        slack_fraction=float(area[resp.state == SLACK].sum() / area.sum()),
        max_displacement=float(np.linalg.norm(u, axis=1).max()),
        stress_summary=stress_measures(sig, area),
        batten_moment=bending_moments(model.beams, x) if model.beams.names else None,
        stable=None if stability is None else stability.stable,
        smallest_eigenvalue=None if stability is None else stability.smallest_real)


STRESS_PERCENTILE = 99.0  # area-weighted percentile of the stress measures (see stress_measures)


def area_percentile(values: np.ndarray, area: np.ndarray, percent: float) -> float:
    """The value below which `percent` % of the area lies: values (m,) per element, area (m,)
    m^2. Elements are sorted by value and each value is placed at the middle of its own
    area share, then interpolated linearly, so the measure is continuous as the mesh
    refines (an element-wise maximum is not)."""
    order = np.argsort(values)
    v, w = values[order], area[order]
    mid = (np.cumsum(w) - 0.5 * w) / w.sum()
    return float(np.interp(percent / 100.0, mid, v))


def stress_measures(principal: np.ndarray, area: np.ndarray) -> dict[str, float]:
    """Scalar stress measures, N/m, from the principal Cauchy stress resultants (m, 2) and
    the reference element areas (m,).

    A point support (a clew or head held at one node) is a stress singularity: the largest
    element stress there grows without bound as the mesh refines. The area-weighted
    percentiles converge instead: `max_principal_p99` is the major principal stress
    exceeded on 1 % of the sail's area, `max_principal_p95` on 5 %; `min_principal_p01` is
    the minor principal stress below which 1 % of the area lies (about zero in a wrinkled
    sail). `max_principal` and `min_principal` are the element extremes (mesh-dependent at
    point supports), kept under their old names for existing readers."""
    s1, s2 = principal[:, 0], principal[:, 1]
    return {"max_principal": float(s1.max()), "min_principal": float(s2.min()),
            "max_principal_p99": area_percentile(s1, area, STRESS_PERCENTILE),
            "max_principal_p95": area_percentile(s1, area, 95.0),
            "min_principal_p01": area_percentile(s2, area, 100.0 - STRESS_PERCENTILE)}
