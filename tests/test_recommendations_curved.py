"""apply(hausdorff=h) on curved surfaces: mmgs remeshes them within h (issue 19, curved part)."""

from __future__ import annotations

import numpy as np
import pytest
from _shapes import cube_sphere, enclosed_volume, torus_surface
from _surfgroups import near_flat_facet_pairs

import tetpipe as tp
from tetpipe import recommendations as R
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._triangulate import triangulate_plc
from tetpipe.errors import GeometryError
from tetpipe.poly import PLC

pytest.importorskip("mmgpy")

LO, HI = 30.0, 160.0


def tri_angles(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    q = p[t]
    out = []
    for k in range(3):
        u, v = q[:, (k + 1) % 3] - q[:, k], q[:, (k + 2) % 3] - q[:, k]
        out.append(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))))
    return np.stack(out, 1)


def far(p_from, t_from, p_to, t_to) -> float:
    """Largest distance from samples of surface `from` (vertices and a 6 x 6 barycentric grid
    per triangle, finer than apply()'s own 4 x 4) to surface `to`."""
    w = np.array([[i, j, 6 - i - j] for i in range(7) for j in range(7 - i)]) / 6.0
    x = np.concatenate([p_from[np.unique(t_from)], np.einsum("sk,tkj->tsj", w, p_from[t_from]).reshape(-1, 3)])
    return float(TriangleLocator(p_to, t_to).query(x)[0].max())


def thin_torus(n: int = 40, wound_back: bool = False) -> PLC:
    """A torus whose grid is finer around the ring than across it (10 % of its corners below
    30 degrees at n = 40), jittered so that no four points are coplanar; `wound_back`: its
    thinnest triangle reversed (one odd facet of the input, as the turbocompressor had)."""
    pts, tris = torus_surface(n=n, m=10)
    pts = pts + np.random.default_rng(0).normal(scale=1e-4, size=pts.shape)
    if wound_back:  # its thinnest triangle: one mmgs gets
        tris = tris.copy()
        k = int(tri_angles(pts, tris).min(axis=1).argmin())
        tris[k] = tris[k][::-1]
    return PLC.from_triangles(pts, tris, np.full(len(tris), 4))


@pytest.fixture(scope="module")
def torus_run():
    """One apply() on the torus with one reversed facet, h = 1e-2 x diagonal, shared by the
    tests below (each checks its own property of it)."""
    plc = thin_torus(wound_back=True)
    h = 1e-2 * diagonal(plc)
    out, log = R.apply(plc, hausdorff=h, return_log=True)
    return plc, h, out, log


def cylinder(n: int = 48, height: float = 2.0) -> tuple[np.ndarray, list[list[int]], list[int]]:
    """Points, polygons and markers: flat caps (one n-gon each, markers 1 and 2) and a side of n tall quads (marker 3)."""
    u = 2 * np.pi * np.arange(n) / n
    pts = np.array([[np.cos(a), np.sin(a), z] for z in (0.0, height) for a in u])
    quads = [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n)]
    polys = quads + [list(range(n))[::-1], list(range(n, 2 * n))]
    return pts, polys, [3] * n + [1, 2]


def sliver_sphere() -> tuple[np.ndarray, np.ndarray]:
    """A good cube sphere with one edge split near its end (two slivers)."""
    pts, tris = cube_sphere(6)
    # split the edge (a, b) shared by two triangles at 1/20 of its length, on the sphere
    e = np.sort(tris[:, [0, 1]], axis=1)[0]
    a, b = int(e[0]), int(e[1])
    x = pts[a] + 0.05 * (pts[b] - pts[a])
    pts = np.vstack([pts, x / np.linalg.norm(x)])
    n = len(pts) - 1
    rows = []
    for t in tris.tolist():
        if a in t and b in t:
            i = t.index(a)
            if t[(i + 1) % 3] == b:
                c = t[(i + 2) % 3]
                rows += [[a, n, c], [n, b, c]]
            else:
                c = t[(i + 1) % 3]
                rows += [[a, c, n], [n, c, b]]
        else:
            rows.append(t)
    return pts, np.array(rows)


