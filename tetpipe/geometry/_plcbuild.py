"""Private kernels behind :meth:`tetpipe.geometry.Assembly.to_plc`.

From triangle surfaces of disjoint solids to one conforming PLC:

1. merge coincident vertices of all parts (so touching parts share vertex ids);
2. group each part's edge-adjacent coplanar triangles into planar facets and
   trace their boundary loops (outer outline plus holes);
3. facets of different parts lying in one plane are overlaid with 2D booleans
   (Clipper2 through ``manifold3d.CrossSection``): the common part becomes one
   interface facet, the rest stays with its part; output vertices are snapped
   back onto the input vertices (new ones only where outlines cross);
4. every vertex lying inside a polygon edge is inserted into that edge (no
   T-junctions: TetGen needs facets to meet at shared vertices and edges only,
   TetGen manual section 5.1.1);
5. a facet with two straight runs of its outline on one line (a notch in a
   straight side) is replaced by its triangles, one facet each: TetGen's facet
   triangulation can lose such a facet entirely (:func:`split_fragile_facets`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from manifold3d import CrossSection
from manifold3d import triangulate as _triangulate
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .._kernels import locate
from .._kernels.cdt import triangulate_loops
from .._kernels.polygons import plane_basis, polygon_cycle, signed_area_2d
from .._manifold import even_odd, offset
from .._typing import FloatArray, IntArray
from ..errors import GeometryError

#: scaled 2D coordinates span about this many units (Clipper2 keeps 8 decimals)
_SCALE2D = 1000.0


@dataclass
class Facet:
    """One output facet: polygons (vertex-id loops), hole points, owner parts."""

    loops: list[IntArray]
    hole_points: list[FloatArray]
    owners: tuple[int, ...]  # sorted part indices (1 = boundary of a part, 2 = interface)


def merge_vertices(points: FloatArray, tol: float) -> tuple[FloatArray, IntArray]:
    """Merge points closer than `tol`; returns (unique points (u, 3), map (n,) -> unique id)."""
    n = len(points)
    tree = cKDTree(points)
    pairs = tree.query_pairs(tol, output_type="ndarray")
    if len(pairs) == 0:
        return points.copy(), np.arange(n, dtype=np.int64)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    # representative: the first point of each component (keeps coordinates exact)
    first = np.full(labels.max() + 1, n, np.int64)
    np.minimum.at(first, labels, np.arange(n))
    return points[first], labels.astype(np.int64)


def coplanar_groups(
    points: FloatArray, tris: IntArray, tri_part: IntArray, tol: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Label edge-connected coplanar triangles of the same part.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64
        Outward oriented triangles (merged vertex ids).
    tri_part : (t,) int64
        Part of each triangle.
    tol : float
        Distance below which a vertex counts as lying in a plane.

    Returns
    -------
    group : (t,) int64
        Group label of each triangle (0..g-1).
    normals : (g, 3) float64
        Unit outward normal of each group (its largest triangle's).
    origins : (g, 3) float64
        A point of each group's plane.
    """
    t = len(tris)
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    cr = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cr, axis=1)
    longest = np.sqrt(np.max(np.stack([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1), ((a - c) ** 2).sum(1)]), axis=0))
    good = area2 > 10.0 * tol * np.maximum(longest, tol)  # height 2A/L above 10 tol
    nrm = np.zeros_like(cr)
    nrm[good] = cr[good] / area2[good, None]
    # triangle pairs sharing an edge (in opposite directions) inside one part
    e_from = tris.reshape(-1)
    e_to = tris[:, [1, 2, 0]].reshape(-1)
    e_tri = np.repeat(np.arange(t), 3)
    e_opp = tris[:, [2, 0, 1]].reshape(-1)  # vertex opposite each edge
    lo, hi = np.minimum(e_from, e_to), np.maximum(e_from, e_to)
    part = tri_part[e_tri]
    order = np.lexsort((hi, lo, part))
    lo_s, hi_s, p_s = lo[order], hi[order], part[order]
    same = (lo_s[1:] == lo_s[:-1]) & (hi_s[1:] == hi_s[:-1]) & (p_s[1:] == p_s[:-1])
    # keep only edges used exactly twice in their part (manifold edges)
    start = np.flatnonzero(same)
    ok = np.ones(len(start), bool)
    if len(start):
        ok &= ~np.isin(start - 1, start)  # not a third use
        ok &= ~np.isin(start + 1, start)
    i1, i2 = order[start[ok]], order[start[ok] + 1]
    t1, t2 = e_tri[i1], e_tri[i2]
    o1, o2 = e_opp[i1], e_opp[i2]
    both = good[t1] & good[t2]
    d12 = np.abs(np.einsum("ij,ij->i", nrm[t1], points[o2] - a[t1]))
    d21 = np.abs(np.einsum("ij,ij->i", nrm[t2], points[o1] - a[t2]))
    co = both & (d12 < tol) & (d21 < tol) & (np.einsum("ij,ij->i", nrm[t1], nrm[t2]) > 0.5)
    links = [np.stack([t1[co], t2[co]], 1)]
    # a sliver (no reliable normal) joins one good neighbour whose plane holds it
    for s, g_ in ((t1, t2), (t2, t1)):
        sel = ~good[s] & good[g_]
        if np.any(sel):
            ss, gg = s[sel], g_[sel]
            dist = np.abs(np.einsum("ijk,ik->ij", points[tris[ss]] - a[gg][:, None, :], nrm[gg]))
            fit = np.all(dist < tol, axis=1)
            ss, gg = ss[fit], gg[fit]
            _, first = np.unique(ss, return_index=True)
            links.append(np.stack([ss[first], gg[first]], 1))
    lk = np.concatenate(links)
    g = coo_matrix((np.ones(len(lk)), (lk[:, 0], lk[:, 1])), shape=(t, t))
    ng, group = connected_components(g, directed=False)
    group = group.astype(np.int64)
    # plane of each group: its largest triangle
    best = np.full(ng, -1, np.int64)
    key = np.lexsort((area2, group))  # by group, then area ascending
    best[group[key]] = key  # last write wins = largest area
    normals = nrm[best]
    bad = ~good[best]
    if np.any(bad):  # groups made of slivers only: keep the sliver's own (unreliable) normal
        normals[bad] = cr[best[bad]] / np.maximum(area2[best[bad], None], 1e-300)
    return group, normals, a[best]


