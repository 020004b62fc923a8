"""The structural model at one shape: internal forces and their tangent, the residuals
Newton solves (all 3n nodal dofs, and reduced to the free dofs q), and the result of a
solve with its stresses, states and reactions. The model itself is built in model.py.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

import numpy as np

from .beams import beam_terms, bending_moments
from .bending import bending_forces
from .cables import cable_response, cable_tensions, sliding_blocks
from .loads import pressure_forces
from .materials import SLACK, WRINKLED
from .membrane import (assemble_vector, element_dofs, membrane_response, principal_strains,
                       principal_stresses)
from .model import StructuralModel
from .restraints import reactions

if TYPE_CHECKING:
    import scipy.sparse as sp

    from ..solve.stability import Stability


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
        return self._parts[0].tangent_pattern.matrix(self.tangent_values(membrane_minus))

    def tangent_values(self, membrane_minus: np.ndarray | None = None) -> np.ndarray:
        """The data of tangent() on the model's tangent_pattern."""
        model, x, Kc, Kb = self._parts
        Km = self.membrane.stiffness if membrane_minus is None else self.membrane.stiffness - membrane_minus
        sliding = [k[None] for k in sliding_blocks(model.cables, x)]
        return model.tangent_pattern.values([Km, Kc, *sliding, *Kb])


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
