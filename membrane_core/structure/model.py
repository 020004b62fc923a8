"""The structural model: membrane triangles + cables + restraints under follower pressure.

Unknowns q are the free nodal coordinates (restraints.py): x = x_ref + lambda u_presc + T q.
Residual r_x = f_int(x) - f_ext(x) (N, all 3n nodal dofs), reduced r_q = T^T r_x,
tangent K_q = T^T (K_membrane + K_cable - K_pressure) T. Lambda scales pressure, applied
forces and prescribed displacements (load stepping). This module builds the model; its
forces, residuals and results at a shape are equilibrium.py, and the structure-only solve
that uses them is solve/structural.py.
"""
from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from .beams import Beams, make_beams, no_beams, node_line
from .bending import Bending, make_bending
from .cables import Cables, make_cables, sliding_bars
from ..io.case_schema import CableSpec, Case, MaterialSpec, ReinforcementSpec, RestraintSpec, SolverSpec
from .materials import ElementMaterial, Isotropic, MaterialError, Orthotropic, element_material
from .membrane import ReferenceGeometry, SparsePattern, element_dofs, reference_geometry
from ..io.mesh import Mesh, MeshError
from .restraints import RestraintGroup, RestraintMap, make_restraints, removed_basis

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
