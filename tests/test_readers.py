"""Surface readers for files as they are (issue 19): known answers on generated files."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

import tetpipe as tp
from tetpipe.errors import GeometryError, IntersectionError, OpenSurfaceError
from tetpipe.geometry.surface import defects
from tetpipe.io import Surface, read_surface

CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"

#: the unit cube as 8 corners and 6 outward quads
CORNERS = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
QUADS = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])


def _closed_ok(s: Surface, n_points: int, volume: float) -> None:
    assert len(s.points) == n_points
    assert defects(s.points, s.faces) == []
    p = s.points[s.faces]
    assert np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6 == pytest.approx(volume, rel=1e-12)


def test_obj_seams_quads_groups_and_negative_indices(tmp_path):
    # every face has its own copy of its corners, as texture seams make them (f v/vt/vn)
    lines = ["# cube split at every edge", "mtllib x.mtl"]
    for k, q in enumerate(QUADS):
        lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in CORNERS[q]]
        lines += [f"vt 0.{k} 0.{k}", "vn 0 0 1", "g bottom" if k < 2 else "o sides"]
        # first faces with absolute v/vt/vn, the rest with negative (relative) indices
        if k % 2:
            lines.append("f " + " ".join(f"{-4 + j}/-1/-1" for j in range(4)))
        else:
            lines.append("f " + " ".join(f"{4 * k + j + 1}/{k + 1}/{k + 1}" for j in range(4)))
    path = tmp_path / "cube.obj"
    path.write_text("\n".join(lines) + "\n")
    s = read_surface(path)
    _closed_ok(s, 8, 1.0)
    assert len(s.faces) == 12 and s.group_names == ["bottom", "sides"]
    assert np.bincount(s.groups).tolist() == [4, 8] and s.markers.min() == 1
    part = tp.geometry.from_surface(path)
    assert part.name == "cube" and part.volume == pytest.approx(1.0)


def test_obj_ngon_nonconvex(tmp_path):
    # an L-shaped prism: two non-convex hexagons and six quads
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2.0]])
    pts = np.concatenate([np.c_[L, np.zeros(6)], np.c_[L, np.ones(6)]])
    faces = [list(range(5, -1, -1)), list(range(6, 12))] + [[i, (i + 1) % 6, (i + 1) % 6 + 6, i + 6] for i in range(6)]
    path = tmp_path / "ell.obj"
    path.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in pts)
        + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces)
    )
    s = read_surface(path)
    _closed_ok(s, 12, 3.0)
    assert len(s.faces) == 2 * 4 + 6 * 2 and set(np.bincount(s.polygon).tolist()) == {4, 2}


def _tri_cube() -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([QUADS[:, [0, 1, 2]], QUADS[:, [0, 2, 3]]])
    return CORNERS, t


def test_stl_ascii_solids_as_groups(tmp_path):
    pts, tri = _tri_cube()
    body = []
    for name, rows in (("top side", tri[::2]), ("rest", tri[1::2])):
        body.append(f"solid {name}")
        for t in rows:
            body += ["  facet normal 0 0 0", "    outer loop"]
            body += [f"      vertex {x:.17g} {y:.17g} {z:.17g}" for x, y, z in pts[t]]
            body += ["    endloop", "  endfacet"]
        body.append(f"endsolid {name}")
    path = tmp_path / "cube.stl"
    path.write_text("\n".join(body) + "\n")
    s = read_surface(path)
    _closed_ok(s, 8, 1.0)
    assert s.group_names == ["top side", "rest"] and np.bincount(s.groups).tolist() == [6, 6]


def test_stl_binary(tmp_path):
    pts, tri = _tri_cube()
    data = b"binary cube".ljust(80, b"\0") + struct.pack("<I", len(tri))
    for t in tri:
        data += struct.pack("<12fH", 0, 0, 0, *pts[t].reshape(-1), 0)
    path = tmp_path / "cube.stl"
    path.write_bytes(data)
    s = read_surface(path)
    _closed_ok(s, 8, 1.0)
    assert s.group_names == ["binary cube"]


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_with_quads_and_extra_properties(tmp_path, fmt):
    head = ["ply", f"format {fmt} 1.0", "element vertex 8", "property double x", "property double y",
            "property double z", "property uchar red", "element face 6",
            "property list uchar int vertex_indices", "end_header"]  # fmt: skip
    path = tmp_path / "cube.ply"
    if fmt == "ascii":
        rows = [f"{x} {y} {z} 255" for x, y, z in CORNERS] + ["4 " + " ".join(map(str, q)) for q in QUADS]
        path.write_text("\n".join(head + rows) + "\n")
    else:
        bo = "<" if "little" in fmt else ">"
        data = ("\n".join(head) + "\n").encode()
        data += b"".join(struct.pack(bo + "dddB", *p, 255) for p in CORNERS)
        data += b"".join(struct.pack(bo + "B4i", 4, *q) for q in QUADS)
        path.write_bytes(data)
    s = read_surface(path)
    _closed_ok(s, 8, 1.0)


@pytest.mark.parametrize("kw", ["OFF", "COFF", "NOFF"])
def test_off_polygons(tmp_path, kw):
    extra = {"OFF": "", "COFF": " 1 0 0 1", "NOFF": " 0 0 1"}[kw]
    rows = [kw, "# a comment", "8 6 12"] + [f"{x} {y} {z}{extra}" for x, y, z in CORNERS]
    rows += ["4 " + " ".join(map(str, q)) + " 0.5 0.5 0.5" for q in QUADS]
    path = tmp_path / "cube.off"
    path.write_text("\n".join(rows) + "\n")
    s = read_surface(path)
    _closed_ok(s, 8, 1.0)
    assert tp.geometry.from_surface(path).volume == pytest.approx(1.0)


def test_open_surface_names_the_defect(tmp_path):
    path = tmp_path / "lidless.off"
    path.write_text("OFF\n8 5 0\n" + "".join(f"{x} {y} {z}\n" for x, y, z in CORNERS)
                    + "".join("4 " + " ".join(map(str, q)) + "\n" for q in QUADS[1:]))  # fmt: skip
    with pytest.raises(
        OpenSurfaceError,
        match=r"lidless: the surface is not closed: 4 boundary edges .* at \(0\.0, 0\.0, 0\.0\).*repair=True",
    ):
        tp.geometry.from_surface(path)


def test_self_intersecting_surface_names_the_defect(tmp_path):
    # two unit cubes overlapping in one file: closed, manifold, intersecting
    pts = np.concatenate([CORNERS, CORNERS + 0.5])
    faces = np.concatenate([QUADS, QUADS + 8])
    path = tmp_path / "two.obj"
    path.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in pts)
        + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces)
    )
    with pytest.raises(IntersectionError, match=r"two: the surface intersects itself: \d+ triangle pairs .* near \("):
        tp.geometry.from_surface(path)


def test_unreadable(tmp_path):
    p = tmp_path / "x.off"
    p.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(GeometryError, match="expected 3 vertex and 1 face lines"):
        read_surface(p)
    with pytest.raises(GeometryError, match="unknown surface format"):
        read_surface(tmp_path / "x.3ds" if (tmp_path / "x.3ds").write_text("") == 0 else p)


SEAMED = ["bunny", "fish_low_resolution", "skull_low_resolution", "spot_low_resolution", "cube"]


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"the shared corpus is not at {CORPUS} (a user's own clone)")
@pytest.mark.parametrize("name", SEAMED)
def test_corpus_seam_split_files_are_closed(name):
    s = read_surface(CORPUS / f"{name}.obj")
    assert defects(s.points, s.faces) == []


def _write_obj(path: Path, pts: np.ndarray, faces: np.ndarray) -> None:
    path.write_text(
        "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in pts.tolist())
        + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces.tolist())
    )


@pytest.mark.parametrize("inner", ["apart", "region", "hole"])
def test_several_bodies_become_an_assembly(tmp_path, inner):
    small = 0.25 + 0.5 * CORNERS
    second = {"apart": CORNERS + [3, 0, 0], "region": small, "hole": small}[inner]
    quads2 = QUADS[:, ::-1] if inner == "hole" else QUADS  # inward: a cavity
    path = tmp_path / "two.obj"
    _write_obj(path, np.concatenate([CORNERS, second]), np.concatenate([QUADS, quads2 + 8]))
    asm = tp.geometry.from_surface(path)
    assert isinstance(asm, tp.Assembly) and len(asm.parts) == 2
    holes = [p.hole for p in asm.parts]
    assert holes.count(True) == (inner == "hole")
    plc = asm.to_plc()
    if tp.backends.available() and "tetgen" in tp.backends.available():
        mesh = tp.tetrahedralize(plc, backend="tetgen")
        want = {"apart": 2.0, "region": 1.0, "hole": 1.0 - 0.125}[inner]
        assert mesh.volume() == pytest.approx(want, rel=1e-12)
        if inner == "region":
            assert len(np.unique(mesh.tet_regions)) == 2
