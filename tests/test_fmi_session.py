"""membrane_core.fmi, the session the FMU's solver worker runs, called directly: outcomes
that the FMU tests cannot provoke on demand."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from membrane_core import cosim, fmi

SMALL = (Path(__file__).parents[1] / "membrane_core" / "cases" / "mainsail.toml").read_text() \
    .replace("divisions = [40]", "divisions = [6]")


@pytest.fixture()
def model(tmp_path):
    (tmp_path / fmi.CASE_FILE).write_text(SMALL)
    m = fmi.load_model(tmp_path)
    assert fmi.initialise(m).status == "ok"
    return m


class Unstable:
    """A converged result that its solver calls unstable (Result.stable = False)."""

    def __init__(self, result):
        self._result = result
        self.stable = False

    def __getattr__(self, name):
        return getattr(self._result, name)


def test_an_unstable_equilibrium_is_a_warning_with_stable_false(model, monkeypatch):
    solve = cosim.equilibrium
    monkeypatch.setattr(cosim, "equilibrium", lambda *a, **k: Unstable(solve(*a, **k)))
    model.values["AWA"] = 36.0
    outcome = fmi.step(model)
    assert outcome.status == "warning" and "unstable" in outcome.messages[0][1]
    assert model.values["converged"] and model.values["stable"] is False
    monkeypatch.setattr(cosim, "equilibrium", solve)
    model.values["AWA"] = 37.0
    assert fmi.step(model).status == "ok" and model.values["stable"] is True


def test_check_stability_false_skips_the_test_and_keeps_the_equilibrium(model, monkeypatch):
    # the FMU parameter check_stability (start: the case's [solver] stability, true here)
    # reaches every solve of a step: with it false the result is not assessed (stable None,
    # the output stable stays true) and the equilibrium is the same bits as with the test
    assert model.values["check_stability"] is True
    seen = []
    solve = cosim.equilibrium
    monkeypatch.setattr(cosim, "equilibrium", lambda *a, **k: seen.append(solve(*a, **k)) or seen[-1])
    state = fmi.save_state(model)
    model.values["AWA"] = 36.0
    assert fmi.step(model).status == "ok"
    checked = dict(model.values)
    fmi.restore_state(model, state)
    model.values["check_stability"] = False
    model.values["AWA"] = 36.0
    assert fmi.step(model).status == "ok"
    assert seen[0].stable is True and seen[1].stable is None and model.values["stable"] is True
    assert seen[0].smallest_eigenvalue is not None and seen[1].smallest_eigenvalue is None
    np.testing.assert_array_equal(seen[1].nodes, seen[0].nodes)
    for name in ("drive", "side", "heel_moment", "lift", "drag"):
        assert model.values[name] == checked[name], name


def test_a_restored_state_must_fit_the_mesh(model):
    state = fmi.save_state(model)
    state["x"] = state["x"][:-1]
    with pytest.raises(ValueError, match="mesh needs"):
        fmi.restore_state(model, state)
    with pytest.raises(ValueError, match="lacks"):
        fmi.restore_state(model, {"x": None})


def test_inputs_out_of_range_name_the_input():
    # the same limits the FMU declares (README, "MembraneWing.fmu")
    ok = cosim.Inputs(AWS=8.0, AWA=35.0)
    assert cosim.check_inputs(ok) is None
    for inputs, word in ((cosim.Inputs(AWS=8.0, AWA=180.5), "AWA = 180.5"),
                         (cosim.Inputs(AWS=0.0, AWA=35.0), "AWS = 0"),
                         (cosim.Inputs(AWS=8.0, AWA=35.0, heel=89.5), "heel = 89.5")):
        assert word in cosim.check_inputs(inputs)
    assert cosim.check_inputs(cosim.Inputs(AWS=8.0, AWA=-180.0, heel=-89.0)) is None


NAN = float("nan")


@pytest.mark.parametrize("inputs, words", [
    (dict(AWS=NAN, AWA=35.0), "AWS = nan"), (dict(AWS=8.0, AWA=NAN), "AWA = nan"),
    (dict(AWS=8.0, AWA=35.0, heel=NAN), "heel = nan"), (dict(AWS=-1.0, AWA=35.0), "AWS = -1"),
    (dict(AWS=8.0, AWA=-180.5), "AWA = -180.5"), (dict(AWS=8.0, AWA=35.0, heel=90.0), "heel = 90"),
    (dict(AWS=8.0, AWA=35.0, heel=-90.0), "heel = -90"), (dict(AWS=8.0, AWA=35.0, heel=-89.5), "heel = -89.5"),
    (dict(AWS=8.0, AWA=35.0, displacements={"clew": (0.0, NAN, 0.0)}), "clew.dy = nan")])
def test_every_input_check_refuses_and_names_the_input(inputs, words):
    # README "MembraneWing.fmu": AWS >= 0 (0 has no equilibrium), AWA in [-180, 180],
    # |heel| <= 89 (at 90 deg the rig lies in the water plane), every input finite
    assert words in cosim.check_inputs(cosim.Inputs(**inputs))


def test_zero_wind_is_refused_as_having_no_equilibrium():
    # README: AWS = 0 is in the declared range but has no equilibrium (nothing holds the shape)
    assert "without wind" in cosim.check_inputs(cosim.Inputs(AWS=0.0, AWA=35.0))
    assert "negative" in cosim.check_inputs(cosim.Inputs(AWS=-0.1, AWA=35.0))


def test_port_tack_inputs_are_the_mirror_image_about_the_centreplane():
    # y -> -y: AWA and heel change sign, so does every displacement's y component
    m = cosim.mirrored(cosim.Inputs(AWS=8.0, AWA=-35.0, heel=-5.0,
                                    displacements={"clew": (0.1, 0.2, 0.3), "head": (0.0, -0.4, 0.5)}))
    assert (m.AWS, m.AWA, m.heel) == (8.0, 35.0, 5.0)
    assert m.displacements == {"clew": (0.1, -0.2, 0.3), "head": (0.0, 0.4, 0.5)}


def test_continuation_interpolates_the_inputs_linearly_in_halved_steps():
    # a failed warm solve is retried through 2, 4, ... equal sub-steps from the previous
    # inputs: the k-th of n sub-steps has the inputs previous + (k/n) (inputs - previous)
    from types import SimpleNamespace

    previous = cosim.Inputs(AWS=8.0, AWA=30.0, heel=0.0, displacements={"clew": (0.0, 0.0, 0.0)})
    target = cosim.Inputs(AWS=10.0, AWA=40.0, heel=4.0, displacements={"clew": (0.4, -0.2, 0.0)})
    seen, heels = [], []

    def run(step, x, x_heel=None):
        seen.append(step)
        heels.append(x_heel)            # the heel the start shape x was reached at
        return SimpleNamespace(converged=len(seen) > 1, nodes=x)   # the 2-step try fails at once

    cosim._continuation(target, previous, "x0", SimpleNamespace(converged=False), run, max_substeps=8)
    assert heels == [0.0, 0.0, 1.0, 2.0, 3.0]
    got = [(s.AWS, s.AWA, s.heel, s.displacements["clew"]) for s in seen]
    want = [(9.0, 35.0, 2.0, (0.2, -0.1, 0.0))] + [
        (8.0 + 0.5 * k, 30.0 + 2.5 * k, 1.0 * k, (0.1 * k, -0.05 * k, 0.0)) for k in range(1, 5)]
    assert len(got) == 5
    for g, w in zip(got, want):
        np.testing.assert_allclose(np.r_[g[:3], g[3]], np.r_[w[:3], w[3]], rtol=1e-12, atol=1e-15)


def test_the_edges_of_the_input_ranges_are_accepted():
    for inputs in (dict(AWS=1e-3, AWA=180.0, heel=89.0), dict(AWS=8.0, AWA=-180.0, heel=-89.0),
                   dict(AWS=8.0, AWA=0.0, displacements={"clew": (0.1, -0.2, 0.0)})):
        assert cosim.check_inputs(cosim.Inputs(**inputs)) is None


def test_every_parameter_check_names_the_parameter(model):
    # README "MembraneWing.fmu": Ed and rho positive, max_iterations >= 1, max_step_time >= 0
    # (0: no limit); the edges are accepted
    ok = dict(model.values)
    for name, value, words in (("Ed", 0.0, "Ed = 0.0"), ("rho", float("nan"), "rho = nan"),
                               ("max_iterations", 0, "max_iterations = 0"),
                               ("max_step_time", -1.0, "max_step_time = -1.0")):
        model.values.update(ok)
        model.values[name] = value
        assert words in fmi._check_parameters(model), name
    model.values.update(ok)
    model.values.update({"max_iterations": 1, "max_step_time": 0.0, "Ed": 1e-6, "rho": 1e-6})
    assert fmi._check_parameters(model) is None



def test_separated_output_follows_the_strips(model):
    """The FMU's `separated` is the solve's: the mainsail sheeted 15 deg has every strip
    attached at AWA 25 deg (10 deg of incidence at the boom) and stalled strips at 40 deg
    (tests/test_viscous.py, docs/orc_comparison.md); drag_total = drag + drag_viscous."""
    for awa, stalled in ((25.0, False), (40.0, True)):
        model.values["AWA"] = awa
        assert fmi.step(model).status == "ok"
        assert model.values["separated"] is stalled
        v = model.values
        assert v["drag_total"] == pytest.approx(v["drag"] + v["drag_viscous"], rel=1e-12)
        assert v["drive_total"] < v["drive"]


def _steps_with_and_without_the_predictor(model, awas):
    """Newton iterations of FMU steps through `awas`, by `model` (the predictor on) and by a
    fresh model of the same case stepped without it (the warm start alone); every step's
    outputs agree to the solver's tolerance."""
    plain_model = fmi.load_model(Path(model.base.source).parent)
    assert fmi.initialise(plain_model).status == "ok"
    predicted, plain = [], []
    for awa in awas:
        model.values["AWA"] = plain_model.values["AWA"] = awa
        assert fmi.step(model).status == "ok"
        plain_model.before = None                  # never a predictor: the warm start alone
        assert fmi.step(plain_model).status == "ok"
        predicted.append(model.values["iterations"])
        plain.append(plain_model.values["iterations"])
        for key in ("lift", "drag", "drive", "clew.Fx", "stress_max"):
            assert model.values[key] == pytest.approx(plain_model.values[key], rel=1e-6), key
    return predicted, plain


