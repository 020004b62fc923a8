"""Designed sail shapes (io/design.py) and the flying-shape sections (io/sections.py)."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core import load_case
from membrane_core.analysis import solve
from membrane_core.io.case_schema import CaseError
from membrane_core.io.case_mesh import build_mesh
from membrane_core.io.case import CaseText
from membrane_core.io.design import mean_line, planform_coordinates, planform_corners, stripe_values
from membrane_core.io.sections import sections


def moulded_mainsail(path, overrides=()):
    """The built-in mainsail with its [design] stripes replaced by mould = path."""
    text = CaseText.read("mainsail")
    head, rest = text.text.split("[design]", 1)
    rest = rest[rest.index("[sets]"):]
    return load_case(CaseText(f"{head}[design]\nmould = {str(path)!r}\n\n{rest}", "moulded.toml", path.parent),
                     list(overrides))


def test_mean_line_peaks_at_one_at_the_draft():
    """The NACA four-digit mean line scaled to depth 1: value 1 and zero slope at xi = p,
    zero at both ends (Abbott & von Doenhoff 1959, sec. 6.4)."""
    xi = np.linspace(0.0, 1.0, 100001)
    for p in (0.3, 0.45, 0.5, 0.6):
        y = mean_line(xi, p)
        assert y[0] == pytest.approx(0.0, abs=1e-12) and y[-1] == pytest.approx(0.0, abs=1e-12)
        assert y.max() == pytest.approx(1.0, abs=1e-9)
        assert xi[np.argmax(y)] == pytest.approx(p, abs=1e-4)


@pytest.mark.parametrize("corners", [
    [[0, 0, 1.8], [-4.3467, 1.1647, 1.8], [0, 0, 14.8]],                 # the mainsail triangle
    [[0, 0, 0], [2.0, 0, 0], [2.5, 6.0, 0], [1.5, 6.0, 0]],               # a tapered, swept quad
])
def test_planform_coordinates_invert_the_bilinear_map(corners):
    c = planform_corners(corners)
    rng = np.random.default_rng(3)
    eta, xi = rng.uniform(0, 0.98, 50), rng.uniform(0, 1, 50)
    L = c[0] + eta[:, None] * (c[3] - c[0])
    T = c[1] + eta[:, None] * (c[2] - c[1])
    x = (1 - xi[:, None]) * L + xi[:, None] * T
    e, s = planform_coordinates(x, c)
    np.testing.assert_allclose(e, eta, atol=1e-10)
    np.testing.assert_allclose(s, xi, atol=1e-10)


def test_designed_mainsail_sections_recover_its_stripes():
    """The unloaded designed mainsail at 20 divisions, read back by the section analysis:
    camber and draft at 25/50/75 % height equal the stripes interpolated linearly there
    (the target is the design itself), within 0.1 % and 0.5 % of the chord (faceting)."""
    case = load_case("mainsail", ["mesh.divisions=[20]"])
    mesh = build_mesh(case)
    secs = sections(mesh, mesh.nodes, frame="boat")
    camber, draft, _ = stripe_values(case.design.stripes, np.array([0.25, 0.5, 0.75]))
    assert [s["height_fraction"] for s in secs] == [0.25, 0.5, 0.75]
    np.testing.assert_allclose([s["camber"] for s in secs], camber, atol=1e-3)
    np.testing.assert_allclose([s["draft"] for s in secs], draft, atol=5e-3)
    assert 0.10 <= min(camber) and max(camber) <= 0.13 and 0.45 <= min(draft) and max(draft) <= 0.50


def test_twist_turns_the_chord_by_the_stripe_angle():
    """A stripe twist turns the chord about the luff: the section's chord angle equals
    the interpolated twist (exact for a straight chord, so zero camber here)."""
    case = load_case("mainsail", ["mesh.divisions=[16]", "design.stripes=[{ height = 0.0, camber = 0.0, draft = "
                                  "0.5, twist_deg = 0.0 }, { height = 1.0, camber = 0.0, draft = 0.5, twist_deg = 8.0 }]"])
    mesh = build_mesh(case)
    secs = sections(mesh, mesh.nodes, frame="boat")
    np.testing.assert_allclose([s["chord_angle_deg"] for s in secs], [2.0, 4.0, 6.0], atol=0.05)


def test_port_tack_design_is_the_mirror_image():
    """The mirrored case file (clew to starboard) bulges to starboard: its designed nodes are
    the starboard ones mirrored about y = 0."""
    star = build_mesh(load_case("mainsail"))
    port = build_mesh(load_case("mainsail", ["mesh.corners=[[0,0,1.8],[-4.3467,-1.1647,1.8],[0,0,14.8]]"]))
    np.testing.assert_allclose(port.nodes, star.nodes * [1.0, -1.0, 1.0], atol=1e-12)


def test_mould_file_gives_the_stripe_shape(tmp_path):
    """A mould written from the stripe design at 40 divisions and read back for a 10-division
    sail puts every node on the designed surface to within the mould's faceting (2 mm on a
    4.5 m chord; the chordal error of 0.11 m elements on a 12 % section)."""
    # no twist: the stripe design then moves each node along the planform normal only, as
    # the mould does, so the two meshes' nodes coincide (with twist they lie on the same
    # surface at other points of it)
    flat = ("design.stripes=[{ height = 0.0, camber = 0.10, draft = 0.5 }, { height = 0.5, camber = 0.125, "
            "draft = 0.46 }, { height = 0.9, camber = 0.11, draft = 0.45 }]")
    fine = build_mesh(load_case("mainsail", ["mesh.divisions=[40]", flat]))
    path = tmp_path / "mould.obj"
    lines = [f"v {x:.12g} {y:.12g} {z:.12g}" for x, y, z in fine.nodes]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in fine.triangles]
    path.write_text("\n".join(lines) + "\n")
    coarse = build_mesh(load_case("mainsail", [flat]))
    moulded = build_mesh(moulded_mainsail(path))
    assert np.abs(moulded.nodes - coarse.nodes).max() < 2e-3


@pytest.mark.parametrize("value, words", [
    ("design.stripes=[{ height = 0.5, camber = 0.1, draft = 0.5 }, { height = 0.2, camber = 0.1, draft = 0.5 }]",
     "must increase"),
    ("design.stripes=[{ height = 0.5, camber = 0.1, draft = 0.99 }]", "draft"),
    ("design.stripes=[{ height = 0.5, camber = 0.5, draft = 0.5 }]", "deeper than 30 %"),
    ("design.stripes=[{ height = 0.5, draft = 0.5 }]", "needs camber"),
    ("design.camber_side=[0, 0, 0]", "camber_side"),
])
def test_bad_design_input_is_one_line(value, words):
    with pytest.raises(CaseError) as exc:
        load_case("mainsail", [value])
    msg = str(exc.value)
    assert words in msg and "\n" not in msg and "[design]" in msg


def test_mould_outside_the_sail_is_refused(tmp_path):
    """A mould smaller than the sail: the first uncovered node is named."""
    small = build_mesh(load_case("mainsail", ["mesh.corners=[[0,0,1.8],[-2.0,0.536,1.8],[0,0,8.0]]"]))
    path = tmp_path / "small.obj"
    path.write_text("\n".join([f"v {x} {y} {z}" for x, y, z in small.nodes]
                              + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in small.triangles]) + "\n")
    with pytest.raises(CaseError, match="does not cover node"):
        build_mesh(moulded_mainsail(path))


def test_designed_mainsail_converges_from_its_mould_and_keeps_its_camber():
    """The built-in mainsail (designed, stress-free) converges at its own wind; the flying
    sections bulge to leeward (positive camber) with the draft inside the chord."""
    r = solve(load_case("mainsail", ["mesh.divisions=[10]"]))
    assert r.converged
    assert len(r.sections) == 3
    for s in r.sections:
        assert 0.05 < s["camber"] < 0.2 and 0.25 < s["draft"] < 0.75
    assert [s["camber"] for s in r.to_json()["sections"]] == [s["camber"] for s in r.sections]


@pytest.mark.slow
def test_flying_sections_are_stable_under_mesh_refinement():
    """Camber and draft of the flying shape at three heights change by less than 2 % of the
    chord from 20 to 28 divisions (measured: docs/results.md#flying-shape)."""
    out = []
    for div in (20, 28):
        r = solve(load_case("mainsail", [f"mesh.divisions=[{div}]"]))
        assert r.converged
        out.append(np.array([[s["camber"], s["draft"]] for s in r.sections]))
    assert np.abs(out[1] - out[0]).max() < 0.02


def _mould_file(tmp_path):
    fine = build_mesh(load_case("mainsail", ["mesh.divisions=[20]"]))
    path = tmp_path / "mould.obj"
    path.write_text("\n".join([f"v {x:.12g} {y:.12g} {z:.12g}" for x, y, z in fine.nodes]
                              + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in fine.triangles]) + "\n")
    return path


