"""Mesh generators, validation, import and node-set selectors."""
from __future__ import annotations

import numpy as np
import pytest

from membrane_core.io.mesh import MeshError, planform, validate
from membrane_core.io.meshfile import read_mesh
from membrane_core.io.selectors import select


def test_fig1_triangle_is_the_regular_n_squared_layout():
    # Paper, Fig. 1 / Fig. 2: equal subdivisions of base chord and semispan give n^2
    # congruent triangles (16, 25, 36, 49 elements).
    for n in (4, 5, 6, 7):
        mesh = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [n])
        assert mesh.n_elements == n * n
        np.testing.assert_allclose(mesh.areas, 0.5 / n**2, rtol=1e-12)


def test_degenerate_quad_with_zero_tip_chord_and_named_sets():
    mesh = planform([[0, 0, 0], [2, 0, 0], [2.25, 2.25, 0], [2.25, 2.25, 0]], [6, 10])
    assert mesh.n_elements == 60
    tip = mesh.node_sets["le_tip"]
    assert np.array_equal(tip, mesh.node_sets["te_tip"])         # the tip is one node
    assert len(mesh.set_edges("trailing_edge")) == 10
    assert len(mesh.set_edges("leading_edge")) == 10
    assert (mesh.normals[:, 2] > 0).all()


def test_structured_layout_grading_camber_twist():
    corners = [[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]]
    flat = planform(corners, [4, 6], layout="structured")
    assert flat.n_elements == 2 * 4 * 6
    graded = planform(corners, [8, 6], grading="cosine")
    x_root = np.sort(graded.nodes[graded.node_sets["root"], 0])
    assert np.diff(x_root)[0] < np.diff(x_root)[3]               # denser at the leading edge
    cambered = planform(corners, [8, 6], camber=0.1)
    assert cambered.nodes[:, 2].max() == pytest.approx(0.1, rel=1e-12)  # 10 % of 1 m chord at mid-chord
    twisted = planform(corners, [4, 6], twist_deg=10.0)
    te_tip = twisted.nodes[twisted.node_sets["te_tip"][0]]
    assert te_tip[2] == pytest.approx(-np.sin(np.radians(10.0)), rel=1e-9)  # nose up: TE drops


def test_validation_errors_name_the_element():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 2, 0]], float)
    with pytest.raises(MeshError, match="triangle 1 repeats a node"):
        validate(nodes[:4], [[0, 1, 2], [0, 3, 3]])
    with pytest.raises(MeshError, match="zero area"):
        validate(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float), [[0, 1, 2]])
    with pytest.raises(MeshError, match="duplicates"):
        validate(nodes[:3], [[0, 1, 2], [2, 1, 0]])
    with pytest.raises(MeshError, match="node 4 is not used"):
        validate(nodes, [[0, 1, 2], [1, 3, 2]])
    with pytest.raises(MeshError, match="non-manifold"):
        extra = np.vstack([nodes[:4], [[0.5, 0.5, 1.0]]])
        validate(extra, [[0, 1, 2], [1, 3, 2], [1, 2, 4]])
    with pytest.raises(MeshError, match="outside"):
        validate(nodes[:3], [[0, 1, 5]])
    with pytest.raises(MeshError, match="non-finite"):
        validate(np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]]), [[0, 1, 2]])


def test_orientation_is_made_consistent():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    mesh = validate(nodes, [[0, 1, 2], [1, 2, 3]])     # second triangle walks 1-2 the same way
    assert np.allclose(mesh.normals, [0, 0, 1])


