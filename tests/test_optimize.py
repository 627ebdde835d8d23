"""tp.optimize: better dihedral angles, the same boundary and the same region volumes."""

from __future__ import annotations

import functools
import io
import os
import warnings

import numpy as np
import pytest
from _shapes import nested_boxes, two_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.backends import gmsh as gb
from tetpipe.errors import OptionError
from tetpipe.optimization import boundary_changes, boundary_key, optimize

needs_gmsh = pytest.mark.skipif(not gb.available(), reason="gmsh is not installed")


@pytest.fixture(autouse=True, params=["compiled", "numpy"])
def kernels(request, monkeypatch):
    """Every test twice: with the numba kernels of tetpipe._optkernels and with the numpy fallback."""
    from tetpipe import _optkernels

    if request.param == "compiled" and not _optkernels.ENABLED:
        pytest.skip("numba is not installed (or TETPIPE_NO_NUMBA is set)")
    monkeypatch.setattr(_optkernels, "ENABLED", request.param == "compiled")
    return request.param


@functools.cache
def raw(shape: str) -> tp.TetMesh:
    """A TetGen mesh with poor angles (no quality bound), several regions and markers."""
    plc = {
        "two": lambda: two_boxes(0.004, 0.01),
        # 260 tets, 11 of them left outside (28, 125) by the plain passes and none after two
        # widened ones: the same branches as "two" at a seventh of its cost on the numpy path
        "two-small": lambda: two_boxes(0.02, 0.04),
        "nested": lambda: nested_boxes(False, True, 0.02, 0.2),
    }[shape]()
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


# ----------------------------------------------------------------------------- "improve": flips and insertion
_T = (15.0, 150.0)
_S3 = np.sqrt(3.0) / 2.0
_TRI = np.array([[1.0, 0.0, 0.0], [-0.5, _S3, 0.0], [-0.5, -_S3, 0.0]])


def _tetset(tets) -> set[tuple[int, ...]]:
    return {tuple(sorted(t)) for t in np.asarray(tets).tolist()}


def _flip_only(points, tets, regions=None, faces=None):
    from tetpipe import _flips
    from tetpipe.mesh import boundary_faces

    tets = np.asarray(tets, np.int64)
    regions = np.zeros(len(tets), np.int32) if regions is None else np.asarray(regions, np.int32)
    faces = boundary_faces(tets, regions)[0] if faces is None else np.asarray(faces, np.int64)
    p, t, r, f, st = _flips.improve_topology(points, tets, regions, faces, _T, insert=False)
    return tp.TetMesh(points=p, tets=t, tet_regions=r, faces=f), st


def _flat_pair(h: float = 0.1):
    """Two flat tets on an equilateral triangle, apexes at +-h: their shared face is bad."""
    return np.r_[_TRI, [[0.0, 0.0, h], [0.0, 0.0, -h]]], np.array([[0, 1, 2, 3], [0, 2, 1, 4]])


def _wide_ring(h: float = 0.8):
    """Three tets around the edge 3-4 whose ring 0, 1, 2 makes a 169 degree dihedral at that edge."""
    p = np.array([[1.0, 0.0, 0.0], [-1.0, 0.15, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, h], [0.0, 0.0, -h]])
    return p, np.array([[4, 3, 0, 1], [4, 3, 1, 2], [4, 3, 2, 0]])


def test_a_2_3_flip_replaces_a_bad_shared_face():
    from tetpipe import _flips

    p, t = _flat_pair()
    assert tp.mesh.signed_volumes(p, t).min() > 0
    assert _flips.tet_quality(p[t], _T).max() < 1
    out, st = _flip_only(p, t)
    assert st["flips"] == 1
    assert _tetset(out.tets) == {(0, 1, 3, 4), (1, 2, 3, 4), (0, 2, 3, 4)}
    out.validate()
    assert _flips.tet_quality(out.points[out.tets], _T).min() > 1  # from 0.65 to 1.5
    assert out.volume() == pytest.approx(tp.mesh.signed_volumes(p, t).sum(), rel=1e-14)


