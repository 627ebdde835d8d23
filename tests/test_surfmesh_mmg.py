"""tetpipe._surfmesh with MMG2D (``mesher="mmg"``) and the gmsh backend's surface="mmg": conforming, planar, sized."""

from __future__ import annotations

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
from tetpipe._kernels.shells import enclosed_volume
from tetpipe.errors import BackendError, OptionError

mmgpy = pytest.importorskip("mmgpy")
from tetpipe._surfmesh import _check_conforming, remesh_groups  # noqa: E402


@pytest.mark.parametrize("make", [box, one_marker_two_boxes, lambda: nested_boxes(hole=True, regions=False)])
def test_mmg_groups_keep_their_plane_area_and_conform(make):
    plc = make()
    tris, g, n = groups_of(plc)
    h = 0.15
    pts, t, tg = remesh_groups(plc.points, tris, g, np.full(n, h), mesher="mmg")
    assert_groups_kept(plc, tris, g, n, pts, t, tg)
    # the enclosed volume is the PLC's (the hollow box: 64 - 8)
    assert enclosed_volume(pts, t[tg >= 0]) == pytest.approx(enclosed_volume(plc.points, tris), rel=1e-12)
    assert angles(pts, t).min() >= 25.0
    e, _ = edges_of(t)
    mean_edge = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1).mean()
    assert 0.8 * h < mean_edge < 1.2 * h


def test_mmg_keeps_a_segment_inside_a_group():
    """A fin stands on the middle of a square (one group): the line it stands on must survive, unsplit."""
    pts, tris, g = fin_on_square()
    assert_fin_line_kept(*remesh_groups(pts, tris, g, np.array([0.1, 0.1]), mesher="mmg"))


def test_mmg_meshes_each_group_at_its_own_size():
    plc = two_boxes(-1.0, -1.0)
    tris, g, n = groups_of(plc)
    cen = np.array([plc.points[tris[g == k]].reshape(-1, 3).mean(axis=0) for k in range(n)])
    size = np.where(cen[:, 0] < 1.0, 0.1, 0.4)  # the left box's groups fine, the right box's coarse
    pts, t, tg = remesh_groups(plc.points, tris, g, size, mesher="mmg")
    for k in range(n):
        e, _ = edges_of(t[tg == k])
        mean = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1).mean()
        # the coarse groups share their rim with fine ones (split at 0.1), their mean edge is between
        assert (0.8 * 0.1 < mean < 1.2 * 0.1) if size[k] == 0.1 else (0.1 < mean < 1.2 * 0.4)
    right = tg[np.all(pts[t][..., 0] > 1.0 - 1e-15, axis=1) & ~np.all(np.abs(pts[t][..., 0] - 1) < 1e-15, axis=1)]
    left = tg[np.all(pts[t][..., 0] < 1.0 + 1e-15, axis=1) & ~np.all(np.abs(pts[t][..., 0] - 1) < 1e-15, axis=1)]
    assert len(left) > 4 * len(right)


def test_mmg_is_deterministic():
    """Two MMG calls on two threads: the same input gives the very same surface."""
    plc = one_marker_two_boxes()
    tris, g, n = groups_of(plc)
    first = remesh_groups(plc.points, tris, g, np.full(n, 0.2), mesher="mmg")
    again = remesh_groups(plc.points, tris, g, np.full(n, 0.2), mesher="mmg")
    for x, y in zip(first, again):
        assert np.array_equal(x, y)


def test_a_broken_group_fails_the_conformity_check():
    """A triangle dropped from MMG's cube surface, then a group folded onto itself: both are caught."""
    plc = box()
    tris, g, n = groups_of(plc)
    pts, t, tg = remesh_groups(plc.points, tris, g, np.full(n, 0.25), mesher="mmg")
    e, cnt = edges_of(t)
    # the check passes on the whole surface (every edge: 2 triangles) ...
    _check_conforming(t, tg, e[:, 0], e[:, 1], cnt)
    # ... and fails without one of its triangles
    with pytest.raises(BackendError, match="does not conform"):
        _check_conforming(t[1:], tg[1:], e[:, 0], e[:, 1], cnt)
    # a group whose two triangles overlap (one flipped over the other): not a planar domain
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.9, 0.9, 0]], float)
    bad = np.array([[0, 1, 2], [0, 1, 3]])
    with pytest.raises(BackendError):
        remesh_groups(p, bad, np.zeros(2, np.int64), np.array([0.1]), mesher="mmg")


def test_bad_sizes_are_option_errors():
    plc = box()
    tris, g, n = groups_of(plc)
    for bad in (0.0, -0.1, np.nan, np.inf):
        with pytest.raises(OptionError, match="finite and > 0"):
            remesh_groups(plc.points, tris, g, np.full(n, bad), mesher="mmg")
    with pytest.raises(OptionError, match="one size per group"):
        remesh_groups(plc.points, tris, g, np.full(n - 1, 0.1), mesher="mmg")
    with pytest.raises(OptionError, match="mesher"):
        remesh_groups(plc.points, tris, g, np.full(n, 0.1), mesher="frontal")


gmsh = pytest.importorskip("gmsh")


@pytest.mark.parametrize(
    "make, volumes",
    [
        (box, {0: 1.0}),
        (lambda: nested_boxes(hole=True, regions=False), {0: 56.0}),
        (lambda: nested_boxes(hole=False, regions=True), {1: 56.0, 2: 8.0}),
    ],
)
def test_gmsh_mmg_surface_conforms(make, volumes):
    plc = make()
    m = tp.tetrahedralize(plc, backend="gmsh", surface="mmg", mesh_size=0.3, algorithm="hxt", num_threads=1)
    m.validate()
    assert m.info["seconds_surface"] > 0 and m.info["options"]["surface"] == "mmg"
    on_input_facets(plc, m)
    assert set(np.unique(m.face_markers).tolist()) == set(np.unique(plc.facet_markers).tolist())
    got = m.region_volumes()
    assert sorted(got) == sorted(volumes)
    for r, v in volumes.items():
        assert got[r] == pytest.approx(v, rel=1e-12)
    assert m.volume() == pytest.approx(sum(volumes.values()), rel=1e-12)


def test_gmsh_mmg_surface_options_are_checked():
    with pytest.raises(OptionError, match="needs a mesh size"):
        tp.tetrahedralize(box(), backend="gmsh", surface="mmg")
    with pytest.raises(OptionError, match="mesh_size"):
        tp.tetrahedralize(box(), backend="gmsh", surface="mmg", mesh_size=-0.2)