def group_loops(points: FloatArray, tris: IntArray, group: IntArray, normals: FloatArray) -> list[list[IntArray]]:
    """Boundary loops of each coplanar group, outer loops counter-clockwise about the normal.

    Returns
    -------
    list of list of (k,) int64
        ``loops[g]`` are the vertex-id loops of group `g`.
    """
    ng = len(normals)
    loops: list[list[IntArray]] = [[] for _ in range(ng)]
    counts = np.bincount(group, minlength=ng)
    single = counts[group] == 1
    for ti in np.flatnonzero(single):
        loops[group[ti]].append(tris[ti].copy())
    multi = np.flatnonzero(~single)
    if len(multi) == 0:
        return loops
    mt = tris[multi]
    mg = group[multi]
    u = mt.reshape(-1)
    v = mt[:, [1, 2, 0]].reshape(-1)
    g = np.repeat(mg, 3)
    n = int(points.shape[0])
    k_fwd = (g * n + u) * n + v
    k_rev = (g * n + v) * n + u
    bnd = ~np.isin(k_fwd, k_rev)
    u, v, g = u[bnd], v[bnd], g[bnd]
    # next edge: the boundary edge of the same group starting where this one ends
    skey = g * n + u
    order = np.argsort(skey, kind="stable")
    sk = skey[order]
    want = g * n + v
    lo = np.searchsorted(sk, want, side="left")
    hi = np.searchsorted(sk, want, side="right")
    if np.any(hi == lo):
        raise GeometryError("a planar face has an open boundary (the surface is not closed)")
    nxt = order[lo]
    amb = np.flatnonzero(hi - lo > 1)
    for e in amb:  # vertex visited twice by the outline: take the sharpest turn (simple loops)
        cand = order[lo[e] : hi[e]]
        nm = normals[g[e]]
        e1, e2 = plane_basis(nm)
        d0 = points[u[e]] - points[v[e]]
        a0 = np.arctan2(d0 @ e2, d0 @ e1)
        dc = points[v[cand]] - points[v[e]]
        ac = np.mod(np.arctan2(dc @ e2, dc @ e1) - a0, 2 * np.pi)
        ac[ac <= 1e-12] = 2 * np.pi
        nxt[e] = cand[np.argmax(ac)]
    used = np.zeros(len(u), bool)
    # when ambiguous choices collide, fall back to a first-unused walk
    for s in range(len(u)):
        if used[s]:
            continue
        loop = []
        e = s
        while not used[e]:
            used[e] = True
            loop.append(u[e])
            e2_ = nxt[e]
            if used[e2_] and e2_ != s:
                # pick any unused edge leaving v[e] in this group
                cand = order[np.searchsorted(sk, g[e] * n + v[e]) : np.searchsorted(sk, g[e] * n + v[e], side="right")]
                free = cand[~used[cand]]
                if len(free) == 0:
                    break
                e2_ = free[0]
            e = e2_
        if len(loop) >= 3:
            loops[g[s]].append(np.asarray(loop, np.int64))
    return loops