@pytest.fixture(scope="module")
def bodies_run():
    """One apply() shared by the tests below: the cylinder and, beside it, the sliver sphere
    (marker 7); h = 5e-3 x the cylinder's diagonal."""
    cp, cpolys, cmarks = cylinder()
    sp, stris = sliver_sphere()
    pts = np.vstack([cp, sp + [4.0, 0.0, 1.0]])
    polys = cpolys + (stris + len(cp)).tolist()
    plc = PLC.from_polygons(pts, polys, cmarks + [7] * len(stris))
    h = 5e-3 * float(np.linalg.norm(np.ptp(cp, axis=0)))
    out, log = R.apply(plc, hausdorff=h, return_log=True)
    return plc, h, out, log


def diagonal(plc: PLC) -> float:
    return float(np.linalg.norm(np.ptp(plc.points, axis=0)))


def moved_bound(log: R.ApplyLog) -> float:
    return float(str(log).split("surface moved by at most ")[1].split(";")[0].split()[0])


def test_thin_torus_comes_into_the_interval_within_the_bound(torus_run):
    plc, h, out, log = torus_run
    t_in, _ = triangulate_plc(plc)
    a_in = tri_angles(plc.points, t_in)
    assert ((a_in < LO) | (a_in > HI)).sum() >= 0.1 * a_in.size
    text = str(log)
    assert "mmgs remeshed 1 of 1 pieces of 1 curved patches" in text, text
    assert log.after.errors == ()
    t_out, _ = triangulate_plc(out)
    a = tri_angles(out.points, t_out)
    # a closed smooth surface forces no angle: every corner comes into the interval (the
    # choice puts the interval before the size: a smaller result with one 27.5-degree corner
    # was kept before)
    assert a.min() >= LO and a.max() <= HI, (a.min(), a.max())
    stated = moved_bound(log)
    assert 0 < stated <= h
    # measured here, both ways and more finely than apply() does: within the bound
    d1, d2 = far(out.points, t_out, plc.points, t_in), far(plc.points, t_in, out.points, t_out)
    assert max(d1, d2) <= h and max(d1, d2) <= 1.2 * stated
    # no self-intersection: apply()'s check() of the output ran the exact test (errors == ())
    # the enclosed volume changes by at most bound x area (the input's: the same torus with its
    # odd facet wound as the rest)
    v0 = enclosed_volume(plc.points, torus_surface(n=40, m=10)[1])
    v1 = log.after.volume
    area = (
        0.5 * np.linalg.norm(np.cross(*(plc.points[t_in[:, k]] - plc.points[t_in[:, 0]] for k in (1, 2))), axis=1).sum()
    )
    assert abs(v1 - v0) <= h * area
    assert set(np.unique(out.facet_markers).tolist()) == {4}


def test_the_remeshed_torus_meshes(torus_run):
    _, _, out, log = torus_run
    mesh = tp.tetrahedralize(out, backend="tetgen")
    assert mesh.volume() == pytest.approx(log.after.volume, rel=1e-9)


def test_cylinder_caps_stay_exact_and_markers_stay(bodies_run):
    plc, h, out, log = bodies_run
    assert "mmgs remeshed 2 of 2 pieces of 2 curved patches" in str(log), str(log)
    assert log.after.errors == ()
    t_out, f_out = triangulate_plc(out)
    mk = out.facet_markers[f_out]
    p = out.points
    assert set(np.unique(mk).tolist()) == {1, 2, 3, 7}
    # caps: exactly on their planes, the same area, every input rim point still there
    for m, z in ((1, 0.0), (2, 2.0)):
        v = np.unique(t_out[mk == m])
        assert np.all(p[v, 2] == z)
        area = (
            0.5
            * np.linalg.norm(
                np.cross(p[t_out[mk == m, 1]] - p[t_out[mk == m, 0]], p[t_out[mk == m, 2]] - p[t_out[mk == m, 0]]),
                axis=1,
            ).sum()
        )
        n = 48
        assert area == pytest.approx(0.5 * n * np.sin(2 * np.pi / n), rel=1e-12)
    t_in, f_in = triangulate_plc(plc)
    rim = {tuple(x) for x in plc.points[np.unique(t_in[plc.facet_markers[f_in] <= 3])]}
    assert rim <= {tuple(x) for x in p}
    # the side: no corner outside the interval but forced ones (none: the rim's wedges are 90)
    side = t_out[mk == 3]
    a = tri_angles(p, side)
    assert a.min() >= LO and a.max() <= HI, (a.min(), a.max())
    side_in = t_in[plc.facet_markers[f_in] == 3]
    d = max(far(p, side, plc.points, side_in), far(plc.points, side_in, p, side))
    assert moved_bound(log) <= 0.9 * h and d <= h and d <= 1.2 * moved_bound(log)
    # no self-intersection: apply()'s check() of the output ran the exact test (errors == ())


