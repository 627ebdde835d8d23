"""tp.tetrahedralize(size=...): float, callable and background-mesh size fields, on small cubes."""

from __future__ import annotations

import numpy as np
import pytest
from _shapes import two_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe import sizefield
from tetpipe._kernels.tets import kuhn_grid
from tetpipe.backends import available as backends_available
from tetpipe.errors import MeshError, OptionError
from tetpipe.quality import size_conformity

BACKENDS = backends_available()
C = np.array([1.0, 1.0, 1.0])  # centre of the cube model [0, 2]^3
R = np.sqrt(3.0)  # |c|: centre to corner


def graded(lo: float, hi: float):
    """h = lo at the centre of the cube, hi at its corners, linear in the distance to the centre."""
    return lambda x: lo + (hi - lo) * np.linalg.norm(np.asarray(x) - C, axis=1) / R


def cube() -> tp.PLC:
    return tp.geometry.MODELS["cube"]().to_plc()


def contrast(mesh: tp.TetMesh, size) -> tuple[float, float]:
    """Mean edge length near the corners / near the centre: achieved, requested."""
    sc = size_conformity(mesh, size)
    d = np.linalg.norm(sc.midpoints - C, axis=1)
    centre, corner = d < 0.35 * R, d > 0.8 * R
    return (
        float(sc.lengths[corner].mean() / sc.lengths[centre].mean()),
        float(sc.requested[corner].mean() / sc.requested[centre].mean()),
    )


# ------------------------------------------------------------------ measuring
def test_size_conformity_of_one_tet():
    pts = np.array([[1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]], float)  # regular, edge 2 sqrt 2
    mesh = tp.TetMesh(points=pts, tets=[[0, 1, 2, 3]])
    sc = size_conformity(mesh, np.sqrt(2.0))
    assert len(sc.ratios) == 6
    assert np.allclose(sc.ratios, 2.0)
    p = sc.percentiles()
    assert list(p) == ["min", "p5", "p50", "p95", "max"]
    assert p["p50"] == pytest.approx(2.0)
    # a callable is evaluated at the edge midpoints
    sc2 = size_conformity(mesh, lambda x: 1.0 + x[:, 0] ** 2)
    assert np.allclose(sc2.requested, 1.0 + sc2.midpoints[:, 0] ** 2)
    assert np.allclose(sc2.ratios, sc2.lengths / sc2.requested)
    assert np.allclose(sc2.lengths, 2 * np.sqrt(2.0))


def test_background_mesh_interpolates_linear_fields_exactly():
    pts, tets = kuhn_grid(np.zeros(3), np.full(3, 2.0), 4)
    lin = lambda x: 0.3 + 0.1 * x[:, 0] - 0.05 * x[:, 1] + 0.02 * x[:, 2]  # noqa: E731
    bg = tp.TetMesh(points=pts, tets=tets, point_data={"size": lin(pts)})
    x = np.random.default_rng(1).uniform(0, 2, (500, 3))
    assert np.allclose(sizefield.evaluate(bg, x), lin(x), rtol=0, atol=1e-12)
    # outside the background: the nearest value, not an extrapolation
    out = sizefield.evaluate(bg, np.array([[3.0, 1.0, 1.0]]))
    assert out[0] == pytest.approx(lin(np.array([[2.0, 1.0, 1.0]]))[0])


def test_kuhn_grid_is_a_positive_tiling():
    pts, tets = kuhn_grid(np.zeros(3), np.array([2.0, 1.0, 1.0]), 4)
    v = tp.mesh.signed_volumes(pts, tets)
    assert np.all(v > 0)
    assert v.sum() == pytest.approx(2.0)