def plane_buckets(
    points: FloatArray,
    loops: list[list[IntArray]],
    normals: FloatArray,
    origins: FloatArray,
    group_part: IntArray,
    scale: float,
    tol: float,
) -> list[IntArray]:
    """Sets of groups lying in one plane and belonging to at least two parts.

    Candidates come from nearby plane keys ``(n, n.o / scale)`` of either
    orientation; a pair counts as coplanar when every loop vertex of each group
    lies within `tol` of the other's plane (robust for small facets whose
    normal is poorly determined).
    """
    d = np.einsum("ij,ij->i", normals, origins) / scale
    key = np.concatenate([np.c_[normals, d], np.c_[-normals, -d]])
    tree = cKDTree(key)
    pairs = tree.query_pairs(1e-3, output_type="ndarray")
    ng = len(normals)
    pairs = pairs % ng
    pairs = pairs[(pairs[:, 0] != pairs[:, 1]) & (group_part[pairs[:, 0]] != group_part[pairs[:, 1]])]
    if len(pairs) == 0:
        return []
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    verts = [np.concatenate(lp) if lp else np.zeros(0, np.int64) for lp in loops]
    ok = np.zeros(len(pairs), bool)
    for k, (i, j) in enumerate(pairs):
        di = np.abs((points[verts[j]] - origins[i]) @ normals[i])
        dj = np.abs((points[verts[i]] - origins[j]) @ normals[j])
        ok[k] = di.max(initial=0.0) < tol and dj.max(initial=0.0) < tol
    pairs = pairs[ok]
    if len(pairs) == 0:
        return []
    m = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(ng, ng))
    _, lab = connected_components(m, directed=False)
    sizes = np.bincount(lab)
    out = []
    for L in np.flatnonzero(sizes > 1):
        out.append(np.flatnonzero(lab == L))
    return out


def _hole_point(loop2d: FloatArray) -> FloatArray:
    """A point strictly inside the simple polygon `loop2d` (k, 2), any orientation."""
    poly = loop2d if signed_area_2d(loop2d) > 0 else loop2d[::-1]
    tri = np.asarray(_triangulate([np.ascontiguousarray(poly)]), np.int64)
    if len(tri) == 0:
        return poly.mean(axis=0)
    p = poly[tri]
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    ar = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    return p[int(np.argmax(ar))].mean(axis=0)


def loops_to_facet_holes(points: FloatArray, loops: list[IntArray], normal: FloatArray) -> list[FloatArray]:
    """Facet-hole points (3D) for the clockwise (hole) loops of a planar facet."""
    if len(loops) < 2:
        return []
    e1, e2 = plane_basis(normal)
    out = []
    for lp in loops:
        q = points[lp]
        x, y = q @ e1, q @ e2
        if signed_area_2d(np.c_[x, y]) < 0:
            h = _hole_point(np.c_[x, y])
            # back to 3D in the plane of the loop
            off = q[0] - (x[0] * e1 + y[0] * e2)
            out.append(off + h[0] * e1 + h[1] * e2)
    return out