def test_meshio_import_of_an_stl_merges_duplicated_vertices(tmp_path):
    meshio = pytest.importorskip("meshio")
    src = planform([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [3])
    # STL stores every triangle with its own three vertices
    pts = src.nodes[src.triangles].reshape(-1, 3)
    tris = np.arange(len(pts)).reshape(-1, 3)
    path = tmp_path / "wing.stl"
    meshio.write(path, meshio.Mesh(pts, [("triangle", tris)]), binary=False)
    mesh = read_mesh(path)
    assert mesh.n_nodes == src.n_nodes and mesh.n_elements == src.n_elements
    # the same points (STL stores float32: 1e-7) and each facet the source triangle, in order
    key = (lambda a: sorted(map(tuple, np.round(a, 6).tolist())))
    assert key(mesh.nodes) == key(src.nodes)
    for got, want in zip(mesh.nodes[mesh.triangles], src.nodes[src.triangles]):
        assert key(got) == key(want)
    assert mesh.areas.sum() == pytest.approx(0.5, rel=1e-6)
    with pytest.raises(MeshError, match="not found"):
        read_mesh(tmp_path / "missing.obj")


def test_selectors():
    mesh = planform([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]], [4, 4])
    known = dict(mesh.node_sets)
    assert len(select(mesh, "c", {"nearest": [1.1, -0.1, 0]}, known)) == 1
    le = select(mesh, "l", {"line": [[0, 0, 0], [0, 2, 0]]}, known)
    assert np.array_equal(le, mesh.node_sets["leading_edge"])
    box = select(mesh, "b", {"box": [[-1, -1, -1], [0.3, 0.6, 1]]}, known)
    assert set(box) <= set(np.flatnonzero((mesh.nodes[:, 0] <= 0.3) & (mesh.nodes[:, 1] <= 0.6)))
    assert np.array_equal(select(mesh, "r", {"boundary": True}, known), mesh.boundary_nodes)
    assert list(select(mesh, "n", {"nodes": [3, 1, 3]}, known)) == [1, 3]
    path = select(mesh, "p", {"path": [[0, 0, 0], [1, 0, 0]]}, known)     # the root chord
    assert np.array_equal(path, mesh.node_sets["root"])
    both = select(mesh, "u", {"union": ["root", "tip"]}, known)
    assert len(both) == 10
    with pytest.raises(MeshError, match="selects no node"):
        select(mesh, "far", {"line": [[5, 5, 5], [6, 6, 6]]}, known)
    with pytest.raises(MeshError, match="does not exist"):
        select(mesh, "bad", {"nodes": [999]}, known)


# ----------------------------------------------------------------------------- file numbering
# A 2 x 1 strip of unit squares, its vertices listed in a deliberately unsorted order so
# that a reader that sorts or merges by coordinate would renumber them.
STRIP = np.array([[2, 1, 0], [0, 0, 0], [1, 1, 0], [2, 0, 0], [0, 1, 0], [1, 0, 0]], float)
STRIP_TRIS = np.array([[1, 5, 2], [1, 2, 4], [5, 3, 0], [5, 0, 2]])
STRIP_QUADS = np.array([[1, 5, 2, 4], [5, 3, 0, 2]])


def _write(meshio, path, points, cells, **kw):
    meshio.write(path, meshio.Mesh(points, cells), **kw)
    return path


@pytest.mark.parametrize("suffix, kw", [(".obj", {}), (".vtu", {}), (".ply", {}),
                                        (".msh", {"file_format": "gmsh22", "binary": False})])
def test_mesh_files_keep_the_file_vertex_numbering(tmp_path, suffix, kw):
    meshio = pytest.importorskip("meshio")
    path = _write(meshio, tmp_path / f"strip{suffix}", STRIP, [("triangle", STRIP_TRIS)], **kw)
    mesh = read_mesh(path)
    np.testing.assert_array_equal(mesh.nodes, STRIP)                 # same coordinates, same order
    # the same triangles, each the file's node triple (orientation may be flipped)
    assert [sorted(t) for t in mesh.triangles.tolist()] == [sorted(t) for t in STRIP_TRIS.tolist()]
    # a nodes set names the file's vertices: node 0 is the first vertex, at (2, 1, 0)
    np.testing.assert_array_equal(mesh.nodes[select(mesh, "n", {"nodes": [0, 3]}, {})], STRIP[[0, 3]])