def test_a_3_2_flip_removes_the_edge():
    from tetpipe import _flips

    p, t = _wide_ring()
    assert tp.mesh.signed_volumes(p, t).min() > 0
    out, st = _flip_only(p, t)
    assert st["flips"] == 1
    assert _tetset(out.tets) == {(0, 1, 2, 3), (0, 1, 2, 4)}
    out.validate()
    assert _flips.tet_quality(out.points[out.tets], _T).min() > _flips.tet_quality(p[t], _T).min() + 1


def test_edge_removal_picks_the_best_triangulation_of_the_ring():
    from tetpipe import _flips

    assert [len(_flips._triangulations(k)) for k in range(3, 8)] == [1, 2, 5, 14, 42]  # Catalan numbers
    # five tets around the edge 5-6, the last one with a 160 degree dihedral there: a 5-6 flip
    ang = np.radians([0, 70, 140, 180, 200])
    p = np.r_[np.c_[np.cos(ang), np.sin(ang), np.zeros(5)], [[0.0, 0.0, 0.5], [0.0, 0.0, -0.5]]]
    t = np.array([[6, 5, i, (i + 1) % 5] for i in range(5)])
    assert tp.mesh.signed_volumes(p, t).min() > 0
    out, st = _flip_only(p, t)
    assert st["flips"] == 1
    # brute force over the five triangulations of the pentagon: the best is the fan from vertex 0
    best, expect = -np.inf, None
    for tri in _flips._triangulations(5):
        new = np.r_[np.c_[tri, np.full(3, 5)], np.c_[tri[:, [0, 2, 1]], np.full(3, 6)]]
        qn = _flips.tet_quality(p[new], _T).min()
        if qn > best:
            best, expect = qn, new
    assert (
        _tetset(out.tets)
        == _tetset(expect)
        == {(0, 1, 2, 5), (0, 1, 2, 6), (0, 2, 3, 5), (0, 2, 3, 6), (0, 3, 4, 5), (0, 3, 4, 6)}
    )
    out.validate()
    assert _flips.tet_quality(out.points[out.tets], _T).min() == pytest.approx(best)
    assert best > _flips.tet_quality(p[t], _T).min()


@pytest.mark.parametrize("config", ["pair", "ring"])
@pytest.mark.parametrize("why", ["interface", "marked face"])
def test_no_flip_across_an_interface_or_a_marked_face(config, why):
    from tetpipe.mesh import boundary_faces

    p, t = _flat_pair() if config == "pair" else _wide_ring()
    regions = np.zeros(len(t), np.int32)
    faces = None
    if why == "interface":  # tet 0 in another region, the face between them not even listed in `faces`
        regions[0] = 1
        faces = boundary_faces(t)[0]
    else:  # the face between tets 0 and 1 is listed (an internal facet of one region)
        shared = set(t[0]) & set(t[1])
        faces = np.r_[boundary_faces(t)[0], [sorted(shared)]]
    out, st = _flip_only(p, t, regions, faces)
    assert st["flips"] == 0
    assert _tetset(out.tets) == _tetset(t)
    # the same configurations do flip when nothing protects them
    assert _flip_only(p, t)[1]["flips"] == 1


