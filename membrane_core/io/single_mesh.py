"""The mesh of a version-1 case (one sail): generated or read, its named sets, the
restraints checked against each other, and its reference area and chord. A rig's mesh
joins its sails' meshes (rigmesh.py); case_mesh.py chooses between them.
"""
from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .case_schema import Case, CaseError
from .design import apply_design
from .memory import check_memory, estimated_elements
from .mesh import MeshError, planform
from .meshfile import read_mesh
from .selectors import select


def single_mesh(case: Case):
    """The mesh of a version-1 case (one sail) with its named sets (generator sets, then
    [sets] in file order). Refuses (CaseError) a mesh whose solve would not fit the memory
    limit, before generating it, and restraints that contradict each other at a node."""
    ms = case.mesh
    try:
        if ms.file is not None:
            path = ms.file if ms.file.is_absolute() else case.base_dir / ms.file
            mesh = read_mesh(_shipped(case, path))
        else:
            check_memory(case, estimated_elements(ms))
            mesh = planform(ms.corners, ms.divisions, grading=ms.grading, span_grading=ms.span_grading,
                            layout=ms.layout, camber=ms.camber, twist_deg=ms.twist_deg)
            if case.design is not None:
                mesh = _designed(case, mesh)
        check_memory(case, mesh.n_elements)
        known = dict(mesh.node_sets)
        for name, spec in case.sets.items():
            known[name] = select(mesh, name, spec, known)
        mesh = mesh.with_sets(known)
    except MeshError as exc:
        raise CaseError(f"{case.source}: {exc}") from None
    check_restraints(case, mesh)
    return mesh


def _designed(case: Case, mesh):
    def mould(name: Path):
        return read_mesh(_shipped_file(case, name))
    return apply_design(mesh, case.mesh.corners, case.design, mould, source=f"{case.source}: [design]",
                        frame=case.frame)


def _shipped_file(case: Case, name: Path) -> Path:
    path = name if name.is_absolute() else case.base_dir / name
    return _shipped(case, path, name)


def _shipped(case: Case, path: Path, name: Path | None = None) -> Path:
    """The mesh file to read: `path` itself, unless the case came with the file's bytes
    (a sweep task) and this machine has another file there or none; then a private copy
    of the shipped bytes, in a cache folder named by their hash."""
    data = case.files.get(str(case.mesh.file if name is None else name))
    if data is None:
        return path
    try:
        if path.is_file() and path.read_bytes() == data:
            return path
    except OSError:
        pass
    folder = Path(tempfile.gettempdir()) / "membrane-wing-files" / hashlib.sha256(data).hexdigest()[:16]
    copy_ = folder / path.name
    if not copy_.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{path.name}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, copy_)
    return copy_


# ----------------------------------------------------------------------------- restraints
def check_restraints(case: Case, mesh) -> None:
    """Refuse restraints that contradict each other at a node: a node in a fixed set and in
    a displacement set (it would move), or a force on a node that a fixed or displacement
    restraint holds (the force would vanish into the reaction). Sets not in the mesh are
    left for the structural model to report."""
    obj = case.mesh.file is not None and case.mesh.file.suffix.lower() == ".obj"

    def node(i: int) -> str:
        return f"node {i}" + (f" (OBJ vertex {i + 1})" if obj else "")

    def what(k: int) -> str:
        r = case.restraints[k]
        return f"[[restraint]] {k} ({r.type} on set {r.set!r})"

    held: dict[int, int] = {}      # node -> first restraint holding all three directions
    for k, r in enumerate(case.restraints):
        if r.type in ("fixed", "displacement") and r.set in mesh.node_sets:
            for i in mesh.node_sets[r.set].tolist():
                j = held.setdefault(i, k)
                other = case.restraints[j]
                if j != k and {other.type, r.type} == {"fixed", "displacement"}:
                    raise CaseError(f"{case.source}: {node(i)} is in {what(j)} and in {what(k)}: a node cannot "
                                    "be fixed and displaced at once; take it out of one set")
    for k, r in enumerate(case.restraints):
        if r.type == "force" and r.set in mesh.node_sets:
            for i in mesh.node_sets[r.set].tolist():
                if i in held:
                    raise CaseError(f"{case.source}: {node(i)} is in {what(k)} and in {what(held[i])}, which "
                                    "holds it, so the force would go into the reaction; take it out of one set")


def single_reference(case: Case, mesh) -> tuple[float, float]:
    """(reference area m^2, reference chord m) of a version-1 case: from [aero] or the
    mesh's projected planform (projection on the plane normal to the mean element normal)
    and its largest chord along the onset direction."""
    n = (mesh.normals * mesh.areas[:, None]).sum(axis=0)
    n_hat = n / np.linalg.norm(n)
    area = case.aero.reference_area or float(abs((mesh.normals @ n_hat) * mesh.areas).sum())
    chord = case.aero.reference_chord
    if chord is None and case.mesh.corners:
        c = np.asarray(case.mesh.corners)
        c = np.vstack([c, c[2]]) if len(c) == 3 else c
        chord = float(max(np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[3])))
    if chord is None:
        # the largest distance from a leading-edge node (any boundary node when the mesh
        # names no leading edge, as a mesh file) to its nearest trailing-edge node
        le = mesh.nodes[mesh.node_sets.get("leading_edge", mesh.boundary_nodes)]
        te_set = mesh.node_sets.get(case.aero.trailing_edge, mesh.node_sets.get("trailing_edge"))
        if te_set is not None:
            te = mesh.nodes[te_set]
            chord = float(np.max(np.linalg.norm(le[:, None, :] - te[None, :, :], axis=2).min(axis=1)))
        if not chord or not math.isfinite(chord):
            raise CaseError(f"{case.source}: cannot tell the reference chord from the mesh (no leading and "
                            "trailing edge to measure); give [aero] reference_chord = ... (m)")
    return float(area), float(chord)