def test_the_remeshed_bodies_mesh(bodies_run):
    _, _, out, log = bodies_run
    mesh = tp.tetrahedralize(out, backend="tetgen")
    assert mesh.volume() == pytest.approx(log.after.volume, rel=1e-9)


def test_a_bound_mmgs_cannot_meet_keeps_the_triangles_and_says_so():
    plc = PLC.from_triangles(*sliver_sphere(), np.full(434, 7))
    h = 1e-6 * diagonal(plc)  # below what mmgs reaches with hmin = min_edge
    out, log = R.apply(plc, hausdorff=h, return_log=True)
    text = str(log)
    assert "1 curved pieces kept their triangles" in text and "moved" in text, text
    assert "mmgs remeshed" not in text
    assert out.n_points == plc.n_points and np.array_equal(out.points, plc.points)
    assert moved_bound(log) <= h  # only edge flips within the bound, as without mmgs


def test_a_crashing_mmgs_costs_only_the_remesh(monkeypatch):
    """The child running mmgs dies (segfault injected): apply() does not crash, the log says so."""
    monkeypatch.setenv("TETPIPE_TEST_FAULT", "segfault")
    plc = PLC.from_triangles(*sliver_sphere(), np.full(434, 7))
    h = 1e-2 * diagonal(plc)
    out, log = R.apply(plc, hausdorff=h, return_log=True)
    text = str(log)
    assert "kept their triangles" in text and "mmgs failed" in text, text
    assert np.array_equal(out.points, plc.points)
    assert log.after.errors == ()


def test_only_the_bad_triangles_and_their_rings_change(bodies_run):
    """The sphere's two slivers: mmgs gets those and two rings around them; every other
    triangle of the sphere stays exactly."""
    plc, h, out, log = bodies_run
    t_in, f_in = triangulate_plc(plc)
    t_in = t_in[plc.facet_markers[f_in] == 7]
    a_in = tri_angles(plc.points, t_in)
    assert 2 <= ((a_in < LO) | (a_in > HI)).any(axis=1).sum() <= 4
    t_out, f_out = triangulate_plc(out)
    t_out = t_out[out.facet_markers[f_out] == 7]
    a_out = tri_angles(out.points, t_out)
    assert a_out.min() >= LO and a_out.max() <= HI
    key = lambda p, t: {tuple(sorted(map(tuple, p[r].round(15).tolist()))) for r in t}  # noqa: E731
    kept = key(plc.points, t_in) & key(out.points, t_out)
    assert len(kept) >= 0.8 * len(t_in)  # the rest of the sphere is untouched
    d = max(far(out.points, t_out, plc.points, t_in), far(plc.points, t_in, out.points, t_out))
    assert d <= h


def test_one_facet_wound_the_other_way_does_not_turn_the_piece(torus_run):
    """The torus's one reversed facet: the remeshed piece turns as the rest of the surface does."""
    plc, _, out, log = torus_run
    assert "orientation" in [f.kind.split("-")[-1] for f in log.before.warnings]
    assert "mmgs remeshed 1 of 1 pieces" in str(log), str(log)
    assert [f.kind for f in log.after.warnings if "orientation" in f.kind] == []
    assert log.after.volume > 0


def test_the_smallest_result_about_as_good_as_the_best_is_kept():
    """Of mmgs's accepted results, the one with the fewest triangles among those within 1.1 x
    the fewest corners outside is kept, and none with a corner outside when the best has none;
    distances are measured only where they can change the choice (candidate 0, far worse, is
    never measured)."""
    from tetpipe._surfremesh import _choose

    keys = [(50, 100), (0, 1000), (1, 400), (0, 900), (20, 300), (22, 250), (23, 200)]  # (corners outside, triangles)
    rejected = {3}
    calls: list[int] = []

    def measured(i):
        calls.append(i)
        return None if i in rejected else {"out_after": keys[i][0], "i": i}

    assert _choose(keys, measured)["i"] == 1  # 1 corner outside is not as good as none
    assert calls == [3, 1]
    rejected, calls = {3, 1, 2}, []
    assert _choose(keys, measured)["i"] == 5  # 22 is about as good as 20 (23 is not)
    assert calls == [3, 1, 2, 4, 5]
    rejected, calls = {3, 1, 2, 5}, []
    assert _choose(keys, measured)["i"] == 4
    assert calls == [3, 1, 2, 4, 5]
    rejected, calls = set(range(7)), []
    assert _choose(keys, measured) is None and sorted(calls) == list(range(7))


