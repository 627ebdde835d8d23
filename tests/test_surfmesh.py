"""tetpipe._surfmesh: a PLC surface remeshed plane by plane with Triangle, and the gmsh backend's surface="triangle"."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from _shapes import box, nested_boxes, two_boxes
from _surfgroups import (
    angles,
    assert_fin_line_kept,
    assert_groups_kept,
    edges_of,
    fin_on_square,
    groups_of,
    on_input_facets,
    one_marker_two_boxes,
)

import tetpipe as tp
from tetpipe.errors import BackendError, OptionError

triangle = pytest.importorskip("triangle")
from tetpipe._surfmesh import _check_conforming, remesh_groups  # noqa: E402
from tetpipe.backends import gmsh as gb  # noqa: E402


@pytest.mark.parametrize("make", [one_marker_two_boxes, lambda: nested_boxes(hole=True, regions=False), box])
def test_groups_keep_their_plane_area_and_conform(make):
    plc = make()
    tris, g, n = groups_of(plc)
    h = 0.15
    pts, t, tg = remesh_groups(plc.points, tris, g, np.full(n, h))
    assert_groups_kept(plc, tris, g, n, pts, t, tg)
    # Triangle's quality and the size: no angle under 33 deg (the boxes have no small input angle)
    assert angles(pts, t).min() >= 33.0 - 1e-9
    e, _ = edges_of(t)
    mean_edge = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1).mean()
    assert 0.7 * h < mean_edge < 1.3 * h


def test_a_segment_inside_a_group_is_kept():
    """A fin stands on the middle of a square (one group): the line it stands on must survive."""
    pts, tris, g = fin_on_square()
    assert_fin_line_kept(*remesh_groups(pts, tris, g, np.array([0.1, 0.1])))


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
    on_input_facets(plc, m)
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
