"""The gmsh backend on curved triangle surfaces (issue 19): exact, and the scan's triangles kept.

A curved scan's triangles are each alone in their plane: with the default
``surface="remesh"`` and no size that asks for smaller triangles, Gmsh keeps
them (nothing to remesh in their plane) and meshes the volume; planar groups of
several triangles are still remeshed, conforming to the kept triangles beside
them.  The mesh volume must equal the enclosed volume of the input to 1e-12
(relative) and every input triangle must be the union of output boundary
triangles carrying its marker.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _shapes import cube_sphere, enclosed_volume

import tetpipe as tp
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._triangulate import triangulate_plc
from tetpipe.backends import gmsh as gb
from tetpipe.io import read_surface

pytestmark = [
    pytest.mark.skipif(not gb.available(), reason="gmsh is not installed"),
    pytest.mark.filterwarnings("ignore::tetpipe.recommendations.GeometryWarning"),
]

CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
#: closed, valid corpus scans gmsh meshes in about a second each (every triangle alone in its plane)
CORPUS_SCANS = ["fish_low_resolution", "spot_low_resolution", "torus"]


def _areas(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def _check_exact(mesh: tp.TetMesh, plc: tp.PLC, volume: float | None = None) -> None:
    """Volume to 1e-12 (the facets' enclosed volume unless given); every output face on one input
    facet with its marker; the faces on each input facet cover its area (the facet is the union of
    output boundary triangles)."""
    tris, tri_facet = triangulate_plc(plc)
    points = plc.points
    volume = enclosed_volume(points, tris) if volume is None else volume
    assert mesh.volume() == pytest.approx(volume, rel=1e-12, abs=0)
    diag = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    loc = TriangleLocator(points, tris)
    fp = mesh.points[mesh.faces]
    d_v, _, _ = loc.query(fp.reshape(-1, 3))
    assert d_v.max() <= 1e-12 * diag
    d_c, under, _ = loc.query(fp.mean(axis=1))
    assert d_c.max() <= 1e-12 * diag
    facet = tri_facet[under]
    assert np.array_equal(mesh.face_markers, plc.facet_markers[facet])
    covered = np.bincount(facet, weights=_areas(mesh.points, mesh.faces), minlength=plc.n_facets)
    wanted = np.bincount(tri_facet, weights=_areas(points, tris), minlength=plc.n_facets)
    np.testing.assert_allclose(covered, wanted, rtol=1e-9)
    bf, _ = mesh.boundary_faces(interfaces=True)
    assert len(bf) == len(mesh.faces)


def _same_triangles(pa: np.ndarray, ta: np.ndarray, pb: np.ndarray, tb: np.ndarray) -> bool:
    """The two triangle sets are the same triangles (by corner coordinates, any order)."""

    def keys(p, t):
        c = p[t]  # (n, 3, 3)
        order = np.lexsort(c.transpose(2, 0, 1)[::-1])  # sort the corners of each triangle
        c = np.take_along_axis(c, order[..., None], axis=1)
        return {tuple(r) for r in c.reshape(len(t), 9).tolist()}

    return keys(pa, ta) == keys(pb, tb)


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"the shared corpus is not at {CORPUS} (a user's own clone)")
@pytest.mark.parametrize("name", CORPUS_SCANS)
def test_corpus_scans_mesh_exactly_with_their_markers(name):
    s = read_surface(CORPUS / f"{name}.obj")
    # seven markers in stripes across the surface: the kept triangles of one marker are one surface
    markers = (1 + np.arange(len(s.faces)) % 7).astype(np.int64)
    plc = tp.PLC.from_triangles(s.points, s.faces, markers)
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1)
    mesh.validate()
    assert mesh.info["options"]["surface"] == "remesh"
    assert mesh.info["n_surfaces_remeshed"] == 0  # a scan: every triangle alone in its plane
    assert mesh.info["n_surface_entities"] == 7
    _check_exact(mesh, plc)
    assert _same_triangles(mesh.points, mesh.faces, s.points, s.faces)


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"the shared corpus is not at {CORPUS} (a user's own clone)")
def test_corpus_scan_through_from_surface_keeps_the_enclosed_volume():
    path = CORPUS / "bunny.obj"
    s = read_surface(path)
    plc = tp.Assembly((tp.geometry.from_surface(path),)).to_plc()
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1)
    assert mesh.volume() == pytest.approx(enclosed_volume(s.points, s.faces), rel=1e-12, abs=0)
    assert sum(mesh.marker_areas().values()) == pytest.approx(_areas(s.points, s.faces).sum(), rel=1e-12)


def _dome(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A cube sphere whose lower half is pressed flat onto z = 0: a curved dome on a planar disk."""
    pts, tris = cube_sphere(n)
    pts[:, 2] = np.maximum(pts[:, 2], 0.0)
    return pts, tris[_areas(pts, tris) > 1e-14]  # triangles of the equator ring pressed to segments


def test_curved_dome_keeps_its_triangles_and_remeshes_the_flat_disk():
    pts, tris = _dome(8)
    # the user's path: the disk's coplanar triangles become one polygon facet
    plc = tp.Assembly((tp.geometry.from_surface((pts, tris), name="dome"),)).to_plc()
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1)
    mesh.validate()
    _check_exact(mesh, plc)
    flat = np.all(mesh.points[mesh.faces][:, :, 2] == 0.0, axis=1)
    curved = pts[tris][:, :, 2].max(axis=1) > 0.0
    assert _same_triangles(mesh.points, mesh.faces[~flat], pts, tris[curved])  # the dome as given
    # the disk is one planar group, remeshed by Gmsh inside the dome's fixed rim
    disk = mesh.faces[flat]
    ptris, _ = triangulate_plc(plc)
    pflat = ptris[np.all(plc.points[ptris][:, :, 2] == 0.0, axis=1)]  # the disk facet's triangulation
    assert mesh.info["n_surfaces_remeshed"] == 1
    assert not _same_triangles(mesh.points, disk, plc.points, pflat)
    # the disk's rim (edges of one disk face) is the dome's rim as given: no new node on it
    e = np.sort(disk[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges, count = np.unique(e, axis=0, return_counts=True)
    rim_out = {tuple(p) for p in mesh.points[np.unique(edges[count == 1])].tolist()}
    top = np.unique(tris[curved])
    rim_in = {tuple(p) for p in pts[top[pts[top, 2] == 0.0]].tolist()}
    assert rim_out == rim_in


def test_keep_gives_back_every_input_triangle_with_its_marker():
    pts, tris = _dome(8)
    markers = np.where(pts[tris][:, :, 2].max(axis=1) > 0.0, 1, 2)
    plc = tp.PLC.from_triangles(pts, tris, markers)
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1, surface="keep")
    assert mesh.info["n_surfaces_remeshed"] == 0 and mesh.info["n_surface_entities"] == 2
    _check_exact(mesh, plc)
    assert _same_triangles(mesh.points, mesh.faces, pts, tris)


def test_a_size_below_the_triangles_remeshes_them_in_their_planes():
    pts, tris = _dome(6)
    markers = np.arange(1, len(tris) + 1)
    plc = tp.PLC.from_triangles(pts, tris, markers)  # every triangle its own facet and marker
    longest = np.sqrt(max(((pts[tris[:, i]] - pts[tris[:, (i + 1) % 3]]) ** 2).sum(1).max() for i in range(3)))
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1, mesh_size=0.5 * longest)
    assert mesh.info["n_surfaces_remeshed"] > 0.5 * mesh.info["n_surfaces"]
    assert len(mesh.faces) > 2 * len(tris)
    _check_exact(mesh, plc)


def test_curved_body_in_remeshed_air_shares_its_kept_surface():
    """A ball of kept triangles inside an air box whose six faces Gmsh remeshes: two volumes on one
    kept entity, each region exact."""
    pts, tris = cube_sphere(6)
    plc = tp.Assembly((tp.geometry.from_surface((pts, tris), name="ball"),)).with_air(1.0).to_plc()
    mesh = tp.tetrahedralize(plc, backend="gmsh", num_threads=1)
    mesh.validate()
    assert mesh.info["n_surfaces_remeshed"] == 6 and mesh.info["n_volumes"] == 2
    vols = mesh.region_volumes()
    ball = enclosed_volume(pts, tris)
    assert min(vols.values()) == pytest.approx(ball, rel=1e-12, abs=0)
    assert sum(vols.values()) == pytest.approx(4.0**3, rel=1e-12)
    _check_exact(mesh, plc, volume=4.0**3)
    faces_on_ball = mesh.faces[np.abs(np.linalg.norm(mesh.points[mesh.faces].mean(axis=1), axis=1)) < 1.5]
    assert _same_triangles(mesh.points, faces_on_ball, pts, tris)
