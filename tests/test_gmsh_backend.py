"""The gmsh backend: discrete entities, TetGen's meaning of regions and markers, exact boundary."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from _shapes import box, nested_boxes, two_boxes

import tetpipe as tp
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._triangulate import triangulate_plc
from tetpipe.backends import gmsh as gb
from tetpipe.errors import BackendError, OptionError

pytestmark = pytest.mark.skipif(not gb.available(), reason="gmsh is not installed")

SHAPES = {
    "cube": lambda: box(),
    "hollow": lambda: nested_boxes(hole=True, regions=False),
    "nested": lambda: nested_boxes(hole=False, regions=True),
    "two-region": lambda: two_boxes(-1.0, -1.0),
}
VOLUMES = {"cube": {0: 1.0}, "hollow": {0: 56.0}, "nested": {1: 56.0, 2: 8.0}, "two-region": {1: 1.0, 2: 1.0}}
AREAS = {
    "cube": {1: 6.0},
    "hollow": {1: 96.0, 2: 24.0},
    "nested": {1: 96.0, 2: 24.0},
    "two-region": {1: 5.0, 2: 5.0, 3: 1.0},
}


@functools.cache
def mesh_of(shape: str, algorithm: str = "delaunay", surface: str = "remesh") -> tp.TetMesh:
    plc = SHAPES[shape]()
    lo, hi = plc.bounding_box
    h = float(np.linalg.norm(hi - lo)) / 8
    # one thread: this machine is shared, and HXT's threads only wait on each other here
    return tp.tetrahedralize(plc, backend="gmsh", mesh_size=h, algorithm=algorithm, num_threads=1, surface=surface)


@pytest.mark.parametrize("surface", ["remesh", "triangle"])
@pytest.mark.parametrize("algorithm", ["delaunay", "hxt"])
@pytest.mark.parametrize("shape", list(SHAPES))
def test_meshes_validate_with_exact_volumes_and_areas(shape, algorithm, surface):
    mesh = mesh_of(shape, algorithm, surface)
    mesh.validate()
    assert mesh.info["options"]["surface"] == surface
    assert mesh.info["backend"] == "gmsh" and mesh.info["options"]["algorithm"] == algorithm
    assert mesh.info["version"].startswith("gmsh") and mesh.info["seconds_backend"] > 0
    assert mesh.n_tets > 100
    vols = mesh.region_volumes()
    assert sorted(vols) == sorted(VOLUMES[shape])
    for r, v in VOLUMES[shape].items():
        assert vols[r] == pytest.approx(v, rel=1e-9)
    areas = mesh.marker_areas()
    assert sorted(areas) == sorted(AREAS[shape])
    for m, a in AREAS[shape].items():
        assert areas[m] == pytest.approx(a, rel=1e-9)


@pytest.mark.parametrize("surface", ["remesh", "triangle"])
@pytest.mark.parametrize("shape", list(SHAPES))
def test_boundary_is_preserved_exactly(shape, surface):
    """Every output face lies on an input facet (distance ~ round-off) and carries its marker."""
    plc = SHAPES[shape]()
    mesh = mesh_of(shape, surface=surface)
    tris, tri_facet = triangulate_plc(plc)
    lo, hi = plc.bounding_box
    diag = float(np.linalg.norm(hi - lo))
    loc = TriangleLocator(plc.points, tris)
    fp = mesh.points[mesh.faces]
    d_v, _, _ = loc.query(fp.reshape(-1, 3))
    assert d_v.max() <= 1e-12 * diag
    d_c, tri, _ = loc.query(fp.mean(axis=1))
    assert d_c.max() <= 1e-12 * diag
    # the facet under each face's centroid has the face's marker (faces are inside one facet)
    inner = d_c <= 1e-12 * diag
    assert np.array_equal(plc.facet_markers[tri_facet[tri[inner]]], mesh.face_markers[inner])
    # the faces are exactly the boundary and interfaces of the tets, and the PLC corners are kept
    bf, _ = mesh.boundary_faces(interfaces=True)
    assert len(bf) == len(mesh.faces)
    assert {tuple(r) for r in np.sort(bf, axis=1).tolist()} == {tuple(r) for r in np.sort(mesh.faces, axis=1).tolist()}
    kept = {tuple(p) for p in mesh.points.tolist()}
    assert all(tuple(p) in kept for p in plc.points.tolist())


def test_hollow_box_has_no_tet_in_the_cavity_and_markers_on_their_shells():
    mesh = mesh_of("hollow")
    c = mesh.points[mesh.tets].mean(axis=1)
    assert not np.any(np.all((c > 1.0) & (c < 3.0), axis=1))
    r1 = np.abs(mesh.points[mesh.faces[mesh.face_markers == 1]].mean(axis=1) - 2.0).max(axis=1)
    r2 = np.abs(mesh.points[mesh.faces[mesh.face_markers == 2]].mean(axis=1) - 2.0).max(axis=1)
    assert np.allclose(r1, 2.0, rtol=0, atol=1e-12) and np.allclose(r2, 1.0, rtol=0, atol=1e-12)


def test_two_regions_mean_what_the_seeds_say():
    mesh = mesh_of("two-region")
    c = mesh.points[mesh.tets].mean(axis=1)
    assert np.all(c[mesh.tet_regions == 1, 0] < 1.0) and np.all(c[mesh.tet_regions == 2, 0] > 1.0)
    f3 = mesh.points[mesh.faces[mesh.face_markers == 3]]
    assert np.all(np.abs(f3[..., 0] - 1.0) <= 1e-15)


def test_unseeded_inner_cell_gets_attribute_zero_like_tetgen():
    plc = nested_boxes(hole=False, regions=False)
    m = tp.tetrahedralize(plc, backend="gmsh", mesh_size=1.0, algorithm="delaunay", num_threads=1, check=False)
    ref = tp.tetrahedralize(plc, backend="tetgen", check=False)
    assert sorted(m.region_volumes()) == sorted(ref.region_volumes()) == [0]
    assert m.volume() == pytest.approx(64.0, rel=1e-12)
    # the inner box's facets separate two cells of one region: kept as marked faces, as TetGen does
    assert ref.marker_areas()[2] == pytest.approx(24.0, rel=1e-12)
    assert m.marker_areas()[2] == pytest.approx(24.0, rel=1e-12)


def test_region_volume_bounds_become_sizes():
    plc = nested_boxes(hole=False, regions=True, inner_max_volume=0.002, outer_max_volume=0.5)
    m = tp.tetrahedralize(plc, backend="gmsh", algorithm="delaunay", num_threads=1)
    v = m.signed_volumes()
    inner, outer = np.median(v[m.tet_regions == 2]), np.median(v[m.tet_regions == 1])
    # a Gmsh size is a target edge, not a bound: the inner tets are about the regular tet
    # of the bound (measured 1.5x), the outer ones much coarser
    assert 0.5 * 0.002 < inner < 2 * 0.002
    assert outer > 2 * inner
    free = tp.tetrahedralize(nested_boxes(False, True), backend="gmsh", algorithm="delaunay", num_threads=1)
    assert np.median(free.signed_volumes()[free.tet_regions == 2]) > 5 * inner


def test_max_volume_is_the_regular_tet_edge():
    assert gb.edge_length_for_volume(1.0 / (6 * np.sqrt(2))) == pytest.approx(1.0, rel=1e-15)
    m = tp.tetrahedralize(box(), backend="gmsh", max_volume=1e-3, algorithm="delaunay", num_threads=1)
    assert m.info["mesh_size"] == pytest.approx(gb.edge_length_for_volume(1e-3))
    # tets of about that edge: the mean volume is of the order of the bound
    assert 0.3e-3 < m.volume() / m.n_tets < 3e-3


def test_in_process_run_matches_the_cells():
    m = tp.tetrahedralize(two_boxes(-1, -1), backend="gmsh", mesh_size=0.3, algorithm="delaunay", isolate=False)
    assert m.info["isolated"] is False
    m.validate()
    assert m.region_volumes()[1] == pytest.approx(1.0, rel=1e-12)


def test_keep_surface_uses_the_input_triangles():
    plc = box()
    m = tp.tetrahedralize(plc, backend="gmsh", surface="keep", algorithm="delaunay", num_threads=1)
    assert len(m.faces) == 12  # the cube's triangulated facets, untouched
    assert m.volume() == pytest.approx(1.0, rel=1e-12)


def test_options_are_checked():
    with pytest.raises(OptionError, match="algorithm"):
        tp.tetrahedralize(box(), backend="gmsh", algorithm="frontal")
    with pytest.raises(OptionError, match="no_such_option"):
        tp.tetrahedralize(box(), backend="gmsh", no_such_option=1)
    with pytest.raises(OptionError, match="isolate=True"):
        tp.tetrahedralize(box(), backend="gmsh", timeout=5, isolate=False)
    with pytest.warns(UserWarning, match="radius_edge"):
        tp.tetrahedralize(box(), backend="gmsh", radius_edge=1.5, mesh_size=0.5, algorithm="delaunay")


def test_gmsh_abort_is_a_backend_error(monkeypatch):
    monkeypatch.setenv("TETPIPE_TEST_FAULT", "abort")
    with pytest.raises(BackendError, match="SIGABRT"):
        tp.tetrahedralize(box(), backend="gmsh")