def test_steps_along_a_ramp_start_from_the_secant_and_reach_the_same_equilibrium(model):
    # AWA 35 -> 36 -> 37 -> 38: from the third step on the start is extrapolated from the
    # last two equilibria (cosim.secant_start); the outputs are those of a plain warm start
    # to the solver's tolerance, and the predicted steps take fewer Newton iterations
    predicted, plain = _steps_with_and_without_the_predictor(model, (36.0, 37.0, 38.0))
    assert predicted[0] == plain[0]                # the first step has one equilibrium behind it
    assert sum(predicted[1:]) < sum(plain[1:])


def test_the_secant_start_lies_on_the_line_through_the_last_two_equilibria():
    x0, x1 = np.zeros((3, 3)), np.ones((3, 3))
    a, b = cosim.Inputs(AWS=8.0, AWA=35.0), cosim.Inputs(AWS=8.0, AWA=36.0)

    def start(awa, aws=8.0):
        return cosim.secant_start((a, x0), b, x1, cosim.Inputs(AWS=aws, AWA=awa))
    np.testing.assert_allclose(start(36.5), 1.5)           # half the last change further on
    np.testing.assert_allclose(start(35.0), 0.0)           # back: the equilibrium before
    np.testing.assert_allclose(start(35.25), 0.25)         # back, between the two
    np.testing.assert_allclose(start(34.0), -1.0)          # back, beyond the one before
    assert start(36.0, aws=9.0) is None                    # a turn
    assert start(39.0) is None                             # too far ahead (3 changes)
    assert start(32.0) is None                             # too far back (3 changes beyond the one before)
    assert cosim.secant_start((a, x0), b, x1, b) is None   # no change