def test_polish_brings_corners_into_the_interval_on_the_input():
    """The polish of a result (or of the input): on a cylinder patch whose outline is required,
    one inner point pushed next to its neighbour and one pushed onto the outline (corners
    4.6-134 degrees), the flips and moves bring every corner into the interval; the required
    points stay exactly, the moved ones are on the input, the outline is kept."""
    from tetpipe._surfpolish import polish
    from tetpipe._surfremesh import _check, _edge_table

    nu, nz = 7, 6
    th, z = np.radians(np.linspace(0, 60, nu)), np.linspace(0, 1, nz)
    TH, Z = np.meshgrid(th, z, indexing="ij")
    TH[2, 2] += 0.8 * (th[1] - th[0])
    Z[4, 1] -= 0.85 * (z[1] - z[0])
    p = np.c_[np.cos(TH.ravel()), np.sin(TH.ravel()), Z.ravel()]
    t = []
    for i in range(nu - 1):
        for j in range(nz - 1):
            a, b, c, d = i * nz + j, (i + 1) * nz + j, (i + 1) * nz + j + 1, i * nz + j + 1
            t += [[a, b, c], [a, c, d]]
    t = np.array(t)
    key, _, cnt = _edge_table(t)
    e = key[cnt == 1]
    req = np.zeros(len(p), bool)
    req[np.unique(e)] = True
    a0 = tri_angles(p, t)
    assert ((a0 < LO) | (a0 > HI)).sum() >= 6
    loc = TriangleLocator(p, t)
    q, u, old = polish(p, t, np.arange(len(p)), e, req, loc, LO, HI, 0.05)
    a1 = tri_angles(q, u)
    assert a1.min() >= LO and a1.max() <= HI, (a1.min(), a1.max())
    assert np.array_equal(q[req], p[req]) and np.all(old[req] == np.flatnonzero(req))
    assert (old < 0).any() and loc.query(q[old < 0])[0].max() <= 1e-12
    assert _check(t, e, q, u, old) == ""


def test_the_vertex_pair_filter_drops_only_pairs_that_do_not_meet():
    """self_intersections skips pairs sharing one vertex that a plane through it separates: on random
    (also nearly coplanar) pairs, every skipped pair is one the exact test finds apart, and
    the filter skips most of the apart ones in a fan."""
    from tetpipe._kernels.predicates import _apart_at_vertex, triangle_pairs_intersect

    rng = np.random.default_rng(3)
    n = 3000
    pts = rng.normal(size=(5 * n, 3)) * np.repeat([[1.0, 1.0, 1.0], [1.0, 1.0, 1e-9]], [4 * n, n], axis=0)
    pts[::5] = 0.0  # the shared vertex of each pair
    tris = np.stack([np.arange(0, 5 * n, 5)[:, None] + c for c in ([0, 1, 2], [0, 3, 4])], 1).reshape(-1, 3)
    pairs = np.arange(2 * n).reshape(-1, 2)
    apart = _apart_at_vertex(pts, tris, pairs)
    V = pts[tris]
    meet = triangle_pairs_intersect(V[pairs[:, 0]], V[pairs[:, 1]], tris[pairs[:, 0]], tris[pairs[:, 1]])
    assert not (apart & meet).any()
    assert apart.sum() >= 0.3 * (~meet).sum() and meet.any()
    # a fan of 8 around a vertex of a plane: the 20 non-neighbouring pairs are all skipped
    ang = 2 * np.pi * np.arange(8) / 8
    fan = np.vstack([[0.0, 0.0, 0.0], np.c_[np.cos(ang), np.sin(ang), 0.3 * np.cos(ang) * 1e-9]])
    ft = np.array([[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)])
    fp = np.array([(i, j) for i in range(8) for j in range(i + 1, 8) if (j - i) % 8 not in (1, 7)])
    assert len(fp) == 20 and _apart_at_vertex(fan, ft, fp).all()


