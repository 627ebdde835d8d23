"""apply() keeps recommendation 1: coplanar facets merged, each plane triangulated to quality.

Every corner outside [30, 160] degrees that apply() leaves must be *forced* by the input: at
an input vertex, between two input edges (its two sides run along edges the input has at
that vertex), and itself below 30 degrees.  The checks below decide that from the input's
own edges, independently of how apply() groups the facets.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_tetgen
from test_recommendations import random_box, wedge

import tetpipe as tp
from tetpipe import recommendations as R
from tetpipe._kernels.cdt import triangulate_loops
from tetpipe._surfremesh import corner_angles_of
from tetpipe._triangulate import triangulate_plc
from tetpipe.poly import PLC

LO, HI = 30.0, 160.0


def sliver_cube() -> PLC:
    """The unit cube whose top face is split into a 5-degree sliver triangle and the rest."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]])
    pts = np.vstack([pts, [[1, np.tan(np.radians(5.0)), 1]]])  # 8: on the top's edge x = 1
    facets = [[0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 8, 5], [2, 3, 7, 6], [3, 0, 4, 7], [4, 5, 8], [4, 8, 6, 7]]
    return PLC.from_polygons(pts, facets, name="sliver-cube")


def prism(section: np.ndarray, height: float, fan_from_centre: bool, side_rows: int = 1) -> PLC:
    """A prism over a polygon (counter-clockwise), caps fanned, sides split into thin triangles."""
    k = len(section)
    rings = [np.c_[section, np.full(k, z)] for z in np.linspace(0.0, height, side_rows + 1)]
    pts = list(np.concatenate(rings))
    tris = []
    for cap, z, flip in ((0, 0.0, True), (side_rows, height, False)):
        ids = list(range(cap * k, cap * k + k))
        if fan_from_centre:
            c = len(pts)
            pts.append([*section.mean(axis=0), z])
            fan = [[c, ids[i], ids[(i + 1) % k]] for i in range(k)]
        else:
            fan = [[ids[0], ids[i], ids[i + 1]] for i in range(1, k - 1)]
        tris += [t[::-1] for t in fan] if flip else fan
    for r in range(side_rows):
        for i in range(k):
            a, b = r * k + i, r * k + (i + 1) % k
            c, d = a + k, b + k
            tris += [[a, b, d], [a, d, c]]
    return PLC.from_triangles(np.asarray(pts, float), np.asarray(tris))


def star(n: int = 5, tip_deg: float = 20.0, r_out: float = 1.0) -> np.ndarray:
    """A star polygon with `n` tips of angle `tip_deg` (counter-clockwise)."""
    # inner radius from the tip angle: the tip sees the two neighbouring inner vertices
    a = np.pi / n
    half = np.radians(tip_deg) / 2
    r_in = r_out * np.sin(half) / np.sin(np.pi - half - a)
    ang = np.arange(2 * n) * a
    r = np.where(np.arange(2 * n) % 2 == 0, r_out, r_in)
    return np.c_[r * np.cos(ang), r * np.sin(ang)]


def input_edge_dirs(plc: PLC) -> dict[int, np.ndarray]:
    """Unit directions of the input's edges (polygon sides and its facets' triangulation) at each vertex."""
    tris, _ = triangulate_plc(plc)
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    for p in range(plc.n_polygons):
        lp = plc.polygon(p)
        e = np.concatenate([e, np.c_[lp, np.roll(lp, -1)]])
    out: dict[int, list] = {}
    for a, b in np.unique(np.sort(e, axis=1), axis=0).tolist():
        d = plc.points[b] - plc.points[a]
        d /= np.linalg.norm(d)
        out.setdefault(a, []).append(d)
        out.setdefault(b, []).append(-d)
    return {v: np.array(d) for v, d in out.items()}


