"""Every available backend on the same shapes; crash isolation of the in-process ones."""

from __future__ import annotations

import functools
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from _shapes import box, nested_boxes, two_boxes

import tetpipe as tp
from tetpipe._kernels import locate, shells
from tetpipe.backends import pytetwild as ptw
from tetpipe.errors import BackendError, BackendTimeout, OptionError

BACKENDS = tp.backends.available()
IN_PROCESS = [b for b in ("tetgen-lib", "pytetwild") if b in BACKENDS]
EXACT = {"tetgen", "tetgen-lib"}


def _exact(backend: str, mesh: tp.TetMesh) -> bool:
    """Boundary-conforming backends (no fTetWild-style envelope) are exact up to round-off."""
    return backend in EXACT or "envelope" not in mesh.info


SHAPES = {
    "cube": lambda: box(),
    "hollow": lambda: nested_boxes(hole=True, regions=False),
    "two-region": lambda: two_boxes(-1.0, -1.0),
}


def _options(backend: str, plc: tp.PLC) -> dict:
    # ideal edge ~ diagonal / 7: coarse, and fast for fTetWild (a much coarser target is *slower*)
    lo, hi = plc.bounding_box
    diag = float(np.linalg.norm(hi - lo))
    return {"max_volume": (diag / 7) ** 3 / (6 * np.sqrt(2))}


@functools.cache
def mesh_of(backend: str, shape: str) -> tp.TetMesh:
    plc = SHAPES[shape]()
    return tp.tetrahedralize(plc, backend=backend, **_options(backend, plc))


def _tol(backend: str, mesh: tp.TetMesh, area: float, volume: float) -> float:
    """Relative volume tolerance: round-off, or the envelope bound (area x envelope)."""
    if _exact(backend, mesh):
        return 1e-12
    return area * mesh.info["envelope"] / volume


def _face_centroids(mesh: tp.TetMesh, marker: int) -> np.ndarray:
    return mesh.points[mesh.faces[mesh.face_markers == marker]].mean(axis=1)


def _geom_tol(backend: str, mesh: tp.TetMesh) -> float:
    return 1e-12 if _exact(backend, mesh) else 1.5 * mesh.info["envelope"]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shape", list(SHAPES))
def test_backend_meshes_shape_and_validates(backend, shape):
    mesh = mesh_of(backend, shape)
    mesh.validate()
    assert mesh.info["backend"] == backend
    assert mesh.info["version"] and mesh.info["seconds_backend"] > 0
    assert mesh.n_tets > 20


