"""Tests of tetpipe.recommendations on hand-made surfaces: every finding fires on its
defect and stays silent on a clean cube; apply() keeps volume and validity."""

from __future__ import annotations

import numpy as np
import pytest

from tetpipe import recommendations as R
from tetpipe._fixes import _subdivide_level
from tetpipe._triangulate import triangulate_plc
from tetpipe.errors import GeometryError
from tetpipe.poly import PLC

# the paper's Fig. 8 cube (side 2), outward quads
CUBE_PTS = np.array(
    [[2, 2, 0], [2, 0, 0], [0, 0, 0], [0, 2, 0], [2, 2, 2], [2, 0, 2], [0, 0, 2], [0, 2, 2]], dtype=float
)
CUBE_QUADS = np.array([[0, 1, 2, 3], [4, 7, 6, 5], [0, 4, 5, 1], [1, 5, 6, 2], [2, 6, 7, 3], [4, 0, 3, 7]])


def cube(offset=(0.0, 0.0, 0.0), scale=1.0, quads=CUBE_QUADS, **kw) -> PLC:
    return PLC.from_triangles(CUBE_PTS * scale + np.asarray(offset), quads, **kw)


def cube_tris(points=CUBE_PTS) -> PLC:
    q = CUBE_QUADS
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return PLC.from_triangles(points, tris)


def merge(*plcs: PLC) -> PLC:
    """Disjoint union of single-polygon-per-facet PLCs."""
    pts, polys, off = [], [], 0
    for p in plcs:
        pts.append(p.points)
        polys += [(p.polygon(i) + off).tolist() for i in range(p.n_polygons)]
        off += p.n_points
    return PLC.from_polygons(np.concatenate(pts), polys)


def kinds(plc, **kw):
    return R.check(plc, **kw).kinds


# ----------------------------------------------------------------------------- clean inputs


def test_clean_cube_has_no_findings():
    r = R.check(cube())
    assert r.ok, str(r)
    assert r.volume == pytest.approx(8.0) and r.signed_volume == pytest.approx(8.0)
    assert str(r).endswith("no findings")
    r.raise_for_errors()


def test_clean_triangulated_cube_and_sphere():
    assert R.check(cube_tris()).ok
    trimesh = pytest.importorskip("trimesh")
    s = trimesh.creation.icosphere(3)
    r = R.check(PLC.from_triangles(s.vertices, s.faces))
    assert r.errors == () and r.volume == pytest.approx(s.volume, rel=1e-12)


def two_region_box() -> PLC:
    """A 2 x 1 x 1 box split by an interface at x = 1: its 4 interface edges are shared by 3 facets."""
    x = [0.0, 1.0, 2.0]
    pts = np.array([[xi, y, z] for xi in x for y in (0, 1) for z in (0, 1)], float)
    idx = lambda i, y, z: 4 * i + 2 * y + z  # noqa: E731
    polys = [
        [idx(0, 0, 0), idx(0, 0, 1), idx(0, 1, 1), idx(0, 1, 0)],  # x = 0
        [idx(2, 0, 0), idx(2, 1, 0), idx(2, 1, 1), idx(2, 0, 1)],  # x = 2
        [idx(1, 0, 0), idx(1, 1, 0), idx(1, 1, 1), idx(1, 0, 1)],  # interface
    ]
    for i in (0, 1):
        a, b = i, i + 1
        polys += [
            [idx(a, 0, 0), idx(b, 0, 0), idx(b, 0, 1), idx(a, 0, 1)],  # y = 0
            [idx(a, 1, 0), idx(a, 1, 1), idx(b, 1, 1), idx(b, 1, 0)],  # y = 1
            [idx(a, 0, 0), idx(a, 1, 0), idx(b, 1, 0), idx(b, 0, 0)],  # z = 0
            [idx(a, 0, 1), idx(b, 0, 1), idx(b, 1, 1), idx(a, 1, 1)],  # z = 1
        ]
    regions = [[0.5, 0.5, 0.5, 1, 0], [1.5, 0.5, 0.5, 2, 0]]
    return PLC.from_polygons(pts, polys, regions=regions)


