"""tetpipe._surfmesh: a PLC surface remeshed plane by plane with Triangle, and the gmsh backend's surface="triangle"."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from _shapes import box, nested_boxes, two_boxes
from _surfgroups import angles, groups_of, one_marker_two_boxes

import tetpipe as tp
from tetpipe._triangulate import triangulate_plc
from tetpipe.errors import BackendError, OptionError

triangle = pytest.importorskip("triangle")
from tetpipe._surfmesh import _check_conforming, remesh_groups  # noqa: E402
from tetpipe.backends import gmsh as gb  # noqa: E402


def edge_counts(t: np.ndarray) -> np.ndarray:
    return np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0, return_counts=True)[1]


@pytest.mark.parametrize("make", [one_marker_two_boxes, lambda: nested_boxes(hole=True, regions=False), box])
def test_groups_keep_their_plane_area_and_conform(make):
    plc = make()
    tris, g, n = groups_of(plc)
    h = 0.15
    pts, t, tg = remesh_groups(plc.points, tris, g, np.full(n, h))
    assert np.array_equal(pts[: len(plc.points)], plc.points)  # the input points first, unchanged
    assert np.array_equal(np.unique(tg), np.arange(n))
    for k in range(n):
        old, new = tris[g == k], t[tg == k]
        # the same plane: every new point on the group's plane to round-off
        a = plc.points[old]
        nrm = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]).sum(axis=0)
        nrm /= np.linalg.norm(nrm)
        assert np.abs((pts[new] - a[0, 0]) @ nrm).max() <= 1e-14
        # the same area, the same orientation
        b = pts[new]
        area_new = np.cross(b[:, 1] - b[:, 0], b[:, 2] - b[:, 0]) @ nrm
        assert np.all(area_new > 0)
        assert area_new.sum() == pytest.approx((np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]) @ nrm).sum(), rel=1e-12)
    # closed and conforming: as many triangles on every edge as before (2, or 3 on the interface's rim)
    assert set(edge_counts(t).tolist()) == set(edge_counts(tris).tolist())
    # Triangle's quality and the size: no angle under 33 deg (the boxes have no small input angle)
    assert angles(pts, t).min() >= 33.0 - 1e-9
    e = np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    mean_edge = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1).mean()
    assert 0.7 * h < mean_edge < 1.3 * h


def test_a_segment_inside_a_group_is_kept():
    """A fin stands on the middle of a square (one group): the line it stands on must survive."""
    pts = np.array(
        [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 1, 0], [1, 1, 0], [0.5, 0, 0.5], [0.5, 1, 0.5]], float
    )
    sq = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]  # the square z = 0, in two halves
    fin = [[1, 4, 7], [1, 7, 6]]  # x = 0.5, standing on the line (1, 4)
    tris = np.array(sq + fin)
    g = np.array([0, 0, 0, 0, 1, 1])
    p, t, tg = remesh_groups(pts, tris, g, np.array([0.1, 0.1]))
    xs = p[t[tg == 0]][..., 0]
    assert not np.any((xs.min(axis=1) < 0.5 - 1e-12) & (xs.max(axis=1) > 0.5 + 1e-12))
    # the line carries the two halves and the fin: 3 triangles on each of its 10 pieces
    e, cnt = np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0, return_counts=True)
    on_line = np.all(np.abs(p[e][..., 0] - 0.5) < 1e-15, axis=1) & np.all(np.abs(p[e][..., 2]) < 1e-15, axis=1)
    assert on_line.sum() == 10 and np.all(cnt[on_line] == 3)
    assert set(cnt[~on_line].tolist()) == {1, 2}


def test_a_shared_segment_takes_the_smaller_size():
    plc = two_boxes(-1.0, -1.0)
    tris, g, n = groups_of(plc)
    cen = np.array([plc.points[tris[g == k]].reshape(-1, 3).mean(axis=0) for k in range(n)])
    size = np.where(cen[:, 0] < 1.0, 0.1, 0.4)  # the left box's groups fine, the right box's coarse
    pts, t, tg = remesh_groups(plc.points, tris, g, size)
    on_x1 = np.all(np.abs(pts[t][..., 0] - 1.0) < 1e-15, axis=1)
    # the interface is the left box's (x = 1 has its centroid at 1.0, not < 1): its rim edges
    # are shared with the fine groups, so they are split at about 0.1
    rim = np.unique(np.sort(t[on_x1][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    y, z = pts[rim][..., 1], pts[rim][..., 2]
    along_bottom = np.all(np.abs(z) < 1e-15, axis=1)
    seg_len = np.abs(y[along_bottom, 1] - y[along_bottom, 0])
    assert len(seg_len) == 10 and np.allclose(seg_len, 0.1, rtol=1e-12)
    right = tg[np.all(pts[t][..., 0] > 1.0 - 1e-15, axis=1) & ~on_x1]
    left = tg[np.all(pts[t][..., 0] < 1.0 + 1e-15, axis=1) & ~on_x1]
    assert np.bincount(left).sum() > 4 * np.bincount(right).sum()


def test_a_broken_surface_is_a_backend_error():
    t = np.array([[0, 1, 2], [0, 2, 3]])
    with pytest.raises(BackendError, match="does not conform"):
        _check_conforming(t, np.zeros(2, np.int64), np.array([0, 1]), np.array([1, 2]), np.array([2, 2]))


def test_gmsh_triangle_surface_on_a_paper_model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        asm = tp.MODELS["c-magnet"]()
    plc = asm.to_plc()
    lo, hi = plc.bounding_box
    m = tp.tetrahedralize(plc, backend="gmsh", surface="triangle", mesh_size=float(np.linalg.norm(hi - lo)) / 30)
    m.validate()
    assert m.info["seconds_surface"] > 0 and m.info["options"]["surface"] == "triangle"
    # every boundary / interface face lies on an input facet, with that facet's marker
    from tetpipe._kernels.locate import TriangleLocator

    tris, tri_facet = triangulate_plc(plc)
    diag = float(np.linalg.norm(hi - lo))
    loc = TriangleLocator(plc.points, tris)
    d_v, _, _ = loc.query(m.points[m.faces].reshape(-1, 3))
    d_c, tri, _ = loc.query(m.points[m.faces].mean(axis=1))
    assert d_v.max() <= 1e-12 * diag and d_c.max() <= 1e-12 * diag
    assert np.array_equal(plc.facet_markers[tri_facet[tri]], m.face_markers)
    want = asm.region_volumes()
    got = m.region_volumes()
    assert sorted(got) == sorted(want)
    for r, v in want.items():
        assert got[r] == pytest.approx(v, rel=1e-9)


def test_triangle_surface_options_are_checked():
    with pytest.raises(OptionError, match="needs a mesh size"):
        tp.tetrahedralize(box(), backend="gmsh", surface="triangle")
    with pytest.raises(OptionError, match="min_angle_2d"):
        tp.tetrahedralize(box(), backend="gmsh", surface="triangle", mesh_size=0.3, min_angle_2d=40)
    with pytest.raises(OptionError, match="surface"):
        tp.tetrahedralize(box(), backend="gmsh", surface="frontal")
    assert "triangle" in gb.SURFACES


def test_one_marker_on_two_shells_gives_two_surface_loops():
    """A hollow box whose both shells carry marker 1: Gmsh's entities are split by shell too,
    else the volume's outer loop and its cavity's would share one surface."""
    plc = nested_boxes(hole=True, regions=False)
    plc = dataclasses.replace(plc, facet_markers=np.ones_like(plc.facet_markers))
    m = tp.tetrahedralize(plc, backend="gmsh", surface="triangle", mesh_size=0.5, algorithm="delaunay", num_threads=1)
    m.validate()
    assert m.info["n_surface_entities"] == 2
    assert m.volume() == pytest.approx(56.0, rel=1e-12)
    assert m.marker_areas() == {1: pytest.approx(96.0 + 24.0, rel=1e-12)}


def test_region_volume_bounds_size_the_surfaces_they_touch():
    """No global size: each region's bound sizes its cells and the surfaces around them (the finer side wins)."""
    plc = nested_boxes(hole=False, regions=True, inner_max_volume=0.002, outer_max_volume=0.5)
    m = tp.tetrahedralize(plc, backend="gmsh", surface="triangle", algorithm="delaunay", num_threads=1)
    m.validate()
    v = m.signed_volumes()
    inner, outer = np.median(v[m.tet_regions == 2]), np.median(v[m.tet_regions == 1])
    assert 0.5 * 0.002 < inner < 2 * 0.002
    assert outer > 2 * inner
    # the inner box's faces (between the regions) are at the inner size, the outer box's much coarser
    f = m.points[m.faces]
    area = 0.5 * np.linalg.norm(np.cross(f[:, 1] - f[:, 0], f[:, 2] - f[:, 0]), axis=1)
    assert np.median(area[m.face_markers == 1]) > 4 * np.median(area[m.face_markers == 2])
    assert m.region_volumes() == {1: pytest.approx(56.0, rel=1e-12), 2: pytest.approx(8.0, rel=1e-12)}