class _NewVertices:
    """Vertices created by the 2D overlay, deduplicated."""

    def __init__(self, base: int, tol: float):
        self.base = base
        self.tol = tol
        self.pts: list[FloatArray] = []

    def add(self, p: FloatArray) -> int:
        for i, q in enumerate(self.pts):  # few: only where outlines cross
            if np.linalg.norm(q - p) < self.tol:
                return self.base + i
        self.pts.append(p)
        return self.base + len(self.pts) - 1


def overlay_bucket(
    points: FloatArray,
    members: IntArray,
    loops: list[list[IntArray]],
    normals: FloatArray,
    origins: FloatArray,
    group_part: IntArray,
    part_names: list[str],
    tol: float,
    scale: float,
    newv: _NewVertices,
) -> list[tuple[Facet, FloatArray]]:
    """Overlay the coplanar groups `members` of several parts; return the pieces as facets.

    Each piece comes with the normal its loops turn about: a piece of two parts (an
    interface) turns about the first group's normal, a piece of one part as that part's
    face (outward).
    """
    nrm = normals[members[0]]
    e1, e2 = plane_basis(nrm)
    o = origins[members[0]]
    s = _SCALE2D / scale
    ids = np.unique(np.concatenate([np.concatenate(loops[g]) for g in members]))
    uv = np.c_[(points[ids] - o) @ e1, (points[ids] - o) @ e2] * s
    tree = cKDTree(uv)
    snap = tol * s
    segs = []
    for g in members:
        for lp in loops[g]:
            segs.append(np.c_[lp, np.roll(lp, -1)])
    seg = np.concatenate(segs)
    pos = {int(v): i for i, v in enumerate(ids)}
    seg_uv = np.array([[uv[pos[int(a)]], uv[pos[int(b)]]] for a, b in seg])

    regions = []
    for g in members:
        cont = [uv[np.searchsorted(ids, lp)] for lp in loops[g]]
        regions.append(even_odd(cont))
    pieces: list[tuple[CrossSection, frozenset[int]]] = []
    for gi, reg in zip(members, regions):
        rest = reg
        nxt: list[tuple[CrossSection, frozenset[int]]] = []
        for pc, own in pieces:
            inter = pc ^ reg
            if not _negligible(inter, snap):
                nxt.append((inter, own | {int(gi)}))
            diff = pc - reg
            if not _negligible(diff, snap):
                nxt.append((diff, own))
            rest = rest - pc
        if not _negligible(rest, snap):
            nxt.append((rest, frozenset({int(gi)})))
        pieces = nxt

    out = []
    for pc, own in pieces:
        parts = sorted({int(group_part[g]) for g in own})
        if len(parts) != len(own):
            raise GeometryError(f"part {part_names[parts[0]]!r} covers one planar face twice (self-overlap)")
        if len(own) > 2:
            names = ", ".join(repr(part_names[p]) for p in parts)
            raise GeometryError(f"parts {names} overlap: more than two meet on one face")
        if len(own) == 2:
            ga, gb = sorted(own)
            if normals[ga] @ normals[gb] > 0:
                raise GeometryError(
                    f"parts {part_names[parts[0]]!r} and {part_names[parts[1]]!r} overlap "
                    "(coplanar faces on the same side)"
                )
        for comp in pc.decompose():
            polys = comp.to_polygons()
            vloops = []
            holes = []
            for poly in polys:
                poly = np.asarray(poly, np.float64)
                vid = []
                for q in poly:
                    dist, j = tree.query(q)
                    if dist <= snap:
                        vid.append(int(ids[j]))
                    else:
                        vid.append(newv.add(_lift(q, seg_uv, seg, points, o, e1, e2, s, snap)))
                # drop repeats created by snapping
                vid_a = np.asarray(vid, np.int64)
                keep = vid_a != np.roll(vid_a, 1)
                vid_a = vid_a[keep]
                if len(vid_a) < 3:
                    continue
                if signed_area_2d(poly) < 0:
                    h = _hole_point(poly) / s
                    holes.append(o + h[0] * e1 + h[1] * e2)
                vloops.append(vid_a)
            if not vloops:
                continue
            if len(own) == 1 and normals[next(iter(own))] @ nrm < 0:
                # a piece of one part's face alone is wound as that face (the pieces come out
                # counter-clockwise about the bucket's first normal)
                out.append((Facet([lp[::-1].copy() for lp in vloops], holes, tuple(parts)), -nrm))
            else:
                out.append((Facet(vloops, holes, tuple(parts)), nrm))
    return out


