"""The gmsh backend keeps every input facet (issue 19): coplanar facets of one marker stay apart.

Adjacent coplanar facets with the same marker form one planar group in the gmsh
backend; the group may be remeshed (by Gmsh, Triangle or MMG2D), but every input
facet must still be the union of output boundary triangles with its marker, as
TetGen keeps it: no output triangle may straddle the edge between two facets of a
group.  The box here has each face split into coplanar facets of the face's marker:
an L and a square, a ring with a hole and the square that fills it, two strips,
four quadrants, two triangles along a diagonal, and one whole face.  In Gmsh's
remesh the curve between the L and its square (or the ring and its square) is
bent at a corner no third surface reaches: it must keep its corners and still be
split to the size.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from _shapes import enclosed_volume

import tetpipe as tp
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._triangulate import triangulate_plc
from tetpipe.backends import gmsh as gb

pytestmark = [
    pytest.mark.skipif(not gb.available(), reason="gmsh is not installed"),
    pytest.mark.filterwarnings("ignore::tetpipe.recommendations.GeometryWarning"),
]

#: lattice cells along each side of the box, and the box's sides (dyadic: exact areas)
N = 4
SIDES = np.array([2.0, 1.5, 1.0])

#: face -> (fixed axis, at 0 or N, u axis, v axis) with u x v the outward normal
FACES = {
    "x0": (0, 0, 2, 1),
    "x1": (0, N, 1, 2),
    "y0": (1, 0, 0, 2),
    "y1": (1, N, 2, 0),
    "z0": (2, 0, 1, 0),
    "z1": (2, N, 0, 1),
}
SQUARE = [(0, 0), (4, 0), (4, 4), (0, 4)]
INNER = [(1, 1), (3, 1), (3, 3), (1, 3)]
#: face -> its facets, each a list of polygons (corners in (u, v), counter-clockwise) and an
#: optional hole point (u, v) inside the facet's plane
SPLITS = {
    "z1": [([[(0, 0), (4, 0), (4, 2), (2, 2), (2, 4), (0, 4)]], None), ([[(2, 2), (4, 2), (4, 4), (2, 4)]], None)],
    "z0": [([SQUARE, INNER], (2, 2)), ([INNER], None)],  # a ring with a hole, and the square in it
    "x0": [([[(0, 0), (4, 0), (4, 1), (0, 1)]], None), ([[(0, 1), (4, 1), (4, 4), (0, 4)]], None)],
    "x1": [([[(i, j), (i + 2, j), (i + 2, j + 2), (i, j + 2)]], None) for i in (0, 2) for j in (0, 2)],
    "y0": [([[(0, 0), (4, 0), (4, 4)]], None), ([[(0, 0), (4, 4), (0, 4)]], None)],
    "y1": [([SQUARE], None)],
}
MODES = ("remesh", "triangle", "mmg", "keep")
#: below the lattice spacing (0.25 .. 0.5): every group remeshed; above the box: nothing asks for smaller
SIZES = {"fine": 0.12, "coarse": 4.0}


def _lattice(face: str, u: int, v: int) -> tuple[int, int, int]:
    axis, at, ua, va = FACES[face]
    ijk = [0, 0, 0]
    ijk[axis], ijk[ua], ijk[va] = at, u, v
    return tuple(ijk)


def _densify(corners: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Every lattice point along the polygon's sides (axis-parallel or diagonal): the facets conform."""
    out = []
    for (u0, v0), (u1, v1) in zip(corners, corners[1:] + corners[:1]):
        n = max(abs(u1 - u0), abs(v1 - v0))
        out += [(u0 + (u1 - u0) * k // n, v0 + (v1 - v0) * k // n) for k in range(n)]
    return out


@functools.cache
def split_box() -> tp.PLC:
    """The box [0, 2] x [0, 1.5] x [0, 1], each face (marker 1..6) split into coplanar facets."""
    ids: dict[tuple[int, int, int], int] = {}
    facets, markers, facet_holes = [], [], []
    for m, (face, split) in enumerate(SPLITS.items(), start=1):
        for polys, hole in split:
            facets.append([[ids.setdefault(_lattice(face, u, v), len(ids)) for u, v in _densify(p)] for p in polys])
            markers.append(m)
            if hole is not None:
                facet_holes.append((len(facets) - 1, np.array(_lattice(face, *hole)) * SIDES / N))
    points = np.array(sorted(ids, key=ids.get), float) * SIDES / N
    return tp.PLC.from_facets(points, facets, np.array(markers), facet_holes=facet_holes, name="split-box")


@functools.cache
def split_box_triangles() -> tp.PLC:
    """The same box with every triangle of its facets a facet of its own (the face's marker)."""
    plc = split_box()
    tris, tri_facet = triangulate_plc(plc)
    return tp.PLC.from_triangles(plc.points, tris, plc.facet_markers[tri_facet], name="split-box-triangles")


@functools.cache
def split_box_markers() -> tp.PLC:
    """The same box with a marker per facet: coplanar neighbours in different groups (Gmsh's curve
    between two of them is bent at the L's inner corner and around the ring's hole)."""
    plc = split_box()
    return dataclasses.replace(plc, facet_markers=np.arange(1, plc.n_facets + 1, dtype=np.int32))


INPUTS = {"facets": split_box, "triangles": split_box_triangles, "markers": split_box_markers}


def _areas(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _facet_of_faces(mesh: tp.TetMesh, plc: tp.PLC) -> tuple[np.ndarray, dict[int, int]]:
    """The input facet under each output boundary triangle's centroid, and the triangles that
    straddle a facet's edge (a corner off the closure of that facet), counted per facet."""
    tris, tri_facet = triangulate_plc(plc)
    points = plc.points
    tol = 1e-12 * float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    fp = mesh.points[mesh.faces]
    d, under, _ = TriangleLocator(points, tris).query(fp.mean(axis=1))
    assert d.max() <= tol
    facet = tri_facet[under]
    straddle = {}
    for f in range(plc.n_facets):
        sel = facet == f
        if sel.any():
            dv, _, _ = TriangleLocator(points, tris[tri_facet == f]).query(fp[sel].reshape(-1, 3))
            if dv.max() > tol:
                straddle[f] = int((dv.reshape(-1, 3).max(axis=1) > tol).sum())
    return facet, straddle


def check_facets_kept(mesh: tp.TetMesh, plc: tp.PLC) -> None:
    """The mesh volume is the input's to 1e-12; every output boundary triangle lies in the closure of
    one input facet (none straddles a facet's edge) and carries its marker; the triangles in each
    facet cover its area to 1e-12."""
    tris, tri_facet = triangulate_plc(plc)
    assert mesh.volume() == pytest.approx(enclosed_volume(plc.points, tris), rel=1e-12, abs=0)
    facet, straddle = _facet_of_faces(mesh, plc)
    np.testing.assert_array_equal(mesh.face_markers, plc.facet_markers[facet])
    assert not straddle, f"output triangles cross input facet edges (facet: triangles): {straddle}"
    covered = np.bincount(facet, weights=_areas(mesh.points, mesh.faces), minlength=plc.n_facets)
    wanted = np.bincount(tri_facet, weights=_areas(plc.points, tris), minlength=plc.n_facets)
    np.testing.assert_allclose(covered, wanted, rtol=1e-12, atol=0)


def test_the_split_box_is_what_it_says():
    plc = split_box()
    assert plc.n_facets == 13 and sorted(set(plc.facet_markers.tolist())) == [1, 2, 3, 4, 5, 6]
    tris, tri_facet = triangulate_plc(plc)
    assert enclosed_volume(plc.points, tris) == pytest.approx(float(np.prod(SIDES)), rel=1e-15)
    wanted = np.bincount(tri_facet, weights=_areas(plc.points, tris))
    assert wanted[2] == pytest.approx(SIDES[0] * SIDES[1] * 12 / 16, rel=1e-15)  # the ring around its hole


@pytest.mark.skipif("tetgen" not in tp.backends.available(), reason="the TetGen program is not installed")
@pytest.mark.parametrize("name", sorted(INPUTS))
def test_tetgen_keeps_every_facet(name):
    plc = INPUTS[name]()
    check_facets_kept(tp.tetrahedralize(plc, backend="tetgen", max_volume=0.01), plc)


#: keep meshes the input triangles whatever the size (and HXT fills the coarse box at 0.12 in ~8 s)
CASES = [(m, s) for m in MODES for s in sorted(SIZES) if not (m == "keep" and s == "fine")]


@pytest.mark.parametrize("name", sorted(INPUTS))
@pytest.mark.parametrize(("surface", "size"), CASES)
def test_gmsh_keeps_every_facet(surface, size, name):
    if surface in gb.OWN_SURFACES:
        pytest.importorskip({"triangle": "triangle", "mmg": "mmgpy"}[surface])
    plc = INPUTS[name]()
    mesh = tp.tetrahedralize(plc, backend="gmsh", surface=surface, mesh_size=SIZES[size], num_threads=1, isolate=False)
    mesh.validate()
    check_facets_kept(mesh, plc)
    if surface == "remesh" and size == "coarse" and name == "triangles":
        assert mesh.info["n_surfaces_remeshed"] == 0  # every facet one triangle below the size: kept
    if size == "fine" and surface != "keep":
        assert len(mesh.faces) > 4 * len(triangulate_plc(plc)[0])  # remeshed, not kept
        # the edges between the L and its square (a bent curve in Gmsh) are split to the size
        on = (mesh.points[:, 2] == 1.0) & (mesh.points[:, 0] >= 1.0) & (mesh.points[:, 1] >= 0.75)
        lens = []
        for a, b in ((0, 1), (1, 2), (2, 0)):
            u, v = mesh.points[mesh.faces[:, a]], mesh.points[mesh.faces[:, b]]
            corner = (u[:, 0] == 1.0) & (v[:, 0] == 1.0) | (u[:, 1] == 0.75) & (v[:, 1] == 0.75)
            sel = on[mesh.faces[:, a]] & on[mesh.faces[:, b]] & corner
            lens.append(np.linalg.norm(u[sel] - v[sel], axis=1))
        lens = np.concatenate(lens)
        assert len(lens) and lens.max() <= 1.05 * SIZES["fine"]


@pytest.mark.parametrize("surface", ["remesh", "triangle"])
def test_exact_boundary_false_remeshes_a_group_across_its_facets(surface):
    if surface == "triangle":
        pytest.importorskip("triangle")
    plc = split_box()
    kw = dict(backend="gmsh", surface=surface, mesh_size=SIZES["fine"], num_threads=1, isolate=False)
    mesh = tp.tetrahedralize(plc, exact_boundary=False, **kw)
    tris, _ = triangulate_plc(plc)
    assert mesh.volume() == pytest.approx(enclosed_volume(plc.points, tris), rel=1e-12, abs=0)
    assert mesh.info["options"]["exact_boundary"] is False
    facet, straddle = _facet_of_faces(mesh, plc)
    np.testing.assert_array_equal(mesh.face_markers, plc.facet_markers[facet])  # one marker per group
    assert straddle  # the facets' common edges are not kept
    assert tp.tetrahedralize(plc, **kw).info["options"]["exact_boundary"] is True
