"""The vortex lattice's topology on a mesh (shape-independent, built once per mesh): its
bound segments and their loops, the trailing-edge wake legs, the mirror images (a symmetry
plane, the water surface) and, for the mapped lattices, the quarter-chord node map
(lattice_map.py). vlm.py solves the lattice on a shape; its docstring describes the three
lattice kinds.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .lattice_map import quarter_chord_map
from ..io.mesh import Mesh, MeshError

if TYPE_CHECKING:
    from . import wake as wake_mod

LATTICES = ("quarter-chord", "swept", "paper")
# The chordwise shift of the lattice nodes, as a fraction of each node's downstream edge
# (lattice_map.py). The swept lattice's 1/8 with its control points at 1/4: the spanwise
# sides and the diagonals' midpoints of a row of split quads are vortex lines half an element
# apart, and the 1/4-3/4 rule at that spacing puts them 1/8 element downstream with the
# control points half-way between. The quarter-chord lattice's 1/5 was chosen by measurement:
# it puts the centre of pressure of a flat rectangular wing on AVL's at every mesh tried
# (1/4, the quad lattice's value, leaves it 0.9 % c aft at 6 chordwise elements) and moves
# no lift by more than 0.3 % (docs/vlm.md).
_CHORD_SHIFT = {"quarter-chord": 0.2, "swept": 0.125}


@dataclass(frozen=True)
class Mirror:
    """Image x' = scale * x + offset; odd reflections reverse vortex orientation."""

    scale: tuple[float, float, float]
    offset: tuple[float, float, float]
    odd: bool