def test_an_obj_file_is_read_by_its_own_one_based_numbering(tmp_path):
    f = tmp_path / "strip.obj"
    f.write_text("\ufeff# exported by hand\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in STRIP)
                 + "vt 0 0\nf 2/1 6/1 3/1 5/1\nf -4 -3 -6 -1\n")   # slashes, negative (relative) indices
    mesh = read_mesh(f)
    np.testing.assert_array_equal(mesh.nodes, STRIP)
    assert mesh.n_elements == 4 and mesh.areas.sum() == pytest.approx(2.0)
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n")
    with pytest.raises(MeshError, match=r"line 4: face 1 refers to vertex 4, but the file defines vertices 1\.\.3"):
        read_mesh(f)
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"vertex 4 is not used by any triangle.*count from 1"):
        read_mesh(f)
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"vertex 3 has a non-finite coordinate"):
        read_mesh(f)
    f.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n\xff\xfe")
    with pytest.raises(MeshError, match="not UTF-8"):
        read_mesh(f)


def test_stl_numbering_is_first_appearance_of_the_merged_vertices(tmp_path):
    meshio = pytest.importorskip("meshio")
    pts = STRIP[STRIP_TRIS].reshape(-1, 3)                        # three own vertices per facet
    path = _write(meshio, tmp_path / "strip.stl", pts, [("triangle", np.arange(12).reshape(-1, 3))], binary=False)
    mesh = read_mesh(path)
    # distinct vertices in facet order: 1, 5, 2, 4, 3, 0 of STRIP
    np.testing.assert_array_equal(mesh.nodes, STRIP[[1, 5, 2, 4, 3, 0]])
    assert [sorted(t) for t in mesh.triangles.tolist()] == [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 2, 5]]


@pytest.mark.parametrize("suffix", [".obj", ".vtu", ".msh"])
def test_quads_of_a_mixed_file_are_split_not_dropped(tmp_path, suffix):
    meshio = pytest.importorskip("meshio")
    kw = {"file_format": "gmsh22", "binary": False} if suffix == ".msh" else {}
    path = _write(meshio, tmp_path / f"mixed{suffix}", STRIP,
                  [("triangle", STRIP_TRIS[:2]), ("quad", STRIP_QUADS[1:])], **kw)
    mesh = read_mesh(path)
    assert mesh.n_elements == 4 and mesh.areas.sum() == pytest.approx(2.0)      # nothing dropped
    # the quad a b c d -> a b c, a c d (fan from its first vertex)
    assert [sorted(t) for t in mesh.triangles.tolist()[2:]] == [[0, 3, 5], [0, 2, 5]]
    np.testing.assert_array_equal(mesh.nodes, STRIP)


def test_mesh_file_errors_name_the_file_numbering(tmp_path):
    meshio = pytest.importorskip("meshio")
    twin = np.vstack([STRIP, STRIP[2]])                               # node 6 sits on node 2
    tris = np.vstack([STRIP_TRIS[:3], [[6, 0, 5]]])
    path = _write(meshio, tmp_path / "twin.vtu", twin, [("triangle", tris)])
    with pytest.raises(MeshError, match=r"node 2 and node 6 are at the same point.*numbering from 0"):
        read_mesh(path)
    bad = np.vstack([STRIP, [[3, 0, 0]]])                            # node 6 in line with nodes 3 and 5
    path = _write(meshio, tmp_path / "line.vtu", bad, [("triangle", np.vstack([STRIP_TRIS, [[3, 6, 5]]]))])
    with pytest.raises(MeshError, match=r"cell 4 \(node 3, node 6, node 5\) has zero area"):
        read_mesh(path)
    nan = STRIP.copy()
    nan[3, 1] = np.nan
    path = _write(meshio, tmp_path / "nan.vtu", nan, [("triangle", STRIP_TRIS)])
    with pytest.raises(MeshError, match=r"node 3 has a non-finite coordinate \[2.0, nan, 0.0\]"):
        read_mesh(path)
    path = _write(meshio, tmp_path / "tet.vtu", STRIP[:4], [("tetra", np.array([[0, 1, 2, 3]]))])
    with pytest.raises(MeshError, match="tetra cells"):
        read_mesh(path)