def test_point_data_checked_and_exported():
    pts, tets = kuhn_grid(np.zeros(3), np.ones(3), 1)
    with pytest.raises(MeshError, match=r"point_data\['size'\] must have length 8"):
        tp.TetMesh(points=pts, tets=tets, point_data={"size": np.ones(7)})
    m = tp.TetMesh(points=pts, tets=tets, point_data={"size": np.arange(8.0)})
    back = tp.TetMesh.from_meshio(m.to_meshio())
    assert np.array_equal(back.point_data["size"], np.arange(8.0))
    assert np.array_equal(m.to_pyvista().point_data["size"], np.arange(8.0))


# ------------------------------------------------------------------ TetGen
@requires_tetgen
def test_tetgen_graded_field():
    h = graded(0.1, 0.4)
    mesh = tp.tetrahedralize(cube(), size=h)
    assert "m" in mesh.info["switches"]
    sc = mesh.info["size_conformity"]
    assert 0.6 <= sc["p50"] <= 1.6, sc
    assert sc == pytest.approx(size_conformity(mesh, h).as_dict())
    got, want = contrast(mesh, h)
    assert want > 1.8
    assert got > 0.6 * want, (got, want)  # the grading is kept, not flattened
    assert mesh.info["size"]["source"] == "callable"
    assert mesh.info["size"]["min"] == pytest.approx(0.1, rel=0.05)


@requires_tetgen
def test_tetgen_float_size():
    coarse = tp.tetrahedralize(cube(), size=0.5)
    fine = tp.tetrahedralize(cube(), size=0.25)
    for mesh in (coarse, fine):
        assert 0.6 <= mesh.info["size_conformity"]["p50"] <= 1.6
    assert fine.n_tets > 4 * coarse.n_tets  # (0.5 / 0.25)^3 = 8 in theory


@requires_tetgen
def test_tetgen_background_mesh():
    pts, tets = kuhn_grid(np.full(3, -0.01), np.full(3, 2.01), 8)
    h = graded(0.1, 0.4)
    bg = tp.TetMesh(points=pts, tets=tets, point_data={"size": h(pts)})
    mesh = tp.tetrahedralize(cube(), size=bg)
    assert mesh.info["size"]["source"] == "mesh"
    assert 0.6 <= mesh.info["size_conformity"]["p50"] <= 1.6
    got, want = contrast(mesh, h)
    assert got > 0.6 * want


@requires_tetgen
def test_tightest_of_size_and_max_volume():
    mv = 0.002
    mesh = tp.tetrahedralize(cube(), size=0.5, max_volume=mv)
    assert mesh.signed_volumes().max() <= mv * (1 + 1e-9)  # TetGen's -a is a hard bound
    assert mesh.info["size_conformity"]["p50"] < 0.6  # far finer than the size asks


@requires_tetgen
def test_tightest_of_size_and_region_bounds():
    plc = two_boxes(0.0005, -1.0)  # left box bounded, right box free
    mesh = tp.tetrahedralize(plc, size=0.25)
    v = mesh.signed_volumes()
    assert v[mesh.tet_regions == 1].max() <= 0.0005 * (1 + 1e-9)
    sc = size_conformity(mesh, 0.25)
    right = sc.midpoints[:, 0] > 1.2
    assert 0.6 <= np.median(sc.ratios[right]) <= 1.6  # the size governs where no bound is tighter


# ------------------------------------------------------------------ bad input
def _nan(x):
    v = np.ones(len(x))
    v[3] = np.nan
    return v


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda x: np.zeros(len(x)), r"`size\(points\)` must be positive and finite, got 0\.0 at point \["),
        (lambda x: -np.ones(len(x)), r"`size\(points\)` must be positive"),
        (_nan, r"`size\(points\)` must be positive and finite, got nan"),
        (lambda x: np.full(len(x), np.inf), r"`size\(points\)` must be positive and finite, got inf"),
        (lambda x: np.ones(len(x) - 1), r"`size\(points\)` must have shape \(\d+,\)"),
        (lambda x: np.ones((len(x), 1)), r"`size\(points\)` must have shape \(\d+,\).*got \(\d+, 1\)"),
        (lambda x: ["a"] * len(x), r"`size\(points\)` must return numbers"),
        (lambda x: 1 / 0, r"`size\(points\)` raised ZeroDivisionError"),
        (0.0, "`size` must be a positive finite edge length"),
        (float("nan"), "`size` must be a positive finite edge length"),
        (float("inf"), "`size` must be a positive finite edge length"),
        ("fine", "`size` must be a number, a callable"),
        (True, "`size` must be a number, a callable"),
    ],
)
def test_bad_size(bad, match, monkeypatch):
    monkeypatch.setenv("TETPIPE_TETGEN", "/bin/false")  # TetGen must never run
    with pytest.raises(OptionError, match=match):
        tp.tetrahedralize(cube(), size=bad)


