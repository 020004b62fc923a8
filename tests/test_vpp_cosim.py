"""examples/vpp_cosim: YachtModel.fmu + MembraneWing.fmu co-simulated in libcosim (libcosimpy), for real."""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest
from example_modules import example

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")
pytest.importorskip("libcosimpy")

from membrane_core.fmu_build import c_compiler  # noqa: E402

if c_compiler() is None:
    pytest.skip("building MembraneWing.fmu needs a C compiler (gcc or cc on PATH, or CC=...)",
                allow_module_level=True)

EXAMPLE = Path(__file__).parents[1] / "examples" / "vpp_cosim"
MAINSAIL = (Path(__file__).parents[1] / "membrane_core" / "cases" / "mainsail.toml").read_text()
SMALL = MAINSAIL.replace("divisions = [40]", "divisions = [6]")


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    """A copy of OspSystemStructure.xml with its build/ folder (small sail mesh) in a temporary folder."""
    d = tmp_path_factory.mktemp("vpp")
    case = d / "mainsail-small.toml"
    case.write_text(SMALL)
    shutil.copy2(EXAMPLE / "OspSystemStructure.xml", d / "OspSystemStructure.xml")
    fmus = example("vpp_cosim/build.py").build_all(d / "build", case=str(case))
    return d / "OspSystemStructure.xml", case, fmus


@pytest.fixture(scope="module")
def steady(system):
    path, case, _ = system
    return example("vpp_cosim/run_vpp.py").main(["--system", str(path), "--case", str(case), "--quiet", "--t-max", "200"])


def test_yacht_model_apparent_wind(system):
    """Apparent wind = true wind - boat velocity, AWA from the bow positive from starboard."""
    from fmpy import simulate_fmu

    fmu = str(system[2]["YachtModel"])
    tws, twa = 6.0, 50.0
    for v0 in (0.0, 3.0):
        res = simulate_fmu(fmu, start_time=0.0, stop_time=1.0, output_interval=1.0,
                           start_values={"TWS": tws, "TWA": twa, "V0": v0, "roll_damping": 1e12,
                                         "mass": 1e12},  # frozen state
                           output=["V", "AWS", "AWA", "resistance", "heel"])
        ax, ay = tws * math.cos(math.radians(twa)) + v0, tws * math.sin(math.radians(twa))
        assert res["V"][0] == pytest.approx(v0)
        assert res["AWS"][0] == pytest.approx(math.hypot(ax, ay), rel=1e-12)
        assert res["AWA"][0] == pytest.approx(math.degrees(math.atan2(ay, ax)), rel=1e-12)
        assert res["heel"][-1] == pytest.approx(0.0, abs=1e-9)
    # R(6 kn) = 600 N with the default hull (the documented calibration)
    res = simulate_fmu(fmu, stop_time=1.0, output_interval=1.0, start_values={"V0": 6 * 1852 / 3600, "mass": 1e12},
                       output=["resistance"])
    assert res["resistance"][0] == pytest.approx(600.0, rel=0.01)


def test_boat_speed_settles_with_forces_in_balance(steady):
    assert steady["settled"] and steady["converged"]
    history = steady["history"]
    assert len(history) >= 10
    speeds = [row["V"] for row in history[-4:]]
    assert max(speeds) - min(speeds) < 1e-3  # m/s over the last few steps
    # surge equilibrium: the sail drive equals the hull resistance
    # (the yacht's input is the sail output one communication step earlier: equal once settled)
    assert steady["drive"] == pytest.approx(steady["sail_drive"], rel=1e-3)
    for drive in (steady["sail_drive"], steady["drive"]):
        assert abs(drive - steady["resistance"]) < 0.01 * drive
    # heel equilibrium: the sail heeling moment equals the righting moment k sin(phi)
    assert steady["heel_moment"] == pytest.approx(steady["sail_heel_moment"], rel=1e-3)
    for moment in (steady["sail_heel_moment"], steady["heel_moment"]):
        assert abs(moment - steady["righting_moment"]) < 0.01 * moment
    assert steady["righting_moment"] == pytest.approx(60000.0 * math.sin(math.radians(steady["heel"])), rel=1e-9)


