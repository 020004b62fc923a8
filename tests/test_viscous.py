"""Viscous forces (aero/viscous.py): the strip integral against a hand computation, the
drag bookkeeping of a solve, user polars, windage, and the separated flag of a sweep
beyond the stall."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from membrane_core import load_case
from membrane_core.aero import viscous
from membrane_core.aero.flow import wing_axes
from membrane_core.analysis import solve
from membrane_core.io.case_schema import CaseError


def test_strip_integral_matches_a_hand_computation():
    """Four elements in two strips (span positions 0.1, 0.3 | 0.6, 0.9 m of a 0..1 m span),
    onset 10 m/s along x, rho 1.2: q = 60 Pa. Lift direction of wing_axes for V along x is
    x cross y = +z.
      strip 0: S = 0.2 + 0.3 = 0.5 m^2, F_z = 30 + 15 = 45 N -> cl = 45 / (60 * 0.5) = 1.5
      strip 1: S = 0.25 + 0.25 = 0.5 m^2, F_z = 12 + 18 = 30 N -> cl = 1.0
    polar cd = 0.02 + 0.01 cl^2 (tabulated finely, so linear interpolation is within 1e-5):
      cd0 = 0.02 + 0.0225 = 0.0425 -> D0 = 60 * 0.5 * 0.0425 = 1.275 N
      cd1 = 0.02 + 0.01   = 0.03   -> D1 = 60 * 0.5 * 0.03   = 0.9 N
    total 2.175 N along +x; cl_max = 1.2 makes strip 0 separated, strip 1 attached."""
    cl = np.linspace(-1.0, 2.0, 3001)
    polar = viscous.Polar(cl=tuple(cl), cd=tuple(0.02 + 0.01 * cl**2), cl_max=1.2, cl_min=-1.0)
    force = np.array([[0, 0, 30.0], [0, 0, 15.0], [0, 0, 12.0], [0, 0, 18.0]])
    area = np.array([0.2, 0.3, 0.25, 0.25])
    position = np.array([0.1, 0.3, 0.6, 0.9])
    velocity = np.tile([10.0, 0.0, 0.0], (4, 1))
    polar_hi = viscous.Polar(cl=polar.cl, cd=polar.cd, cl_max=2.0, cl_min=-1.0)
    strips, f = viscous.strip_forces(force, area, position, velocity, 1.2, polar_hi, wing_axes, 2, (0.0, 1.0))
    np.testing.assert_allclose(strips.cl, [1.5, 1.0], rtol=1e-12)
    np.testing.assert_allclose(strips.drag, [1.275, 0.9], rtol=1e-5)
    np.testing.assert_allclose(f, [2.175, 0.0, 0.0], rtol=1e-5, atol=1e-12)
    strips, _ = viscous.strip_forces(force, area, position, velocity, 1.2, polar, wing_axes, 2, (0.0, 1.0))
    assert strips.separated.tolist() == [True, False]
    # beyond the attached range the drag is held at the range's end: cd(1.2) = 0.0344
    assert strips.cd[0] == pytest.approx(0.02 + 0.01 * 1.2**2, rel=1e-5)


def test_constant_polar_gives_cd0_times_q_times_wetted_area():
    """With cd = c0 for every cl the strip integral is c0 q S whatever the lift distribution:
    a rigid rectangular wing at 10 m/s, rho 1.225 (q = 61.25 Pa), c0 = 0.01."""
    case = load_case("rectangular-wing", ["viscous.polar={ cl = [-2.0, 3.0], cd = [0.01, 0.01], cl_max = 3.0 }"])
    r = solve(case, rigid=True)
    area = float(r.mesh.areas.sum())
    q = 0.5 * 1.225 * case.flow.speed**2
    assert r.drag_profile == pytest.approx(0.01 * q * area, rel=1e-9)


def test_drag_total_is_induced_plus_profile_plus_windage():
    """The built-in mainsail with 0.8 m^2 of windage at the reference height: windage drag
    = q C_D A exactly, and drag_total = drag + profile + windage (to rounding)."""
    r = solve(load_case("mainsail", ["viscous.windage_area=0.8"]), rigid=True)
    assert r.drag_windage == pytest.approx(r.dynamic_pressure * 0.8, rel=1e-12)
    assert r.drag_total == pytest.approx(r.drag + r.drag_profile + r.drag_windage, rel=1e-12)
    assert r.CD_total == pytest.approx(r.drag_total / (r.dynamic_pressure * r.reference_area), rel=1e-12)
    assert r.extra["drive_total"] < r.extra["drive"]         # viscous drag costs drive
    j = r.to_json()
    for key in ("drag_viscous", "drag_total", "CD_viscous", "CD_total", "separated", "strips", "sections"):
        assert key in j


def test_viscous_disabled_reports_no_viscous_keys():
    r = solve(load_case("mainsail", ["viscous.enabled=false"]), rigid=True)
    assert r.drag_total is None and r.separated is None and not r.strips


@pytest.mark.parametrize("value, words", [
    ("viscous.strips=0", "strips"),
    ("viscous.polar={ cl = [0.0, 0.5, 1.0], cd = [0.01, 0.02] , cl_max = 1.0 }", "one cd per cl"),
    ("viscous.polar={ cl = [1.0, 0.0], cd = [0.01, 0.02], cl_max = 1.0 }", "must increase"),
    ("viscous.polar={ cl = [0.0, 1.0], cd = [0.01, 0.02], cl_max = 2.0 }", "within the table"),
    ("viscous.windage_area=-1", "non-negative"),
    ("viscous.colour=1", "unknown key"),
])
def test_bad_viscous_input_is_one_line(value, words):
    with pytest.raises(CaseError) as exc:
        load_case("mainsail", [value])
    assert words in str(exc.value) and "\n" not in str(exc.value) and "[viscous]" in str(exc.value)


def test_a_sweep_beyond_the_stall_awa_sets_separated(tmp_path):
    """Rigid designed mainsail, sheeted 15 deg: at AWA 20 deg every strip's section lift
    is inside the attached range, at 60 deg (45 deg incidence at the boom) they are far
    beyond it; the sweep CSV and the VPP table say so, and so does the warning."""
    from membrane_core.sweep import run_sweep
    from membrane_core.vpp_table import write_vpp_table

    out, vpp = tmp_path / "s.csv", tmp_path / "vpp.csv"
    run_sweep("mainsail", {"flow.awa_deg": [20.0, 60.0]}, out, rigid=True, progress=False)
    write_vpp_table(out, vpp, "mainsail", keys=["flow.awa_deg"])
    rows = {float(r["awa_deg"]): r for r in csv.DictReader(open(vpp))}
    assert rows[20.0]["separated"] == "false"
    assert rows[60.0]["separated"] == "true"
    sweep_rows = {float(r["flow.awa_deg"]): r for r in csv.DictReader(open(out))}
    assert "flow separated" in sweep_rows[60.0]["warnings"]
    assert "flow separated" not in sweep_rows[20.0]["warnings"]
    # the sweep CSV flattens the sections (strips stay in the JSON)
    assert 0.05 < float(sweep_rows[20.0]["sections.1.camber"]) < 0.2
    assert not any(k.startswith("strips") for k in sweep_rows[20.0])
    assert float(rows[60.0]["CD_total"]) == pytest.approx(float(rows[60.0]["CD"]) + float(rows[60.0]["CD_viscous"]),
                                                          rel=1e-9)
