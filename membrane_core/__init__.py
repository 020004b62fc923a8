"""membrane-wing: aeroelastic analysis of membrane wings.

Method: Jackson & Christie, "Numerical Analysis of Three-Dimensional Elastic Membrane
Wings", AIAA Journal 25(5), 1987 - a triangular vortex lattice on the current shape
coupled to large-displacement constant-strain membrane triangles, solved by Newton-Raphson.
"""
__version__ = "0.1.0"

from .io.case_schema import Case, CaseError  # noqa: E402
from .io.case import load_case  # noqa: E402
from .io.mesh import Mesh, MeshError  # noqa: E402

__all__ = ["Case", "CaseError", "Mesh", "MeshError", "load_case", "__version__"]
