"""The memory guard: a solve's peak memory estimated from the element count, checked
against a limit before the mesh is built (docs/results.md, Mesh size and memory)."""
from __future__ import annotations

import math
import os

import numpy as np

from .case_schema import Case, CaseError, MeshSpec

#: bytes of a solve: a fixed part (interpreter, numba, meshio) plus dense element-by-element
#: matrices (influence coefficients and their shape derivatives, the coupled tangent);
#: measured peak RSS: 370 MB for a 1600-element coupled solve, 420 MB for a rigid
#: 3200-element one, so 80 B per element pair is an upper estimate
MEMORY_BASE_BYTES = 250e6
MEMORY_BYTES_PER_ELEMENT_PAIR = 80.0


def estimated_elements(ms: MeshSpec) -> int:
    """Element count of a generated planform from its divisions, without generating it:
    N x M x (1 + tip chord / root chord) for the uniform layout, 2 N M for structured."""
    div = list(ms.divisions) * (2 if len(ms.divisions) == 1 else 1)
    n, m = int(div[0]), int(div[1])
    c = np.asarray(ms.corners, float)
    if ms.layout == "structured":
        taper = 1.0
    elif c.shape == (3, 3):
        taper = 0.0
    else:
        root, tip = np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[2] - c[3])
        taper = float(tip / root) if root > 0 and np.isfinite(tip / root) else 1.0
    return int(n * m * (1.0 + min(taper, 1e6)))


def estimated_memory(n_elements: int) -> float:
    """Peak memory (bytes) of a solve on n_elements triangles (upper estimate)."""
    return MEMORY_BASE_BYTES + MEMORY_BYTES_PER_ELEMENT_PAIR * float(n_elements) ** 2


def memory_limit(case: Case) -> tuple[float, str]:
    """(limit in bytes, where it comes from): [solver] memory_limit_gb, else the
    MEMBRANE_WING_MEMORY_LIMIT_GB environment variable, else 75 % of the physical memory."""
    if case.solver.memory_limit_gb is not None:
        return case.solver.memory_limit_gb * 1e9, "[solver] memory_limit_gb"
    env = os.environ.get("MEMBRANE_WING_MEMORY_LIMIT_GB")
    if env:
        try:
            v = float(env)
        except ValueError:
            v = float("nan")
        if not (math.isfinite(v) and v > 0):
            raise CaseError(f"MEMBRANE_WING_MEMORY_LIMIT_GB = {env!r} is not a positive number of GB")
        return v * 1e9, "MEMBRANE_WING_MEMORY_LIMIT_GB"
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        total = 16e9
    return 0.75 * total, "75 % of this machine's memory"


def check_memory(case: Case, n_elements: int) -> None:
    need = estimated_memory(n_elements)
    limit, origin = memory_limit(case)
    if need > limit:
        raise CaseError(f"{case.source}: the mesh has about {n_elements} elements, and a solve needs about "
                        f"{need / 1e9:.3g} GB (dense {n_elements} x {n_elements} matrices), more than the "
                        f"{limit / 1e9:.3g} GB limit ({origin}); use fewer divisions or raise "
                        "[solver] memory_limit_gb")