def test_region_interface_is_not_non_manifold():
    r = R.check(two_region_box())
    assert r.ok, str(r)
    assert r.volume == pytest.approx(2.0)


def test_nested_interface_is_not_judged_for_orientation():
    # a small cube inside a big one (two regions): the inner surface is an interface, wound either way
    for quads in (CUBE_QUADS, CUBE_QUADS[:, ::-1]):
        r = R.check(merge(cube(), cube(offset=(0.5, 0.5, 0.5), scale=0.5, quads=quads)))
        assert r.ok, str(r)
        assert r.volume == pytest.approx(8.0)  # the inner cube is inside, not added


def test_facet_with_hole_and_tunnel_is_clean():
    # a 3 x 3 x 1 slab with a square through-hole: top and bottom facets carry an inner polygon
    o = [[0, 0], [3, 0], [3, 3], [0, 3]]
    i = [[1, 1], [1, 2], [2, 2], [2, 1]]
    pts = np.array([[x, y, z] for z in (0, 1) for x, y in o + i], float)
    top = [[8, 9, 10, 11], [12, 13, 14, 15]]  # outline and inner polygon
    bot = [[3, 2, 1, 0], [7, 6, 5, 4]]
    sides = [[a, b, b + 8, a + 8] for a, b in zip([0, 1, 2, 3], [1, 2, 3, 0])]
    holes = [[b, a, a + 8, b + 8] for a, b in zip([4, 5, 6, 7], [5, 6, 7, 4])]
    facets = [top, bot] + [[s] for s in sides] + [[h] for h in holes]
    plc = PLC.from_facets(pts, facets, facet_holes=[(0, (1.5, 1.5, 1.0)), (1, (1.5, 1.5, 0.0))])
    r = R.check(plc)
    assert r.errors == (), str(r)
    assert r.volume == pytest.approx(8.0)


# ----------------------------------------------------------------------------- each defect fires


def test_nan_point():
    pts = CUBE_PTS.copy()
    pts[3, 1] = np.nan
    r = R.check(PLC.from_triangles(pts, CUBE_QUADS))
    assert r.kinds == {"nan"} and not r.ok
    with pytest.raises(GeometryError, match="NaN"):
        r.raise_for_errors()


def test_coincident_vertices():
    pts = np.concatenate([CUBE_PTS, [[2, 2, 2 + 1e-12]]])
    plc = PLC.from_triangles(pts, CUBE_QUADS)
    r = R.check(plc)
    assert "coincident-vertices" in r
    assert r["coincident-vertices"].ids.tolist() == [[4, 8]]
    assert r["coincident-vertices"].severity == "error"
    # the same point 1e-3 away is fine
    pts[8, 2] = 2.001
    assert "coincident-vertices" not in kinds(PLC.from_triangles(pts, CUBE_QUADS))


def test_degenerate_facet():
    # a sliver facet 0-1-mid(0,1) glued nowhere: zero area
    pts = np.concatenate([CUBE_PTS, [[2, 1, 0]]])
    polys = CUBE_QUADS.tolist() + [[0, 8, 1]]
    r = R.check(PLC.from_polygons(pts, polys))
    assert "degenerate-facet" in r and 6 in r["degenerate-facet"].ids
    # a polygon repeating a vertex
    polys = CUBE_QUADS.tolist()
    polys[0] = [0, 1, 1, 2, 3]
    assert "degenerate-facet" in kinds(PLC.from_polygons(CUBE_PTS, polys))


def test_open_edges():
    r = R.check(cube(quads=CUBE_QUADS[1:]))
    assert "open-edge" in r
    e = r["open-edge"].ids
    assert sorted(map(tuple, e.tolist())) == [(0, 1), (0, 3), (1, 2), (2, 3)]
    with pytest.raises(GeometryError, match="open-edge"):
        r.raise_for_errors()