def test_background_mesh_without_size_field(monkeypatch):
    monkeypatch.setenv("TETPIPE_TETGEN", "/bin/false")
    pts, tets = kuhn_grid(np.zeros(3), np.full(3, 2.0), 1)
    with pytest.raises(OptionError, match=r'TetMesh without a point field "size" \(point fields: \'h\'\)'):
        tp.tetrahedralize(cube(), size=tp.TetMesh(points=pts, tets=tets, point_data={"h": np.ones(len(pts))}))
    bad = np.ones(len(pts))
    bad[2] = -1.0
    with pytest.raises(OptionError, match=r'`size.point_data\["size"\]` must be positive and finite, got -1\.0'):
        tp.tetrahedralize(cube(), size=tp.TetMesh(points=pts, tets=tets, point_data={"size": bad}))


@pytest.mark.skipif("tetgen-lib" not in BACKENDS, reason="the tetgen package is not installed")
def test_tetgen_lib_refuses_size():
    with pytest.raises(OptionError, match="not supported by the tetgen-lib backend.*pyvista/tetgen#65"):
        tp.tetrahedralize(cube(), backend="tetgen-lib", size=0.5)


# ------------------------------------------------------------------ Gmsh, fTetWild
@pytest.mark.skipif("gmsh" not in BACKENDS, reason="gmsh is not installed")
@pytest.mark.parametrize("surface", ["remesh", "triangle"])
def test_gmsh_graded_field(surface):
    if surface == "triangle":
        pytest.importorskip("triangle")
    h = graded(0.06, 0.36)  # coarser fields have corner regions smaller than their edges
    mesh = tp.tetrahedralize(cube(), backend="gmsh", size=h, surface=surface)
    assert 0.6 <= mesh.info["size_conformity"]["p50"] <= 1.6
    got, want = contrast(mesh, h)
    assert got > 0.5 * want, (got, want)


@pytest.mark.skipif("gmsh" not in BACKENDS, reason="gmsh is not installed")
def test_gmsh_float_size_is_tightest_with_max_volume():
    a = tp.tetrahedralize(cube(), backend="gmsh", size=0.4)
    b = tp.tetrahedralize(cube(), backend="gmsh", size=0.4, max_volume=0.001)  # edge 0.2
    assert 0.6 <= a.info["size_conformity"]["p50"] <= 1.6
    edge = (6 * np.sqrt(2) * 0.001) ** (1 / 3)  # max_volume's edge, the tighter
    assert 0.6 <= np.median(size_conformity(b, edge).ratios) <= 1.6
    assert b.info["size_conformity"]["p50"] < 0.8  # against size=0.4: finer


@pytest.mark.skipif("pytetwild" not in BACKENDS, reason="pytetwild is not installed")
def test_pytetwild_graded_field_has_an_effect():
    h = graded(0.15, 0.5)
    mesh = tp.tetrahedralize(cube(), backend="pytetwild", size=h)
    got, want = contrast(mesh, h)
    assert got > max(0.5 * want, 1.2), (got, want)  # a uniform mesh would give ~1
    assert 0.6 <= mesh.info["size_conformity"]["p50"] <= 1.6
