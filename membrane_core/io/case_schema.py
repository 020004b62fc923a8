"""The case's schema: the keys each table of a case file takes and their kinds, and the
frozen specs a parsed case is made of (Case and its parts). Parsing is in case_parse.py,
loading in case.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .battens_spec import BattenSpec
from .design import DesignSpec
from .viscous_spec import ViscousSpec


class CaseError(ValueError):
    """An invalid case file or override."""


# ----------------------------------------------------------------------------- schema
# Each table maps key -> kind. Kinds: "num", "pos" (> 0), "nonneg", "int", "posint",
# "bool", "str", "vec3", "points", "ints", "table" (free-form, checked later).
TOP_KEYS = {"name": "str", "frame": "str", "description": "str", "version": "posint"}
TABLE_KEYS: dict[str, dict[str, str]] = {
    "mesh": {"generator": "str", "corners": "points", "divisions": "ints", "grading": "str",
             "span_grading": "str", "layout": "str", "camber": "num", "twist_deg": "num", "file": "str"},
    "aero": {"enabled": "bool", "trailing_edge": "str", "symmetry": "str", "water_plane_z": "num",
             "reference_area": "pos", "reference_chord": "pos", "pressure_method": "str", "lattice": "str",
             "wake": "str"},
    "flow": {"speed": "nonneg", "alpha_deg": "num", "beta_deg": "num", "rho": "pos",
             "aws": "nonneg", "awa_deg": "num", "heel_deg": "num", "tws": "nonneg", "twa_deg": "num",
             "boat_speed": "nonneg", "reference_height": "pos", "gradient_exponent": "nonneg"},
    "material": {"E": "pos", "nu": "num", "thickness": "num", "Ed": "pos", "aeroelastic_number": "pos",
                 "wrinkling": "bool", "prestress": "nonneg", "orthotropic": "table", "bending": "nonneg"},
    "load": {"pressure": "num"},
    "solver": {"tolerance": "pos", "max_iterations": "posint", "aero_stiffness": "str",
               "load_steps": "posint", "line_search": "bool", "memory_limit_gb": "pos", "stability": "bool",
               "sequencing": "str"},
}
ARRAY_KEYS: dict[str, dict[str, str]] = {
    "restraint": {"set": "str", "type": "str", "direction": "vec3", "normal": "vec3",
                  "displacement": "vec3", "force": "vec3", "name": "str", "radius": "nonneg", "bend": "vec3"},
    "reinforcement": {"set": "str", "factor": "pos", "radius": "nonneg", "name": "str", "bending": "nonneg"},
    "cable": {"set": "str", "EA": "pos", "prestress": "nonneg", "rest_length_factor": "pos", "name": "str",
              "sliding": "bool"},
}
ORTHOTROPIC_KEYS = {"E1": "pos", "E2": "pos", "nu12": "num", "G12": "pos", "fibre_direction": "vec3", "thickness": "pos",
          "units": "str"}
#: |heel| from this angle on has the mast in or below the water plane (the FMU refuses it too)
MAX_HEEL_DEG = 90.0
SET_KEYS = {"nearest", "line", "box", "boundary", "nodes", "path", "union", "tol"}
RESTRAINT_TYPES = ("fixed", "slide_line", "slide_plane", "displacement", "force")
AERO_STIFFNESS = ("none", "follower", "full")
SEQUENCING = ("fallback", "first", "off")   # where the coarse-mesh guess goes among the starts from flat


@dataclass(frozen=True)
class MeshSpec:
    generator: str | None = "quad"
    corners: tuple[tuple[float, float, float], ...] = ()
    divisions: tuple[int, ...] = (4, 8)
    grading: str = "uniform"
    span_grading: str | None = None
    layout: str = "uniform"
    camber: float = 0.0
    twist_deg: float = 0.0
    file: Path | None = None


@dataclass(frozen=True)
class AeroSpec:
    enabled: bool = True
    trailing_edge: str = "trailing_edge"
    symmetry: str | None = None          # "y=0" style mirror plane, or None
    water_plane_z: float | None = None
    reference_area: float | None = None
    reference_chord: float | None = None
    lattice: str = "quarter-chord"       # aero/lattice.LATTICES: "quarter-chord" (default), "swept" or "paper"
    wake: str = "straight"               # "straight" legs along the onset or "relaxed" (aero/wake.py)


@dataclass(frozen=True)
class FlowSpec:
    speed: float = 10.0
    alpha_deg: float = 5.0
    beta_deg: float = 0.0
    rho: float = 1.225
    aws: float | None = None
    awa_deg: float | None = None
    heel_deg: float = 0.0
    tws: float | None = None
    twa_deg: float | None = None
    boat_speed: float | None = None
    reference_height: float = 10.0
    gradient_exponent: float = 0.0


@dataclass(frozen=True)
class MaterialSpec:
    E: float | None = None
    nu: float = 0.3
    thickness: float | None = None
    Ed: float | None = None
    aeroelastic_number: float | None = None
    wrinkling: bool = True
    prestress: float = 0.0
    orthotropic: Mapping[str, Any] | None = None
    bending: float = 0.0           # cloth bending stiffness B, N m (structure/bending.py)


@dataclass(frozen=True)
class RestraintSpec:
    set: str
    type: str
    direction: tuple[float, float, float] | None = None
    normal: tuple[float, float, float] | None = None
    displacement: tuple[float, float, float] | None = None
    force: tuple[float, float, float] | None = None
    name: str = ""
    radius: float = 0.0   # > 0: the restraint acts on every node within this distance of the set (a ring or board)
    bend: tuple[float, float, float] | None = None   # slide_line: prescribed bend at mid-length (mast bend), m


@dataclass(frozen=True)
class ReinforcementSpec:
    """A patch of sail cloth `factor` times as stiff: the discs of `radius` m about the set's
    nodes, each element stiffened by the share of its area they cover (radius 0: the
    elements touching the set, whole)."""
    set: str
    factor: float = 1.0
    radius: float = 0.0
    name: str = ""
    bending: float = 0.0           # the patch's own bending stiffness, N m (a tabling, a batten pocket)


@dataclass(frozen=True)
class CableSpec:
    set: str
    EA: float
    prestress: float = 0.0
    rest_length_factor: float = 1.0
    name: str = ""
    sliding: bool = False          # one tension along the whole cable (runs free in its tabling)


@dataclass(frozen=True)
class LoadSpec:
    pressure: float = 0.0


@dataclass(frozen=True)
class SolverSpec:
    tolerance: float = 1e-8
    max_iterations: int = 50
    aero_stiffness: str = "follower"
    load_steps: int = 1
    line_search: bool = True
    memory_limit_gb: float | None = None   # None: MEMBRANE_WING_MEMORY_LIMIT_GB, else 75 % of RAM
    stability: bool = True   # the stability test of every converged coupled equilibrium
    sequencing: str = "fallback"   # the coarse-mesh guess from flat: after the tensioned guess, first, or off


@dataclass(frozen=True)
class Case:
    """A complete, validated case. `raw` is the merged TOML data it came from."""

    name: str
    frame: str
    description: str
    mesh: MeshSpec
    sets: Mapping[str, Mapping[str, Any]]
    aero: AeroSpec
    flow: FlowSpec
    material: MaterialSpec
    restraints: tuple[RestraintSpec, ...]
    cables: tuple[CableSpec, ...]
    load: LoadSpec
    solver: SolverSpec
    source: str = "<case>"
    base_dir: Path = field(default_factory=Path.cwd)
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)
    files: Mapping[str, bytes] = field(default_factory=dict, repr=False)   # shipped mesh files (CaseText)
    reinforcements: tuple[ReinforcementSpec, ...] = ()
    sails: tuple["Case", ...] = ()      # version 2: the rig's sails, each a version-1 case (io/rig.py)
    viscous: ViscousSpec = ViscousSpec()        # [viscous]: section polar, strips, windage (viscous_spec.py)
    design: DesignSpec | None = None            # [design]: the designed stress-free shape (design.py)
    battens: tuple[BattenSpec, ...] = ()        # [[batten]]: beams along node lines (battens_spec.py)
