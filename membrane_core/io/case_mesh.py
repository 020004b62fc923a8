"""The mesh a case describes and its reference values: one sail's (single_mesh.py) or a
rig's, its sails' joined (rigmesh.py)."""
from __future__ import annotations

from .case_schema import Case
from .rigmesh import rig_mesh, rig_reference
from .single_mesh import single_mesh, single_reference


def build_mesh(case: Case):
    """The case's mesh with its named sets. Refuses (CaseError) a mesh whose solve would not
    fit the memory limit, before generating it, and restraints that contradict each other
    at a node (single_mesh.single_mesh); a rig's is its sails' meshes joined."""
    return rig_mesh(case) if case.sails else single_mesh(case)


def reference_values(case: Case, mesh) -> tuple[float, float]:
    """(reference area m^2, reference chord m): from [aero] or the mesh's projected
    planform and its largest chord along the onset direction (single_mesh.single_reference).
    A rig: the sum of its sails' areas and the largest sail chord (rigmesh.py)."""
    return rig_reference(case, mesh) if case.sails else single_reference(case, mesh)