def quad_torus(n: int = 30, m: int = 12, R0: float = 2.0, r: float = 0.5) -> PLC:
    """A torus of n x m quads (each one facet, planar to round-off): near square inside, 2:1
    on the outside (corners of 27 degrees in their triangles there)."""
    u, v = 2 * np.pi * np.arange(n) / n, 2 * np.pi * np.arange(m) / m
    U, V = np.meshgrid(u, v, indexing="ij")
    pts = np.c_[
        ((R0 + r * np.cos(V)) * np.cos(U)).ravel(), ((R0 + r * np.cos(V)) * np.sin(U)).ravel(), (r * np.sin(V)).ravel()
    ]
    quads = [
        [i * m + j, ((i + 1) % n) * m + j, ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m]
        for i in range(n)
        for j in range(m)
    ]
    return PLC.from_polygons(pts, quads, [5] * len(quads))


def test_quads_no_piece_touches_stay_one_facet():
    """An input quad outside every remeshed piece keeps its one facet: split into two triangle
    facets, its halves would be two facets in one plane to round-off (the Klein bottle's ring
    quads: 5644 such pairs after apply(), where TetGen left flat tets of volume 1e-20)."""
    plc = quad_torus()
    out, log = R.apply(plc, hausdorff=1e-2 * diagonal(plc), return_log=True)
    assert "mmgs remeshed" in str(log) and log.after.errors == ()

    def quads(q: PLC) -> set:
        """Each 4-gon facet as the set of its corners' coordinates."""
        polys = [q.facet(f) for f in range(q.n_facets)]
        return {frozenset(map(tuple, q.points[pp[0]].tolist())) for pp in polys if len(pp) == 1 and len(pp[0]) == 4}

    q_in, q_out = quads(plc), quads(out)
    assert q_out <= q_in and len(q_out) >= 0.3 * len(q_in), (len(q_out), len(q_in))
    # no two output facets meet nearly flat (within 1e-4 degrees) but not flat: the input has none
    assert near_flat_facet_pairs(plc) == 0 and near_flat_facet_pairs(out) == 0


def sphere_with_cavity_under_its_sliver(gap: float = 1e-3, half: float = 0.008, depth: float = 0.05) -> PLC:
    """The sliver sphere (marker 7) with a small box cavity (marker 9, wound inward) just under
    its sliver: the box's top is `gap` below the sliver triangle's plane."""
    sp, stris = sliver_sphere()
    tri = next(t for t in stris.tolist() if len(sp) - 1 in t)
    p = sp[tri]
    n = np.cross(p[1] - p[0], p[2] - p[0])
    n /= np.linalg.norm(n)
    n *= np.sign(n @ p.mean(axis=0))
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    c = p.mean(axis=0) - (gap + depth) * n
    box = np.array([c + a * half * u + b * half * v + z * depth * n for z in (0, 1) for a in (-1, 1) for b in (-1, 1)])
    quads = [[1, 3, 2, 0], [6, 7, 5, 4], [4, 5, 1, 0], [3, 7, 6, 2], [2, 6, 4, 0], [5, 7, 3, 1]]  # inward
    polys = stris.tolist() + [[len(sp) + i for i in q] for q in quads]
    return PLC.from_polygons(np.vstack([sp, box]), polys, [7] * len(stris) + [9] * 6)


def test_a_piece_that_would_cross_the_rest_is_reverted(monkeypatch):
    """mmgs's remesh of the sliver would pass through the cavity 1e-3 under it: the exact
    crossing test of the curved stage reverts that piece, the surface stays the input's and
    valid.  Without that test (patched out), the same apply() returns a surface check() finds
    self-intersecting (apply()'s last check raises): the case does cross."""
    from tetpipe import _facetmesh

    plc = sphere_with_cavity_under_its_sliver()
    assert R.check(plc).errors == ()
    h = 1e-2 * diagonal(plc)
    out, log = R.apply(plc, hausdorff=h, return_log=True)
    assert "crosses the surface: 1" in str(log), str(log)
    assert log.after.errors == ()
    assert np.array_equal(out.points, plc.points)

    def rows(q: PLC) -> set:
        return {frozenset(q.facet(f)[0].tolist()) for f in range(q.n_facets)}

    assert rows(out) == rows(plc)
    monkeypatch.setattr(_facetmesh, "self_intersections", lambda *a, **k: np.zeros(0, np.int64))
    with pytest.raises(GeometryError, match="apply.. produced an invalid PLC .self-intersection"):
        R.apply(plc, hausdorff=h)
