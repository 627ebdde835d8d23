"""tp.refine: TetGen -r on an existing mesh keeps points, regions and markers and meets the bounds."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.backends import tetgen as tg
from tetpipe.errors import BackendTimeout, OptionError
from tetpipe.sizing import estimate_tets, refine, volume_bounds

pytestmark = requires_tetgen

REL = 1e-12


@functools.cache
def coarse(name: str) -> tp.TetMesh:
    """TetGen's default mesh of a model (the c-magnet: two regions and an interface)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the c-magnet's recommendation warnings
        plc = tp.geometry.MODELS[name]().to_plc()
    return tp.tetrahedralize(plc, backend="tetgen")


def check_kept(before: tp.TetMesh, after: tp.TetMesh, bounds: np.ndarray) -> None:
    """The guarantees of refine: valid, points kept, volumes and areas kept, (after.n_tets,) `bounds` met."""
    after.validate()
    have = {tuple(r) for r in after.points.tolist()}
    assert all(tuple(r) in have for r in before.points.tolist()), "an input point was lost"
    v0, v1 = before.region_volumes(), after.region_volumes()
    assert sorted(v0) == sorted(v1)
    for r, v in v0.items():
        assert v1[r] == pytest.approx(v, rel=REL)
    a0, a1 = before.marker_areas(), after.marker_areas()
    assert sorted(a0) == sorted(a1)
    for k, a in a0.items():
        assert a1[k] == pytest.approx(a, rel=REL)
    assert np.all(after.signed_volumes() <= bounds * (1 + REL))


def per_region(mesh: tp.TetMesh, regions: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each tet of regions `regions`, the largest bound `b` of `mesh`'s tets of its region."""
    top = {int(r): b[mesh.tet_regions == r].max() for r in np.unique(mesh.tet_regions)}
    return np.array([top[int(r)] for r in regions])


@pytest.mark.parametrize("name, frac", [("cube", 0.02), ("c-magnet", 0.2), ("capacitor", 0.2)])
def test_float_bound(name, frac):
    mesh = coarse(name)
    bound = frac * mesh.signed_volumes().mean()
    out = refine(mesh, max_volume=bound)
    check_kept(mesh, out, np.full(out.n_tets, bound))
    assert out.n_tets > mesh.n_tets
    assert out.signed_volumes().max() <= bound * (1 + REL)
    assert out.info["switches"] == "-rqaAO0zQ"
    assert out.info["refine"]["estimate"] <= out.n_tets


def test_array_bound_per_region_with_inf():
    """c-magnet: a bound in region 1 only (inf in region 2); the interface keeps its marker."""
    mesh = coarse("c-magnet")
    b = np.where(mesh.tet_regions == mesh.tet_regions.min(), 0.3 * mesh.signed_volumes().mean(), np.inf)
    out = refine(mesh, max_volume=b)
    check_kept(mesh, out, per_region(mesh, out.tet_regions, b))
    r1 = out.tet_regions == mesh.tet_regions.min()
    assert out.signed_volumes()[r1].max() <= b.min() * (1 + REL)
    # where there is no bound, TetGen adds only what grading and quality need
    assert np.count_nonzero(~r1) < np.count_nonzero(r1)


def test_array_bound_varies_per_tet():
    """Bounds that jump from tet to tet: each region's largest bound is met (TetGen hands bounds on)."""
    mesh = coarse("capacitor")
    rng = np.random.default_rng(0)
    b = mesh.signed_volumes() * rng.uniform(0.1, 2.0, mesh.n_tets)
    out = refine(mesh, max_volume=b)
    check_kept(mesh, out, per_region(mesh, out.tet_regions, b))
    assert out.n_tets > estimate_tets(mesh, b)


@pytest.mark.parametrize("name", ["cube", "c-magnet"])
def test_callable_of_centroids(name):
    """A size field is met at every output centroid (TetGen runs again where it was not)."""
    mesh = coarse(name)
    mv = mesh.signed_volumes().mean()
    lo, hi = mesh.points.min(axis=0), mesh.points.max(axis=0)
    calls = []

    def size(x):
        calls.append(x.shape)
        return mv * (0.05 + 0.5 * ((x[:, 0] - lo[0]) / (hi[0] - lo[0])) ** 2)

    out = refine(mesh, max_volume=size)
    assert calls[0] == (mesh.n_tets, 3) and len(calls) == out.info["refine"]["passes"] + 1
    check_kept(mesh, out, size(out.points[out.tets].mean(axis=1)))


def test_quality_bounds_as_tetrahedralize():
    """The quality bounds TetGen's refinement guarantees, and where the dihedral one may be missed.

    TetGen's ``-q`` radius-edge bound is its refinement's stopping rule: every
    tet meets it.  The ``/15`` minimum dihedral is met by every tet made only of
    TetGen's own points, but ``-r`` keeps the input mesh's points where they are
    and TetGen rejects Steiner points too close to them, so a tet with an input
    vertex may stay below it (under manifold3d 4.0's c-magnet: one tet of
    41,029 at 14.24 degrees, two of its vertices input points; none under 3.5.5).
    """
    mesh = coarse("c-magnet")
    out = refine(mesh, max_volume=0.5 * mesh.signed_volumes().mean(), radius_edge=1.5, min_dihedral=15)
    assert out.info["switches"] == "-rq1.5/15aAO0zQ"
    q = tp.quality.measure(out)
    assert q.radius_edge.max() <= 1.5 * (1 + 1e-9)
    is_input = np.zeros(out.n_points, bool)
    index = {tuple(r): i for i, r in enumerate(out.points.tolist())}
    is_input[[index[tuple(r)] for r in mesh.points.tolist()]] = True
    own = ~is_input[out.tets].any(axis=1)  # tets made of TetGen's Steiner points only
    assert own.sum() > 0.5 * out.n_tets
    assert q.min_dihedral[own].min() >= 15 * (1 - 1e-9)
    below = np.count_nonzero(q.min_dihedral < 15 * (1 - 1e-9))
    assert below <= 1e-3 * out.n_tets, f"{below} of {out.n_tets} tets below 15 degrees"  # not dropped wholesale
    check_kept(mesh, out, np.full(out.n_tets, 0.5 * mesh.signed_volumes().mean()))


def test_input_is_not_changed():
    mesh = coarse("cube")
    pts, tets = mesh.points.copy(), mesh.tets.copy()
    refine(mesh, max_volume=0.5)
    assert np.array_equal(mesh.points, pts) and np.array_equal(mesh.tets, tets)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.ones(5), r"`max_volume` must be a number or have shape \(6,\)"),
        (np.ones((6, 1)), r"`max_volume` must .* shape \(6,\)"),
        (np.r_[np.ones(5), np.nan], "`max_volume` must be positive.*tet 5"),
        (np.r_[np.ones(5), 0.0], "`max_volume` must be positive"),
        (-1.0, "`max_volume` must be positive"),
        ("fine", "`max_volume` must be a number"),
        (lambda x: np.ones(3), r"`max_volume\(centroids\)` must .* shape \(6,\)"),
    ],
)
def test_bad_bounds(bad, match, monkeypatch):
    monkeypatch.setenv("TETPIPE_TETGEN", "/bin/false")  # TetGen must never run
    with pytest.raises(OptionError, match=match):
        refine(coarse("cube"), max_volume=bad)