def test_a_shipped_mould_is_used_where_the_file_is_absent(tmp_path):
    """A case text that carries the mould's bytes (a sweep task on another machine) builds
    the same mesh after the file itself is gone."""
    path = _mould_file(tmp_path)
    text = CaseText.read("mainsail")
    head, rest = text.text.split("[design]", 1)
    rest = rest[rest.index("[sets]"):]
    toml = f"{head}[design]\nmould = \"mould.obj\"\n\n{rest}"
    here = build_mesh(load_case(CaseText(toml, "m.toml", tmp_path)))
    shipped = CaseText(toml, "m.toml", tmp_path).with_files(["mould.obj"])
    path.unlink()
    there = build_mesh(load_case(shipped))
    np.testing.assert_array_equal(there.nodes, here.nodes)


def test_the_fmu_bundles_the_mould(tmp_path):
    """build-fmu copies a [design] mould into the FMU's resources and points the bundled
    case at it."""
    pytest.importorskip("fmpy")
    import zipfile

    from membrane_core.fmu_build import build, c_compiler
    if c_compiler() is None:
        pytest.skip("no C compiler")
    _mould_file(tmp_path)                      # tmp_path / "mould.obj"
    text = CaseText.read("mainsail").text
    head, rest = text.split("[design]", 1)
    rest = rest[rest.index("[sets]"):]
    case = tmp_path / "moulded.toml"
    case.write_text(f"{head}[design]\nmould = \"mould.obj\"\n\n{rest}".replace("divisions = [40]", "divisions = [6]"))
    fmu = build(str(case), tmp_path / "M.fmu")
    with zipfile.ZipFile(fmu) as z:
        assert "resources/mould.obj" in z.namelist()
        assert 'mould = "mould.obj"' in z.read("resources/case.toml").decode()