def edge_touching_cubes() -> PLC:
    """Two cubes sharing only the edge x = y = 2 (welded vertices)."""
    m = merge(cube(), cube(offset=(2, 2, 0)))
    pts, pv = m.points, m.polygon_vertices.copy()
    for i in range(8, 16):
        j = np.flatnonzero(np.all(np.isclose(pts[:8], pts[i]), axis=1))
        if len(j):
            pv[pv == i] = j[0]
    used = np.unique(pv)
    new = np.zeros(len(pts), int) - 1
    new[used] = np.arange(len(used))
    plc = m.replace(polygon_vertices=pv)
    return PLC.from_polygons(pts[used], [new[plc.polygon(i)] for i in range(plc.n_polygons)])


def test_edge_contact_between_cubes_is_a_warning():
    r = R.check(edge_touching_cubes())
    assert r.errors == (), str(r)
    assert r.kinds == {"edge-contact"}
    assert r["edge-contact"].ids.shape == (1, 2) and r["edge-contact"].severity == "warning"
    assert r.volume == pytest.approx(16.0)


def test_non_manifold_edge_fin_inside():
    # a fin from the cube's edge x = y = 2 into its inside: the inside meets itself across that edge
    pts = np.concatenate([CUBE_PTS, [[1, 1, 0], [1, 1, 2]]])
    polys = CUBE_QUADS.tolist() + [[0, 4, 9, 8]]
    r = R.check(PLC.from_polygons(pts, polys))
    assert "non-manifold-edge" in r and r["non-manifold-edge"].severity == "error"
    assert r["non-manifold-edge"].ids.tolist() == [[0, 4]]
    assert "open-edge" in r and "dangling-facet" not in r  # the fin lies inside the region


def test_dangling_fin_outside():
    pts = np.concatenate([CUBE_PTS, [[3, 2, 0], [3, 2, 2]]])  # a fin continuing face x=2 beyond the edge
    polys = CUBE_QUADS.tolist() + [[0, 8, 9, 4]]
    r = R.check(PLC.from_polygons(pts, polys))
    assert {"dangling-facet", "edge-contact", "open-edge"} <= r.kinds and "non-manifold-edge" not in r
    assert r["dangling-facet"].ids.tolist() == [6]


def test_inverted_and_inconsistent_orientation():
    r = R.check(cube(quads=CUBE_QUADS[:, ::-1]))
    assert r.kinds == {"inverted-orientation"}
    assert r.volume == pytest.approx(8.0) and r.signed_volume == pytest.approx(-8.0)
    assert r["inverted-orientation"].severity == "warning"
    q = CUBE_QUADS.copy()
    q[2] = q[2, ::-1]
    r = R.check(cube(quads=q))
    assert r.kinds == {"inconsistent-orientation"}
    assert r["inconsistent-orientation"].ids.tolist() == [2]


def test_self_intersection_of_overlapping_cubes():
    plc = merge(cube(), cube(offset=(1, 1, 1)))
    r = R.check(plc)
    assert "self-intersection" in r and r["self-intersection"].severity == "error"
    # disjoint cubes do not intersect; touching at one vertex would be non-conforming, not tested
    assert "self-intersection" not in kinds(merge(cube(), cube(offset=(3, 0, 0))))
    # a cube nested strictly inside another is a valid (two-region) PLC
    assert R.check(merge(cube(), cube(offset=(0.5, 0.5, 0.5), scale=0.5))).errors == ()


def test_self_intersection_fold_over_coplanar():
    # a triangle folded back onto its coplanar neighbour: shares an edge, overlaps it
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0.2, 0]], float)
    plc = PLC.from_triangles(pts, [[0, 1, 2], [1, 0, 3]])
    assert "self-intersection" in kinds(plc)
    pts[3] = [0.5, -0.2, 0]
    assert "self-intersection" not in kinds(PLC.from_triangles(pts, [[0, 1, 2], [1, 0, 3]]))


