"""The bad-input campaign (property-based, hypothesis): every input either solves or
exits with status 2 and one line ``membrane-wing: error: ...``; never a traceback, never
exit 1. A solve that runs and does not converge may exit 3 (its JSON says why).

Strategies (what is drawn):
- ``overrides``: 1-3 ``--set KEY=VALUE`` on the arrow wing, keys from KEYS (real keys of
  every table, misspelt ones, keys under values, array indices, sets and restraints),
  values from ``values``: small ints, any 32-bit float (NaN, inf), booleans, printable
  text (taken raw after '='), short int lists, lists of 3-vectors, and nested lists up to
  40 deep (the RecursionError trap).
- ``case files``: the BASE case with one key of one table deleted, replaced or added, and
  the text written with a random encoding prefix (none, a UTF-8 BOM, a stray Latin-1 byte).
- ``OBJ files``: 3-9 vertices from a small coordinate set plus NaN, 1e200 and coincident
  points; faces of 3-5 vertex numbers in -10..12 (0, negative, out of range, repeats),
  optionally with v/vt/vn slashes, and the encoding prefixes of the case files.
- ``garbage files``: up to 300 random bytes named .obj, .vtu, .msh, .stl, .ply or .xyz.
- ``meshio files``: the same points and triangle/quad cells written as VTU, Gmsh 2.2 or
  ASCII STL.
- ``sweep options``: 1-2 ``--set`` items built from ranges START:STOP:STEP of drawn numbers
  or value lists, plus optional --segment, --rigid and output paths that may collide.
The default run is bounded (a few hundred examples, well under a minute); the slow
profile (``pytest -m slow``) draws ten times as many.
"""
from __future__ import annotations

import contextlib
import io
import math
import sys
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from membrane_core.aero import lattice as lattice_mod
from membrane_core.aero import vlm
from membrane_core.io.case_schema import CaseError
from membrane_core.cli import main
from membrane_core.aero.flow import wing_onset
from membrane_core.io.mesh import MeshError, validate
from membrane_core.io.meshfile import read_mesh

SLOW = 10      # the slow profile draws SLOW times the default number of examples


def campaign(examples: int, *strategies):
    """@given(*strategies) at `examples` examples; a twin ``<name>_slow``, marked slow, draws
    SLOW times as many."""
    def make(body, n):
        return settings(max_examples=n, deadline=None, database=None,
                        suppress_health_check=[HealthCheck.function_scoped_fixture,
                                               HealthCheck.too_slow])(given(*strategies)(body))

    def deco(body):
        sys.modules[body.__module__].__dict__[body.__name__ + "_slow"] = pytest.mark.slow(make(body, SLOW * examples))
        return make(body, examples)
    return deco


def run_cli(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


def assert_clean_exit(rc: int, err: str, allowed=(0, 2, 3)) -> None:
    assert rc in allowed, err
    assert "Traceback" not in err, err
    if rc == 2:
        assert err.count("\n") == 1 and err.startswith("membrane-wing: error: "), err


KEYS = ["mesh.divisions", "mesh.corners", "mesh.grading", "mesh.layout", "mesh.camber", "mesh.twist_deg",
        "mesh.generator", "mesh.file", "flow.speed", "flow.alpha_deg", "flow.beta_deg", "flow.rho",
        "flow.heel_deg", "aero.symmetry", "aero.trailing_edge", "aero.enabled", "aero.reference_area",
        "aero.reference_chord", "sets.s", "sets.s.nearest", "sets.s.line", "sets.s.path", "frame", "name",
        "version", "mesh", "flow.alpha_deg.x", "restraint", "restraint.0.type", "restraint.0.set",
        "restraint.0.name", "restraint.1.displacement", "restraint.3.force", "cable.0.EA", "material.Ed",
        "material.nu", "material.E", "material.thickness", "material.orthotropic", "material.aeroelastic_number",
        "solver.max_iterations", "solver.aero_stiffness", "solver.memory_limit_gb", "mesh.divisions.0"]

scalars = st.one_of(st.integers(-3, 14), st.floats(allow_nan=True, allow_infinity=True, width=32),
                    st.booleans(), st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=12))
nested = st.integers(1, 40).map(lambda n: "[" * n + "1" + "]" * n)
values = st.one_of(scalars, st.lists(st.integers(-2, 12), max_size=4),
                   st.lists(st.lists(st.floats(-3, 3), min_size=3, max_size=3), max_size=5), nested)


def toml_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return v  # raw text: the CLI must cope with anything typed after '='
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(t) for t in v) + "]"
    raise TypeError(v)


