"""tp.optimize: better dihedral angles, the same boundary and the same region volumes."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from _shapes import nested_boxes, two_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.backends import gmsh as gb
from tetpipe.errors import OptionError
from tetpipe.optimization import boundary_changes, boundary_key, optimize

needs_gmsh = pytest.mark.skipif(not gb.available(), reason="gmsh is not installed")


@functools.cache
def raw(shape: str) -> tp.TetMesh:
    """A TetGen mesh with poor angles (no quality bound), several regions and markers."""
    plc = {"two": lambda: two_boxes(0.004, 0.01), "nested": lambda: nested_boxes(False, True, 0.02, 0.2)}[shape]()
    return tp.tetrahedralize(plc, backend="tetgen", quality=False)


def _angles(mesh: tp.TetMesh) -> tuple[float, float]:
    s = tp.quality.measure(mesh).summary()
    return s["min_dihedral"], s["max_dihedral"]


def _same_geometry(a: tp.TetMesh, b: tp.TetMesh) -> None:
    ch = boundary_changes(a, b)
    assert ch["same_vertices"] and ch["max_distance"] <= 1e-12 and ch["max_area_change"] <= 1e-12
    va, vb = a.region_volumes(), b.region_volumes()
    assert sorted(va) == sorted(vb)
    for r in va:
        assert vb[r] == pytest.approx(va[r], rel=1e-12)
    ma, mb = a.marker_areas(), b.marker_areas()
    assert sorted(ma) == sorted(mb)
    # faces sit on region interfaces / the boundary of the same regions
    b.validate()


@requires_tetgen
@pytest.mark.parametrize("shape", ["two", "nested"])
def test_tetgen_optimizer_improves_angles_and_keeps_boundary(shape):
    m = raw(shape)
    o = optimize(m, "tetgen")
    lo0, hi0 = _angles(m)
    lo1, hi1 = _angles(o)
    assert lo1 > lo0 and hi1 < hi0
    _same_geometry(m, o)
    step = o.info["optimize"][0]
    assert step["method"] == "tetgen" and "r" in step["switches"] and "YY" in step["switches"]
    assert "O9/7" in step["switches"] and "o/140" in step["switches"]


@needs_gmsh
@pytest.mark.parametrize("shape", ["two", "nested"])
def test_gmsh_optimizer_improves_angles_and_keeps_the_very_triangles(shape):
    m = raw(shape)
    o = optimize(m, "gmsh")
    lo0, hi0 = _angles(m)
    lo1, hi1 = _angles(o)
    assert lo1 > lo0 and hi1 < hi0
    _same_geometry(m, o)
    assert o.info["boundary"]["same_triangles"]
    k0, k1 = boundary_key(m), boundary_key(o)
    np.testing.assert_array_equal(k0[0], k1[0])
    np.testing.assert_array_equal(k0[1], k1[1])


@requires_tetgen
@needs_gmsh
def test_chained_methods_are_no_worse_than_one():
    m = raw("two")
    one = optimize(m, "tetgen")
    both = optimize(m, ("tetgen", "gmsh", "tetgen"))
    assert [s["method"] for s in both.info["optimize"]] == ["tetgen", "gmsh", "tetgen"]
    assert _angles(both)[0] >= _angles(one)[0] - 1e-9
    assert _angles(both)[1] <= _angles(one)[1] + 1e-9
    _same_geometry(m, both)


def test_a_moved_boundary_is_detected():
    m = raw("two")
    pts = m.points.copy()
    b = np.unique(m.faces)[0]
    pts[b] += 1e-6
    moved = m.replace(points=pts)
    ch = boundary_changes(m, moved)
    assert not ch["same_vertices"] and not ch["same_triangles"]
    flipped = m.replace(face_markers=np.where(m.face_markers == 3, 1, m.face_markers))
    assert boundary_changes(m, flipped)["max_area_change"] > 0.1


def test_options_are_checked():
    m = raw("two")
    with pytest.raises(OptionError, match="method"):
        optimize(m, "stellar")
    with pytest.raises(OptionError, match="level"):
        optimize(m, level=12)
    with pytest.raises(OptionError, match="boundary faces"):
        optimize(m.replace(faces=np.zeros((0, 3), np.int64), face_markers=np.zeros(0, np.int32)))



def test_own_smoothing_never_worsens_a_bad_tet_and_keeps_the_boundary():
    from tetpipe.optimization import _tet_quality, smooth

    m = raw("nested")
    s = smooth(m, sweeps=10)
    q0, q1 = _tet_quality(m.points[m.tets], (15.0, 150.0)), _tet_quality(s.points[s.tets], (15.0, 150.0))
    assert np.all(q1 >= np.minimum(q0, 1.0) - 1e-12)
    # the worst tet may have only fixed vertices; the bad ones as a whole improve
    assert np.sum(q1 < 1) < np.sum(q0 < 1)
    assert np.sum(np.maximum(1 - q1, 0)) < 0.9 * np.sum(np.maximum(1 - q0, 0))
    np.testing.assert_array_equal(s.tets, m.tets)
    b = np.unique(m.faces)
    np.testing.assert_array_equal(s.points[b], m.points[b])
    _same_geometry(m, s)


def test_tet_quality_matches_the_quality_module():
    from tetpipe.optimization import _tet_quality

    m = raw("two")
    q = tp.quality.measure(m, dihedrals=True)
    ref = np.minimum(q.metric("min_dihedral") / 15, (180 - q.metric("max_dihedral")) / 30)
    np.testing.assert_allclose(_tet_quality(m.points[m.tets], (15.0, 150.0)), ref, rtol=0, atol=1e-10)