def test_non_planar_facet_warning():
    pts = CUBE_PTS.copy()
    pts[0, 2] = 0.01
    r = R.check(PLC.from_triangles(pts, CUBE_QUADS))
    assert "non-planar-facet" in r and r["non-planar-facet"].severity == "warning"
    assert r["non-planar-facet"].ids.tolist() == [0]  # the move is within the planes x = 2 and y = 2


def test_angle_warning():
    pts = CUBE_PTS.copy()
    pts[:, 0] *= 10.0  # 20 x 2 x 2 box
    r = R.check(PLC.from_triangles(pts, np.concatenate([CUBE_QUADS[:, [0, 1, 2]], CUBE_QUADS[:, [0, 2, 3]]])))
    assert r.kinds == {"angle"}
    f = r["angle"]
    assert f.severity == "warning" and len(f.ids) == 8  # the 8 long triangles; the end caps are 45-45-90
    assert R.check(PLC.from_triangles(pts, CUBE_QUADS)).ok  # as quads, all angles are 90


def wedge(apex_deg=10.0, length=10.0) -> PLC:
    """A prism with a sharp fold (apex angle `apex_deg`) and long thin side facets."""
    h = 1.0
    half = np.tan(np.radians(apex_deg / 2)) * h
    sec = np.array([[0.0, 0.0], [half, h], [-half, h]])
    pts = np.array([[x, y, z] for x in (0.0, length) for y, z in sec])
    polys = [[0, 2, 1], [3, 4, 5], [0, 1, 4, 3], [1, 2, 5, 4], [2, 0, 3, 5]]
    return PLC.from_polygons(pts, polys, name="wedge")


def test_sparse_transition_warning():
    r = R.check(wedge())
    assert "sparse-transition" in r
    assert r["sparse-transition"].ids.tolist() == [[0, 3]]
    assert r["sparse-transition"].values[0] == pytest.approx(170.0)
    # a short fold is not sparse
    assert "sparse-transition" not in kinds(wedge(length=0.5))


def test_report_str_and_raise():
    r = R.check(cube(quads=CUBE_QUADS[1:]))
    s = str(r)
    assert "errors" in s and "open-edge" in s
    with pytest.raises(GeometryError) as ei:
        r.raise_for_errors()
    assert "open-edge" in str(ei.value) and "dangling" in str(ei.value)


def test_report_warn_emits_geometry_warnings():
    r = R.check(wedge())
    with pytest.warns(R.GeometryWarning) as got:
        r.warn()
    text = " ".join(str(w.message) for w in got)
    assert len(got) == 2 and "angle" in text and "sparse-transition" in text
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        R.check(cube()).warn()  # a clean cube warns about nothing


def test_check_accepts_objects_with_to_plc():
    class Part:
        def to_plc(self, check=True):
            assert check is False
            return cube()

    assert R.check(Part()).ok
    with pytest.raises(GeometryError, match="to_plc"):
        R.check(object())


# ----------------------------------------------------------------------------- triangulation