def direct_vpp(case, tws=6.5, twa=52.0, k=60000.0):
    """Boat speed (m/s) and heel (deg) from the force balance solved without co-simulation:
    scipy root-finding of drive(V, heel) = R(V) and heel_moment(V, heel) = k sin(heel), each
    sail force from a cold direct solve (membrane_core.analysis, tolerance 1e-10) at the
    apparent wind of V (YachtModel.py's equations and defaults, written out here)."""
    from scipy.optimize import root

    from membrane_core.analysis import solve
    from membrane_core.io.case import load_case

    def resistance(v):
        return 0.5 * 1025.0 * 25.0 * 0.0035 * v * v + 1.9 * v**4

    shape = {}

    def imbalance(u):
        v, heel = float(u[0]), float(u[1])
        ax, ay = tws * math.cos(math.radians(twa)) + v, tws * math.sin(math.radians(twa))
        r = solve(load_case(case, [f"flow.aws={math.hypot(ax, ay)!r}",
                                   f"flow.awa_deg={math.degrees(math.atan2(ay, ax))!r}",
                                   f"flow.heel_deg={heel!r}", "solver.tolerance=1e-10"]),
                  x0=shape.get("x"))   # Newton started from the last shape: the same equilibrium, sooner
        assert r.converged, r.reason
        shape["x"] = r.nodes
        # drive = Fx of the lattice force plus the viscous force (drive_total, what the
        # co-simulation feeds the yacht: the lattice's Fx less the viscous drag's share along
        # x, drag_viscous cos(AWA) with the drag along the apparent wind) and heeling moment =
        # -Mx (README, boat frame), from the force and moment themselves
        awa = math.radians(math.degrees(math.atan2(ay, ax)))
        drive, heel_moment = r.force[0] - r.drag_viscous * math.cos(awa), -r.moment[0]
        return [(drive - resistance(v)) / 600.0, (heel_moment - k * math.sin(math.radians(heel))) / 6000.0]

    sol = root(imbalance, [3.0, 10.0], method="hybr", options={"xtol": 1e-7})  # a start away from the answer
    assert sol.success, sol.message
    return float(sol.x[0]), float(sol.x[1])


def test_settled_speed_and_heel_match_a_direct_vpp_solve(system, steady):
    # the co-simulation must settle where the force balance is, within 1 % (the run stops
    # when V changes by < 2e-4 m/s over 5 steps; its remaining transient is ~1e-4 of V)
    v, heel = direct_vpp(system[1])
    assert steady["V"] == pytest.approx(v, rel=0.01)
    assert steady["heel"] == pytest.approx(heel, rel=0.01)


def test_steady_state_is_physical(steady):
    v, heel, aws, awa = steady["V"], steady["heel"], steady["AWS"], steady["AWA"]
    assert 4.0 < steady["V_kn"] < 9.0  # a 35 ft yacht close-hauled in 12.6 kn of true wind
    assert v == pytest.approx(steady["V_kn"] * 1852 / 3600)
    assert 2.0 < heel < 20.0  # heeled to port by a wind over starboard
    tws, twa = 6.5, 52.0  # OspSystemStructure.xml
    ax, ay = tws * math.cos(math.radians(twa)) + v, tws * math.sin(math.radians(twa))
    assert aws == pytest.approx(math.hypot(ax, ay), rel=1e-9) and aws > tws
    assert awa == pytest.approx(math.degrees(math.atan2(ay, ax)), rel=1e-9) and 0 < awa < twa
    assert steady["side"] > 0 and steady["sail_drive"] > 0  # side force to port, drive forward
    # the boat accelerated from V0 = 2.5 m/s towards the steady speed, monotonically
    speeds = [row["V"] for row in steady["history"]]
    assert speeds[0] > 2.5 and all(b >= a - 1e-9 for a, b in zip(speeds, speeds[1:]))


def test_the_stability_check_can_be_left_out_with_the_same_steady_state(system, steady):
    # run_vpp --no-stability-check sets the sail FMU's check_stability = false through
    # libcosim: the same equilibria, so the same steady state
    path, case, _ = system
    fast = example("vpp_cosim/run_vpp.py").main(["--system", str(path), "--case", str(case), "--quiet", "--t-max", "200",
                                  "--no-stability-check"])
    assert fast["settled"] and fast["steps"] == steady["steps"]
    assert fast["V"] == pytest.approx(steady["V"], rel=1e-9)
    assert fast["sail_drive"] == pytest.approx(steady["sail_drive"], rel=1e-9)
