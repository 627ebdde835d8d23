"""The reference backend against the real TetGen program."""

from __future__ import annotations

import os

import numpy as np
import pytest
from _shapes import box, nested_boxes, two_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.backends import tetgen as tg
from tetpipe.errors import BackendError, BackendTimeout, BackendUnavailable, GeometryError, OptionError

pytestmark = requires_tetgen


def test_paper_fig8_cube(cube_poly_path):
    plc = tp.poly.read_poly(cube_poly_path)
    assert plc.n_points == 8 and plc.n_facets == 6
    mesh = tp.tetrahedralize(plc, backend="tetgen", max_volume=0.05, radius_edge=1.414)
    mesh.validate()
    assert mesh.volume() == pytest.approx(8.0, rel=1e-12)
    assert mesh.n_tets > 8 / 0.05
    assert mesh.info["switches"] == "-p180q1.414a0.05zQ"
    assert mesh.info["backend"] == "tetgen" and mesh.info["seconds_backend"] > 0
    assert np.all(mesh.signed_volumes() > 0)
    # the boundary triangles cover the cube's surface exactly once
    assert sum(mesh.marker_areas().values()) == pytest.approx(24.0, rel=1e-12)


def test_hollow_box_with_hole_point():
    mesh = tp.tetrahedralize(nested_boxes(hole=True, regions=False), max_volume=0.5)
    mesh.validate()
    assert mesh.volume() == pytest.approx(64 - 8, rel=1e-12)
    areas = mesh.marker_areas()
    assert areas[1] == pytest.approx(96.0) and areas[2] == pytest.approx(24.0)


def test_nested_boxes_without_hole_give_two_regions():
    mesh = tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=0.5)
    mesh.validate()
    vols = mesh.region_volumes()
    assert sorted(vols) == [1, 2]
    assert vols[1] == pytest.approx(56.0, rel=1e-12)
    assert vols[2] == pytest.approx(8.0, rel=1e-12)
    # the interface is in the face list, with its marker
    assert mesh.marker_areas()[2] == pytest.approx(24.0)


def test_per_region_max_volume_gives_denser_region():
    mesh = tp.tetrahedralize(two_boxes(max_left=0.001, max_right=0.05))
    mesh.validate()
    vol = mesh.signed_volumes()
    left, right = vol[mesh.tet_regions == 1], vol[mesh.tet_regions == 2]
    assert left.max() <= 0.001 * (1 + 1e-9)
    assert right.max() <= 0.05 * (1 + 1e-9)
    assert right.max() > 0.001  # the right box was not meshed as finely
    assert len(left) > 5 * len(right)
    assert mesh.region_volumes() == pytest.approx({1: 1.0, 2: 1.0}, rel=1e-12)


def test_interface_faces_shared_by_two_regions():
    mesh = tp.tetrahedralize(two_boxes(0.01, 0.01))
    iface = mesh.faces[mesh.face_markers == 3]
    assert len(iface) > 0
    cent = mesh.points[iface].mean(axis=1)
    assert np.allclose(cent[:, 0], 1.0)


def test_self_intersecting_input_is_a_backend_error():
    # two boxes overlapping without sharing their surfaces
    a = box((0, 0, 0), (2, 2, 2))
    b = box((1, 1, 1), (3, 3, 3))
    pts = np.vstack([a.points, b.points])
    quads = np.vstack([a.polygons_of_size(4)[0], b.polygons_of_size(4)[0] + 8])
    plc = tp.PLC.from_triangles(pts, quads)
    with pytest.raises(BackendError) as info:
        tp.tetrahedralize(plc, check=False)
    assert "TetGen" in str(info.value)
    assert info.value.output  # TetGen's own explanation is carried along


def test_invalid_inputs_never_reach_tetgen():
    plc = box()
    with pytest.raises(GeometryError, match="NaN or infinite"):
        tp.tetrahedralize(plc.replace(points=np.where(np.eye(8, 3, dtype=bool), np.nan, plc.points)))
    bad = tp.PLC.from_triangles(plc.points, np.array([[0, 1, 2, 99]]))
    with pytest.raises(GeometryError, match="point 99"):
        tp.tetrahedralize(bad)
    with pytest.raises(OptionError, match="max_volume"):
        tp.tetrahedralize(plc, max_volume=-1)
    with pytest.raises(OptionError, match="unknown backend"):
        tp.tetrahedralize(plc, backend="nope")
    with pytest.raises(OptionError, match="unknown option"):
        tp.tetrahedralize(plc, frobnicate=True)