def test_insertion_in_a_sliver_between_two_boundary_planes():
    """A slab 0 <= z <= 0.7 whose eight vertices are on its top or bottom: its worst tet gets a point inside."""
    import scipy.spatial

    from tetpipe import _flips
    from tetpipe.mesh import boundary_faces

    # bottom square and the top square turned by 0.15 rad: seven tets, all corners on the two planes
    ang = np.arange(4) * np.pi / 2
    p = np.r_[
        np.c_[np.cos(ang), np.sin(ang), np.zeros(4)], np.c_[np.cos(ang + 0.15), np.sin(ang + 0.15), np.full(4, 0.7)]
    ]
    t = scipy.spatial.Delaunay(p).simplices.astype(np.int64)
    v = tp.mesh.signed_volumes(p, t)
    t[v < 0] = t[v < 0][:, [0, 1, 3, 2]]
    assert len(t) == 7 and np.abs(v).min() > 1e-3
    faces = boundary_faces(t)[0]
    L = _flips._Local(p, t, np.zeros(len(t), np.int32), np.unique(_flips._pack3(faces, 100)), _T, 100)
    assert L.q.min() < 0.6 and L.prot.sum() == 12 and len(faces) == 12
    worst = int(np.argmin(L.q))
    rem, new, reg, newp = _flips.insert_pass(L, np.array([worst]))
    # every tet's circumsphere holds the centroid of the worst: the cavity is the slab, its star 12 tets
    assert sorted(rem.tolist()) == list(range(7)) and len(new) == 12 and len(newp) == 1
    x = newp[0]
    assert 0 < x[2] < 0.7 and np.hypot(x[0], x[1]) < 0.7
    assert np.all(new[:, 3] == len(p))
    assert _tetset(new[:, :3]) == _tetset(faces)  # the boundary triangles are kept, each gets the new point
    pts = np.r_[p, newp]
    assert tp.mesh.signed_volumes(pts, new).min() > 0
    assert tp.mesh.signed_volumes(pts, new).sum() == pytest.approx(tp.mesh.signed_volumes(p, t).sum(), rel=1e-13)
    assert _flips.tet_quality(pts[new], _T).min() > 1.2  # from 0.57: every tet within 15 / 150 degrees


@pytest.mark.parametrize("shape", ["two", "nested"])
def test_improve_raises_both_angles_and_keeps_the_very_boundary(shape):
    m = raw(shape)
    o = optimize(m, "improve")
    lo0, hi0 = _angles(m)
    lo1, hi1 = _angles(o)
    assert lo1 > lo0 + 3 and hi1 < hi0 - 3
    _same_geometry(m, o)
    assert o.info["boundary"]["same_triangles"]
    k0, k1 = boundary_key(m), boundary_key(o)
    np.testing.assert_array_equal(k0[0], k1[0])
    np.testing.assert_array_equal(k0[1], k1[1])
    step = o.info["optimize"][-1]
    assert step["method"] == "improve" and step["flips"] > 0
    b = np.unique(m.faces)
    ob = np.unique(o.faces)
    np.testing.assert_array_equal(np.sort(m.points[b], axis=0), np.sort(o.points[ob], axis=0))


@pytest.mark.parametrize("shape", ["two-small"])
def test_widened_passes_leave_fewer_tets_outside_and_keep_the_boundary(shape, monkeypatch):
    from tetpipe import optimization
    from tetpipe.optimization import _tet_quality

    m = raw(shape)
    target = (28.0, 125.0)  # beyond reach here: the first passes are left stuck somewhere
    kw = dict(min_target=target[0], max_target=target[1])
    monkeypatch.setattr(optimization, "WIDEN", 0)
    plain = optimize(m, "improve", **kw)
    monkeypatch.setattr(optimization, "WIDEN", 2)
    wide = optimize(m, "improve", **kw)
    q0 = _tet_quality(plain.points[plain.tets], target)
    q1 = _tet_quality(wide.points[wide.tets], target)
    step = wide.info["optimize"][-1]
    assert (q0 < 1).sum() > 0
    if step["widened"]:
        assert (q1 < 1).sum() < (q0 < 1).sum() and q1.min() >= q0.min()
    else:
        assert (q1 < 1).sum() == (q0 < 1).sum()
    _same_geometry(m, wide)
    assert wide.info["boundary"]["same_triangles"]


