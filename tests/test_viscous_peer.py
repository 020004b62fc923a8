"""The strip-wise profile drag against a peer: AVL (through optvl) with the same section
polar given as its CDCL profile-drag function, on the rectangular AR-8 wing."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from membrane_core import load_case
from membrane_core.analysis import solve

CD0, K = 0.01, 0.02          # the polar: cd = CD0 + K cl^2 for |cl| <= 1.5

# AVL's CDCL (avl_doc.txt: "CL1 CD1 CL2 CD2 CL3 CD3", a profile-drag CD(CL) made of two
# parabolas with their minimum at CL2) through (-1.5, CD0 + 2.25 K), (0, CD0), (1.5, ...)
# is exactly CD0 + K cl^2 on [-1.5, 1.5]. Full wing (YDUPLICATE), chord 1 m, span 8 m,
# flat plate, 8 x 32 vortices per half.
AVL_WING = f"""rectangular AR 8
0.0
0 0 0.0
8.0 1.0 8.0
0.25 0.0 0.0
#
SURFACE
Wing
8 1.0 32 0.0
YDUPLICATE
0.0
CDCL
-1.5 {CD0 + 2.25 * K} 0.0 {CD0} 1.5 {CD0 + 2.25 * K}
SECTION
0.0 0.0 0.0 1.0 0.0
SECTION
0.0 4.0 0.0 1.0 0.0
"""


def avl_forces(alpha_deg: float) -> dict:
    pytest.importorskip("optvl")
    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    try:
        import peers          # the benchmarks' AVL loader (with optvl's temp-folder workaround)
    finally:
        sys.path.pop(0)
    s, _ = peers.avl_solver(AVL_WING)
    s.set_variable("alpha", alpha_deg)
    s.set_variable("beta", 0.0)
    s.execute_run()
    return s.get_total_forces()


def test_profile_drag_matches_avl_with_the_same_polar():
    """alpha 5 deg. Both codes integrate cd(cl) strip by strip over the span, so CD_viscous
    agrees to the lattices' own difference in lift (ours CL 0.396 at 6 x 16 half-wing
    elements, AVL's 0.403): within 1.5 %. With the lift taken out, the lift-dependent part
    per CL^2, (CDv - CD0) / CL^2 = K <cl^2> / CL^2, which only depends on the shape of the
    spanwise loading, agrees within 1 % (measured 0.4 %)."""
    f = avl_forces(5.0)
    cl = np.linspace(-1.5, 1.5, 301)
    polar = ("viscous.polar={ cl = [" + ", ".join(f"{c:.4f}" for c in cl) + "], cd = ["
             + ", ".join(f"{CD0 + K * c * c:.10f}" for c in cl) + "], cl_max = 1.5 }")
    r = solve(load_case("rectangular-wing", ["mesh.grading=\"uniform\"", "viscous.strips=16", polar]), rigid=True)
    assert r.CD_viscous == pytest.approx(float(f["CDv"]), rel=0.015)
    ours = (r.CD_viscous - CD0) / r.CL**2
    theirs = (float(f["CDv"]) - CD0) / float(f["CL"]) ** 2
    assert ours == pytest.approx(theirs, rel=0.01)