def test_timeout_kills_tetgen_and_cleans_up(tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    with pytest.raises(BackendTimeout):
        tp.tetrahedralize(box(), max_volume=1e-7, timeout=0.5)
    assert not any(p.name.startswith("tetpipe-tetgen-") for p in tmp_path.iterdir())
    assert _processes_in(tmp_path) == []


def _processes_in(folder) -> list[int]:
    """Pids of processes whose working directory lies in `folder` (TetGen runs in its temp dir)."""
    pids = []
    for proc in os.listdir("/proc"):
        if proc.isdigit():
            try:
                cwd = os.readlink(f"/proc/{proc}/cwd")
            except OSError:
                continue
            if cwd.startswith(str(folder)):
                pids.append(int(proc))
    return pids


def test_missing_program_gives_install_hint(monkeypatch):
    monkeypatch.setenv("TETPIPE_TETGEN", "/nonexistent/tetgen")
    assert "tetgen" not in tp.backends.available()
    with pytest.raises(BackendUnavailable, match="apt-get install tetgen"):
        tp.tetrahedralize(box())


def test_crash_becomes_backend_error(tmp_path, monkeypatch):
    fake = tmp_path / "tetgen"
    fake.write_text("#!/bin/sh\necho 'about to crash'\nkill -SEGV $$\n")
    fake.chmod(0o755)
    monkeypatch.setenv("TETPIPE_TETGEN", str(fake))
    with pytest.raises(BackendError, match="SIGSEGV") as info:
        tp.tetrahedralize(box())
    assert "about to crash" in info.value.output


def test_exit_zero_without_mesh_is_an_error(tmp_path, monkeypatch):
    fake = tmp_path / "tetgen"
    fake.write_text("#!/bin/sh\necho 'Opening plc.poly.'\nexit 0\n")
    fake.chmod(0o755)
    monkeypatch.setenv("TETPIPE_TETGEN", str(fake))
    with pytest.raises(BackendError, match="wrote no mesh"):
        tp.tetrahedralize(box())


def test_keep_files_and_verbose(tmp_path):
    mesh = tp.tetrahedralize(box(), max_volume=0.01, verbose=True, keep_files=tmp_path)
    assert (tmp_path / "plc.poly").exists() and (tmp_path / "plc.1.ele").exists()
    assert "Smallest dihedral" in mesh.info["output"]
    again = tp.TetMesh.load(tmp_path / "plc.1.ele")
    assert again.n_tets == mesh.n_tets


def test_switch_building():
    plc = two_boxes(0.1, -1)
    assert tg.build_switches(plc, radius_edge=1.2, min_dihedral=18) == "p180q1.2/18aAzQ"
    assert tg.build_switches(None, max_volume=1e-3, quality=False, verbose=True) == "p180a0.001zV"
    assert os.path.basename(tg.executable() or "") == "tetgen"


def test_check_rejects_self_intersection_before_tetgen(monkeypatch):
    a = box((0, 0, 0), (2, 2, 2))
    b = box((1, 1, 1), (3, 3, 3))
    plc = tp.PLC.from_triangles(np.vstack([a.points, b.points]), np.vstack([a.polygons_of_size(4)[0], b.polygons_of_size(4)[0] + 8]))
    monkeypatch.setenv("TETPIPE_TETGEN", "/bin/false")  # TetGen must never be run
    with pytest.raises(GeometryError, match="intersect"):
        tp.tetrahedralize(plc)


def test_check_is_cached_per_plc(monkeypatch):
    from tetpipe import recommendations

    calls = []
    real = recommendations.check
    monkeypatch.setattr(recommendations, "check", lambda plc, **kw: calls.append(1) or real(plc, **kw))
    plc = box()
    tp.tetrahedralize(plc)
    tp.tetrahedralize(plc, max_volume=0.1)
    assert len(calls) == 1
