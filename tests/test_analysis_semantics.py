"""What a solve reports, checked against the definitions written out by hand.

References: the aeroelastic number AE = Ed / (q c) with q = rho U^2 / 2 (Jackson & Christie
1987, the paper's definition); CL = lift / (q S); a wing-frame case needs an onset speed.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from membrane_core.analysis import solve, solve_rigid
from membrane_core.io.case_schema import CaseError
from membrane_core.io.case import load_case


def test_reported_aeroelastic_number_is_ed_over_q_c():
    # mainsail, Ed = 1 MN/m, AWS 8 m/s, rho 1.225: q = 39.2 Pa; chord = the foot, |clew - tack|
    case = load_case("mainsail", ["mesh.divisions=[4]"])
    r = solve(case)
    assert r.converged
    q = 0.5 * 1.225 * 8.0**2
    foot = math.hypot(4.3467, 1.1647)   # mainsail.toml: clew (-4.3467, 1.1647) m from the tack
    assert r.dynamic_pressure == pytest.approx(q, rel=1e-12)
    assert r.reference_chord == pytest.approx(foot, rel=1e-12)
    assert r.aeroelastic_number == pytest.approx(1.0e6 / (q * foot), rel=1e-12)


def test_rigid_coefficients_are_the_forces_over_q_s():
    r = solve_rigid(load_case("triangular-sail", ["mesh.divisions=[6]"]))
    q = 0.5 * 1.225 * 10.0**2
    assert r.reference_area == pytest.approx(0.5, rel=1e-12)   # the triangle (0,0), (1,0), (1,1), m
    assert r.CL == pytest.approx(r.lift / (q * 0.5), rel=1e-12)
    assert r.CDi == pytest.approx(r.drag / (q * 0.5), rel=1e-12)
    # wing axes: lift normal to the onset in the x-z plane, drag along it (alpha 20 deg)
    a = math.radians(20.0)
    f = np.asarray(r.force)
    assert r.lift == pytest.approx(f @ [-math.sin(a), 0.0, math.cos(a)], rel=1e-12)
    assert r.drag == pytest.approx(f @ [math.cos(a), 0.0, math.sin(a)], rel=1e-12)


def test_wing_case_without_onset_speed_is_refused():
    with pytest.raises(CaseError, match="speed = 0.0 must be positive"):
        solve_rigid(load_case("triangular-sail", ["flow.speed=0"]))