def test_a_step_back_starts_from_the_equilibrium_before_and_reaches_the_same_outputs(model):
    # AWA 35 -> 36 -> 35 -> 35.5: the step back to 35 starts from the equilibrium already
    # found there, the step to 35.5 from halfway between the last two; the outputs are
    # those of a plain warm start to the solver's tolerance, with fewer Newton iterations
    predicted, plain = _steps_with_and_without_the_predictor(model, (36.0, 35.0, 35.5))
    assert predicted[0] == plain[0]                # the first step has one equilibrium behind it
    assert predicted[1] < plain[1] and predicted[2] < plain[2], (predicted, plain)


def test_a_saved_state_keeps_the_predictor_history(model):
    for awa in (36.0, 37.0):
        model.values["AWA"] = awa
        assert fmi.step(model).status == "ok"
    state = fmi.save_state(model)
    assert state["before"]["inputs"]["AWA"] == 36.0
    other = fmi.load_model(Path(model.base.source).parent)
    fmi.restore_state(other, state)
    assert other.before[0] == model.before[0] and np.array_equal(other.before[1], model.before[1])
    del state["before"]                            # a state saved before the predictor existed
    fmi.restore_state(other, state)
    assert other.before is None


def test_a_heel_change_starts_from_the_shape_turned_with_the_rig(model, monkeypatch):
    # the rig heels about x through the origin: the last shape turned by the heel change
    # keeps the sail on its supports, the same equilibrium in fewer Newton iterations
    # than from the untilted shape (measured on the 400-element mainsail: 4-5 against 14-16)
    base, prev, x = model.base, model.last_inputs, model.x
    inputs = cosim.Inputs(AWS=prev.AWS, AWA=prev.AWA, heel=prev.heel + 3.0, displacements=prev.displacements)
    R = cosim.heel_rotation(3.0)
    np.testing.assert_allclose(cosim.heeled(base, x, prev.heel, prev.heel + 3.0), x @ R.T)
    turned = cosim.equilibrium(base, inputs, prev, x)
    monkeypatch.setattr(cosim, "heeled", lambda base, x, a, b: x)
    untilted = cosim.equilibrium(base, inputs, prev, x)
    assert turned.converged and untilted.converged
    assert turned.iterations < untilted.iterations
    np.testing.assert_allclose(turned.force, untilted.force, rtol=1e-6)