@dataclass(frozen=True, eq=False)
class Lattice:
    """Vortex-lattice topology of a mesh (shape-independent, built once).

    seg_nodes (s, 2): bound segments (unique mesh edges minus trailing-edge sides and
    sides lying in a mirror plane), from seg_nodes[:,0] to seg_nodes[:,1].
    seg_elem, seg_sign (s, 2): the loops (element, sense +-1) carried by each segment,
    element -1 when absent. seg_free (s,) True for free boundary segments (edge forces).
    te_nodes (t,): nodes that shed wake legs; leg_elem, leg_sign (t, 2).
    te_sides (k, 2): trailing-edge sides in their element's loop order; te_elem (k,).
    kind: 'paper' or 'quarter-chord'; node_map: the sparse (n, n) map W from mesh nodes
    to lattice nodes (None for the paper lattice: the lattice nodes are the mesh nodes).
    """

    triangles: np.ndarray
    seg_nodes: np.ndarray
    seg_elem: np.ndarray
    seg_sign: np.ndarray
    seg_free: np.ndarray
    te_nodes: np.ndarray
    leg_elem: np.ndarray
    leg_sign: np.ndarray
    te_sides: np.ndarray
    te_elem: np.ndarray
    mirrors: tuple[Mirror, ...]
    kind: str = "paper"
    node_map: sp.csr_matrix | None = None
    wake: "wake_mod.Wake | None" = None     # a relaxed wake's chains (wake.py); None: straight legs

    @property
    def n_elements(self) -> int:
        return int(self.triangles.shape[0])

    def lattice_nodes(self, x: np.ndarray) -> np.ndarray:
        """Lattice node positions (n, 3) m for mesh node positions x (n, 3) m."""
        return x if self.node_map is None else self.node_map @ x

    def to_mesh(self, f: np.ndarray) -> np.ndarray:
        """Nodal forces (n, 3) N on the lattice nodes -> the work-equivalent mesh forces."""
        return f if self.node_map is None else self.node_map.T @ f

    def mirror_copies(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """points (p, 3) and their mirror images as (1 + images, p, 3), with each copy's
        sense (1 + images,): -1 for an odd image, whose vortices run backwards (the
        kernels' copies)."""
        images = [image for _, image in images_of(points, self.mirrors)]
        sense = [1.0] + [-1.0 if mi.odd else 1.0 for mi in self.mirrors]
        return np.stack([points, *images]), np.array(sense)

    @functools.cached_property
    def dof_map(self) -> sp.csr_matrix | None:
        """W expanded to coordinates (3n, 3n): x_v.ravel() = dof_map @ x.ravel() (built once
        per lattice: a Kronecker product costs a coupled iteration tens of ms)."""
        return None if self.node_map is None else sp.kron(self.node_map, sp.identity(3), format="csr")


def mirrors_for(symmetry: str | None, water_plane_z: float | None) -> tuple[Mirror, ...]:
    """Image set for an optional symmetry plane ('y=0', 'x=0', 'z=0') and water plane."""
    planes = []
    if symmetry:
        axis = "xyz".index(symmetry.replace(" ", "")[0])
        s = [1.0, 1.0, 1.0]
        s[axis] = -1.0
        planes.append(Mirror(tuple(s), (0.0, 0.0, 0.0), True))
    if water_plane_z is not None:
        planes.append(Mirror((1.0, 1.0, -1.0), (0.0, 0.0, 2.0 * water_plane_z), True))
    images = list(planes)
    if len(planes) == 2:
        a, b = planes
        images.append(Mirror(tuple(np.multiply(a.scale, b.scale)),
                             tuple(np.multiply(b.scale, a.offset) + np.asarray(b.offset)), False))
    return tuple(images)


def build_lattice(mesh: Mesh, trailing_edge: str = "trailing_edge", symmetry: str | None = None,
                  water_plane_z: float | None = None, kind: str = "paper",
                  flow: np.ndarray | None = None) -> Lattice:
    """Topology of the lattice on `mesh` with its Kutta edge given by a node-set name.
    kinds 'quarter-chord' and 'swept' need `flow`, the onset velocity (n, 3) m/s at the mesh nodes
    (or one (3,) vector), which decides the downstream direction of the lattice map."""
    if kind not in LATTICES:
        raise MeshError(f"unknown lattice {kind!r}; use one of {', '.join(LATTICES)}")
    if trailing_edge not in mesh.node_sets:
        raise MeshError(f"trailing edge set {trailing_edge!r} does not exist; "
                        f"known sets: {', '.join(sorted(mesh.node_sets))}")
    mirrors = mirrors_for(symmetry, water_plane_z)
    x = mesh.nodes
    on_plane = _on_plane(x, mirrors)
    edges = mesh.edges
    n_edges = len(edges)
    valence = mesh.edge_valence
    members = np.zeros(mesh.n_nodes, bool)
    members[mesh.node_sets[trailing_edge]] = True
    is_te = (valence == 1) & members[edges[:, 0]] & members[edges[:, 1]]
    if not is_te.any():
        raise MeshError(f"trailing edge set {trailing_edge!r} contains no boundary edge; "
                        "it must name consecutive nodes along the wing's trailing edge")
    in_plane = on_plane[edges[:, 0]] & on_plane[edges[:, 1]]
    if (is_te & in_plane).any():
        raise MeshError("a trailing-edge side lies in the symmetry or water plane")

    # loops carried by each edge
    elem = np.full((n_edges, 2), -1, np.int64)
    sign = np.zeros((n_edges, 2))
    fill = np.zeros(n_edges, np.int64)
    for e, (sides, signs) in enumerate(zip(mesh.element_edges, mesh.element_edge_signs)):
        for k, s in zip(sides, signs):
            elem[k, fill[k]] = e
            sign[k, fill[k]] = s
            fill[k] += 1
    keep = ~is_te & ~in_plane
    seg_nodes = edges[keep]
    seg_elem, seg_sign = elem[keep], sign[keep]
    seg_free = valence[keep] == 1

    # trailing-edge sides in loop order; the loop a->b is replaced by a->inf and inf->b
    te_ids = np.flatnonzero(is_te)
    te_sides = np.where((sign[te_ids, 0] > 0)[:, None], edges[te_ids], edges[te_ids][:, ::-1])
    te_elem = elem[te_ids, 0]
    te_nodes = np.unique(te_sides)
    te_nodes = te_nodes[~on_plane[te_nodes]]  # a leg in the mirror plane cancels its image
    index = {int(n): i for i, n in enumerate(te_nodes)}
    leg_elem = np.full((len(te_nodes), 2), -1, np.int64)
    leg_sign = np.zeros((len(te_nodes), 2))
    leg_fill = np.zeros(len(te_nodes), np.int64)
    for (a, b), e in zip(te_sides, te_elem):
        for node, s in ((a, 1.0), (b, -1.0)):
            i = index.get(int(node))
            if i is None:
                continue
            if leg_fill[i] == 2:
                raise MeshError(f"trailing edge {trailing_edge!r} branches at node {int(node)}")
            leg_elem[i, leg_fill[i]] = e
            leg_sign[i, leg_fill[i]] = s
            leg_fill[i] += 1
    node_map = None
    if kind != "paper":
        if flow is None:
            raise MeshError(f"the {kind} lattice needs the onset flow direction at the mesh nodes")
        node_map = quarter_chord_map(mesh, np.broadcast_to(np.asarray(flow, float), x.shape), seg_nodes,
                                     seg_free, te_sides, on_plane, _CHORD_SHIFT[kind])
    return Lattice(mesh.triangles, seg_nodes, seg_elem, seg_sign, seg_free, te_nodes, leg_elem, leg_sign,
                   te_sides, te_elem, mirrors, kind, node_map)


def _on_plane(x: np.ndarray, mirrors: tuple[Mirror, ...]) -> np.ndarray:
    """(n,) True for the nodes that lie in an odd mirror plane (their own image)."""
    tol = 1e-9 * float(np.ptp(x, axis=0).max())
    on_plane = np.zeros(len(x), bool)
    for mi in mirrors:
        if mi.odd:
            image = x * np.asarray(mi.scale) + np.asarray(mi.offset)
            on_plane |= np.linalg.norm(image - x, axis=1) <= tol
    return on_plane


def with_flow(lattice: Lattice, mesh: Mesh, flow: np.ndarray) -> Lattice:
    """The lattice of the same mesh in another onset flow (n, 3) or (3,) m/s: the topology
    is kept and only the quarter-chord map, which follows the flow direction, is rebuilt;
    the result equals build_lattice's for that flow."""
    if lattice.kind == "paper":
        return lattice
    node_map = quarter_chord_map(mesh, np.broadcast_to(np.asarray(flow, float), mesh.nodes.shape),
                                 lattice.seg_nodes, lattice.seg_free, lattice.te_sides,
                                 _on_plane(mesh.nodes, lattice.mirrors), _CHORD_SHIFT[lattice.kind])
    return replace(lattice, node_map=node_map)


def images_of(points: np.ndarray, mirrors: tuple[Mirror, ...]):
    """(mirror, image of points) for each mirror."""
    for mi in mirrors:
        yield mi, points * np.asarray(mi.scale) + np.asarray(mi.offset)