def _overrides(overrides):
    argv = ["solve", "arrow-wing"]
    for key, value in overrides:
        if key == "mesh.divisions" and isinstance(value, list) and all(isinstance(t, int) for t in value):
            value = [min(abs(t), 12) for t in value]  # keep the fuzzed meshes small
        argv += ["--set", f"{key}={toml_literal(value)}"]
    return argv


@campaign(120, st.lists(st.tuples(st.sampled_from(KEYS), values), min_size=1, max_size=3), st.booleans())
def test_random_overrides(overrides, rigid):
    argv = _overrides(overrides) + (["--rigid"] if rigid else ["--set", "solver.max_iterations=3"])
    assert_clean_exit(*run_cli(argv))


BASE = tomllib.loads("""
name = "fuzz"
[mesh]
generator = "quad"
corners = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.2, 2.0, 0.0], [1.0, 2.0, 0.0]]
divisions = [3, 5]
[aero]
trailing_edge = "trailing_edge"
symmetry = "y=0"
[flow]
speed = 10.0
alpha_deg = 4.0
heel_deg = 0.0
[material]
Ed = 1.0e5
nu = 0.3
[solver]
max_iterations = 20
""")


def dump(data: dict) -> str:
    lines = [f"{k} = {toml_literal(v) if not isinstance(v, str) else repr(v)}"
             for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {repr(vv) if isinstance(vv, str) else toml_literal(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


@campaign(150, st.data())
def test_malformed_case_files(tmp_path_factory, data):
    case = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    table = data.draw(st.sampled_from(["mesh", "aero", "flow", "material", "solver"]))
    action = data.draw(st.sampled_from(["delete", "replace", "add"]))
    keys = list(case[table])
    if action == "delete" and keys:
        del case[table][data.draw(st.sampled_from(keys))]
    elif action == "replace" and keys:
        case[table][data.draw(st.sampled_from(keys))] = data.draw(values)
    else:
        case[table][data.draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10))] = data.draw(values)
    prefix = data.draw(st.sampled_from([b"", b"\xef\xbb\xbf", b"# \xe9\n"]))
    path = tmp_path_factory.mktemp("case") / "case.toml"
    try:
        path.write_bytes(prefix + dump(case).encode())
    except (TypeError, UnicodeEncodeError):
        return
    rigid = data.draw(st.booleans())
    assert_clean_exit(*run_cli(["solve", str(path)] + (["--rigid"] if rigid else [])))


coords = st.sampled_from([0.0, 0.5, 1.0, 2.0, -1.0])
points = st.one_of(st.tuples(coords, coords, coords),
                   st.sampled_from([(float("nan"), 0.0, 0.0), (1e200, 0.0, 0.0), (0.0, 0.0, 0.0)]))


@campaign(300, st.integers(3, 9).flatmap(lambda n: st.tuples(
    st.lists(st.tuples(coords, coords, coords), min_size=n, max_size=n),
    st.lists(st.tuples(st.integers(-1, n), st.integers(-1, n), st.integers(-1, n)), min_size=1, max_size=10),
    st.lists(st.integers(0, n - 1), min_size=1, max_size=n))))
def test_random_meshes_validate_or_fail_cleanly(args):
    nodes, tris, te = args
    try:
        mesh = validate(np.array(nodes, float), np.array(tris), {"trailing_edge": te})
    except MeshError as exc:
        assert "\n" not in str(exc)
        return
    try:
        lattice = lattice_mod.build_lattice(mesh, "trailing_edge")
        sol = vlm.solve(lattice, mesh.nodes, wing_onset(10.0, 5.0), 1.2)
    except (MeshError, CaseError) as exc:
        assert "\n" not in str(exc)
        return
    assert np.isfinite(sol.force).all() and np.isfinite(sol.pressure_jump).all()


faces = st.lists(st.integers(-10, 12), min_size=3, max_size=5)


def _case_for(tmp, mesh_name: str, te_nodes) -> str:
    f = tmp / "case.toml"
    f.write_text(f'[mesh]\nfile = "{mesh_name}"\n[sets]\nte = {{ nodes = {list(te_nodes)} }}\n'
                 '[aero]\ntrailing_edge = "te"\nreference_chord = 1.0\n')
    return str(f)


@campaign(300, st.lists(points, min_size=3, max_size=9), st.lists(faces, min_size=1, max_size=8), st.booleans(),
       st.lists(st.integers(0, 8), min_size=1, max_size=3), st.sampled_from([b"", b"\xef\xbb\xbf", b"# \xe9\n"]))
def test_random_obj_files(tmp_path_factory, pts, fcs, slashes, te, prefix):
    tmp = tmp_path_factory.mktemp("obj")
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in pts]
    lines += ["f " + " ".join(f"{k}/1/1" if slashes else str(k) for k in f) for f in fcs]
    (tmp / "m.obj").write_bytes(prefix + ("\n".join(lines) + "\n").encode())
    try:
        mesh = read_mesh(tmp / "m.obj")
    except MeshError as exc:
        assert "\n" not in str(exc) and "m.obj" in str(exc)
    else:   # node k is the file's vertex k+1, nothing renumbered
        np.testing.assert_array_equal(mesh.nodes, np.array(pts, float))
    assert_clean_exit(*run_cli(["solve", _case_for(tmp, "m.obj", te), "--rigid"]))


