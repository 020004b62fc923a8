"""Triangle meshes of membrane surfaces: the dataclass, planform generators, validation
(reading mesh files: meshfile.py).

The same flat triangles are the constant-strain membrane elements and the vortex-lattice
elements, so structure and aerodynamics share nodes (Jackson & Christie 1987, sec. II).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np


#: coordinates beyond this (m) are refused: no membrane is 1000 km across, and squares of
#: such numbers overflow the area and collinearity tests
MAX_COORDINATE = 1e6


class MeshError(ValueError):
    """A mesh that cannot be used; the message names the element or node and what to do."""


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangulated surface with named node sets.

    nodes: (n, 3) float, m. triangles: (m, 3) int, node indices, consistently oriented
    (the right-hand normal is the element normal). node_sets: name -> sorted unique
    node indices (int arrays). Derived arrays are computed once on first use.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    node_sets: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.triangles.shape[0])

    @functools.cached_property
    def _edge_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unique undirected edges (e, 2) (sorted node pair), and for each triangle side
        (m, 3) its edge index and the sign (+1 when the triangle walks the edge from
        edges[:,0] to edges[:,1])."""
        tri = self.triangles
        a = tri[:, [0, 1, 2]].ravel()
        b = tri[:, [1, 2, 0]].ravel()
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo.astype(np.int64) * self.n_nodes + hi
        uniq, inverse = np.unique(key, return_inverse=True)
        edges = np.column_stack([uniq // self.n_nodes, uniq % self.n_nodes]).astype(np.int64)
        sign = np.where(a == lo, 1, -1).astype(np.int64)
        return edges, inverse.reshape(-1, 3), sign.reshape(-1, 3)

    @property
    def edges(self) -> np.ndarray:
        """Unique edges (e, 2), each as (low node, high node)."""
        return self._edge_table[0]

    @property
    def element_edges(self) -> np.ndarray:
        """(m, 3) edge index of triangle side k (from vertex k to vertex k+1)."""
        return self._edge_table[1]

    @property
    def element_edge_signs(self) -> np.ndarray:
        """(m, 3) +1 when side k runs along the stored edge direction, else -1."""
        return self._edge_table[2]

    @functools.cached_property
    def edge_valence(self) -> np.ndarray:
        """(e,) number of triangles sharing each edge."""
        return np.bincount(self.element_edges.ravel(), minlength=len(self.edges))

    @property
    def boundary_edges(self) -> np.ndarray:
        """(b, 2) edges used by exactly one triangle."""
        return self.edges[self.edge_valence == 1]

    @functools.cached_property
    def boundary_nodes(self) -> np.ndarray:
        return np.unique(self.boundary_edges)

    @property
    def areas(self) -> np.ndarray:
        """(m,) element areas, m^2."""
        return element_areas(self.nodes, self.triangles)

    @property
    def normals(self) -> np.ndarray:
        """(m, 3) unit element normals (right-hand rule on the vertex order)."""
        c = _cross_sides(self.nodes, self.triangles)
        return c / np.linalg.norm(c, axis=1, keepdims=True)

    @property
    def centroids(self) -> np.ndarray:
        return self.nodes[self.triangles].mean(axis=1)

    def node_set(self, name: str) -> np.ndarray:
        try:
            return self.node_sets[name]
        except KeyError:
            raise MeshError(
                f"no node set named {name!r}; known sets: {', '.join(sorted(self.node_sets)) or 'none'}"
            ) from None

    def set_edges(self, name: str) -> np.ndarray:
        """Boundary edges (k, 2) whose two nodes both belong to the named set."""
        members = np.zeros(self.n_nodes, bool)
        members[self.node_set(name)] = True
        b = self.boundary_edges
        return b[members[b[:, 0]] & members[b[:, 1]]]

    def with_sets(self, extra: Mapping[str, np.ndarray]) -> "Mesh":
        merged = dict(self.node_sets)
        merged.update({k: np.unique(np.asarray(v, np.int64)) for k, v in extra.items()})
        return Mesh(self.nodes, self.triangles, merged)


def _cross_sides(nodes: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    p = nodes[triangles]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def element_areas(nodes: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """nodes (n, 3) m, triangles (m, 3) -> (m,) m^2."""
    return 0.5 * np.linalg.norm(_cross_sides(nodes, triangles), axis=1)


# --------------------------------------------------------------------------- validation

def validate(nodes, triangles, node_sets=None, source: str = "mesh", *,
             node_label=None, element_label=None) -> Mesh:
    """Check a mesh and return it with consistent orientation.

    Errors (MeshError naming the element or node): non-finite coordinates, bad indices,
    degenerate or duplicate triangles, non-manifold edges, unreferenced nodes, a
    non-orientable surface. Inconsistent orientation is fixed, not reported.
    node_label(i) / element_label(k) name node i / triangle k in messages (default
    "node i" / "triangle k", 0-based); a mesh file passes labels in the file's numbering.
    """
    node_label = node_label or (lambda i: f"node {i}")
    element_label = element_label or (lambda k: f"triangle {k}")
    nodes = np.asarray(nodes, dtype=float)
    triangles = np.asarray(triangles)
    if nodes.ndim != 2 or nodes.shape[1] != 3 or len(nodes) < 3:
        raise MeshError(f"{source}: nodes must be an (n, 3) array with n >= 3, got shape {nodes.shape}")
    if triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) < 1:
        raise MeshError(f"{source}: triangles must be an (m, 3) array with m >= 1, got shape {triangles.shape}")
    if not np.issubdtype(triangles.dtype, np.integer):
        if not np.all(np.isfinite(triangles)) or np.any(triangles != np.round(triangles)):
            raise MeshError(f"{source}: triangle node indices must be integers")
    triangles = triangles.astype(np.int64)
    bad = np.flatnonzero(~np.isfinite(nodes).all(axis=1))
    if bad.size:
        raise MeshError(f"{source}: {node_label(int(bad[0]))} has a non-finite coordinate {nodes[bad[0]].tolist()}; "
                        "fix its coordinates")
    out = np.flatnonzero((triangles < 0).any(axis=1) | (triangles >= len(nodes)).any(axis=1))
    if out.size:
        raise MeshError(
            f"{source}: {element_label(int(out[0]))} refers to node {triangles[out[0]].tolist()} outside "
            f"0..{len(nodes) - 1}"
        )
    rep = np.flatnonzero((triangles[:, 0] == triangles[:, 1]) | (triangles[:, 1] == triangles[:, 2])
                         | (triangles[:, 0] == triangles[:, 2]))
    if rep.size:
        raise MeshError(f"{source}: {element_label(int(rep[0]))} repeats a node "
                        f"({_nodes_text(triangles[rep[0]], node_label)}; degenerate); remove it")
    extent = float(np.ptp(nodes, axis=0).max()) or 1.0
    far = float(np.abs(nodes).max())
    if far > MAX_COORDINATE:
        raise MeshError(f"{source}: a node lies {far:.3g} m from the origin (more than {MAX_COORDINATE:.0e} m); "
                        "coordinates are metres: rescale the mesh")
    areas = element_areas(nodes, triangles)
    tiny = np.flatnonzero(~(areas > 1e-12 * extent**2))
    if tiny.size:
        raise MeshError(
            f"{source}: {element_label(int(tiny[0]))} ({_nodes_text(triangles[tiny[0]], node_label)}) "
            "has zero area (degenerate); remove it or fix its nodes"
        )
    key = np.sort(triangles, axis=1)
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = key[first[counts > 1][0]]
        ids = np.flatnonzero((key == dup).all(axis=1))
        raise MeshError(f"{source}: {element_label(int(ids[0]))} and {element_label(int(ids[1]))} are duplicates "
                        f"({_nodes_text(dup, node_label)}); remove one")
    used = np.zeros(len(nodes), bool)
    used[triangles.ravel()] = True
    if not used.all():
        raise MeshError(
            f"{source}: {node_label(int(np.flatnonzero(~used)[0]))} is not used by any triangle (unreferenced); "
            "remove it"
        )
    mesh = Mesh(nodes, triangles, {})
    valence = mesh.edge_valence
    if (valence > 2).any():
        e = mesh.edges[np.flatnonzero(valence > 2)[0]]
        raise MeshError(f"{source}: the edge between {_nodes_text(e, node_label)} is shared by more than two "
                        "triangles (non-manifold)")
    triangles = _orient(mesh, source, element_label)
    sets = {}
    for name, idx in (node_sets or {}).items():
        idx = np.unique(np.asarray(idx, dtype=np.int64))
        if idx.size and (idx.min() < 0 or idx.max() >= len(nodes)):
            raise MeshError(f"{source}: node set {name!r} refers to a node outside 0..{len(nodes) - 1}")
        sets[name] = idx
    return Mesh(nodes, triangles, sets)


def _nodes_text(idx, node_label) -> str:
    return ", ".join(node_label(int(i)) for i in idx)


def _orient(mesh: Mesh, source: str, element_label=None) -> np.ndarray:
    """Flip triangles so every interior edge is walked in opposite directions by its two
    triangles; then orient each connected piece so its summed normal points along the
    positive direction of its largest component."""
    m = mesh.n_elements
    edge_of, sign_of = mesh.element_edges.ravel(), mesh.element_edge_signs.ravel()
    elem_of = np.repeat(np.arange(m), 3)
    order = np.argsort(edge_of, kind="stable")
    neighbours: list[list[tuple[int, bool]]] = [[] for _ in range(m)]
    eo, so, lo = edge_of[order], sign_of[order], elem_of[order]
    pair = np.flatnonzero(eo[1:] == eo[:-1])
    for k in pair:
        a, b = lo[k], lo[k + 1]
        same = so[k] == so[k + 1]  # walked the same way: orientations disagree
        neighbours[a].append((b, same))
        neighbours[b].append((a, same))
    flip = np.full(m, -1, np.int64)
    tri = mesh.triangles.copy()
    cross = _cross_sides(mesh.nodes, mesh.triangles)
    for seed in range(m):
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        stack, piece = [seed], [seed]
        while stack:
            t = stack.pop()
            for u, same in neighbours[t]:
                want = flip[t] ^ int(same)
                if flip[u] < 0:
                    flip[u] = want
                    stack.append(u)
                    piece.append(u)
                elif flip[u] != want:
                    near = element_label(int(u)) if element_label else f"triangle {u}"
                    raise MeshError(f"{source}: the surface is not orientable (near {near}); "
                                    "a membrane must have two sides")
        piece = np.array(piece)
        signed = np.where(flip[piece] == 1, -1.0, 1.0)[:, None] * cross[piece]
        total = signed.sum(axis=0)
        axis = int(np.argmax(np.abs(total)))
        if total[axis] < 0:
            flip[piece] ^= 1
    f = flip == 1
    tri[f] = tri[f][:, [0, 2, 1]]
    return tri


# --------------------------------------------------------------------------- generators

def _stations(n: int, grading: str, kind: str) -> np.ndarray:
    """n+1 parameters in [0, 1]. kind 'span': cosine grading clusters toward the tip;
    kind 'chord': cosine grading clusters toward both leading and trailing edge."""
    t = np.linspace(0.0, 1.0, n + 1)
    if grading == "uniform":
        return t
    if grading == "cosine":
        s = np.sin(0.5 * np.pi * t) if kind == "span" else 0.5 * (1.0 - np.cos(np.pi * t))
        s[0], s[-1] = 0.0, 1.0
        return s
    raise MeshError(f"unknown grading {grading!r}; use 'uniform' or 'cosine'")


def planform(corners: Sequence[Sequence[float]], divisions: Sequence[int], *,
             grading: str = "uniform", span_grading: str | None = None,
             layout: str = "uniform", camber: float = 0.0, twist_deg: float = 0.0) -> Mesh:
    """Mesh a triangular or quadrilateral planform.

    corners: 3 points (leading-edge root, trailing-edge root, tip) or 4 points
    (leading-edge root, trailing-edge root, trailing-edge tip, leading-edge tip), m.
    A quad whose tip corners coincide is the triangle. divisions: (N chordwise at the
    root, M spanwise) or (N,) meaning N = M.

    layout 'uniform': each spanwise row gets chordwise divisions in proportion to its
    local chord, so elements keep one size (the regular layout of the paper's Fig. 1:
    a triangle with N = M has N^2 elements). layout 'structured': N chordwise divisions on
    every row (the quadrilateral-lattice layout, each quad split in two).

    grading 'cosine' clusters chordwise rows toward both edges and spanwise rows toward
    the tip; span_grading overrides the spanwise part. camber: maximum parabolic camber as
    a fraction of the local chord, along the planform normal. twist_deg: rotation of the tip
    section about the span line through the leading edge (linear from the root), positive
    moving the trailing edge against the normal (nose up in the wing frame).

    Named sets: leading_edge, trailing_edge, root, tip, le_root, te_root, le_tip, te_tip,
    and the sail names luff, leech, foot, tack, clew, head (head = the leading-edge tip).
    """
    c = np.asarray(corners, dtype=float)
    if c.shape == (3, 3):
        c = np.vstack([c, c[2]])
    if c.shape != (4, 3) or not np.isfinite(c).all():
        raise MeshError(f"corners must be 3 or 4 finite points [x, y, z], got {np.asarray(corners).tolist()}")
    if np.abs(c).max() > MAX_COORDINATE:
        raise MeshError(f"corners lie {np.abs(c).max():.3g} m from the origin (more than {MAX_COORDINATE:.0e} m); "
                        "coordinates are metres")
    div = [int(d) for d in divisions]
    if len(div) == 1:
        div = div * 2
    if len(div) != 2 or min(div) < 1:
        raise MeshError(f"divisions must be [N] or [N, M] with positive integers, got {list(divisions)}")
    n_chord, n_span = div
    if layout not in ("uniform", "structured"):
        raise MeshError(f"unknown layout {layout!r}; use 'uniform' or 'structured'")
    le0, te0, te1, le1 = c
    if np.linalg.norm(te0 - le0) <= 0 or np.linalg.norm(0.5 * (le1 + te1) - 0.5 * (le0 + te0)) <= 0:
        raise MeshError("planform corners give a zero root chord or zero span")
    eta = _stations(n_span, span_grading or grading, "span")[:, None]
    return loft(le0 + eta * (le1 - le0), te0 + eta * (te1 - te0), n_chord, grading=grading, layout=layout,
                camber=camber, twist_deg=twist_deg * eta[:, 0])


def loft(leading: np.ndarray, trailing: np.ndarray, n_chord: int, *, grading: str = "uniform",
         layout: str = "uniform", camber: float = 0.0, twist_deg=0.0) -> Mesh:
    """Mesh the surface between matching leading- and trailing-edge points, root first.

    leading, trailing: (k, 3) m, one pair per spanwise row (rows of zero chord, e.g. a
    pointed tip, become a single node). n_chord: chordwise divisions of the first row;
    layout, grading, camber as for `planform`; twist_deg: scalar or (k,) per row, rotation
    about the span line through the leading edge. Sets as for `planform`.
    """
    leading, trailing = np.asarray(leading, float), np.asarray(trailing, float)
    if leading.shape != trailing.shape or leading.ndim != 2 or leading.shape[1] != 3 or len(leading) < 2:
        raise MeshError("loft needs two (k, 3) arrays of leading- and trailing-edge points, k >= 2")
    if layout not in ("uniform", "structured"):
        raise MeshError(f"unknown layout {layout!r}; use 'uniform' or 'structured'")
    chord_vec = trailing - leading
    chords = np.linalg.norm(chord_vec, axis=1)
    if chords[0] <= 0:
        raise MeshError("loft: the root chord is zero")
    span_dir = 0.5 * (leading[-1] + trailing[-1]) - 0.5 * (leading[0] + trailing[0])
    normal = np.cross(chord_vec[0], span_dir)
    if np.linalg.norm(normal) <= 1e-12 * chords.max() * np.linalg.norm(span_dir):
        raise MeshError("planform corners are collinear: the root chord and the span direction are parallel")
    normal /= np.linalg.norm(normal)
    axis = span_dir / np.linalg.norm(span_dir)
    twist = np.broadcast_to(np.radians(twist_deg), chords.shape)
    counts = _row_divisions(n_chord, chords / chords[0], chords <= 1e-12 * chords.max(), layout)
    nodes: list[np.ndarray] = []
    rows: list[np.ndarray] = []
    for le, te, chord, nc, angle in zip(leading, trailing, chords, counts, twist):
        xi = _stations(nc, grading, "chord") if nc else np.zeros(1)
        pts = le + xi[:, None] * (te - le)
        if nc and camber:
            pts = pts + (4.0 * camber * chord * xi * (1 - xi))[:, None] * normal
        if nc and angle:
            pts = le + _rotate(pts - le, axis, angle)
        rows.append(np.arange(len(nodes), len(nodes) + len(pts)))
        nodes.extend(pts)
    nodes_arr = np.array(nodes)
    triangles = []
    for ia, ib in zip(rows[:-1], rows[1:]):
        triangles.extend(_zip_strip(ia, ib, nodes_arr))
    first = [r[0] for r in rows]
    last = [r[-1] for r in rows]
    sets = {
        "leading_edge": np.array(first),
        "trailing_edge": np.array(last),
        "root": rows[0],
        "tip": rows[-1],
        "le_root": np.array([first[0]]),
        "te_root": np.array([last[0]]),
        "le_tip": np.array([first[-1]]),
        "te_tip": np.array([last[-1]]),
    }
    sets.update(luff=sets["leading_edge"], leech=sets["trailing_edge"], foot=sets["root"],
                tack=sets["le_root"], clew=sets["te_root"], head=sets["le_tip"])
    return validate(nodes_arr, np.array(triangles), sets, source="planform mesh")


def _row_divisions(n_chord: int, relative_chord: np.ndarray, point: np.ndarray, layout: str) -> list[int]:
    """Chordwise divisions per spanwise row. 'uniform': proportional to the local chord,
    rounded cumulatively so the total stays that of the exact proportion (a taper-0
    planform with N x M divisions gets exactly N*M triangles), at least one per row;
    'structured': N on every row. Rows of zero chord (a pointed tip) get none."""
    if layout == "structured":
        return [0 if p else n_chord for p in point]
    target = np.where(point, 0.0, n_chord * relative_chord)
    target[0] = n_chord
    cumulative = np.floor(np.cumsum(target) + 1e-9)
    counts = np.diff(np.concatenate([[0.0], cumulative])).astype(int)
    return [0 if p else max(1, int(c)) for p, c in zip(point, counts)]


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of vectors v (k, 3) about a unit axis by angle (rad)."""
    cos, sin = np.cos(angle), np.sin(angle)
    return v * cos + np.cross(axis, v) * sin + np.outer(v @ axis, axis) * (1 - cos)


def _zip_strip(ia: np.ndarray, ib: np.ndarray, x: np.ndarray) -> list[list[int]]:
    """Triangulate the strip between two rows of nodes ia, ib (coordinates x) by walking
    both rows and closing each triangle across the shorter of the two candidate
    diagonals (greedy Delaunay-like strip triangulation; ties go to the outer row):
    len(ia)+len(ib)-2 triangles, each with two nodes on one row and one on the other."""
    out = []
    i = k = 0
    while i < len(ia) - 1 or k < len(ib) - 1:
        if k == len(ib) - 1:
            advance_a = True
        elif i == len(ia) - 1:
            advance_a = False
        else:
            via_a = np.linalg.norm(x[ia[i + 1]] - x[ib[k]])
            via_b = np.linalg.norm(x[ia[i]] - x[ib[k + 1]])
            advance_a = via_a < via_b * (1 - 1e-9)
        if advance_a:
            out.append([ia[i], ia[i + 1], ib[k]])
            i += 1
        else:
            out.append([ia[i], ib[k + 1], ib[k]])
            k += 1
    return out


def mirrored(mesh: Mesh, axis: int = 1) -> Mesh:
    """The mesh plus its mirror image in the plane x[axis] = 0, nodes on the plane shared.
    Node sets are united with their images (a half wing's trailing edge becomes the full
    wing's); the image triangles are reversed so the orientation stays consistent."""
    x = mesh.nodes
    tol = 1e-9 * float(np.ptp(x, axis=0).max())
    on_plane = np.abs(x[:, axis]) <= tol
    other = np.flatnonzero(~on_plane)
    image = np.arange(mesh.n_nodes)
    image[other] = mesh.n_nodes + np.arange(len(other))
    flip = np.ones(3)
    flip[axis] = -1.0
    sets = {k: np.union1d(v, image[v]) for k, v in mesh.node_sets.items()}
    return validate(np.vstack([x, x[other] * flip]), np.vstack([mesh.triangles, image[mesh.triangles][:, ::-1]]),
                    sets, source="mirrored mesh")