def test_budget_stops_before_running(monkeypatch):
    mesh = coarse("cube")
    b = volume_bounds(mesh, 1e-6)
    assert estimate_tets(mesh, b) >= 8 / 1e-6
    monkeypatch.setattr(tg, "run_on_mesh", lambda *a, **k: pytest.fail("TetGen ran"))
    with pytest.raises(OptionError, match="over the budget `max_tets`=1,000"):
        refine(mesh, max_volume=1e-6, max_tets=1000)


def test_budget_stops_inside_tetgen():
    """The estimate (84) is under the budget, TetGen's mesh (over 200) is not: -S stops it."""
    mesh = coarse("cube")
    assert estimate_tets(mesh, volume_bounds(mesh, 0.1)) < 100
    with pytest.raises(OptionError, match="over the budget"):
        refine(mesh, max_volume=0.1, max_tets=100)
    out = refine(mesh, max_volume=0.1, max_tets=10_000)
    assert out.info["switches"] == "-rqaAO0S10000zQ" and out.n_tets <= 10_000


def test_timeout(tmp_path, monkeypatch):
    fake = tmp_path / "tetgen"
    fake.write_text("#!/bin/sh\nsleep 60\n")
    fake.chmod(0o755)
    monkeypatch.setenv("TETPIPE_TETGEN", str(fake))
    with pytest.raises(BackendTimeout, match="TetGen's refinement did not finish within 0.5 s"):
        refine(coarse("cube"), max_volume=0.1, timeout=0.5)


def test_public_and_other_errors():
    mesh = coarse("cube")
    assert tp.refine is refine
    with pytest.raises(OptionError, match="no boundary faces"):
        refine(mesh.replace(faces=np.zeros((0, 3), np.int64), face_markers=np.zeros(0, np.int32)), max_volume=1.0)
    with pytest.raises(OptionError, match="`max_tets`"):
        refine(mesh, max_volume=1.0, max_tets=0)


@pytest.mark.parametrize("n", [3, 4])
def test_cospherical_boundary_with_one_marker_per_sphere(n):
    """Two concentric cube-sphere shells (every boundary point on a sphere, one marker per sphere):
    points, volumes, marker areas and the two markers are kept (refine hands TetGen one marker per
    plane and maps them back)."""
    from _shapes import cube_sphere

    pts, tris, mks, off = [], [], [], 0
    for k, r in enumerate((1.0, 1.5)):
        p, t = cube_sphere(int(round(n * r)))
        pts.append(r * p)
        tris.append(t + off)
        mks.append(np.full(len(t), k + 1))
        off += len(p)
    plc = tp.PLC.from_triangles(np.concatenate(pts), np.concatenate(tris), np.concatenate(mks), holes=[(0.0, 0.0, 0.0)])
    mesh = tp.tetrahedralize(plc, backend="tetgen", switches="Y")
    bound = 0.3 * float(mesh.signed_volumes().max())
    fine = refine(mesh, max_volume=bound, timeout=60)
    check_kept(mesh, fine, np.full(fine.n_tets, bound))
    assert sorted(np.unique(fine.face_markers)) == [1, 2]
    assert fine.info["refine"]["flat_tets"] == 0