def test_stripes_shape_a_wing_planform_too():
    """The same [design] table on the rectangular wing (wing frame, quad planform): camber
    goes along the planform normal (+z here) and the sections read it back."""
    case = load_case("rectangular-wing", ["mesh.divisions=[16, 8]", "design.stripes=[{ height = 0.0, camber = 0.06, "
                                          "draft = 0.4 }, { height = 1.0, camber = 0.03, draft = 0.3 }]"])
    mesh = build_mesh(case)
    assert mesh.nodes[:, 2].max() > 0 and mesh.nodes[:, 2].min() >= -1e-12
    secs = sections(mesh, mesh.nodes, frame="wing")
    np.testing.assert_allclose([s["camber"] for s in secs], [0.0525, 0.045, 0.0375], atol=1e-3)
    np.testing.assert_allclose([s["draft"] for s in secs], [0.375, 0.35, 0.325], atol=5e-3)


def test_design_with_a_mesh_file_is_refused(tmp_path):
    mesh = tmp_path / "sail.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    case = tmp_path / "c.toml"
    case.write_text('[mesh]\nfile = "sail.obj"\n[design]\nstripes = [{ height = 0.5, camber = 0.1, draft = 0.5 }]\n')
    with pytest.raises(CaseError, match=r"\[design\] shapes a generated planform"):
        load_case(case)
