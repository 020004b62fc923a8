"""The structural model of a rig: one StructuralModel on the combined mesh (io/rigmesh.py).

Each sail is first built as a model of its own, on its slice of the combined mesh with
its own restraints, cables, reinforcements and material: that checks it (sets, rigid-body
modes: a jib held by nothing is named, even when the mainsail is held) and gives its
per-element material. The combined model then has the sails' restraints and cables
under their prefixed names (`jib.clew`) and the sails' element materials concatenated in
mesh order, so the Newton system of the rig is one sparse system with a block per sail.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..io.case_schema import Case
from ..io.rigmesh import sail_mesh, sail_ranges
from ..io.mesh import Mesh
from .materials import ElementMaterial
from .model import StructuralModel, StructureError, build_model, material_from_spec


def _own(entries, sail: str):
    """The entries of one sail with the sail prefix taken off their set and name."""
    head = sail + "."
    return tuple(replace(e, set=e.set[len(head):], name=e.name[len(head):])
                 for e in entries if e.set.startswith(head))


def rig_structure(case: Case, mesh: Mesh) -> StructuralModel:
    """Rig case + combined mesh (heel applied) -> one StructuralModel. Raises
    StructureError naming the sail."""
    materials = []
    for sail, r in zip(case.sails, sail_ranges(case, mesh)):
        try:
            own = build_model(sail_mesh(mesh, r), material_from_spec(sail.material),
                              _own(case.restraints, sail.name), _own(case.cables, sail.name),
                              case.load.pressure, case.solver,
                              reinforcements=_own(case.reinforcements, sail.name))
        except StructureError as exc:
            raise StructureError(f"[[sail]] {sail.name!r}: {exc}") from None
        materials.append(own.material)
    model = build_model(mesh, material_from_spec(case.sails[0].material), case.restraints, case.cables,
                        case.load.pressure, case.solver, check_rigid_modes=False)
    return replace(model, material=concatenated(materials))


def concatenated(materials: list[ElementMaterial]) -> ElementMaterial:
    """The element materials of consecutive element ranges as one (same wrinkling law)."""
    first = materials[0]
    return replace(first, C=np.concatenate([m.C for m in materials]),
                   strain_offset=np.concatenate([m.strain_offset for m in materials]),
                   Ed=np.concatenate([m.Ed for m in materials]))
