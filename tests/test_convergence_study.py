"""examples/sail_convergence.py: the observed order and Richardson limit it reports, on
sequences with a known answer, and the table it regenerates from the study's logs
(docs/convergence.md)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from example_modules import example

ROOT = Path(__file__).resolve().parents[1]
study = example("sail_convergence.py")


@pytest.mark.parametrize("p", [0.5, 1.0, 1.5])
def test_order_and_limit_of_a_power_law(p):
    n = np.array([100.0, 196, 400, 784, 1600, 2500])
    v = 600.0 - 3000.0 * n**-p                 # changes ~ N^-p exactly in the limit of fine meshes
    got_p, limit = study.order_and_limit(n, v)
    assert got_p == pytest.approx(p, rel=0.05)
    assert limit == pytest.approx(600.0, rel=2e-3)


def test_a_logarithmic_drift_has_no_limit_and_a_sign_change_no_order():
    n = np.array([100.0, 196, 400, 784, 1600])
    p, limit = study.order_and_limit(n, 600.0 + 40.0 * np.log(n))
    assert p < study.MIN_ORDER and math.isnan(limit)
    p, limit = study.order_and_limit(n, np.array([1.0, 1.1, 1.05, 1.07, 1.06]))
    assert math.isnan(p) and math.isnan(limit)


def test_the_built_in_mainsail_log_meets_the_study_criteria():
    # docs/convergence.md: the two finest meshes of the built-in mainsail differ by < 0.5 % in
    # drive, side force and heel moment, and by < 5 % in the stress percentiles
    rows = study.read(ROOT / "docs" / "convergence" / "mainsail-sliding-line-bending10.jsonl")
    assert len(rows) >= 5 and rows[-1]["elements"] >= 2500
    last, prev = rows[-1]["outputs"], rows[-2]["outputs"]
    for key in ("drive", "side", "heel_moment"):
        assert abs(last[key] / prev[key] - 1) < 0.005
    for key in ("stress.max_principal_p95", "stress.max_principal_p99"):
        assert abs(last[key] / prev[key] - 1) < 0.05
    assert "| drive |" in study.table(rows)


def test_the_built_in_triangular_sail_log_meets_the_study_criteria():
    # docs/convergence.md, "The triangular sail": the case as it ships (the log's rows carry
    # no overrides), studied to 10201 elements; CL, lift and drag change by < 0.5 % between
    # the two finest meshes, and the default mesh (2601) is one of the study's
    rows = study.read(ROOT / "docs" / "convergence" / "triangular-sail-builtin.jsonl")
    assert rows[-1]["elements"] >= 2500 and all(r["overrides"] == [] and r["status"] == "converged" for r in rows)
    last, prev = rows[-1]["outputs"], rows[-2]["outputs"]
    for key in ("CL", "lift", "drag"):
        assert abs(last[key] / prev[key] - 1) < 0.005
    from membrane_core.io.case import load_case
    default = load_case("triangular-sail").mesh.divisions[0]
    assert default in {r["divisions"] for r in rows}


def test_the_built_in_triangular_sail_lift_slope_at_its_default_mesh_is_avls():
    # The rigid built-in sail at 2 deg on its default mesh (2601 triangles, swept lattice):
    # AVL (optvl, the Fig. 1 planform as a full AR-4 delta, converged to 4 digits) gives
    # CL_alpha = 0.05846/deg; measured 0.05825 (-0.35 %). The quarter-chord lattice there gives
    # 0.05803 (-0.74 %), so this also checks which lattice the case file names.
    from membrane_core.analysis import solve_rigid
    from membrane_core.io.case import load_case
    r = solve_rigid(load_case("triangular-sail", ["flow.alpha_deg=2"]))
    assert r.mesh.n_elements == 2601
    assert r.CL / 2.0 == pytest.approx(0.05846, rel=0.005)


@pytest.mark.slow
def test_the_leech_hook_experiment_shows_bending_and_the_sliding_line_calm_the_drift():
    # examples/leech_hook.py on the sail the study was made on (--former: the mainsail
    # without its mould, battens and corner rings), frozen pressure of the 64-element coupled
    # solve, 64 and 256 elements. Measured: without bending and with a bonded leech line the
    # leech-row slope 0.025 -> 0.004 and the rigid-lattice drive +4.4 %; with both (bending
    # 10 N m, sliding line) 0.029 -> -0.013 and +1.7 %. The study's first measurement (docs/
    # convergence.md) gave +4.3 % and +1.6 %.
    hook = example("leech_hook.py")
    rise = {}
    for label, ov in (("former", ["material.bending=0", "cable.0.sliding=false"]), ("built-in", [])):
        pressure = hook.frozen_pressure(8, ov, former=True)
        coarse, fine = (hook.hook(d, pressure, ov, former=True) for d in (8, 16))
        assert coarse["status"] == fine["status"] == "converged"
        assert fine["leech_slope"] < coarse["leech_slope"]          # the leech row turns with the mesh
        rise[label] = fine["drive"] / coarse["drive"] - 1
    assert rise["former"] > 2 * rise["built-in"] > 0
