"""The combined mesh of a rig: every sail's mesh in file order, with disjoint node and
element ranges, so the lattice (which couples every panel with every other) and one
structural model solve the whole rig; per-sail quantities are slices of it.

Node sets of the combined mesh: each sail's sets prefixed with its name (`jib.clew`),
the sail's whole node range under its plain name (`jib`), and the union of the sails'
trailing edges (io/rig.py RIG_TRAILING_EDGE).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .case_schema import Case
from .memory import check_memory
from .mesh import Mesh
from .rig import RIG_TRAILING_EDGE
from .single_mesh import single_mesh, single_reference


@dataclass(frozen=True)
class SailRange:
    """Where one sail sits in the combined mesh: nodes [node_start, node_stop), elements
    [element_start, element_stop)."""

    name: str
    node_start: int
    node_stop: int
    element_start: int
    element_stop: int

    @property
    def nodes(self) -> slice:
        return slice(self.node_start, self.node_stop)

    @property
    def elements(self) -> slice:
        return slice(self.element_start, self.element_stop)


def rig_mesh(case: Case) -> Mesh:
    """The rig's combined mesh (each sail built and checked as its own case first)."""
    meshes = [single_mesh(sail) for sail in case.sails]
    check_memory(case, sum(m.n_elements for m in meshes))
    nodes, triangles, sets, te = [], [], {}, []
    offset = 0
    for sail, m in zip(case.sails, meshes):
        nodes.append(m.nodes)
        triangles.append(m.triangles + offset)
        for k, v in m.node_sets.items():
            sets[f"{sail.name}.{k}"] = np.asarray(v, np.int64) + offset
        sets[sail.name] = np.arange(offset, offset + m.n_nodes, dtype=np.int64)
        te.append(np.asarray(m.node_sets[sail.aero.trailing_edge], np.int64) + offset
                  if sail.aero.trailing_edge in m.node_sets else np.zeros(0, np.int64))
        offset += m.n_nodes
    sets[RIG_TRAILING_EDGE] = np.concatenate(te)
    return Mesh(np.vstack(nodes), np.vstack(triangles).astype(np.int64), sets)


def sail_ranges(case: Case, mesh: Mesh) -> tuple[SailRange, ...]:
    """Each sail's node and element range in the combined mesh (file order)."""
    out = []
    element = 0
    for sail in case.sails:
        idx = mesh.node_sets[sail.name]
        lo, hi = int(idx[0]), int(idx[-1]) + 1
        count = int(np.count_nonzero((mesh.triangles[:, 0] >= lo) & (mesh.triangles[:, 0] < hi)))
        out.append(SailRange(sail.name, lo, hi, element, element + count))
        element += count
    return tuple(out)


def sail_mesh(mesh: Mesh, r: SailRange) -> Mesh:
    """One sail's own mesh (its own node numbers and unprefixed set names) cut from the
    combined mesh, at the combined mesh's node positions."""
    head = r.name + "."
    sets = {k[len(head):]: v - r.node_start for k, v in mesh.node_sets.items() if k.startswith(head)}
    return Mesh(mesh.nodes[r.nodes], mesh.triangles[r.elements] - r.node_start, sets)


def rig_reference(case: Case, mesh: Mesh) -> tuple[float, float]:
    """(area m^2, chord m) of a rig: [aero] reference_area / reference_chord when given,
    else the sum of the sails' own reference areas and the largest sail chord."""
    per_sail = [single_reference(sail, sail_mesh(mesh, r)) for sail, r in zip(case.sails, sail_ranges(case, mesh))]
    area = case.aero.reference_area or sum(a for a, _ in per_sail)
    chord = case.aero.reference_chord or max(c for _, c in per_sail)
    return float(area), float(chord)
