"""The TetGen file formats: round trips, hand-written files, malformed files."""

from __future__ import annotations

import numpy as np
import pytest
from _shapes import box, nested_boxes

import tetpipe as tp
from tetpipe import poly
from tetpipe.errors import PolyFormatError

FRAME_POLY = """\
# A square frame: a 4 x 4 x 1 slab with a 2 x 2 hole through it.
# Written by hand in the style of the TetGen manual: 1-based, comments, blank lines.

16 3 0 0   # nodes
 1 0 0 0
 2 4 0 0
 3 4 4 0
 4 0 4 0
 5 1 1 0
 6 3 1 0
 7 3 3 0
 8 1 3 0
 9 0 0 1
10 4 0 1
11 4 4 1
12 0 4 1
13 1 1 1
14 3 1 1
15 3 3 1
16 1 3 1

10 1   # facets, with boundary markers
2 1 5        # bottom: outline + inner square, one facet hole
4 1 2 3 4
4 5 6 7 8
1 2 2 0      # the facet-hole point (inside the inner square)
2 1 6        # top
4 9 10 11 12
4 13 14 15 16
1 2 2 1
1 0 1
4 1 2 10 9
1 0 1
4 2 3 11 10
1 0 1
4 3 4 12 11
1 0 1
4 4 1 9 12
1 0 2
4 5 6 14 13
1 0 2
4 6 7 15 14
1 0 2
4 7 8 16 15
1 0 2
4 8 5 13 16

0        # no volume holes
1        # one region
1 0.5 0.5 0.5 7 -1
"""


def test_roundtrip_is_exact_and_input_unchanged(tmp_path):
    rng = np.random.default_rng(0)
    plc = nested_boxes(hole=True, regions=True)
    pts = plc.points + rng.normal(scale=1e-3, size=plc.points.shape)  # non-round floats
    plc = plc.replace(points=pts, point_markers=np.arange(len(pts)), facet_markers=np.arange(12) - 5)
    before = {k: np.array(getattr(plc, k)) for k in ("points", "polygon_vertices", "regions", "holes")}
    for first in (0, 1):
        path = poly.write_poly(plc, tmp_path / f"p{first}.poly", first_index=first)
        back = poly.read_poly(path)
        assert back.equals(plc)
    for k, v in before.items():
        assert np.array_equal(getattr(plc, k), v)


def test_handwritten_frame_parses_and_meshes(tmp_path):
    path = tmp_path / "frame.poly"
    path.write_text(FRAME_POLY)
    plc = poly.read_poly(path)
    assert plc.n_points == 16 and plc.n_facets == 10 and plc.n_polygons == 12
    assert plc.facet(0)[1].tolist() == [4, 5, 6, 7]  # 1-based in the file, 0-based here
    assert plc.facet_holes.tolist() == [[2.0, 2.0, 0.0], [2.0, 2.0, 1.0]]
    assert plc.facet_hole_facets.tolist() == [0, 1]
    assert plc.regions.tolist() == [[0.5, 0.5, 0.5, 7.0, -1.0]]
    again = poly.read_poly(poly.write_poly(plc, tmp_path / "frame2.poly"))
    assert again.equals(plc)
    mesh = tp.tetrahedralize(plc, backend="tetgen")
    assert mesh.volume() == pytest.approx(12.0, rel=1e-12)
    assert set(mesh.regions.tolist()) == {7}


def test_smesh_roundtrip(tmp_path):
    plc = box(marker=4)
    back = poly.read_smesh(poly.write_smesh(plc, tmp_path / "b.smesh"))
    assert back.equals(plc)


def test_node_count_zero_reads_node_file(tmp_path):
    plc = box()
    poly.write_node(tmp_path / "b.node", plc.points, first_index=1)
    text = poly.write_poly(plc, tmp_path / "full.poly").read_text()
    # replace the node section by "0 3 0 0"
    lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
    body = "\n".join(["0 3 0 0"] + lines[1 + 8 :])
    (tmp_path / "b.poly").write_text(body + "\n")
    assert poly.read_poly(tmp_path / "b.poly").equals(plc)


def _lines(text: str) -> list[str]:
    return text.splitlines()