def _negligible(cs: CrossSection, width: float) -> bool:
    """True if the region is empty or thinner than about `width` everywhere."""
    if cs.is_empty() or cs.area() <= 0:
        return True
    return offset(cs, -2.0 * width, 4).is_empty()


def _lift(
    q: FloatArray,
    seg_uv: FloatArray,
    seg: IntArray,
    points: FloatArray,
    o: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    s: float,
    snap: float,
) -> FloatArray:
    """3D position of an overlay vertex: on the input edges it lies on (exact), else lifted."""
    a, b = seg_uv[:, 0], seg_uv[:, 1]
    ab = b - a
    L2 = np.maximum((ab**2).sum(1), 1e-300)
    t = np.clip(((q - a) * ab).sum(1) / L2, 0.0, 1.0)
    d = np.linalg.norm(a + t[:, None] * ab - q, axis=1)
    near = np.flatnonzero(d < 10 * snap)
    if len(near) >= 2:
        i = near[0]
        for j in near[1:]:
            den = ab[i, 0] * ab[j, 1] - ab[i, 1] * ab[j, 0]
            if abs(den) > 1e-9 * np.sqrt(L2[i] * L2[j]):
                w = a[j] - a[i]
                ti = (w[0] * ab[j, 1] - w[1] * ab[j, 0]) / den
                pa, pb = points[seg[i, 0]], points[seg[i, 1]]
                return pa + ti * (pb - pa)
    if len(near) >= 1:
        i = near[0]
        pa, pb = points[seg[i, 0]], points[seg[i, 1]]
        return pa + t[i] * (pb - pa)
    return o + (q[0] * e1 + q[1] * e2) / s


def _csr(loops: list[IntArray]) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """Loops as flat ids with, per flat position, the positions of the next and previous vertex."""
    sizes = np.fromiter(map(len, loops), np.int64, len(loops))
    flat = np.concatenate(loops).astype(np.int64)
    offs = np.concatenate([[0], np.cumsum(sizes)])
    nxt, prv, _ = polygon_cycle(offs)
    return flat, offs, nxt, prv


def split_edges(points: FloatArray, loops: list[IntArray], tol: float) -> list[IntArray]:
    """Insert into every loop edge the loop vertices lying strictly inside it (no T-junctions).

    Parameters
    ----------
    points : (n, 3) float64
    loops : list of (k,) int64
    tol : float
        Distance from the edge below which a vertex lies on it.
    """
    if not loops:
        return loops
    flat, offs, nx, _ = _csr(loops)
    nxt = flat[nx]
    used = np.unique(flat)
    tree = cKDTree(points[used])
    pa, pb = points[flat], points[nxt]
    mid = 0.5 * (pa + pb)
    rad = 0.5 * np.linalg.norm(pb - pa, axis=1) + tol
    # the two end points are always in the ball: look closer only where there is more
    more = np.flatnonzero(tree.query_ball_point(mid, rad, return_length=True) > 2)
    if len(more) == 0:
        return loops
    cand = tree.query_ball_point(mid[more], rad[more])
    lens = np.fromiter(map(len, cand), np.int64, len(cand))
    e_idx = np.repeat(more, lens)
    v = used[np.fromiter(itertools.chain.from_iterable(cand), np.int64, int(lens.sum()))]
    keep = (v != flat[e_idx]) & (v != nxt[e_idx])
    e_idx, v = e_idx[keep], v[keep]
    ab = pb[e_idx] - pa[e_idx]
    L2 = np.maximum((ab**2).sum(1), 1e-300)
    t = ((points[v] - pa[e_idx]) * ab).sum(1) / L2
    d = np.linalg.norm(pa[e_idx] + t[:, None] * ab - points[v], axis=1)
    on = (d < tol) & (t > 0) & (t < 1)
    e_idx, v, t = e_idx[on], v[on], t[on]
    if len(e_idx) == 0:
        return loops
    order = np.lexsort((t, e_idx))
    e_idx, v = e_idx[order], v[order]
    # rebuild: after each edge's start vertex, its inserted vertices
    ins_count = np.bincount(e_idx, minlength=len(flat))
    new_flat = np.zeros(len(flat) + len(v), np.int64)
    starts = np.arange(len(flat)) + np.concatenate([[0], np.cumsum(ins_count)[:-1]])
    new_flat[starts] = flat
    mask = np.ones(len(new_flat), bool)
    mask[starts] = False
    new_flat[mask] = v
    new_offs = offs + np.concatenate([[0], np.cumsum(np.add.reduceat(ins_count, offs[:-1]))])
    return [new_flat[new_offs[i] : new_offs[i + 1]] for i in range(len(loops))]