def test_triangulate_keeps_area_and_winding():
    trimesh = pytest.importorskip("trimesh")
    # an L-shaped (non-convex) prism
    sec = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    pts = np.array([[x, y, z] for z in (0.0, 1.0) for x, y in sec])
    k = len(sec)
    polys = [list(range(k))[::-1], list(range(k, 2 * k))] + [[i, (i + 1) % k, (i + 1) % k + k, i + k] for i in range(k)]
    plc = PLC.from_polygons(pts, polys)
    tris, fac = triangulate_plc(plc)
    m = trimesh.Trimesh(pts, tris, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume == pytest.approx(3.0)
    assert np.bincount(fac).tolist() == [4, 4, 2, 2, 2, 2, 2, 2]
    assert R.check(plc).errors == ()


# ----------------------------------------------------------------------------- apply


@pytest.mark.parametrize("angles", ["paper", "remesh"])
def test_apply_merges_triangle_pairs_into_quads(angles):
    out, log = R.apply(cube_tris(), return_log=True, angles=angles)
    assert isinstance(out, PLC)
    assert out.n_facets == 6 and np.all(out.polygon_sizes == 4)
    assert R.check(out).ok
    assert ("merged 12" if angles == "paper" else "12 facets merged; 6 became one polygon") in str(log)


def test_apply_does_not_merge_non_coplanar_or_bad_quads():
    pts = CUBE_PTS.copy()
    pts[:, 0] *= 10.0
    p = PLC.from_triangles(pts, np.concatenate([CUBE_QUADS[:, [0, 1, 2]], CUBE_QUADS[:, [0, 2, 3]]]))
    out = R.apply(p, subdivide=False, transitions=False)
    assert out.n_facets == 6 and R.check(out).ok
    # a tetrahedron has no coplanar pair
    tet = PLC.from_triangles(
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]), [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]
    )
    assert R.apply(tet, subdivide=False, transitions=False).n_facets == 4


def test_apply_subdivides_conformingly_and_keeps_volume():
    w = wedge()
    before = R.check(w)
    out, log = R.apply(w, return_log=True, max_levels=2, angles="paper")
    after = log.after
    assert after.errors == ()
    assert after.volume == pytest.approx(before.volume, rel=1e-9)
    assert out.n_points > w.n_points
    # the end caps were split level by level, the fold got points, and the sparse-transition warning is gone
    s = str(log)
    assert "level 1" in s and "level 2" in s and "rec. 2" in s
    assert "sparse-transition" not in after
    # corner angles survive subdivision: rec. 3 cannot fix the 10-degree apex, and says so
    assert "angle" in after and "could not fix" in s


@pytest.mark.parametrize("apex_x", [1.0, 0.3])
def test_subdivide_cuts_obtuse_angle_at_altitude_foot(apex_x):
    # a flat triangle with a ~170-degree angle: split at the altitude foot, no angle above 90 remains
    pts = np.array([[0, 0, 0], [2, 0, 0], [apex_x, 0.05, 0]])
    base = PLC.from_triangles(pts, [[0, 1, 2]])
    out, n2, n4, nq, left = _subdivide_level(base, 30, 160, 1e-6, 1e-3)
    assert (n2, n4, nq) == (1, 0, 0)
    ang = R.corner_angles(out)[0]
    assert ang.max() == pytest.approx(90.0)
    assert np.allclose(out.points[-1], [apex_x, 0, 0])
    # a 4-split keeps a 170-degree corner (a child similar to the parent): the reason not to use it
    quad = PLC.from_polygons(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]), [[0, 1, 2, 3]])
    assert _subdivide_level(quad, 30, 160, 1e-6, 1e-3)[2:4] == (0, 0)  # complying: untouched


def test_apply_rejects_invalid_input_and_tiny_min_edge():
    with pytest.raises(GeometryError, match="open-edge"):
        R.apply(cube(quads=CUBE_QUADS[1:]))
    from tetpipe.errors import OptionError

    with pytest.raises(OptionError, match="min_edge"):
        R.apply(cube(), min_edge=1e-12)


def test_apply_on_two_regions_keeps_interface_valid():
    p = two_region_box()
    tris, fac = triangulate_plc(p)
    tri_plc = PLC.from_triangles(p.points, tris, regions=p.regions)
    out, log = R.apply(tri_plc, return_log=True)
    assert log.after.errors == () and log.after.volume == pytest.approx(2.0, rel=1e-12)
    assert out.n_facets == 11 and len(out.regions) == 2


