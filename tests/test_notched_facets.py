"""Facets with two straight runs on one line, and loud failure when TetGen loses a region.

A planar face whose straight side is interrupted by a notch (the compressor wheel's
hub cone where a blade enters it) has vertices on one line that no collinear edge
joins.  TetGen's facet triangulation rounds such a vertex onto a segment's line,
drops the segment, and its hole carving then removes the whole facet: the surface
is open and the region is removed as exterior, while TetGen exits normally.
"""

from __future__ import annotations

import numpy as np
import pytest
from _shapes import box, nested_boxes
from conftest import requires_tetgen
from manifold3d import Manifold, Mesh64
from manifold3d import triangulate as mtriangulate

import tetpipe as tp
from tetpipe import validate
from tetpipe._kernels.polygons import plane_basis
from tetpipe.errors import BackendError
from tetpipe.geometry import Assembly, Part
from tetpipe.geometry import _plcbuild as pb

#: one face of the compressor wheel's hub cone under manifold3d 4.0 (a blade cuts the
#: notch 3-4-5; vertices 2, 3, 5, 6 lie on one line): TetGen meshed none of it
NOTCHED = np.array(
    [
        [-0.22499999999999998, 0.38971143170299744, -1.0],
        [-0.29999999999999993, 0.5196152422706632, -0.7],
        [-0.22961005941905385, 0.5543277195067721, -0.7],
        [-0.19938897841981695, 0.48136757588883844, -0.8579429807685285],
        [-0.23699598580829825, 0.4179571744928502, -0.9385914683727807],
        [-0.17876165192259974, 0.43156880450375873, -0.9657465842312372],
        [-0.1722075445642904, 0.415745789630079, -1.0],
    ]
)


def _pyramid(base: np.ndarray, height: float = 0.1) -> Manifold:
    """A pyramid on the planar polygon `base` (outward counter-clockwise), apex inside."""
    area = 0.5 * np.sum(np.cross(base, np.roll(base, -1, axis=0)), axis=0)
    n = area / np.linalg.norm(area)
    e1, e2 = plane_basis(n)
    uv = np.ascontiguousarray(np.c_[base @ e1, base @ e2])
    bottom = np.asarray(mtriangulate([uv]), np.int64)
    k = len(base)
    pts = np.vstack([base, base.mean(axis=0) - height * n])
    sides = np.array([[k, (i + 1) % k, i] for i in range(k)])
    tris = np.vstack([bottom, sides])
    p = pts[tris]
    if np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() < 0:
        tris = tris[:, ::-1]
    return Manifold(Mesh64(vert_properties=np.ascontiguousarray(pts), tri_verts=np.ascontiguousarray(tris, np.uint64)))


def _square_loop(notch: bool) -> tuple[np.ndarray, list[np.ndarray]]:
    """A unit square in z = 0 with two extra vertices on its bottom side, notched or not."""
    if notch:  # (0,0) (0.3,0) up to (0.5,0.2) down to (0.7,0) (1,0) ...
        q = [[0, 0], [0.3, 0], [0.5, 0.2], [0.7, 0], [1, 0], [1, 1], [0, 1]]
    else:
        q = [[0, 0], [0.3, 0], [0.7, 0], [1, 0], [1, 1], [0, 1]]
    pts = np.c_[np.asarray(q, float), np.zeros(len(q))]
    return pts, [np.arange(len(q))]


@pytest.mark.parametrize("notch", [False, True])
def test_two_runs_on_one_line_are_found(notch):
    pts, loops = _square_loop(notch)
    assert pb._fragile(pts, [loops], 1e-12).tolist() == [notch]
    new, got = pb.split_fragile_facets(pts, [loops], [np.array([0.0, 0.0, 1.0])], 1e-12)
    got = got[0]
    if not notch:
        assert got is None and len(new) == 0
        return
    # triangles covering the face exactly: same area, every vertex used, turning like the face;
    # added points inside the face, in its plane; no sliver (ear clipping made 11-degree ones)
    allp = np.vstack([pts, new])
    assert np.all(new[:, 2] == 0.0)
    a = [0.5 * np.cross(allp[t[1]] - allp[t[0]], allp[t[2]] - allp[t[0]])[2] for t in got]
    assert min(a) > 0 and sum(a) == pytest.approx(1.0 - 0.5 * 0.4 * 0.2)
    assert set(np.concatenate(got).tolist()) == set(range(len(allp)))
    tri = allp[np.array(got)]
    ang = [
        np.degrees(np.arccos(np.clip(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v), -1, 1)))
        for t in tri
        for k in range(3)
        for u, v in [(t[(k + 1) % 3] - t[k], t[(k + 2) % 3] - t[k])]
    ]
    assert min(ang) >= pb.FRAGILE_MIN_ANGLE, min(ang)