# ----------------------------------------------------------------------------- speed-ups keep the results
def test_compiled_quality_matches_numpy():
    from tetpipe import _flips, _optkernels

    if not _optkernels.ENABLED:
        pytest.skip("compiled kernels off (numpy run, or numba not installed)")
    m = raw("nested")
    rng = np.random.default_rng(3)
    p = m.points[m.tets]
    p = np.concatenate([p, p[:, [1, 0, 2, 3]], rng.random((500, 4, 3)), np.repeat(p[:1, :1], 4, axis=1)])
    got = _optkernels.quality_points(p, _T)
    _optkernels.ENABLED = False
    try:
        ref = _flips.tet_quality(p, _T)
        star_ref = _flips._star_quality(p[:7, :3], p[:9, 3], _T)
    finally:
        _optkernels.ENABLED = True
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    assert (got == -1).sum() == (ref == -1).sum() > 0  # inverted and flat tets: -1 on both paths
    np.testing.assert_allclose(_optkernels.quality_indexed(m.points, m.tets, _T), ref[: m.n_tets], atol=1e-12)
    # the threaded loops (used from PARALLEL_MIN tets on) give the serial ones' very values
    serial = _optkernels.quality_points(p, _T), _optkernels.quality_indexed(m.points, m.tets, _T)
    old = _optkernels.PARALLEL_MIN
    _optkernels.PARALLEL_MIN = 0
    try:
        np.testing.assert_array_equal(_optkernels.quality_points(p, _T), serial[0])
        np.testing.assert_array_equal(_optkernels.quality_indexed(m.points, m.tets, _T), serial[1])
    finally:
        _optkernels.PARALLEL_MIN = old
    np.testing.assert_allclose(_flips._star_quality(p[:7, :3], p[:9, 3], _T), star_ref, atol=1e-12)