def test_ear_clip_never_makes_flat_triangles():
    # a triangle with points on every side: any fan from a corner would make flat triangles
    xy = np.array([[0, 0], [1, 0], [2, 0], [1.5, 0.5], [1, 1], [0.5, 0.5]], float)
    from tetpipe._kernels.polygons import ear_clip

    t = ear_clip(xy)
    assert len(t) == 4
    a, b, c = xy[t[:, 0]], xy[t[:, 1]], xy[t[:, 2]]
    area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert np.all(area > 1e-6) and area.sum() == pytest.approx(1.0)


def test_rec2_refines_the_fold_and_keeps_it_conforming():
    w = wedge()
    out, log = R.apply(w, merge=False, subdivide=False, return_log=True)
    assert "sparse-transition" not in log.after and log.after.errors == ()
    # the fold edge (0, 3) is now a chain of points, each in both facets beside it
    on_fold = np.flatnonzero((np.abs(out.points[:, 1]) < 1e-12) & (np.abs(out.points[:, 2]) < 1e-12))
    assert len(on_fold) > 2
    assert np.all(np.diff(np.sort(out.points[on_fold, 0])) <= 2.0 * 1.0 + 1e-9)  # spacing <= ratio x width
    # 'insert' keeps the neighbours as single polygons with straight vertices
    ins = R.apply(w, merge=False, subdivide=False, conform="insert")
    assert ins.n_facets == w.n_facets and R.check(ins).errors == ()


@pytest.mark.skipif(__import__("shutil").which("tetgen") is None, reason="TetGen not installed")
def test_apply_output_meshes_with_tetgen():
    import tetpipe as tp

    out = R.apply(wedge(apex_deg=20.0, length=4.0), max_levels=2)
    mesh = tp.tetrahedralize(out, backend="tetgen", check=False, quality=False)
    assert mesh.n_tets > 0
    assert tp.mesh.signed_volumes(mesh.points, mesh.tets).sum() == pytest.approx(R.check(out).volume, rel=1e-9)


def random_box(seed: int, size=(3.0, 1.0, 1.0), n_edge=3, n_face=6) -> PLC:
    """A box whose faces are Delaunay triangulations of random points (shared edge points conform)."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    L = np.asarray(size)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    pts = list(corners * L)
    edge_pts = {}
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(corners[a] != corners[b]) == 1:
                t = np.sort(rng.uniform(0.05, 0.95, n_edge))
                edge_pts[(a, b)] = list(range(len(pts), len(pts) + n_edge))
                pts += list((corners[a] + t[:, None] * (corners[b] - corners[a])) * L)
    tris = []
    for axis in range(3):
        for side in (0, 1):
            cs = [c for c in range(8) if corners[c, axis] == side]
            ids = cs + [i for (a, b), e in edge_pts.items() if a in cs and b in cs for i in e]
            other = [d for d in range(3) if d != axis]
            inner = rng.uniform(0.1, 0.9, (n_face, 2))
            new = np.zeros((n_face, 3))
            new[:, axis] = side
            new[:, other] = inner
            ids += list(range(len(pts), len(pts) + n_face))
            pts += list(new * L)
            P = np.asarray(pts)
            tri = np.asarray(ids)[Delaunay(P[ids][:, other]).simplices]
            n = np.cross(P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]])
            outward = (n[:, axis] > 0) == (side == 1)
            tri[~outward] = tri[~outward][:, ::-1]
            tris.append(tri)
    return PLC.from_triangles(np.asarray(pts), np.concatenate(tris))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_apply_on_random_triangulated_boxes_keeps_volume_and_validity(seed):
    box = random_box(seed)
    before = R.check(box)
    assert before.errors == () and before.volume == pytest.approx(3.0, rel=1e-12), str(before)
    out, log = R.apply(box, return_log=True, max_levels=2)
    assert log.after.errors == ()
    assert log.after.volume == pytest.approx(before.volume, rel=1e-9)
    assert "inconsistent-orientation" not in log.after and "inverted-orientation" not in log.after
    assert out.n_facets != box.n_facets  # something was merged or split
