"""The case-file front end of the structure: a Case and its mesh -> StructuralModel, for one
sail (model.build_model with the case's battens and bend) or a rig (rig.py)."""
from __future__ import annotations

from ..io.case_schema import Case
from ..io.mesh import Mesh
from .model import StructuralModel, build_model, material_from_spec, with_battens_and_bend
from .rig import rig_structure


def build_structure(case: Case, mesh: Mesh) -> StructuralModel:
    """Case + mesh -> StructuralModel. Raises StructureError (one line) for bad input."""
    if case.sails:
        return rig_structure(case, mesh)      # a rig: the sails' models assembled
    model = build_model(mesh, material_from_spec(case.material), case.restraints, case.cables,
                        case.load.pressure, case.solver, reinforcements=case.reinforcements,
                        bending=case.material.bending)
    return with_battens_and_bend(model, case)