def seed_inside(points: FloatArray, tris: IntArray, n_try: int = 16) -> FloatArray:
    """A point strictly inside the closed outward-oriented surface (see :func:`tetpipe._kernels.locate.seed_inside`)."""
    best = locate.seed_inside(points[tris], n_try=n_try)
    if best is None:
        raise GeometryError("cannot find a point inside the part (is the surface closed and outward oriented?)")
    return best


def drop_collinear(points: FloatArray, loops: list[IntArray], tol: float) -> list[IntArray]:
    """Remove vertices that lie straight between their two loop neighbours in every loop using them.

    Such a vertex only subdivides edges (e.g. the rings along a straight tube);
    removing it everywhere keeps the PLC conforming and spares TetGen long runs of
    collinear, cocircular points on thin strips, on which its facet triangulation
    can stall.
    """
    if not loops:
        return loops
    flat, offs, nx, pv = _csr(loops)
    a, v, b = points[flat[pv]], points[flat], points[flat[nx]]
    ab = b - a
    L2 = np.maximum((ab**2).sum(1), 1e-300)
    t = ((v - a) * ab).sum(1) / L2
    d = np.linalg.norm(a + t[:, None] * ab - v, axis=1)
    straight = (d < tol) & (t > 0) & (t < 1)
    n = len(points)
    removable = np.bincount(flat[~straight], minlength=n) == 0
    drop = removable[flat]
    if not np.any(drop):
        return loops
    left = np.add.reduceat((~drop).astype(np.int64), offs[:-1])
    # a loop that would keep fewer than 3 vertices keeps all of them
    keep = ~drop | (np.repeat(left, np.diff(offs)) < 3)
    new_flat = flat[keep]
    new_offs = np.concatenate([[0], np.cumsum(np.add.reduceat(keep.astype(np.int64), offs[:-1]))])
    return [new_flat[new_offs[i] : new_offs[i + 1]] for i in range(len(loops))]


#: smallest angle (degrees) of the triangles a fragile facet is split into, where its corners allow
FRAGILE_MIN_ANGLE = 10.0

#: (edge, vertex) pairs handled at once by :func:`_fragile` (memory: about 100 bytes each)
_PAIRS = 500_000