def sharp_corners(plc: PLC) -> np.ndarray:
    """Input vertices where two feature edges (a crease, a marker change) meet below LO degrees."""
    tris, fac = triangulate_plc(plc)
    p = plc.points
    nrm = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    e = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(tris)), 3)
    feat: dict[tuple[int, int], list[int]] = {}
    for (a, b), t in zip(e.tolist(), owner.tolist()):
        feat.setdefault((a, b), []).append(t)
    at: dict[int, list[np.ndarray]] = {}
    for (a, b), ts in feat.items():
        if (
            len(ts) != 2
            or plc.facet_markers[fac[ts[0]]] != plc.facet_markers[fac[ts[1]]]
            or abs(nrm[ts[0]] @ nrm[ts[1]]) < 1 - 1e-12
        ):
            d = (p[b] - p[a]) / np.linalg.norm(p[b] - p[a])
            at.setdefault(a, []).append(d)
            at.setdefault(b, []).append(-d)
    out = []
    for v, ds in at.items():
        D = np.array(ds)
        c = D @ D.T
        np.fill_diagonal(c, -1)
        if c.max() > np.cos(np.radians(LO)):
            out.append(v)
    return p[out]


def unforced(before: PLC, after: PLC, near: float = 0.0) -> list[tuple[int, float]]:
    """Corners of `after` outside [LO, HI] that the input does not force: not at an input
    vertex between two input edges (and below LO), nor within `near` of a sharp corner
    (where the refinement stops at min_edge)."""
    dirs = input_edge_dirs(before)
    sharp = sharp_corners(before)
    ang, poly = R.corner_angles(after)
    pv = after.polygon_vertices
    nxt = np.concatenate([np.roll(after.polygon(p), -1) for p in range(after.n_polygons)])
    prv = np.concatenate([np.roll(after.polygon(p), 1) for p in range(after.n_polygons)])
    bad = np.flatnonzero(np.isfinite(ang) & (np.abs(ang - 180) > 1e-3) & ((ang < LO) | (ang > HI)))
    left = []
    for i in bad.tolist():
        v = int(pv[i])
        x = after.points[v]
        # the same point in the input (apply() may renumber)
        hit = np.flatnonzero(np.all(before.points == x, axis=1))
        along = False
        if len(hit) and ang[i] < LO:
            d = dirs.get(int(hit[0]), np.zeros((0, 3)))
            u1 = after.points[nxt[i]] - x
            u2 = after.points[prv[i]] - x
            u1, u2 = u1 / np.linalg.norm(u1), u2 / np.linalg.norm(u2)
            along = len(d) > 0 and (d @ u1).max() > 1 - 1e-12 and (d @ u2).max() > 1 - 1e-12
        if not along and near > 0 and len(sharp):
            along = np.linalg.norm(sharp - x, axis=1).min() <= near
        if not along:
            left.append((v, float(ang[i])))
    return left


def check_apply(plc: PLC, near: float = 0.0, **kw) -> tuple[PLC, R.ApplyLog]:
    before = R.check(plc)
    out, log = R.apply(plc, return_log=True, **kw)
    assert log.after.errors == ()
    assert log.after.volume == pytest.approx(before.volume, rel=1e-12)
    assert unforced(plc, out, near) == []
    return out, log


def test_the_sliver_cube_becomes_six_quads():
    """Was: 88 facets with angles from 0.3 to 7.7 degrees."""
    plc = sliver_cube()
    assert "angle" in R.check(plc)
    out, log = check_apply(plc)
    assert "angle" not in log.after
    assert out.n_facets == 6 and np.all(out.polygon_sizes == 4) and out.n_points == 8
    assert "surface moved by at most 0" in str(log)


@pytest.mark.parametrize("seed", range(4))
def test_random_triangulated_boxes_have_no_bad_angle_left(seed):
    box = random_box(seed)
    assert "angle" in R.check(box)
    out, log = check_apply(box)
    assert "angle" not in log.after
    assert out.n_facets == 6  # every face one polygon again