MALFORMED = {
    # name: (mutation of FRAME_POLY lines, expected line number or None, text in message)
    "truncated": (lambda ls: ls[:30], None, "unexpected end of file"),
    "non_numeric_node": (lambda ls: ls[:5] + [" 2 4 zero 0"] + ls[6:], 6, "number"),
    "short_node_line": (lambda ls: ls[:5] + [" 2 4 0"] + ls[6:], 6, "expected 4 numbers"),
    "node_numbering": (lambda ls: ls[:5] + [" 7 4 0 0"] + ls[6:], 6, "consecutive"),
    "index_out_of_range": (lambda ls: ls[:23] + ["4 1 2 3 99"] + ls[24:], 24, "out of range"),
    "negative_index": (lambda ls: ls[:23] + ["4 1 2 3 -1"] + ls[24:], 24, "out of range"),
    "too_few_corners": (lambda ls: ls[:23] + ["4 1 2 3"] + ls[24:], 24, "declares 4 corners"),
    "wrong_facet_count": (lambda ls: ls[:21] + ["11 1   # facets"] + ls[22:], 48, "facet 11 has no polygon"),
    "wrong_node_count": (lambda ls: ls[:3] + ["17 3 0 0"] + ls[4:], 22, "expected 4 numbers"),
    "bad_marker_flag": (lambda ls: ls[:21] + ["10 7"] + ls[22:], 22, "0 or 1"),
    "bad_dimension": (lambda ls: ls[:3] + ["16 2 0 0"] + ls[4:], 4, "dimension"),
    "negative_count": (lambda ls: ls[:3] + ["-16 3 0 0"] + ls[4:], 4, "non-negative"),
    "float_count": (lambda ls: ls[:3] + ["16.5 3 0 0"] + ls[4:], 4, "integer"),
    "huge_count": (lambda ls: ls[:21] + ["99999999999 1"] + ls[22:], 22, "count"),
    "huge_but_plausible_count": (lambda ls: ls[:21] + ["999999 1"] + ls[22:], 22, "declares 999999 facets"),
    "extra_data": (lambda ls: ls + ["1 2 3"], None, "unexpected data"),
    "region_short": (lambda ls: ls[:-1] + ["1 0.5 0.5"], None, "region"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_poly_names_file_and_line(tmp_path, case):
    mutate, line, text = MALFORMED[case]
    path = tmp_path / f"{case}.poly"
    path.write_text("\n".join(mutate(_lines(FRAME_POLY))) + "\n")
    with pytest.raises(PolyFormatError) as info:
        poly.read_poly(path)
    err = info.value
    assert err.path == str(path)
    assert err.line is not None
    if line is not None:
        assert err.line == line, str(err)
    assert text in str(err), str(err)
    assert str(path) in str(err)


def test_binary_garbage_and_missing_file(tmp_path):
    path = tmp_path / "g.poly"
    path.write_bytes(b"\x00\xff\xfe garbage \x80")
    with pytest.raises(PolyFormatError):
        poly.read_poly(path)
    with pytest.raises(PolyFormatError, match="cannot read"):
        poly.read_poly(tmp_path / "missing.poly")


def test_node_ele_face_roundtrip_and_meshio_reads_them(tmp_path):
    import meshio

    mesh = tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=0.5)
    mesh.save(tmp_path / "m.node")
    back = tp.TetMesh.load(tmp_path / "m.ele")
    for k in ("points", "tets", "tet_regions", "faces", "face_markers"):
        assert np.array_equal(getattr(back, k), getattr(mesh, k)), k
    m = meshio.read(tmp_path / "m.ele", file_format="tetgen")
    assert np.array_equal(m.points, mesh.points)
    assert np.array_equal(m.cells_dict["tetra"], mesh.tets)
    assert np.array_equal(m.cell_data["tetgen:ref"][0].astype(int), mesh.tet_regions)


def test_malformed_ele_and_node(tmp_path):
    poly.write_node(tmp_path / "a.node", np.eye(4, 3))
    (tmp_path / "a.ele").write_text("2 4 0\n0 0 1 2 3\n1 0 1 2\n")
    with pytest.raises(PolyFormatError, match="line 3"):
        poly.read_ele(tmp_path / "a.ele")
    (tmp_path / "b.ele").write_text("1 4 0\n0 0 1 2 9\n")
    with pytest.raises(PolyFormatError, match="outside"):
        poly.read_ele(tmp_path / "b.ele", n_nodes=4)
    (tmp_path / "c.node").write_text("3 3 0 0\n0 0 0 0\n1 1 0 x\n2 0 1 0\n")
    with pytest.raises(PolyFormatError, match="line 3"):
        poly.read_node(tmp_path / "c.node")
    (tmp_path / "d.face").write_text("1 1\n0 0 1\n")
    with pytest.raises(PolyFormatError, match="line 2"):
        poly.read_face(tmp_path / "d.face")


def test_large_ele_fast_path_matches(tmp_path):
    rng = np.random.default_rng(1)
    tets = rng.integers(0, 1000, size=(20000, 4))
    attr = rng.integers(-3, 4, size=20000)
    poly.write_ele(tmp_path / "x.ele", tets, attributes=attr, first_index=1)
    with open(tmp_path / "x.ele", "a") as fh:
        fh.write("# Generated by tetgen -pq x.poly\n")
    back = poly.read_ele(tmp_path / "x.ele", node_base=1, n_nodes=1000)
    assert np.array_equal(back.cells, tets)
    assert np.array_equal(back.attributes[:, 0], attr)
    assert back.first_index == 1


def test_plc_storage_is_flat_for_a_million_triangles():
    n = 1_000_000
    tri = np.arange(3 * n, dtype=np.int64).reshape(n, 3) % 1000
    plc = tp.PLC.from_triangles(np.zeros((1000, 3)), tri)
    assert plc.n_facets == n
    assert all(isinstance(getattr(plc, k), np.ndarray) for k in ("polygon_vertices", "polygon_offsets", "facet_offsets"))
    rows, ids = plc.polygons_of_size(3)
    assert np.array_equal(rows, tri)
