"""Case files version 2 (a rig of [[sail]] tables): parsing, refusals, the combined model."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from membrane_core import load_case
from membrane_core.analysis import build_aeroelastic, solve
from membrane_core.io.case_schema import CaseError
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import CaseText
from membrane_core.io.rig import with_sails
from membrane_core.io.rigmesh import sail_ranges

SAIL = """
[[sail]]
name = "{name}"
trailing_edge = "trailing_edge"
[sail.mesh]
generator = "quad"
corners = [[{x}, 0.0, 0.0], [{x1}, 0.0, 0.0], [{x1}, 2.0, 0.0], [{x}, 2.0, 0.0]]
divisions = [3, 4]
[sail.material]
Ed = 1.0e4
[[sail.restraint]]
set = "leading_edge"
type = "fixed"
[[sail.restraint]]
set = "{held}"
type = "fixed"
"""


def rig(*sails, head="", names=("a", "b"), held=("trailing_edge", "trailing_edge")) -> CaseText:
    text = 'version = 2\nframe = "wing"\n' + head + "[flow]\nspeed = 10.0\nalpha_deg = 3.0\n"
    for k, (name, h) in enumerate(zip(names, held)):
        text += SAIL.format(name=name, x=2.0 * k, x1=2.0 * k + 1.0, held=h)
    return CaseText(text + "".join(sails), "rig.toml", Path.cwd())


def refused(text: CaseText, *overrides) -> str:
    with pytest.raises(CaseError) as info:
        load_case(text, list(overrides))
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("rig.toml: ")
    return msg


def test_combined_mesh_has_disjoint_ranges_and_prefixed_names():
    case = load_case(rig())
    mesh = build_mesh(case)
    a, b = sail_ranges(case, mesh)
    assert (a.node_start, a.node_stop, a.element_start) == (0, 20, 0)
    assert (b.node_start, b.element_start, b.element_stop) == (20, 24, 48)
    assert set(mesh.node_sets["b.leading_edge"]) <= set(range(20, 40))
    assert [r.name for r in case.restraints] == ["a.leading_edge", "a.trailing_edge", "b.leading_edge",
                                                 "b.trailing_edge"]
    # one trailing edge of 2 x 4 sides: the union of both sails'
    model, _ = build_aeroelastic(case, cache=False)
    assert len(model.lattice.te_sides) == 8
    assert model.structure.material.C.shape == (48, 3, 3)


def test_per_sail_material_and_overrides():
    case = load_case(rig(), ["sail.1.material.Ed=3.0e4"])
    model, _ = build_aeroelastic(case, cache=False)
    ed = model.structure.material.Ed
    assert np.allclose(ed[:24], 1e4) and np.allclose(ed[24:], 3e4)


@pytest.mark.parametrize("change, expect", [
    (dict(names=("a", "a")), "[[sail]] 0 and 1 are both named 'a'"),
    (dict(names=("a", "b.c")), "[[sail]] 1 name = 'b.c'"),
    (dict(head="[mesh]\ndivisions = [2]\n"), "[mesh] at the top level of a version-2 case"),
    (dict(head='[aero]\ntrailing_edge = "te"\n'), "[aero] trailing_edge in a version-2 case"),
    (dict(held=("trailing_edge", "a.trailing_edge")), "[[sail]] 'b' [[restraint]] 1 names set 'a.trailing_edge' "
                                                      "of sail 'a'"),
])
def test_refusals_name_the_sail_and_what_to_do(change, expect):
    assert expect in refused(rig(**change))


def test_refusals_inside_a_sail_name_it():
    msg = refused(rig(), "sail.1.mesh.divison=[2]")
    assert msg.startswith("rig.toml: [[sail]] 1 ('b'): unknown key 'divison' in [mesh]; did you mean 'divisions'?")
    msg = refused(rig(), "sail.0.material.aeroelastic_number=100")
    assert "[[sail]] 0 ('a')" in msg and "give Ed" in msg
    msg = refused(CaseText('version = 2\n[flow]\nspeed = 1.0\n', "rig.toml", Path.cwd()))
    assert "needs one [[sail]] table per sail" in msg


def test_a_sail_held_by_nothing_is_named():
    # sail b only on its leading edge: it can rotate about it; the message says which sail
    case = load_case(rig(), ["sail.1.restraint.1.type=force", "sail.1.restraint.1.force=[0, 0, 1]"])
    with pytest.raises(CaseError, match=r"\[\[sail\]\] 'b': unrestrained rigid-body mode: rotation"):
        build_aeroelastic(case, cache=False)


def test_version_1_and_unknown_versions():
    assert not load_case("mainsail").sails
    with pytest.raises(CaseError, match="reads versions 1 and 2"):
        load_case("mainsail", ["version=3"])


def test_a_rig_of_one_sail_is_the_version_1_case():
    # the same sail as a version-1 file and as a one-sail rig: the same equilibrium
    one = with_sails(load_case(rig()), ["a"])
    v1 = CaseText('frame = "wing"\n[flow]\nspeed = 10.0\nalpha_deg = 3.0\n' + SAIL.format(
        name="a", x=0.0, x1=1.0, held="trailing_edge").replace("[[sail]]\nname = \"a\"\n", "[aero]\n")
        .replace("[sail.", "[").replace("[[sail.", "[["), "v1.toml", Path.cwd())
    r1, r2 = solve(load_case(v1)), solve(one)
    assert r1.converged and r2.converged
    assert r2.CL == pytest.approx(r1.CL, rel=1e-10)
    assert r2.sails["a"]["CL"] == pytest.approx(r1.CL, rel=1e-10)
    assert r2.sails["a"]["reactions"]["leading_edge"] == pytest.approx(r1.reactions["leading_edge"], rel=1e-8)
    assert np.allclose(r2.nodes, r1.nodes, atol=1e-10)