def _fragile(points: FloatArray, facet_loops: list[list[IntArray]], tol: float) -> np.ndarray:
    """Per facet: some vertex lies on the line of a loop edge without continuing that edge's straight run.

    E.g. a straight side interrupted by a notch: the two pieces of the side lie on one
    line but are not joined by collinear edges.  TetGen's facet triangulation
    (``triangulate``/``sscoutsegment``) takes a vertex rounded onto the line of a
    segment for a vertex *on* that segment and drops the segment; its hole carving then
    removes every triangle of the facet, the surface opens and the region goes with it,
    without an error.  `tol` is the distance below which a vertex is on a line.
    """
    nf = len(facet_loops)
    out = np.zeros(nf, bool)
    sizes = np.array([sum(map(len, lps)) for lps in facet_loops], np.int64)
    # two runs on one line need five vertices; facets in batches of about _PAIRS pairs
    cand = np.flatnonzero(sizes >= 5)
    batch: list[int] = []
    load = 0
    for f in [*cand.tolist(), -1]:
        if f >= 0 and (load + sizes[f] ** 2 <= _PAIRS or not batch):
            batch.append(f)
            load += int(sizes[f]) ** 2
            continue
        if batch:
            out[batch] = _fragile_batch(points, [facet_loops[g] for g in batch], tol)
        batch, load = ([f], int(sizes[f]) ** 2) if f >= 0 else ([], 0)
    return out


def _fragile_batch(points: FloatArray, facet_loops: list[list[IntArray]], tol: float) -> np.ndarray:
    loops = [lp for lps in facet_loops for lp in lps]
    loop_facet = np.repeat(np.arange(len(facet_loops)), [len(lps) for lps in facet_loops])
    flat, offs, nx, pv = _csr(loops)
    n = len(flat)
    loop_of = np.repeat(np.arange(len(loops)), np.diff(offs))
    fac = loop_facet[loop_of]  # facet of each position
    f_start = np.searchsorted(fac, np.arange(len(facet_loops)))
    f_size = np.bincount(fac, minlength=len(facet_loops))
    pa, pb = points[flat], points[flat[nx]]
    d = pb - pa
    u = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    # straight runs: a position continues the run of the edge before it when its vertex
    # lies between its loop neighbours (as in drop_collinear)
    a, v, b = points[flat[pv]], pa, pb
    ab = b - a
    t = ((v - a) * ab).sum(1) / np.maximum((ab**2).sum(1), 1e-300)
    straight = (np.linalg.norm(a + t[:, None] * ab - v, axis=1) < tol) & (t > 0) & (t < 1)
    run = np.cumsum(~straight)  # run id of the edge starting at each position
    for lo, hi in zip(offs[:-1], offs[1:]):  # edges before a loop's first corner close its last run
        corner = np.flatnonzero(~straight[lo:hi])
        if len(corner) and corner[0] > 0:
            run[lo : lo + corner[0]] = run[hi - 1]
    bad = np.zeros(len(facet_loops), bool)
    reps = f_size[fac]
    ends = np.cumsum(reps)
    e0 = 0
    while e0 < n:  # edges in blocks of about _PAIRS (edge, position) pairs of one facet
        e1 = max(e0 + 1, int(np.searchsorted(ends, ends[e0] - reps[e0] + _PAIRS, side="right")))
        r = reps[e0:e1]
        e_idx = np.repeat(np.arange(e0, e1), r)
        first = np.concatenate([[0], np.cumsum(r)[:-1]])
        p_idx = f_start[fac[e_idx]] + np.arange(len(e_idx)) - np.repeat(first, r)
        w = points[flat[p_idx]] - pa[e_idx]
        along = np.einsum("ij,ij->i", w, u[e_idx])
        dist = np.linalg.norm(w - along[:, None] * u[e_idx], axis=1)
        on = (dist < tol) & (flat[p_idx] != flat[e_idx]) & (flat[p_idx] != flat[nx[e_idx]])
        e_idx, p_idx = e_idx[on], p_idx[on]
        # the vertex at p is on the run of edge e if the edge starting or ending there is
        in_run = (run[p_idx] == run[e_idx]) | (run[pv[p_idx]] == run[e_idx])
        bad[fac[e_idx[~in_run]]] = True
        e0 = e1
    return bad


