"""TetMesh: contract, validate(), conversions and file round trips."""

from __future__ import annotations

import numpy as np
import pytest
from _shapes import nested_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.errors import MeshError

REG_TET = np.array([[1, 1, 1], [1, -1, -1], [-1, -1, 1], [-1, 1, -1]], float)  # positively oriented


def single(tet=(0, 1, 2, 3)):
    return tp.TetMesh(REG_TET, [tet])


def test_fields_are_read_only_and_coerced():
    m = single()
    assert m.points.dtype == np.float64 and m.tets.dtype == np.int64
    assert m.tet_regions.dtype == np.int32 and m.tet_regions.tolist() == [0]
    with pytest.raises(ValueError):
        m.points[0, 0] = 5.0
    with pytest.raises(MeshError, match=r"shape \(n, 4\), got \(1, 3\)"):
        tp.TetMesh(REG_TET, [[0, 1, 2]])


def test_handover_skips_the_copy_and_still_checks():
    pts = REG_TET.copy()
    m = tp.TetMesh(points=tp.mesh.Handover(pts), tets=[[0, 1, 2, 3]])
    assert np.shares_memory(m.points, pts) and not m.points.flags.writeable
    plain = tp.TetMesh(points=pts, tets=[[0, 1, 2, 3]])
    assert not np.shares_memory(plain.points, pts)
    with pytest.raises(MeshError, match=r"shape \(n, 4\), got \(1, 3\)"):
        tp.TetMesh(REG_TET, tp.mesh.Handover(np.array([[0, 1, 2]])))


def test_validate_catches_each_violation():
    m = single()
    assert m.volume() == pytest.approx(8 / 3)
    m.validate()
    with pytest.raises(MeshError, match="not positively oriented"):
        single((0, 1, 3, 2)).validate()
    single((0, 1, 3, 2)).oriented().validate()
    with pytest.raises(MeshError, match="outside"):
        tp.TetMesh(REG_TET, [[0, 1, 2, 4]]).validate()
    with pytest.raises(MeshError, match="used by no tet"):
        tp.TetMesh(np.vstack([REG_TET, [[5, 5, 5]]]), [[0, 1, 2, 3]]).validate()
    with pytest.raises(MeshError, match="repeat a vertex"):
        tp.TetMesh(REG_TET, [[0, 1, 1, 3]]).validate()
    with pytest.raises(MeshError, match="not faces of any tet"):
        tp.TetMesh(
            np.vstack([REG_TET, [[2, 2, 2]]]), [[0, 1, 2, 3], [0, 1, 2, 4]], faces=[[1, 2, 4], [0, 3, 4]]
        ).oriented().validate()
    faces, _ = single().boundary_faces()
    with pytest.raises(MeshError, match="missing"):
        tp.TetMesh(REG_TET, [[0, 1, 2, 3]], faces=faces[:3]).validate()
    tp.TetMesh(REG_TET, [[0, 1, 2, 3]], faces=faces).validate()


def test_boundary_faces_point_outward():
    faces, owner = single().boundary_faces()
    p = REG_TET[faces]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    outward = p.mean(axis=1)  # the centroid is at the origin
    assert np.all(np.einsum("ij,ij->i", normal, outward) > 0)


@requires_tetgen
@pytest.mark.parametrize("suffix", [".vtu", ".msh", ".xdmf", ".node", ".vtk"])
def test_save_load_roundtrip_keeps_regions_and_markers(tmp_path, suffix):
    mesh = tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=1.0)
    path = mesh.save(tmp_path / f"m{suffix}")
    back = tp.TetMesh.load(path)
    assert np.allclose(back.points, mesh.points, rtol=0, atol=0)
    assert np.array_equal(back.tets, mesh.tets)
    assert np.array_equal(back.tet_regions, mesh.tet_regions)
    assert np.array_equal(back.faces, mesh.faces)
    assert np.array_equal(back.face_markers, mesh.face_markers)
    assert not any(p.name.endswith(".tmp") or p.name.startswith(".") for p in tmp_path.iterdir())


@requires_tetgen
def test_meshio_and_pyvista_conversion():
    mesh = tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=1.0)
    m = mesh.to_meshio()
    assert m.cells_dict["tetra"].shape == mesh.tets.shape
    back = tp.TetMesh.from_meshio(m)
    assert np.array_equal(back.tet_regions, mesh.tet_regions)
    pv = pytest.importorskip("pyvista")
    grid = mesh.to_pyvista()
    assert isinstance(grid, pv.UnstructuredGrid)
    assert grid.volume == pytest.approx(64.0)
    assert np.array_equal(tp.TetMesh.from_pyvista(grid).tet_regions, mesh.tet_regions)


def test_unreadable_mesh_file_is_a_tetpipe_error_not_an_exit(tmp_path):
    bad = tmp_path / "bad.vtu"
    bad.write_text("garbage")
    with pytest.raises(tp.PolyFormatError, match="bad.vtu"):
        tp.TetMesh.load(bad)


def test_written_files_have_ordinary_permissions(tmp_path):
    import os

    from tetpipe._io import atomic_write

    old = os.umask(0o022)
    try:
        with atomic_write(tmp_path / "a.txt") as fh:
            fh.write("x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_signed_volumes_in_blocks_match_the_determinant(monkeypatch):
    """Blocks of VOLUME_BLOCK tets (here 7 blocks, the last one short) give each tet's det / 6."""
    from tetpipe import mesh as mesh_mod

    rng = np.random.default_rng(3)
    pts = rng.normal(size=(50, 3))
    tets = rng.integers(0, 50, size=(1000, 4))
    ref = np.linalg.det(pts[tets[:, 1:]] - pts[tets[:, :1]]) / 6.0
    monkeypatch.setattr(mesh_mod, "VOLUME_BLOCK", 150)
    got = mesh_mod.signed_volumes(pts, tets)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
    assert np.any(got < 0) and np.any(got > 0)