@pytest.mark.parametrize("seed", range(2))
def test_marker_patches_are_remeshed_and_keep_their_areas(seed):
    """Faces split into two marked patches along a jagged line: the patches are planes of
    their own, with corners that may be sharp (forced) and sides that need points."""
    box = random_box(seed)
    tris, fac = triangulate_plc(box)
    c = box.points[tris].mean(axis=1)
    mk = np.where(c[:, 0] + 0.5 * c[:, 1] < 1.6, 2, 3)
    plc = PLC.from_triangles(box.points, tris, markers=mk)
    before = R.check(plc)
    out, log = R.apply(plc, return_log=True)
    assert log.after.errors == ()
    assert log.after.volume == pytest.approx(before.volume, rel=1e-12)
    # each marker keeps its area
    t_in, f_in = triangulate_plc(plc)
    t_out, f_out = triangulate_plc(out)

    def area(p, t):
        return 0.5 * np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]), axis=1).sum()

    for m in (2, 3):
        a_in = area(plc.points, t_in[plc.facet_markers[f_in] == m])
        a_out = area(out.points, t_out[out.facet_markers[f_out] == m])
        assert a_out == pytest.approx(a_in, rel=1e-12)
    # what is not forced: few, counted in the log, and where the refinement stopped at
    # min_edge (beside a sharp corner) or at least at Ruppert's 20 degrees
    left = unforced(plc, out, near=10 * 1e-3 * before.stats["diagonal"])
    assert len(left) <= 0.01 * len(out.polygon_vertices)
    assert all(a >= 20.0 for _, a in left)


@pytest.mark.parametrize("k", [5, 7, 12])
def test_ngon_prisms_merge_to_polygons(k):
    t = np.linspace(0, 2 * np.pi, k + 1)[:-1]
    sec = np.c_[np.cos(t), np.sin(t)]
    plc = prism(sec, height=6.0, fan_from_centre=False, side_rows=2)
    assert "angle" in R.check(plc)
    out, log = check_apply(plc)
    assert "angle" not in log.after
    assert out.n_facets == k + 2 and sorted(set(out.polygon_sizes.tolist())) == sorted({4, k})


def test_star_prism_keeps_only_its_sharp_tips():
    sec = star(5, tip_deg=20.0)
    plc = prism(sec, height=0.5, fan_from_centre=True)
    out, log = check_apply(plc)
    ang, poly = R.corner_angles(out)
    bad = np.isfinite(ang) & (ang < LO)
    # what is left: 20-degree corners at the ten tip vertices of the two caps
    tips = {tuple(np.round(np.r_[sec[i], z], 12)) for i in range(0, 10, 2) for z in (0.0, 0.5)}
    assert {tuple(np.round(out.points[v], 12)) for v in out.polygon_vertices[bad]} == tips
    assert np.allclose(ang[bad], 20.0)
    assert ang[np.isfinite(ang)].max() <= HI
    assert "10 forced" in str(log)


def test_wedge_apex_is_forced():
    w = wedge(apex_deg=10.0, length=4.0)
    out, log = check_apply(w)
    ang, _ = R.corner_angles(out)
    assert np.allclose(np.sort(ang[np.isfinite(ang) & (ang < LO)]), [10.0, 10.0])