@campaign(150, st.lists(points, min_size=3, max_size=8), st.lists(st.lists(st.integers(0, 7), min_size=3, max_size=4),
                                                          min_size=1, max_size=6),
       st.sampled_from(["vtu", "msh", "stl"]), st.lists(st.integers(0, 7), min_size=1, max_size=3))
def test_random_meshio_files(tmp_path_factory, pts, cells, fmt, te):
    meshio = pytest.importorskip("meshio")
    tmp = tmp_path_factory.mktemp("mio")
    n = len(pts)
    tris = [c for c in cells if len(c) == 3 and max(c) < n]
    quads = [c for c in cells if len(c) == 4 and max(c) < n]
    blocks = ([("triangle", np.array(tris))] if tris else []) + \
        ([("quad", np.array(quads))] if quads and fmt != "stl" else [])
    if not blocks:
        return
    f = tmp / f"m.{fmt}"
    kw = {"file_format": "gmsh22", "binary": False} if fmt == "msh" else {"binary": False} if fmt == "stl" else {}
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()), \
            np.errstate(all="ignore"):
        meshio.write(f, meshio.Mesh(np.array(pts, float), blocks), **kw)
    try:
        read_mesh(f)
    except MeshError as exc:
        assert "\n" not in str(exc)
    assert_clean_exit(*run_cli(["solve", _case_for(tmp, f.name, te), "--rigid"]))


@campaign(60, st.binary(max_size=300), st.sampled_from(["obj", "vtu", "msh", "stl", "ply", "xyz"]))
def test_garbage_mesh_files(tmp_path_factory, data, fmt):
    f = tmp_path_factory.mktemp("junk") / f"m.{fmt}"
    f.write_bytes(data)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            read_mesh(f)
        except MeshError as exc:
            assert "\n" not in str(exc) and str(f) in str(exc)


number = st.one_of(st.integers(-5, 20), st.floats(-5, 20, allow_nan=False), st.sampled_from(["x", "", "nan", "1e9"]))
sweep_keys = st.sampled_from(["flow.alpha_deg", "flow.speed", "mesh.divisions", "flow.alpah_deg", "solver.tolerance",
                              "flow.heel_deg", "name"])


@campaign(80, st.lists(st.tuples(sweep_keys, st.one_of(
    st.tuples(number, number, number).map(lambda t: ":".join(map(str, t))),
    st.lists(number, min_size=1, max_size=3).map(lambda v: ",".join(map(str, v))))), min_size=1, max_size=2),
    st.sampled_from([None, "0", "1", "-2"]), st.sampled_from(["none", "same", "other"]))
def test_random_sweep_options(tmp_path_factory, items, segment, vpp):
    tmp = tmp_path_factory.mktemp("sweep")
    argv = ["arrow-wing", "--rigid", "--no-progress", "--csv", str(tmp / "s.csv")]
    for key, value in items:
        argv += ["--set", f"{key}={value}"]
    if segment is not None:
        argv += ["--segment", segment]
    if vpp != "none":
        argv += ["--vpp", str(tmp / ("s.csv" if vpp == "same" else "v.csv"))]
    from membrane_core.sweep import MAX_POINTS, parse_grid, grid_points
    try:   # keep the drawn grids small: a sweep of thousands of points is valid but slow
        grid = parse_grid([s for k, v in items for s in [f"{k}={v}"] if ":" in v or "," in v])
        if grid and len(grid_points(grid)) > 12:
            return
    except CaseError:
        pass
    assert MAX_POINTS > 12
    assert_clean_exit(*run_cli(["sweep", *argv]), allowed=(0, 2))