@pytest.mark.parametrize("backend", BACKENDS)
def test_cube_volume_and_marker(backend):
    mesh = mesh_of(backend, "cube")
    assert mesh.volume() == pytest.approx(1.0, rel=_tol(backend, mesh, 6.0, 1.0))
    assert mesh.markers.tolist() == [1]
    assert mesh.regions.tolist() == [0]
    assert mesh.marker_areas()[1] == pytest.approx(6.0, rel=1e-9 if _exact(backend, mesh) else 1e-2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hollow_box_cavity_removed_and_markers_on_their_shells(backend):
    mesh = mesh_of(backend, "hollow")
    assert mesh.volume() == pytest.approx(56.0, rel=_tol(backend, mesh, 96.0 + 24.0, 56.0))
    assert mesh.regions.tolist() == [0]
    assert mesh.markers.tolist() == [1, 2]
    # no tet inside the cavity [1, 3]^3
    c = mesh.points[mesh.tets].mean(axis=1)
    assert not np.any(np.all((c > 1.0) & (c < 3.0), axis=1))
    # marker 1 on the outer shell (max-norm distance 2 from the centre), marker 2 on the inner (1)
    t = _geom_tol(backend, mesh)
    r1 = np.abs(_face_centroids(mesh, 1) - 2.0).max(axis=1)
    r2 = np.abs(_face_centroids(mesh, 2) - 2.0).max(axis=1)
    assert np.all(np.abs(r1 - 2.0) <= t) and np.all(np.abs(r2 - 1.0) <= t)
    areas = mesh.marker_areas()
    rel = 1e-9 if _exact(backend, mesh) else 1e-2
    assert areas[1] == pytest.approx(96.0, rel=rel) and areas[2] == pytest.approx(24.0, rel=rel)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_regions_mean_the_same(backend):
    mesh = mesh_of(backend, "two-region")
    assert mesh.regions.tolist() == [1, 2]
    vols = mesh.region_volumes()
    for r in (1, 2):
        assert vols[r] == pytest.approx(1.0, rel=_tol(backend, mesh, 6.0, 1.0))
    # region 1 is the left box (x < 1), region 2 the right one, as the seeds say
    c = mesh.points[mesh.tets].mean(axis=1)
    assert np.all(c[mesh.tet_regions == 1, 0] < 1.0) and np.all(c[mesh.tet_regions == 2, 0] > 1.0)
    # marker 3 is the shared face x = 1, marker 1 the left box's outside, marker 2 the right's
    assert mesh.markers.tolist() == [1, 2, 3]
    t = _geom_tol(backend, mesh)
    assert np.all(np.abs(_face_centroids(mesh, 3)[:, 0] - 1.0) <= t)
    assert np.all(_face_centroids(mesh, 1)[:, 0] <= 1.0 + t)
    assert np.all(_face_centroids(mesh, 2)[:, 0] >= 1.0 - t)
    areas = mesh.marker_areas()
    rel = 1e-9 if _exact(backend, mesh) else 2e-2
    assert areas[1] == pytest.approx(5.0, rel=rel)
    assert areas[2] == pytest.approx(5.0, rel=rel)
    assert areas[3] == pytest.approx(1.0, rel=rel)


def test_backends_agree_on_region_volumes():
    vols = {b: mesh_of(b, "two-region").region_volumes() for b in BACKENDS}
    for b, v in vols.items():
        assert sorted(v) == [1, 2], b
    ref = vols[BACKENDS[0]]
    for b, v in vols.items():
        tol = _tol(b, mesh_of(b, "two-region"), 6.0, 1.0)
        for r in (1, 2):
            assert v[r] == pytest.approx(ref[r], rel=tol + 1e-12)


# ----------------------------------------------------------------------------- pytetwild specifics
def test_edge_length_for_volume_is_the_regular_tet():
    a = ptw.edge_length_for_volume(1.0 / (6 * np.sqrt(2)))
    assert a == pytest.approx(1.0, rel=1e-15)
    # regular tet of edge 2: V = 8 / (6 sqrt 2)
    assert ptw.edge_length_for_volume(8 / (6 * np.sqrt(2))) == pytest.approx(2.0, rel=1e-15)


def test_closest_points_on_triangles_all_voronoi_regions():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    x = np.array([[0.2, 0.2, 1], [-1, -1, 0], [2, -1, 0], [-1, 2, 0], [0.5, -1, 0], [-1, 0.5, 0], [1, 1, 3]])
    want = np.array([[0.2, 0.2, 0], [0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0, 0], [0, 0.5, 0], [0.5, 0.5, 0]])
    n = len(x)
    got = locate.closest_points_on_triangles(x, np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.tile(c, (n, 1)))
    np.testing.assert_allclose(got, want, atol=1e-15)


def test_triangle_locator_is_exact_against_brute_force():
    from tetpipe._triangulate import triangulate_plc

    plc = two_boxes(-1, -1)
    tris, _ = triangulate_plc(plc)
    loc = locate.TriangleLocator(plc.points, tris, max_samples=5000)
    x = np.random.default_rng(1).uniform(-0.5, 2.5, (400, 3))
    d, tri, closest = loc.query(x)
    n, t = len(x), len(tris)
    xr = np.repeat(x, t, axis=0)
    tv = np.tile(tris, (n, 1))
    cp = locate.closest_points_on_triangles(xr, *(plc.points[tv[:, i]] for i in range(3)))
    brute = np.linalg.norm(cp - xr, axis=1).reshape(n, t).min(axis=1)
    np.testing.assert_allclose(d, brute, rtol=0, atol=1e-14)
    # the triangle and the closest point returned are that distance's own
    own = locate.closest_points_on_triangles(x, *(plc.points[tris[tri, i]] for i in range(3)))
    np.testing.assert_array_equal(closest, own)
    np.testing.assert_allclose(np.linalg.norm(closest - x, axis=1), d, rtol=0, atol=1e-14)


def test_shells_and_winding_signatures_identify_cells():
    from tetpipe._triangulate import triangulate_plc

    plc = nested_boxes(hole=False, regions=False)
    tris, _ = triangulate_plc(plc)
    side_shell, n = shells.surface_shells(plc.points, tris)
    assert n == 4  # outside of the outer box, shell region, both sides of the inner box
    x = np.array([[-1.0, 2, 2], [0.5, 0.5, 0.5], [2.0, 2, 2], [3.5, 3.5, 0.5]])
    sig = shells.winding_signatures(x, plc.points, tris, side_shell, n)
    assert not np.any(sig[0])  # outside: every winding number 0
    assert np.array_equal(sig[1], sig[3])  # two points of the shell region
    assert len({tuple(s) for s in sig[:3]}) == 3
    # volumes out of each shell's cell: outer box 4^3 and inner 2^3 (nested_boxes), the outsides negative
    vol = np.sort(shells.shell_volumes(plc.points - 2.0, tris, side_shell, n))
    np.testing.assert_allclose(vol, [-64.0, -8.0, 8.0, 64.0], rtol=1e-12)


def test_fans_around_an_interface_edge():
    """Two boxes sharing a face: the edges where the interface meets the boundary carry three triangles,
    and their three wedges belong to three different shells (left, right, outside)."""
    from tetpipe._triangulate import triangulate_plc

    plc = two_boxes(0.1, 0.1)
    tris, _ = triangulate_plc(plc)
    f = shells.surface_fans(plc.points, tris)
    assert f.n_shells == 3 and f.edge_count.sum() == 3 * len(tris)
    three = np.flatnonzero(f.edge_count == 3)
    assert len(three) >= 4
    for e in three.tolist():
        slots = np.arange(f.group_start[e], f.group_start[e] + 3)
        assert len(set(f.wedge_shell[slots].tolist())) == 3
        assert set(f.after[slots].tolist()) == set(f.order[slots].tolist())  # a cycle within the fan
    vol = np.sort(shells.shell_volumes(plc.points, tris, f.side_shell, f.n_shells))
    np.testing.assert_allclose(vol, [-2.0, 1.0, 1.0], rtol=1e-12)  # the outside, left and right boxes


@pytest.mark.skipif("pytetwild" not in BACKENDS, reason="pytetwild is not installed")
def test_pytetwild_ignores_quality_bounds_with_a_warning():
    with pytest.warns(UserWarning, match="radius_edge"):
        m = tp.tetrahedralize(box(), backend="pytetwild", radius_edge=1.5, edge_length_fac=0.15)
    m.validate()


# ----------------------------------------------------------------------------- isolation
def _worker_children() -> list[int]:
    """Pids of live `tetpipe.backends._worker` processes whose parent is this process."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == me and b"tetpipe.backends._worker" in cmd:
            out.append(int(d.name))
    return out


@pytest.mark.parametrize("backend", IN_PROCESS)
@pytest.mark.parametrize("hook, signame", [("abort", "SIGABRT"), ("segfault", "SIGSEGV")])
def test_native_crash_in_worker_becomes_backend_error(backend, hook, signame, monkeypatch):
    with monkeypatch.context() as mp, pytest.raises(BackendError, match=signame) as ei:
        mp.setenv("TETPIPE_TEST_FAULT", hook)
        tp.tetrahedralize(box(), backend=backend)
    assert ei.value.backend == backend
    assert f"test hook: {hook}" in ei.value.output  # what the child printed before dying
    # this process survived and the backend still works
    assert tp.tetrahedralize(box(), backend="tetgen-lib" if "tetgen-lib" in BACKENDS else backend).n_tets > 0


@pytest.mark.parametrize("backend", IN_PROCESS)
def test_timeout_kills_the_worker_and_cleans_up(backend, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    t0 = time.perf_counter()
    with pytest.raises(BackendTimeout, match="did not finish within 1 s"):
        monkeypatch.setenv("TETPIPE_TEST_FAULT", "sleep")
        tp.tetrahedralize(box(), backend=backend, timeout=1.0)
    assert time.perf_counter() - t0 < 30
    assert _worker_children() == []
    assert list(tmp_path.iterdir()) == []  # the log folder is gone


@pytest.mark.skipif("tetgen-lib" not in BACKENDS, reason="the tetgen package is not installed")
def test_kernel_exception_is_reported(monkeypatch):
    monkeypatch.setenv("TETPIPE_TEST_FAULT", "raise")
    with pytest.raises(BackendError, match="exception inside the kernel"):
        tp.tetrahedralize(box(), backend="tetgen-lib")


@pytest.mark.skipif("tetgen-lib" not in BACKENDS, reason="the tetgen package is not installed")
def test_isolated_and_in_process_give_the_same_mesh():
    plc = two_boxes(0.01, 0.05)
    a = tp.tetrahedralize(plc, backend="tetgen-lib")
    b = tp.tetrahedralize(plc, backend="tetgen-lib", isolate=False)
    assert a.info["isolated"] is True and b.info["isolated"] is False
    assert a.info["seconds_isolation"] > 0
    np.testing.assert_array_equal(a.tets, b.tets)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.tet_regions, b.tet_regions)
    np.testing.assert_array_equal(a.face_markers, b.face_markers)
    # per-region volume bounds reach TetGen through the region list.  TetGen 1.6 (pip
    # tetgen 0.8.4) honours -a only approximately: measured 1-2 % of the tets over the
    # bound, by up to 1.6x (TetGen 1.5, the reference, never exceeds it; see
    # /work/notes/issue-5.md), so this checks the bulk, not every tet.
    v = a.signed_volumes()
    v1, v2 = v[a.tet_regions == 1], v[a.tet_regions == 2]
    assert np.mean(v1 > 0.01) <= 0.03 and np.mean(v2 > 0.05) <= 0.03
    assert v1.max() <= 2 * 0.01 and v2.max() <= 2 * 0.05
    assert np.median(v1) < 0.01 < np.median(v2)


@pytest.mark.parametrize("backend", IN_PROCESS)
def test_timeout_needs_isolation(backend):
    with pytest.raises(OptionError, match="isolate=True"):
        tp.tetrahedralize(box(), backend=backend, timeout=5, isolate=False)


@pytest.mark.parametrize("backend", IN_PROCESS)
def test_unknown_option_is_an_error(backend):
    with pytest.raises(OptionError, match="no_such_option"):
        tp.tetrahedralize(box(), backend=backend, no_such_option=1)


@pytest.mark.skipif("pytetwild" not in BACKENDS, reason="pytetwild is not installed")
def test_pytetwild_region_volume_bounds_through_a_sizing_field():
    mesh = tp.tetrahedralize(two_boxes(0.0002, 0.005), backend="pytetwild")
    mesh.validate()
    assert "sizing field" in mesh.info["note"]
    v = mesh.signed_volumes()
    v1, v2 = v[mesh.tet_regions == 1], v[mesh.tet_regions == 2]
    # a target, not a hard bound (fTetWild sizes edges, and is not deterministic, even on one
    # thread): with bounds 0.0005 / 0.005 the count ratio was 1.2-2.8 over 9 runs (once 1.20,
    # a failure), so the bounds are 25x apart: count ratio 2.6-3.5, mean-volume ratio
    # 0.29-0.39 over 3 runs (1.03 and 0.98 with one uniform edge instead of the field), with
    # no tet of the coarse box over its bound
    assert len(v1) > 1.2 * len(v2)
    assert v1.mean() < 0.85 * v2.mean()
    assert np.median(v1) < 0.0002 and np.median(v2) < 0.005
    assert np.mean(v2 > 0.005) <= 0.02


@pytest.mark.parametrize("isolate", [True, False])
@pytest.mark.parametrize("backend", IN_PROCESS)
def test_no_scratch_files_left_in_the_working_directory(backend, isolate, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tp.tetrahedralize(box(), backend=backend, max_volume=0.05, isolate=isolate)
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    assert os.getcwd() == str(tmp_path)


def test_tetgen_lib_crash_is_diagnosed_only_when_the_input_intersects_itself():
    """TetGen 1.6 sometimes aborts on self-intersecting input instead of reporting it: the exact test says why."""
    from tetpipe._triangulate import triangulate_plc
    from tetpipe.backends import tetgen_lib

    crash = BackendError("tetgen-lib crashed: the worker process was killed by SIGABRT", "munmap_chunk()", "tetgen-lib")
    good = box()
    tris, tri_facet = triangulate_plc(good)
    assert tetgen_lib._diagnose(crash, good, tris, tri_facet) is None  # a valid box: the crash stands as it is
    pts = np.vstack([good.points, good.points + 0.5])
    tris2 = np.vstack([tris, tris + len(good.points)])
    bad = tp.PLC.from_triangles(pts, tris2, np.repeat([1, 2], len(tris)))
    tris_b, facet_b = triangulate_plc(bad)
    with pytest.raises(BackendError, match=r"self-intersections \(exact test\): \d+ pairs of facets") as err:
        tetgen_lib._diagnose(crash, bad, tris_b, facet_b)
    assert "munmap_chunk()" in str(err.value)  # TetGen's own output is kept
    timeout = BackendTimeout("tetgen-lib did not finish within 1 s", "", "tetgen-lib")
    assert tetgen_lib._diagnose(timeout, bad, tris_b, facet_b) is None


def test_pytetwild_kernel_loads_the_extension_without_pyvista():
    """An isolated pytetwild run imports fTetWild's extension only, not the package's pyvista/VTK."""
    import subprocess
    import sys

    if not ptw.available():
        pytest.skip("pytetwild is not installed")
    code = (
        "import sys; from tetpipe.backends._common import compiled_submodule as c; "
        "m = c('pytetwild', 'PyfTetWildWrapper'); assert callable(m.tetrahedralize_mesh); "
        "print(sorted(k for k in ('pyvista', 'vtk', 'pytetwild') if k in sys.modules)); "
        "import pytetwild.PyfTetWildWrapper as w; print(w is m)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[:2] == ["[]", "True"]  # nothing else loaded; a later import gets the same module
    import json.decoder

    from tetpipe.backends._common import compiled_submodule

    assert compiled_submodule("json", "decoder") is json.decoder  # no extension file: the plain import


def test_tetgen_version_is_asked_once_per_program(monkeypatch, tmp_path):
    """``dpkg-query`` runs once per TetGen program file, not once per mesh (its info names the version)."""
    import subprocess

    from tetpipe.backends import tetgen as tg

    if not tg.available():
        pytest.skip("the TetGen program is not installed")
    calls: list[object] = []
    run = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: calls.append(a) or run(*a, **k))
    tg._version_of.cache_clear()
    first = tg.version()
    assert [tg.version() for _ in range(3)] == [first] * 3
    assert len(calls) == (1 if os.path.realpath(tg.executable()).startswith("/usr/bin/") else 0)
    fake = tmp_path / "tetgen"  # another program: its own answer
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setenv("TETPIPE_TETGEN", str(fake))
    assert tg.version() == "unknown"