def test_no_numba_environment_variable_gives_the_numpy_path():
    """``TETPIPE_NO_NUMBA=1``: numba is never imported and the numpy code gives the compiled kernels' values."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np; from tetpipe import _flips, _optkernels as K; "
        "assert not K.ENABLED and 'numba' not in sys.modules; "
        "p = np.random.default_rng(3).random((200, 4, 3)); "
        "np.save(sys.stdout.buffer, _flips.tet_quality(p, (70.0, 110.0)))"
    )
    env = dict(os.environ, TETPIPE_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, check=True, timeout=120)
    got = np.load(io.BytesIO(out.stdout))
    p = np.random.default_rng(3).random((200, 4, 3))
    from tetpipe import _flips, _optkernels

    old = _optkernels.ENABLED
    _optkernels.ENABLED = False
    try:
        ref = _flips.tet_quality(p, (70.0, 110.0))
    finally:
        _optkernels.ENABLED = old
    np.testing.assert_array_equal(got, ref)
    assert (got == -1).any() and (got > 0).any()


def test_threaded_and_serial_kernels_are_cached_apart():
    """One body per kernel, compiled threaded and serial under different cache names.

    numba's ``cache=True`` files are named by qualified name and line, not by
    ``parallel``: one function object compiled both ways would load one
    variant's machine code for the other from the cache.
    """
    from tetpipe import _optkernels

    if not _optkernels.ENABLED:
        pytest.skip("compiled kernels off (numpy run, or numba not installed)")
    for kernel in ("_quality_points", "_quality_indexed"):
        par = getattr(_optkernels, kernel + "_parallel")
        ser = getattr(_optkernels, kernel + "_serial")
        assert par.targetoptions.get("parallel") and not ser.targetoptions.get("parallel")
        assert par.py_func.__code__ is ser.py_func.__code__  # the body is written once
        assert par.py_func.__qualname__ != ser.py_func.__qualname__  # ... and cached under two names


def test_improve_is_deterministic():
    """The same input gives the very same output, run after run (threads or not: numba's loops are per tet)."""
    m = raw("two")
    a, b = optimize(m, "improve"), optimize(m, "improve")
    for f in ("points", "tets", "tet_regions", "faces", "face_markers"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_improve_does_not_depend_on_the_thread_count(monkeypatch):
    from tetpipe import _optkernels

    if not _optkernels.ENABLED:
        pytest.skip("compiled kernels off (numpy run, or numba not installed)")
    import numba

    monkeypatch.setattr(_optkernels, "PARALLEL_MIN", 0)  # the threaded loops even on this small mesh
    m = raw("nested")
    n = numba.get_num_threads()
    a = optimize(m, "improve")
    numba.set_num_threads(1)
    try:
        b = optimize(m, "improve")
    finally:
        numba.set_num_threads(n)
    for f in ("points", "tets", "tet_regions", "faces", "face_markers"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_widened_pass_stays_near_the_stuck_tets(monkeypatch):
    """A raised-target pass changes only tets within WIDEN_RINGS vertex rings of those left outside the target."""
    from tetpipe import optimization

    m = raw("two")
    target = (28.0, 125.0)
    monkeypatch.setattr(optimization, "WIDEN", 0)
    plain, _ = optimization.improve(m, target=target)
    arrs = optimization._Arrays(plain.points, plain.tets, plain.tet_regions, plain.faces)
    q = _flips_quality(plain, target)
    near = optimization._near(plain.tets, plain.n_points, q < 1.0, optimization.WIDEN_RINGS)
    st = dict.fromkeys(("rounds", "flips", "inserted", "moves", "removed_points", "widened"), 0)
    got = optimization._widened(
        arrs, q, q < 1.0, target, (29.0, 123.0), optimization.WIDEN_RINGS, 8, 30, True, True, 100, st
    )
    if got is None:
        pytest.skip("the raised pass found nothing better here")
    new, _ = got
    far = _tetset(plain.tets[~near])
    assert far <= _tetset(new.tets)  # every tet away from the stuck ones is still there
    np.testing.assert_array_equal(new.points[np.unique(plain.tets[~near])], plain.points[np.unique(plain.tets[~near])])


def _flips_quality(mesh, target):
    from tetpipe import _flips

    return _flips.quality_of(mesh.points, mesh.tets, target)


# ----------------------------------------------------------------------------- what improve gives up on
def _wedge(deg: float) -> tp.TetMesh:
    """A prism whose cross-section has a `deg`-degree corner: its edge on the z axis is a boundary wedge of `deg`."""
    a = np.radians(deg)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [np.cos(a), np.sin(a)]])
    pts = np.array([[x, y, z] for z in (0.0, 0.5) for x, y in tri])
    tris = [[0, 2, 1], [3, 4, 5]]  # bottom, top; the three sides as two triangles each
    marks = [1, 2]
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        tris += [[i, j, j + 3], [i, j + 3, i + 3]]
        marks += [3 + k, 3 + k]
    plc = tp.PLC.from_triangles(pts, np.array(tris), np.array(marks))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tp.recommendations.GeometryWarning)  # the 9-degree corner is the point
        return tp.tetrahedralize(plc, backend="tetgen", max_volume=1e-3)


@requires_tetgen
def test_tets_in_a_narrow_boundary_wedge_are_reported_as_forced(kernels):
    if kernels == "numpy":  # the wedge test is numpy either way; the kernels' equality is tested above
        pytest.skip("one run is enough: forced() does not use the compiled kernels")
    m = _wedge(9.0)
    o = optimize(m, "improve")
    step = o.info["optimize"][-1]
    _same_geometry(m, o)
    # every tet on the 9-degree edge has its dihedral there at most 9 degrees: no interior change mends it
    assert step["forced"] >= 1 and step["left"] >= step["forced"]
    assert step["forced_narrowest_wedge"] == pytest.approx(9.0, abs=1e-6)
    assert step["forced_worst"][0] <= 9.0 + 1e-9
    assert step["left"] < step["outside_before"]
    assert step["left_worst"][0] == pytest.approx(_angles(o)[0])


