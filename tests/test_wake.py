"""Relaxed (force-free) wake: chains of vortex segments that follow the local flow."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core import load_case
from membrane_core.analysis import build_mesh, lattice_for, onset_for, solve
from membrane_core.aero import vlm
from membrane_core.io.case_schema import CaseError
from membrane_core.solve import wake_relax


def _rect():
    # uniform trailing-edge sides: the legs' cores (each the mean of its node's sides) and
    # the chains' (the mean of all sides) are then the same
    case = load_case("rectangular-wing", ["mesh.divisions=[4,10]", "mesh.grading=uniform"])
    mesh = build_mesh(case)
    onset = onset_for(case)
    return case, mesh, onset, lattice_for(case, mesh, onset)


def test_straight_chains_are_the_straight_legs():
    # a chain along the onset plus its tail is the same vortex line as the semi-infinite
    # leg; only the cores differ a little (a leg's is 10 % of the mean trailing-edge side at
    # its node, a chain's 10 % of the mean of all sides: the tip's inset side is shorter),
    # which moves single coefficients next to the trailing edge by < 1e-4 of the largest
    case, mesh, onset, lat = _rect()
    chained = wake_relax.with_straight_wake(lat, mesh.nodes, onset, 1.0)
    a, b = vlm.influence(lat, mesh.nodes, onset), vlm.influence(chained, mesh.nodes, onset)
    assert np.abs(a - b).max() <= 1e-4 * np.abs(a).max()
    s1, s2 = vlm.solve(lat, mesh.nodes, onset, 1.225), vlm.solve(chained, mesh.nodes, onset, 1.225)
    assert np.abs(s2.force - s1.force).max() <= 1e-5 * np.linalg.norm(s1.force)


def test_relaxed_wake_of_a_flat_wing_descends_and_leaves_CL_within_1_percent():
    # a single flat wing: the wake's own induction changes its lift by far less than 1 %
    # (Katz & Plotkin 2001, sec. 13.12: the free-wake lift of a planar wing at small
    # incidence is within a fraction of a per cent of the flat-wake value); measured 0.004 %
    case, mesh, onset, lat = _rect()
    straight = vlm.solve(lat, mesh.nodes, onset, 1.225)
    sol, relaxed, relax = wake_relax.relax_rigid(lat, mesh.nodes, onset, 1.225, 1.0)
    assert relax.settled and relax.passes >= 2
    lift = lambda s: s.force @ np.array([-np.sin(np.radians(5.0)), 0.0, np.cos(np.radians(5.0))])  # noqa: E731
    assert abs(lift(sol) / lift(straight) - 1.0) < 0.01
    # the far wake of the inner half span sits below the straight one (downwash), by a
    # fraction of the chord; the tip chain rolls up: upwards and inboard
    start = wake_relax.with_straight_wake(lat, mesh.nodes, onset, 1.0).wake.offsets
    move = relaxed.wake.offsets[:, -1] - start[:, -1]
    y = mesh.nodes[lat.te_nodes, 1]
    inner = y < 2.0
    assert (move[inner, 2] < 0).all() and 0.005 < -move[inner, 2].mean() < 0.5
    tip = np.argmax(y)
    assert move[tip, 2] > 0 and move[tip, 1] < 0


def test_relaxed_wake_case_key_and_result():
    r = solve(load_case("rectangular-wing", ["mesh.divisions=[4,10]", "aero.wake=relaxed"]), rigid=True)
    s = solve(load_case("rectangular-wing", ["mesh.divisions=[4,10]"]), rigid=True)
    assert r.CL == pytest.approx(s.CL, rel=0.01)
    assert r.to_json()["wake_passes"] >= 2 and not r.warnings
    with pytest.raises(CaseError, match="wake = 'free'; use 'straight'"):
        load_case("rectangular-wing", ["aero.wake=free"])


def test_relaxed_wake_of_a_membrane_wing_converges():
    case = load_case("swept-wing", ["aero.wake=relaxed"])
    r = solve(case)
    s = solve(load_case("swept-wing"))
    assert r.converged and s.converged and not r.warnings
    assert r.CL == pytest.approx(s.CL, rel=0.01)        # measured -0.12 %


def test_a_warm_solve_starts_from_the_last_wake():
    # a neighbouring solve's wake (fields["wake"]) starts the next relaxation: the same
    # equilibrium within the stopping rule, in fewer passes (the FMU passes it step to step)
    a = solve(load_case("swept-wing", ["aero.wake=relaxed"]))
    nxt = load_case("swept-wing", ["aero.wake=relaxed", "flow.alpha_deg=11"])
    cold, warm = solve(nxt, x0=a.nodes), solve(nxt, x0=a.nodes, wake0=a.fields["wake"])
    assert cold.converged and warm.converged and not warm.warnings
    assert warm.CL == pytest.approx(cold.CL, rel=1e-3)
    assert warm.extra["wake_passes"] < cold.extra["wake_passes"]
    # a wake that does not fit the lattice is ignored (a fresh start from the straight wake)
    odd = solve(nxt, x0=a.nodes, wake0=a.fields["wake"][:-1])
    assert odd.extra["wake_passes"] == cold.extra["wake_passes"]