def split_fragile_facets(
    points: FloatArray,
    facet_loops: list[list[IntArray]],
    normals: list[FloatArray],
    tol: float,
    min_angle: float = FRAGILE_MIN_ANGLE,
) -> tuple[FloatArray, list[list[IntArray] | None]]:
    """Triangles for each facet whose outline has two straight runs on one line, else None.

    Such a facet (see :func:`_fragile`) goes to TetGen as one facet per triangle:
    a three-vertex facet needs no facet triangulation, so no segment can be lost.
    The triangulation is manifold3d's where its smallest angle is that of the constrained
    Delaunay triangulation, else a quality one (:func:`tetpipe._kernels.cdt.triangulate_loops`:
    constrained Delaunay, then interior points until no angle is below `min_angle`
    where the facet's own corners and sides allow; no point on the facet's sides, so
    the neighbours stay as they are: points on them made TetGen 1.5.0 abort in
    ``sscoutsegment`` on the motor).  Ear clipping (manifold3d 4.0's ``triangulate``)
    fanned long slivers across such a facet, each of whose edges TetGen must keep,
    and its quality refinement filled them with ten times the paper's points.
    The triangles cover the facet exactly (their boundary edges are the loop edges)
    and turn about the facet's normal like its outer loops; a facet whose
    triangulation does not pass that check is left as it is.

    Returns
    -------
    new_points : (k, 3) float64
        Interior points, numbered from ``len(points)``; they lie in their facet's plane.
    triangles : list
        Per facet, its triangles (id triples) or None.
    """
    out: list[list[IntArray] | None] = []
    extra: list[FloatArray] = []
    n_all = len(points)
    for loops, nrm, frag in zip(facet_loops, normals, _fragile(points, facet_loops, tol)):
        if not frag:
            out.append(None)
            continue
        nrm = np.asarray(nrm, np.float64)
        e1, e2 = plane_basis(nrm)
        ids = np.concatenate(loops)
        uv = [np.ascontiguousarray(np.c_[points[lp] @ e1, points[lp] @ e2]) for lp in loops]
        # manifold3d's ear clipping where it is as good as the constrained Delaunay one (the
        # max-min-angle triangulation of these points), else the CDT refined to `min_angle`
        ear = np.asarray(_triangulate(uv), np.int64).reshape(-1, 3)
        cdt = triangulate_loops(uv)
        flat_uv = np.concatenate(uv)
        if cdt is not None and len(ear) and _min_angle(flat_uv, ear) < _min_angle(flat_uv, cdt[1]) - 1e-6:
            got = triangulate_loops(uv, min_angle=min_angle)
        else:
            got = (flat_uv, ear) if len(ear) else cdt
        if got is None:
            out.append(None)
            continue
        xy, t = got[0], got[1]
        k = len(xy) - len(ids)
        # interior points back in 3-D, on the plane through the facet's vertices
        un = nrm / np.linalg.norm(nrm)
        offset = float(np.mean(points[ids] @ un))
        new = xy[len(ids) :, :1] * e1 + xy[len(ids) :, 1:] * e2 + offset * un
        tri = np.concatenate([ids, n_all + np.arange(k)])[t]
        cand = _checked_triangles(np.concatenate([points, *extra, new]), tri, loops, e1, e2)
        if cand is not None and k:
            extra.append(new)
            n_all += k
        out.append(cand)
    return (np.concatenate(extra) if extra else np.zeros((0, 3))), out


def _min_angle(xy: FloatArray, tri: IntArray) -> float:
    """Smallest angle (degrees) of the 2-D triangles `tri`."""
    p = xy[tri]
    out = 180.0
    for k in range(3):
        u, v = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        a = np.degrees(np.arctan2(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]), np.einsum("ij,ij->i", u, v)))
        out = min(out, float(a.min()))
    return out


def _checked_triangles(
    points: FloatArray, tri: IntArray, loops: list[IntArray], e1: FloatArray, e2: FloatArray
) -> list[IntArray] | None:
    """`tri` as loops if they are non-degenerate and their boundary is exactly the loops' edges."""
    if len(tri) == 0:
        return None
    p = np.stack([points[tri] @ e1, points[tri] @ e2], axis=-1)
    d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    if np.any(area <= 0):
        return None
    edges = {(int(a), int(b)) for t in tri for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    boundary = {(a, b) for a, b in edges if (b, a) not in edges}
    want = {(int(a), int(b)) for lp in loops for a, b in zip(lp, np.roll(lp, -1))}
    if boundary != want or len(edges) != 3 * len(tri):
        return None
    return [t.copy() for t in tri]