def test_forced_is_the_wedge_sum_around_a_boundary_edge():
    from tetpipe import _optstuck

    # one tet alone: every edge is a boundary edge and its wedge is the tet's own dihedral angle there
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0.1, 0], [0.5, 0.05, 0.3]])
    tets = np.array([[0, 1, 2, 3]])
    ang = _optstuck.edge_dihedrals(pts[tets])
    fz, w = _optstuck.forced(pts, tets, np.zeros(1, np.int32), np.ones(4, bool), np.array([0]), 15.0)
    assert w[0] == pytest.approx(ang.min()) and bool(fz[0]) == (ang.min() < 15.0)
    # the same tet with an interior point over each face: no edge of it is on the boundary any more
    fz, w = _optstuck.forced(pts, tets, np.zeros(1, np.int32), np.zeros(4, bool), np.array([0]), 15.0)
    assert not fz[0] and w[0] == 360.0
    # a kept boundary triangle with collinear corners: every tet on it is flat, forced whatever its wedges
    flat = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0, 0], [0.5, 0.3, 0.3]])
    tets2 = np.array([[0, 1, 3, 2]])
    fz, w = _optstuck.forced(flat, tets2, np.zeros(1, np.int32), np.zeros(4, bool), np.array([0]), 15.0)
    assert not fz[0]  # no fixed edge, no faces given
    fz, w = _optstuck.forced(
        flat, tets2, np.zeros(1, np.int32), np.zeros(4, bool), np.array([0]), 15.0, np.array([[0, 2, 1]])
    )
    assert fz[0] and w[0] == 0.0
    fz, _ = _optstuck.forced(
        pts, tets, np.zeros(1, np.int32), np.zeros(4, bool), np.array([0]), 15.0, np.array([[0, 1, 2]])
    )
    assert not fz[0]  # a proper triangle is not flat
    # an interior edge (both ends fixed) is surrounded by 360 degrees: never forced
    m = raw("two")
    fixed = np.zeros(m.n_points, bool)
    fixed[m.faces.reshape(-1)] = True
    cand = np.arange(m.n_tets)
    fz, w = _optstuck.forced(m.points, m.tets, m.tet_regions, fixed, cand, 15.0)
    ang = _optstuck.edge_dihedrals(m.points[m.tets])
    assert np.all(w[fz] < 15.0) and np.all(ang.min(axis=1)[fz] <= w[fz] + 1e-9)


def test_a_failed_target_is_tried_again_only_when_its_neighbourhood_changed():
    from tetpipe import _optstuck

    m = raw("two")
    memo = _optstuck.InsertMemo(m.n_points)
    tg = np.array([0, 1])
    assert not memo.unchanged(tg, m.tets, m.tets, m.n_points).any()  # nothing failed yet
    memo.fail(m.tets[tg])
    if _optstuck.PATIENCE > 1:  # tried again while it failed fewer than PATIENCE times
        assert not memo.unchanged(tg, m.tets, m.tets, m.n_points).any()
        for _ in range(_optstuck.PATIENCE - 1):
            memo.fail(m.tets[tg])
    assert memo.unchanged(tg, m.tets, m.tets, m.n_points).all()
    # a vertex of a tet sharing a vertex with target 0 (not with target 1) changes
    star0 = np.flatnonzero(np.isin(m.tets, m.tets[0]).any(axis=1))
    star1 = np.flatnonzero(np.isin(m.tets, m.tets[1]).any(axis=1))
    ring0 = np.setdiff1d(np.unique(m.tets[star0]), np.unique(m.tets[star1]))
    if len(ring0) == 0:
        pytest.skip("targets 0 and 1 share their whole neighbourhood")
    memo.touch(ring0[:1])
    assert memo.unchanged(tg, m.tets, m.tets, m.n_points).tolist() == [False, True]
    memo.fail(m.tets[tg[:1]])  # failed again, after the change: skipped again
    assert memo.unchanged(tg, m.tets, m.tets, m.n_points).all()