def scan_box(noise: float, seed: int = 0, n: int = 6) -> PLC:
    """A unit box whose top is a grid of thin triangles lifted by `noise` (a near-coplanar scan)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, n + 1)
    y = np.linspace(0, 1, 2 * n + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = 1.0 + noise * rng.uniform(-1, 1, X.shape)
    edge = (X == 0) | (X == 1) | (Y == 0) | (Y == 1)
    Z[edge] = 1.0  # the rim stays in the side faces' planes
    top = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    idx = np.arange(len(top)).reshape(X.shape)
    polys = []
    for i in range(n):
        for j in range(2 * n):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            polys += [[a, b, c], [a, c, d]]
    # four side polygons (the rim points on each) and the bottom
    m = len(top)
    pts = np.vstack([top, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]])
    polys += [
        [m, m + 1, *idx[::-1, 0]],
        [m + 1, m + 2, *idx[-1, ::-1]],
        [m + 2, m + 3, *idx[:, -1]],
        [m + 3, m, *idx[0, :]],
        [m, m + 3, m + 2, m + 1],
    ]
    centre = np.array([0.5, 0.5, 0.5])
    out = []
    for q in polys:
        v = pts[q]
        nrm = np.cross(v, np.roll(v, -1, axis=0)).sum(axis=0)
        out.append(q if nrm @ (v.mean(axis=0) - centre) > 0 else q[::-1])
    return PLC.from_polygons(pts, out)


def test_near_coplanar_scan_is_merged_within_the_stated_bound():
    noise = 1e-7
    plc = scan_box(noise)
    assert R.check(plc).errors == ()
    # default tolerance: the bumps are geometry, kept exactly (thin triangles: forced)
    out, log = check_apply(plc)
    assert "surface moved by at most 0" in str(log)
    # a tolerance above the noise: the top is one plane, moved by at most twice the noise
    before = R.check(plc)
    out, log = R.apply(plc, return_log=True, coplanar_tol=1e-6)
    assert log.after.errors == () and "angle" not in log.after
    moved = float(str(log).split("surface moved by at most ")[1].split()[0])
    assert 0 < moved <= 2 * 2 * noise
    assert log.after.volume == pytest.approx(before.volume, abs=2 * noise)
    assert out.n_facets <= 12


def test_cdt_refinement_quality_and_sides():
    """The triangulator alone: a 10 x 1 rectangle needs points on its long sides."""
    rect = np.array([[0, 0], [10, 0], [10, 1], [0, 1.0]])
    pts, tri, side, t = triangulate_loops([rect])
    assert len(tri) == 2  # plain CDT
    pts, tri, side, t = triangulate_loops([rect], min_angle=30.0, split_sides=True)
    p = pts[tri]
    ang = [
        np.degrees(
            np.arccos(
                np.clip(np.einsum("ij,ij->i", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1), -1, 1)
            )
        )
        for k in range(3)
        for u, v in [(p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k])]
    ]
    assert np.min(ang) >= 30.0
    on = side >= 0
    assert on.any() and np.all((t[on] > 0) & (t[on] < 1))
    # side points are halves, quarters, ... of their side (the same seen from either face)
    assert np.all(np.modf(t[on] * 2**20)[0] == 0)
    assert np.allclose(pts[4:][on], rect[side[on]] + t[on, None] * (rect[(side[on] + 1) % 4] - rect[side[on]]))
    # interior-only refinement leaves the long sides alone
    pts, tri, side, t = triangulate_loops([rect], min_angle=30.0)
    assert not (side >= 0).any()


#: a face of the Klein bottle model where the neck meets the body (its plane coordinates, as
#: apply() hands them to the triangulator): two 54-degree corners, sides split unevenly
KLEIN_FACE = [
    [0.7551, -0.1502],
    [0.7416, -0.1317],
    [0.7276, -0.0885],
    [0.7136, -0.0454],
    [0.7136, 0.0454],
    [0.7276, 0.0885],
    [0.7416, 0.1317],
    [0.7551, 0.1502],
    [0.7266, 0.1502],
    [0.6982, 0.1502],
    [0.6413, 0.1502],
    [0.5844, 0.1502],
    [0.5275, 0.1502],
    [0.4138, 0.1502],
    [0.3, 0.1502],
    [0.3, 0.0751],
    [0.3, 0.0],
    [0.3, -0.0751],
    [0.3, -0.1502],
    [0.4138, -0.1502],
    [0.5275, -0.1502],
    [0.5844, -0.1502],
    [0.6413, -0.1502],
    [0.6982, -0.1502],
    [0.7266, -0.1502],
]


def test_cdt_refines_beside_a_corner_it_can_keep_whole():
    """Beside a 54-degree corner (below 60: Miller, Pav and Walkington's lens rule) a skinny
    triangle whose short edge joins the corner's two sides at unequal distances is refined,
    as Triangle does: the corner is above 30 degrees, so one more point fixes it (before: four
    corners of 23-28 degrees left, counted as "not fixed" on the Klein bottle).  A corner below
    the interval keeps its lens (the star's tips above stay forced)."""
    pts, tri, side, t = triangulate_loops([np.array(KLEIN_FACE)], min_angle=30.0, split_sides=True, min_length=0.0063)
    a = corner_angles_of(np.c_[pts, np.zeros(len(pts))], tri)
    assert a.min() >= 30.0 and a.max() <= 160.0, (a.min(), a.max())


@requires_tetgen
@pytest.mark.parametrize("make", [sliver_cube, lambda: prism(star(5, 20.0), 0.5, True)])
def test_apply_output_meshes_to_the_same_volume(make):
    plc = make()
    out = R.apply(plc)
    mesh = tp.tetrahedralize(out, backend="tetgen")
    assert mesh.volume() == pytest.approx(R.check(plc).volume, rel=1e-12)


def test_curved_surface_flips_stay_within_the_stated_bound(monkeypatch):
    """hausdorff > 0 without mmgpy: edges of a curved surface flipped to raise angles, the
    surface within the bound (with mmgpy: tests/test_recommendations_curved.py)."""
    from _shapes import cube_sphere

    from tetpipe import _surfremesh

    monkeypatch.setattr(_surfremesh, "available", lambda: False)

    from tetpipe._kernels.locate import TriangleLocator

    pts, tris = cube_sphere(6)
    plc = PLC.from_triangles(pts, tris)
    diag = R.check(plc).stats["diagonal"]
    out0, log0 = R.apply(plc, return_log=True)
    assert ", 0 edges flipped" in str(log0) and "surface moved by at most 0" in str(log0)
    bound = 1e-3 * diag
    out, log = R.apply(plc, return_log=True, hausdorff=bound)
    assert log.after.errors == ()
    assert ", 0 edges flipped" not in str(log)
    moved = float(str(log).split("surface moved by at most ")[1].split()[0])
    assert 0 < moved <= bound
    a_in, a_out = R.corner_angles(plc)[0], R.corner_angles(out)[0]
    assert a_out.min() >= a_in.min() and np.sort(a_out)[:100].mean() > np.sort(a_in)[:100].mean() + 0.5
    # measured: samples of the new triangles lie within the bound of the input surface (and back)
    t_out, _ = triangulate_plc(out)
    w = np.array([[i, j, 8 - i - j] for i in range(9) for j in range(9 - i)]) / 8.0

    def far(p_from, t_from, p_to, t_to):
        x = np.einsum("sk,tkj->tsj", w, p_from[t_from]).reshape(-1, 3)
        return TriangleLocator(p_to, t_to).query(x)[0].max()

    assert far(out.points, t_out, pts, tris) <= moved * (1 + 1e-9)
    assert far(pts, tris, out.points, t_out) <= moved * (1 + 1e-9)


def test_pm_motor_side_points_propagate_until_every_plane_conforms():
    """The paper's motor: side points travel from the slotted end caps along the slot walls,
    one wall per round (9 rounds).  A round cap of 8 left 48 corners of 16-20 degrees that
    the input does not force (the last round may not split sides)."""
    from tetpipe._facetmesh import remesh_planes
    from tetpipe.geometry import MODELS

    plc = MODELS["pm-motor"]().to_plc()
    diag = float(np.linalg.norm(np.ptp(plc.points, axis=0)))
    out, r = remesh_planes(plc, LO, HI, coplanar_tol=1e-9, min_edge=1e-3 * diag, keep_from=plc.n_points)
    assert r.failed == 0 and r.unfixed == 0 and r.remeshed > 0
    assert unforced(plc, out) == []