def test_a_hole_off_the_outer_lines_is_not_fragile():
    q = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    h = np.array([[0.4, 0.4], [0.4, 0.6], [0.6, 0.6], [0.6, 0.4]], float)
    pts = np.c_[np.vstack([q, h]), np.zeros(8)]
    loops = [np.arange(4), np.arange(4, 8)]
    assert not pb._fragile(pts, [loops], 1e-12)[0]
    # a second square hole in line with the first: two runs on y = 0.4 (and on y = 0.6)
    h2 = h + [0.3, 0.0]
    h[:, 0] -= 0.2
    pts2 = np.c_[np.vstack([q, h, h2]), np.zeros(12)]
    assert pb._fragile(pts2, [[np.arange(4), np.arange(4, 8), np.arange(8, 12)]], 1e-12)[0]


@requires_tetgen
def test_notched_facet_meshes_to_its_volume():
    """Failed (TetGen wrote no mesh) before notched facets went to TetGen as triangles."""
    solid = _pyramid(NOTCHED)
    asm = Assembly([Part("notched", solid, 1, 1)], name="notched")
    plc = asm.to_plc()
    # the notched face became triangles, the sides stayed single facets
    assert plc.n_facets == (len(NOTCHED) - 2) + len(NOTCHED)
    mesh = tp.tetrahedralize(plc, backend="tetgen")
    assert mesh.region_volumes() == {1: pytest.approx(solid.volume(), rel=1e-9)}


@requires_tetgen
def test_notched_facet_next_to_a_box_keeps_both_regions():
    cube = Manifold.cube([0.2, 0.2, 0.2]).translate([0.3, 0.3, -1.2])
    asm = Assembly([Part("notched", _pyramid(NOTCHED), 1, 1), Part("box", cube, 2, 2)], name="pair")
    mesh = tp.tetrahedralize(asm, backend="tetgen")
    assert mesh.region_volumes() == {
        1: pytest.approx(asm.parts[0].solid.volume(), rel=1e-9),
        2: pytest.approx(0.008, rel=1e-9),
    }


@requires_tetgen
def test_a_region_lost_by_tetgen_raises(monkeypatch):
    """Without the triangle split TetGen drops the notched part: an error names it."""
    monkeypatch.setattr(
        pb, "split_fragile_facets", lambda points, loops, normals, tol: (np.zeros((0, 3)), [None] * len(loops))
    )
    cube = Manifold.cube([0.2, 0.2, 0.2]).translate([0.3, 0.3, -1.2])
    asm = Assembly([Part("notched", _pyramid(NOTCHED), 1, 7), Part("box", cube, 2, 2)], name="pair")
    with pytest.raises(BackendError, match=r"no tets in region 7 \(seed 0 at "):
        tp.tetrahedralize(asm, backend="tetgen")


@requires_tetgen
def test_a_seed_in_a_volume_hole_raises():
    plc = nested_boxes(hole=True, regions=True)
    plc = plc.replace(regions=np.vstack([plc.regions, [[2.0, 2.0, 2.5, 5, -1]]]))
    with pytest.raises(BackendError, match=r"no tets in region 5 \(seed 1 at 2, 2, 2.5\)"):
        tp.tetrahedralize(plc, backend="tetgen", check=False)


@requires_tetgen
def test_a_mesh_short_of_the_enclosed_volume_raises():
    plc = box()
    mesh = tp.tetrahedralize(plc, backend="tetgen", max_volume=0.01)
    validate.check_mesh(plc, mesh, "tetgen")  # the whole box: fine
    half = tp.TetMesh(points=mesh.points, tets=mesh.tets[: mesh.n_tets // 2])
    half.info.update(mesh.info)
    with pytest.raises(BackendError, match="differs from the volume 1 enclosed by the PLC"):
        validate.check_mesh(plc, half, "tetgen")
    # with TetGen -c (convex hull) the volume is not checked
    half.info["switches"] = mesh.info["switches"] + "c"
    validate.check_mesh(plc, half, "tetgen")