# ----------------------------------------------------------------------------- issue 22: memory, compiled insertion
def test_splice_in_place_is_concatenate(monkeypatch):
    """_optbuf.splice gives concatenate([a[keep], add]) in place (chunk by chunk) or in a new array, never else."""
    from tetpipe import _optbuf

    monkeypatch.setattr(_optbuf, "CHUNK", 7)  # many chunks, rows moving across chunk borders
    rng = np.random.default_rng(4)
    for trial in range(40):
        n = int(rng.integers(1, 120))
        a = rng.integers(0, 1000, size=(n, 4))
        keep = rng.random(n) < [0.0, 0.5, 0.95, 1.0][trial % 4]
        add = rng.integers(0, 1000, size=(int(rng.integers(0, 30)), 4))
        want = np.concatenate([a[keep], add])
        fresh = _optbuf.splice(a.copy(), keep, add, False)
        np.testing.assert_array_equal(fresh, want)
        own = a.copy()
        got = _optbuf.splice(own, keep, add, True)
        np.testing.assert_array_equal(got, want)
        assert len(want) == 0 or np.shares_memory(got, own) == (len(want) <= n)  # in place when it fits
        # a buffer with room grows in place, and again
        again = _optbuf.splice(fresh, np.ones(len(fresh), bool), add[:3], True)
        np.testing.assert_array_equal(again, np.concatenate([want, add[:3]]))
        assert len(again) == 0 or np.shares_memory(again, fresh) and _optbuf.room(again) == _optbuf.room(fresh)
    ro = np.arange(10.0)
    ro.setflags(write=False)
    np.testing.assert_array_equal(_optbuf.splice(ro, ro > 4, np.ones(2), True), np.r_[ro[5:], 1.0, 1.0])
    ids = rng.integers(0, 50, size=(30, 4))
    u, inv, _ = _optbuf.part_ids(ids, ids[:, :3], 50)
    u0, inv0 = np.unique(ids, return_inverse=True)
    np.testing.assert_array_equal(u, u0)
    np.testing.assert_array_equal(inv, inv0.reshape(ids.shape))
    ren = rng.permutation(50)
    np.testing.assert_array_equal(_optbuf.remap(ren, ids.copy(), True), ren[ids])


def test_improve_does_not_depend_on_chunk_and_batch_sizes_or_in_place_updates(monkeypatch, kernels):
    """In-place splices, chunked gathers and face keys, edge removal in batches: the very same output."""
    from tetpipe import _flips, _optbuf
    from tetpipe.optimization import improve

    if kernels == "numpy":
        pytest.skip("one run is enough: the splices and batches are the same code on both paths")

    m = raw("nested")
    target = (22.0, 140.0)  # several rounds that change tets, and a raised-target pass
    splice, calls = _optbuf.splice, []

    def counted(a, keep, add, inplace, ren=None):
        calls.append(inplace and a.flags.writeable and len(a) >= m.n_tets // 2)
        return splice(a, keep, add, inplace, ren)

    monkeypatch.setattr(_optbuf, "splice", counted)
    a, _ = improve(m, target=target)
    assert sum(calls) >= 2  # whole-mesh arrays were updated in place
    monkeypatch.setattr(_optbuf, "splice", lambda a, keep, add, inplace, ren=None: splice(a, keep, add, False, ren))
    b, _ = improve(m, target=target)  # every splice a new array
    monkeypatch.setattr(_optbuf, "splice", splice)
    monkeypatch.setattr(_optbuf, "CHUNK", 97)
    monkeypatch.setattr(_optbuf, "ROOM", 0.0)
    monkeypatch.setattr(_flips, "EDGE_BATCH", 5)
    c, _ = improve(m, target=target)
    for f in ("points", "tets", "tet_regions", "faces", "face_markers"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        np.testing.assert_array_equal(getattr(a, f), getattr(c, f))


def test_topology_step_leaves_its_inputs_alone_unless_in_place():
    from tetpipe import _flips

    m = raw("two")
    arrs = [m.points.copy(), m.tets.copy(), m.tet_regions.copy(), m.faces.copy()]
    q = _flips.quality_of(m.points, m.tets, _T)
    before = [x.copy() for x in arrs] + [q.copy()]
    out = _flips.improve_topology_q(*arrs, _T, q=q, keep_points=True)
    assert out[4]["flips"] > 0
    for x, y in zip(arrs + [q], before):
        np.testing.assert_array_equal(x, y)
    got = _flips.improve_topology_q(*[x.copy() for x in arrs], _T, q=q.copy(), keep_points=True, inplace=True)
    for x, y in zip(got[:4] + (got[5],), out[:4] + (out[5],)):
        np.testing.assert_array_equal(x, y)


def _compiled_only():
    from tetpipe import _optkernels

    if not _optkernels.ENABLED:
        pytest.skip("compiled kernels off (numpy run, or numba not installed)")


def test_compiled_best_point_is_numpys_bit_for_bit():
    """The compiled insertion point: the same blends, random directions and sums as numpy's, the same point."""
    _compiled_only()
    from tetpipe import _flips

    m = raw("two")
    rng = np.random.default_rng(7)
    for trial in range(40):
        f = int(rng.integers(1, 300)) if trial % 4 == 0 else int(rng.integers(4, 40))
        t = rng.integers(0, m.n_tets, size=f)
        fp = m.points[m.tets[t][:, :3]]
        seed, mid = m.points[m.tets[t[0]]].mean(axis=0), fp.reshape(-1, 3).mean(axis=0)
        r1, r2 = np.random.default_rng(trial), np.random.default_rng(trial)
        q1, x1 = _flips._best_point_numpy(fp, seed, mid, _T, r1)
        q2, x2 = _flips._best_point(fp, seed, mid, _T, r2)
        assert q1 == q2 and np.array_equal(x1, x2)
        assert r1.random() == r2.random()  # the same random numbers drawn


def test_compiled_cavity_is_pythons():
    _compiled_only()
    from tetpipe import _flips, _optkernels
    from tetpipe.mesh import boundary_faces

    m = raw("two")
    n = m.n_points + 10
    faces = np.r_[m.faces, boundary_faces(m.tets)[0]]
    L = _flips._Local(m.points, m.tets, m.tet_regions, np.unique(_flips._pack3(faces, n)), _T, n)
    cc, r2 = _flips._circumcentres(m.points[m.tets])
    used = np.zeros(m.n_tets, bool)
    used[::7] = True
    cav = _optkernels.Cavities(L.prot, L.nbr, cc, r2, used)
    rng = np.random.default_rng(3)
    grown = 0
    for t in rng.integers(0, m.n_tets, size=200).tolist():
        x = m.points[m.tets[t]].mean(axis=0) if t % 2 else cc[t]
        for cap in (3, 64):
            a, b = _flips._cavity(L, t, x, cc, r2, used, cap), cav(t, x, cap)
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
                grown += len(a) > 1
    assert grown > 20  # cavities beyond the seed tet were compared


def test_boundary_check_shortcut_gives_the_full_checks_answer(monkeypatch):
    """The very faces in the very order: boundary_changes' row-by-row shortcut = its sorts and distances."""
    from tetpipe import _optcheck

    m = raw("two")
    o = optimize(m, "improve")
    assert _optcheck.same_face_rows(m, o)
    fast = boundary_changes(m, o)
    monkeypatch.setattr(_optcheck, "same_face_rows", lambda a, b: False)
    assert boundary_changes(m, o) == fast
    moved = m.points.copy()
    moved[m.faces[0, 0]] += 1e-3
    assert not _optcheck.same_face_rows(m, m.replace(points=moved))
    assert _optcheck.region_volumes(m, chunk=97) == pytest.approx(m.region_volumes(), rel=1e-13)
