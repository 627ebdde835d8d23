"""Recommendation 1 kept exactly: coplanar facets merged, then a quality triangulation per plane.

Used by :func:`tetpipe.recommendations.apply` (``angles="remesh"``, the default).

1. The facets are triangulated and split into *groups*: edge-connected triangles of one
   facet marker lying in one plane (every vertex of the neighbour within
   ``coplanar_tol x diagonal`` of the triangle's plane).  A *side* is an edge between
   two groups (or on an open rim): a crease, a marker change.  Vertices and edges
   inside a group are not geometry: they go.
2. A group that is one input facet with no corner above ``max_angle`` stays as it is;
   a group whose outline is one loop with no corner above ``max_angle`` becomes that
   polygon (its corners below ``min_angle`` are forced).  Every other group (holes,
   corners above ``max_angle``) is triangulated anew in its plane by
   :func:`tetpipe._kernels.cdt.triangulate_loops`: the constrained Delaunay
   triangulation of its outline, refined (Ruppert) until no angle is below
   ``min_angle``; sides may be split at the middle of a piece (halves, quarters, ...
   of the input side, the same dyadic points seen from both groups).
3. A point put on a side goes into the group on the other side too, which is then
   triangulated again (it may split further); rounds until no side changes.

The region each group covers is the input's to round-off (interior points are put
back on the group's plane, side points on their side), so the enclosed volume and
every facet's area stay; a group whose vertices are off its plane by up to
``coplanar_tol x diagonal`` (near-coplanar input) moves by at most twice that, which
the log states.  With ``hausdorff > 0`` the curved patches (small groups joined across
smooth edges, :func:`tetpipe._surfremesh.curved_patches`) are left out of the plane
refinement (they only take their neighbours' side points) and remeshed by mmgs within that
distance (:mod:`tetpipe._surfremesh`, measured both ways); a patch mmgs cannot do, or whose
new triangles would cross the surface (exact test), keeps its triangles and gets edge flips
within the distance instead (:func:`flip_within`), as everything does without mmgpy.

**Forced angles.**  An angle outside ``[min_angle, max_angle]`` is *forced* by the
input when it is a corner of a group (an input vertex between two consecutive sides
of that group) whose wedge is below ``min_angle``: any triangulation of the group has a
triangle with that angle or a smaller one, unless the geometry moves.  Wedges above
``max_angle`` are never forced (a point inside the group, or on the opposite side, cuts
them).  Angles left that are not forced (the refinement stopped at ``min_edge`` or at
its point budget, typically in the narrow gap beside a forced corner) are counted in
the log.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import _surfremesh
from ._fixes import _replace_facets
from ._kernels.cdt import triangulate_loops
from ._kernels.polygons import plane_basis
from ._kernels.predicates import self_intersections
from ._plctopo import corner_angles
from ._surfpolish import flip_within
from ._triangulate import triangulate_plc
from ._typing import FloatArray, IntArray
from .poly import PLC

__all__ = ["remesh_planes", "RemeshResult"]

#: rounds of "a side point goes to the neighbour, which is remeshed".  The rounds end by
#: themselves (no side piece is split below ``min_edge``); this only guards the time.  A wave
#: of side points travels one plane per round (the motor's slot walls: 9 rounds), and the last
#: round may not split sides, so a low cap leaves unforced angles (8 left 48 on the motor).
MAX_ROUNDS = 64


class RemeshResult:
    """What :func:`remesh_planes` did: counts for the log."""

    def __init__(self) -> None:
        self.groups = 0  #: coplanar groups found
        self.remeshed = 0  #: groups triangulated anew
        self.merged_facets = 0  #: input facets in groups of more than one facet
        self.new_points = 0
        self.side_points = 0
        self.rounds = 0
        self.forced = 0  #: angles below min_angle at a group corner whose wedge is below it
        self.unfixed = 0  #: other angles still outside the interval (min_edge or budget reached)
        self.failed = 0  #: groups whose outline could not be triangulated (kept as they were)
        self.dropped = 0  #: straight outline vertices dropped
        self.polygons = 0  #: merged groups given as one polygon (their outline)
        #: bound on the distance between the surfaces before and after: twice the largest
        #: distance of a changed group's vertex from its plane (0 for exactly planar input)
        self.hausdorff = 0.0
        self.flips = 0  #: edge flips on curved surfaces (``hausdorff > 0``)
        self.curved: list[str] = []  #: what happened to the curved patches (mmgs), for the log

    def summary(self) -> str:
        """One line for :class:`tetpipe.recommendations.ApplyLog`."""
        return (
            f"{self.groups} planes ({self.merged_facets} facets merged; {self.polygons} became one polygon), "
            f"{self.remeshed} triangulated anew in "
            f"{self.rounds} rounds (+{self.new_points} points inside, +{self.side_points} on creases, "
            f"{self.dropped} straight vertices dropped, {self.flips} edges flipped); angles outside the interval: {self.forced} forced by "
            f"the input, {self.unfixed} not fixed; {self.failed} planes failed (kept); "
            f"surface moved by at most {self.hausdorff:.3g}" + "".join(" ; " + c for c in self.curved)
        )


def _groups(points: FloatArray, tris: IntArray, tri_marker: IntArray, tol: float) -> tuple[IntArray, IntArray]:
    """Group label per triangle, and triangles re-wound so that each group turns one way."""
    t = len(tris)
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    cr = np.cross(b - a, c - a)
    ar = np.linalg.norm(cr, axis=1)
    nrm = cr / np.maximum(ar, 1e-300)[:, None]
    sides = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, inv, cnt = np.unique(sides, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    owner = np.repeat(np.arange(t), 3)
    two = cnt[inv] == 2
    o = np.argsort(inv[two], kind="stable")
    pairs = owner[two][o].reshape(-1, 2)
    opp = tris.reshape(-1)[np.array([2, 0, 1])[None, :].repeat(t, 0).reshape(-1) + 3 * owner]
    opp = opp[two][o].reshape(-1, 2)
    t1, t2 = pairs[:, 0], pairs[:, 1]
    d12 = np.abs(np.einsum("ij,ij->i", nrm[t1], points[opp[:, 1]] - a[t1]))
    d21 = np.abs(np.einsum("ij,ij->i", nrm[t2], points[opp[:, 0]] - a[t2]))
    good = (ar[t1] > 0) & (ar[t2] > 0)
    co = good & (d12 <= tol) & (d21 <= tol) & (tri_marker[t1] == tri_marker[t2])
    co &= np.abs(np.einsum("ij,ij->i", nrm[t1], nrm[t2])) > 0.5
    g = coo_matrix((np.ones(int(co.sum())), (t1[co], t2[co])), shape=(t, t))
    _, label = connected_components(g, directed=False)
    # one winding per group: flip the triangles whose normal opposes the group's largest one's
    order = np.lexsort((ar, label))
    big = np.zeros(label.max() + 1, np.int64)
    big[label[order]] = order
    flip = np.einsum("ij,ij->i", nrm, nrm[big[label]]) < 0
    tris = tris.copy()
    tris[flip] = tris[flip][:, ::-1]
    return label.astype(np.int64), tris


def _flat_groups(pts: FloatArray, tris: IntArray, label: IntArray, tol: float) -> tuple[IntArray, FloatArray]:
    """Groups whose vertices all lie within `tol` of their mean plane; the others split into
    single triangles (a gently curved surface chains pairs that are each within `tol`).

    Returns the labels and each group's largest vertex distance from its plane.
    """
    for _ in range(2):
        ng = int(label.max()) + 1
        cr = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
        nrm = np.stack([np.bincount(label, cr[:, k], minlength=ng) for k in range(3)], axis=1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
        cen = np.stack([np.bincount(label, pts[tris].mean(axis=1)[:, k], minlength=ng) for k in range(3)], axis=1)
        cen /= np.bincount(label, minlength=ng)[:, None]
        d = np.abs(np.einsum("tkj,tj->tk", pts[tris] - cen[label][:, None, :], nrm[label])).max(axis=1)
        dev = np.zeros(ng)
        np.maximum.at(dev, label, d)
        curved = dev > tol
        if not curved.any():
            break
        sel = curved[label]
        label = label.copy()
        label[sel] = ng + np.arange(int(sel.sum()))
        _, label = np.unique(label, return_inverse=True)
    return label.astype(np.int64), dev


def _loops(tris: IntArray) -> list[list[int]] | None:
    """Boundary loops (directed as the triangles turn) of one group; None if not a simple chain."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    key = {(int(x), int(y)) for x, y in e}
    bnd = [(x, y) for x, y in key if (y, x) not in key]
    nxt: dict[int, int] = {}
    for x, y in bnd:
        if x in nxt:
            return None  # a vertex where the group touches itself
        nxt[x] = y
    loops, seen = [], set()
    for s in nxt:
        if s in seen:
            continue
        lp, v = [], s
        while v not in seen:
            seen.add(v)
            lp.append(v)
            v = nxt.get(v, -1)
            if v < 0:
                return None
        if v != s:
            return None
        loops.append(lp)
    return loops


def _drop_straight(
    pts: FloatArray,
    loops_of: list[list[list[int]] | None],
    todo: np.ndarray,
    straight_tol: float,
    R: RemeshResult,
    keep_from: int,
) -> None:
    """Drop outline vertices that are straight (180 degrees) in every group using them.

    Such a vertex only subdivides a side (the sliver cube's split point); left in, the
    refinement would grade towards it.  The groups that lose one are remeshed (`todo`).
    """
    uses: dict[int, list[tuple[int, bool]]] = {}
    for g, lps in enumerate(loops_of):
        if lps is None:
            continue
        for lp in lps:
            q = pts[lp]
            e1, e2 = q - np.roll(q, 1, axis=0), np.roll(q, -1, axis=0) - q
            c = np.linalg.norm(np.cross(e1, e2), axis=1)
            d = np.einsum("ij,ij->i", e1, e2)
            straight = (np.degrees(np.arctan2(c, d)) < straight_tol) & (len(lp) > 3)
            for v, st in zip(lp, straight.tolist()):
                uses.setdefault(v, []).append((g, st))
    blocked = {v for v, u in uses.items() if v >= keep_from or any(loops_of[g] is None for g, _ in u)}
    drop = {v for v, u in uses.items() if v not in blocked and all(st for _, st in u)}
    if not drop:
        return
    for g, lps in enumerate(loops_of):
        if lps is None:
            continue
        new = [[v for v in lp if v not in drop] for lp in lps]
        if any(len(lp) < 3 for lp in new):
            continue  # cannot happen for a loop with a real corner; keep it safe
        if sum(map(len, new)) != sum(map(len, lps)):
            loops_of[g] = new
            todo[g] = True
    R.dropped = len(drop)


def _polygon_ok(
    pts: FloatArray, lps: list[list[int]] | None, min_angle: float, max_angle: float, straight_tol: float
) -> bool:
    """One loop with no corner above `max_angle` (a corner below `min_angle` is forced:
    triangulating the polygon would keep it, or a smaller one)."""
    if lps is None or len(lps) != 1:
        return False
    q = pts[lps[0]]
    e1, e2 = q - np.roll(q, 1, axis=0), np.roll(q, -1, axis=0) - q
    nrm = np.cross(q, np.roll(q, -1, axis=0)).sum(axis=0)
    turn = np.degrees(np.arctan2(np.cross(e1, e2) @ nrm / np.linalg.norm(nrm), np.einsum("ij,ij->i", e1, e2)))
    ang = 180.0 - turn
    corner = np.abs(ang - 180.0) > straight_tol
    return bool(np.all(ang[corner] <= max_angle))


def remesh_planes(
    plc: PLC,
    min_angle: float,
    max_angle: float,
    *,
    coplanar_tol: float,
    min_edge: float,
    straight_tol: float = 1e-3,
    max_points: int = 0,
    keep_from: int | None = None,
    hausdorff: float = 0.0,
) -> tuple[PLC, RemeshResult]:
    """Merge coplanar facets and triangulate each plane to quality (see the module docstring).

    Parameters
    ----------
    plc : PLC
        A valid PLC.
    min_angle, max_angle : float
        Recommendation 1's interval, degrees.
    coplanar_tol : float
        Relative to the bounding-box diagonal: farther from a triangle's plane, a
        neighbour is not in its plane.
    min_edge : float
        No side piece is split below this length, nor an interior point put closer.
    straight_tol : float
        Degrees from 180 within which a facet corner is straight (not a corner).
    max_points : int
        Budget of new points per group (default 20 x its outline's vertices).
    keep_from : int, optional
        Points from this id on are never dropped as straight (recommendation 2's).
    hausdorff : float
        With > 0, edges between single-triangle facets (curved surfaces) are first
        flipped where that raises the smaller angle, the surface staying within this
        distance of the input (:func:`flip_within`).

    Returns
    -------
    (PLC, RemeshResult)
    """
    R = RemeshResult()
    pts = plc.points
    diag = float(np.linalg.norm(np.ptp(pts, axis=0))) if len(pts) else 1.0
    tris, tri_facet = triangulate_plc(plc)
    flipped = np.zeros(len(tris), bool)
    use_mmg = hausdorff > 0 and _surfremesh.available()
    if hausdorff > 0 and not use_mmg:
        R.curved.append("mmgpy not installed: curved surfaces only edge-flipped")
        single = np.bincount(tri_facet, minlength=plc.n_facets)[tri_facet] == 1
        tris, flipped, R.hausdorff = flip_within(pts, tris, single, plc.facet_markers[tri_facet], hausdorff)
        R.flips = int(flipped.sum()) // 2
    label, tris = _groups(pts, tris, plc.facet_markers[tri_facet], coplanar_tol * diag)
    label, dev = _flat_groups(pts, tris, label, coplanar_tol * diag)
    ng = int(label.max()) + 1 if len(label) else 0
    R.groups = ng
    order = np.argsort(label, kind="stable")
    start = np.searchsorted(label[order], np.arange(ng + 1))
    # groups that stay: one whole input facet with no corner above max_angle
    ang, apoly = corner_angles(plc)
    corner = np.isfinite(ang) & (np.abs(ang - 180.0) > straight_tol)
    bad_facet = np.zeros(plc.n_facets, bool)
    # (a small corner of a facet that stays whole is forced: only large ones, or holes, need work)
    bad_facet[plc.polygon_facets[apoly[corner & (ang > max_angle)]]] = True
    facets_of = [np.unique(tri_facet[order[start[g] : start[g + 1]]]) for g in range(ng)]
    todo = np.array([len(f) > 1 or bad_facet[f[0]] for f in facets_of], bool)
    todo[label[flipped]] = True
    tri_marker = plc.facet_markers[tri_facet]
    patch_of = _surfremesh.curved_patches(pts, tris, label, tri_marker) if use_mmg else np.full(ng, -1)
    todo[patch_of >= 0] = False  # remeshed by mmgs below; only side points taken before
    R.merged_facets = int(sum(len(f) for f in facets_of if len(f) > 1))
    loops_of: list[list[list[int]] | None] = [_loops(tris[order[start[g] : start[g + 1]]]) for g in range(ng)]
    _drop_straight(pts, loops_of, todo, straight_tol, R, len(pts) if keep_from is None else keep_from)
    # side -> groups using it
    side_groups: dict[tuple[int, int], list[int]] = {}
    for g in range(ng):
        lps = loops_of[g]
        if lps is None:
            continue
        for lp in lps:
            for x, y in zip(lp, lp[1:] + lp[:1]):
                side_groups.setdefault((min(x, y), max(x, y)), []).append(g)
    for g in range(ng):
        if loops_of[g] is None and todo[g]:
            todo[g] = False
            R.failed += 1
    # a group whose outline is one loop with no corner above max_angle becomes that one polygon
    # (rec. 1's merged faces; it is triangulated only if a neighbour puts a point on its side)
    as_polygon = {
        g for g in np.flatnonzero(todo).tolist() if _polygon_ok(pts, loops_of[g], min_angle, max_angle, straight_tol)
    }
    todo[list(as_polygon)] = False
    # a side of a kept group that a remeshed group must split: the kept group is remeshed then
    split_t: dict[tuple[int, int], set[float]] = {}
    new_pts: list[FloatArray] = []
    n_new = [len(pts)]
    side_id: dict[tuple[int, int, float], int] = {}
    result: dict[int, IntArray] = {}
    normals = {}

    def side_point(a: int, b: int, t: float) -> int:
        k = (a, b, t)
        if k not in side_id:
            side_id[k] = n_new[0]
            new_pts.append(pts[a] + t * (pts[b] - pts[a]))
            n_new[0] += 1
            R.side_points += 1
        return side_id[k]

    dirty = set(np.flatnonzero(todo).tolist())
    while dirty:
        R.rounds += 1
        last = R.rounds >= MAX_ROUNDS  # the last round takes its neighbours' points, adds none on sides
        changed: set[int] = set()
        for g in sorted(dirty):
            lps = loops_of[g]
            assert lps is not None
            gt = tris[order[start[g] : start[g + 1]]]
            if g not in normals:
                cr = np.cross(pts[gt[:, 1]] - pts[gt[:, 0]], pts[gt[:, 2]] - pts[gt[:, 0]]).sum(axis=0)
                normals[g] = cr / np.linalg.norm(cr)
            nrm = normals[g]
            e1, e2 = plane_basis(nrm)
            # loops with the side points already there; each loop edge: (side, t0, t1) along lo -> hi
            ids_l, piece = [], []
            for lp in lps:
                ids: list[int] = []
                for x, y in zip(lp, lp[1:] + lp[:1]):
                    lo, hi = min(x, y), max(x, y)
                    ts = sorted(split_t.get((lo, hi), ()))
                    seq = [0.0, *ts, 1.0] if x == lo else [1.0, *reversed(ts), 0.0]
                    ids.append(x)
                    ids.extend(side_point(lo, hi, t) for t in seq[1:-1])
                    piece.extend((lo, hi, t0, t1) for t0, t1 in zip(seq[:-1], seq[1:]))
                ids_l.append(ids)
            allp = np.concatenate([pts, np.array(new_pts).reshape(-1, 3)])
            flat = np.concatenate([np.array(i, np.int64) for i in ids_l])
            uv = [np.c_[allp[i] @ e1, allp[i] @ e2] for i in ids_l]
            curved = patch_of[g] >= 0
            got = triangulate_loops(
                uv,
                min_angle=0.0 if curved else min_angle,
                split_sides=not (last or curved),
                min_length=min_edge,
                max_points=max_points,
            )
            if got is None:
                R.failed += 1
                todo[g] = False
                result.pop(g, None)
                continue
            xy, t, side, tpar = got
            m0 = len(flat)
            gid = np.concatenate([flat, np.full(len(xy) - m0, -1, np.int64)])
            offset = float(np.mean(allp[flat] @ nrm))
            inner = np.flatnonzero(side < 0)
            if len(inner):
                q = xy[m0 + inner]
                gid[m0 + inner] = n_new[0] + np.arange(len(inner))
                new_pts.extend(list(q[:, :1] * e1 + q[:, 1:] * e2 + offset * nrm))
                n_new[0] += len(inner)
                R.new_points += len(inner)
            for i in np.flatnonzero(side >= 0).tolist():
                lo, hi, t0, t1 = piece[side[i]]
                tg = t0 + float(tpar[i]) * (t1 - t0)
                gid[m0 + i] = side_point(lo, hi, tg)
                if tg not in split_t.setdefault((lo, hi), set()):
                    split_t[(lo, hi)].add(tg)
                    changed.update(h for h in side_groups[(lo, hi)] if h != g)
            result[g] = gid[t]
            as_polygon.discard(g)
        dirty = changed
    if use_mmg and (patch_of >= 0).any():
        group_tris = [result.get(g, tris[order[start[g] : start[g + 1]]]) for g in range(ng)]
        _curved_stage(pts, new_pts, group_tris, patch_of, result, hausdorff, min_angle, max_angle, min_edge, R)
    skip = {g for g in result if patch_of[g] >= 0}
    R.remeshed = len(result) - len(skip)
    R.polygons = len(as_polygon)
    changed_groups = list(result) + list(as_polygon)
    if changed_groups and len(dev) == ng:
        R.hausdorff = max(R.hausdorff, 2.0 * float(dev[changed_groups].max()))
    if not result and not as_polygon:
        return plc, R
    allp = np.concatenate([pts, np.array(new_pts).reshape(-1, 3)])
    polys = {g: loops_of[g][0] for g in as_polygon}
    return _assemble(plc, allp, result, polys, facets_of, R, min_angle, max_angle, skip), R


def _curved_stage(
    pts: FloatArray,
    new_pts: list[FloatArray],
    group_tris: list[IntArray],
    patch_of: IntArray,
    result: dict[int, IntArray],
    bound: float,
    min_angle: float,
    max_angle: float,
    min_edge: float,
    R: RemeshResult,
) -> None:
    """The curved patches' bad triangles (and two rings around them) remeshed by mmgs within
    `bound` (:mod:`tetpipe._surfremesh`); a piece mmgs cannot do, or whose new triangles cross
    another triangle of the surface, is edge-flipped within `bound` instead
    (:func:`flip_within`).  Writes into `result`, `new_pts`."""
    allp = np.concatenate([pts, np.array(new_pts).reshape(-1, 3)])
    n_p = int(patch_of.max()) + 1
    members = [np.flatnonzero(patch_of == p) for p in range(n_p)]
    old = [np.concatenate([group_tris[g] for g in members[p]]).astype(np.int64) for p in range(n_p)]
    owner: list[int] = []  # patch of each piece
    where: list[IntArray] = []  # its triangles, ids into old[patch]
    for p in range(n_p):
        for idx in _surfremesh.local_pieces(allp, old[p], min_angle, max_angle):
            owner.append(p)
            where.append(idx)
    pieces = [old[p][i] for p, i in zip(owner, where)]
    outs = _surfremesh.remesh_patches(allp, pieces, bound, min_angle, max_angle, min_edge, len(allp))
    if outs:
        new_pts.extend(list(np.concatenate([o.points for o in outs]).reshape(-1, 3)))
    allp = np.concatenate([pts, np.array(new_pts).reshape(-1, 3)])
    new = {k: o.tris for k, o in enumerate(outs) if not o.reason}
    reasons: dict[str, int] = {}
    flips: dict[int, tuple[IntArray, float]] = {}
    for k, o in enumerate(outs):
        if not o.reason:
            continue
        key = o.reason.split(" (")[0].split(" > ")[0]
        reasons[key] = reasons.get(key, 0) + 1
        # fallback: edge flips within the bound on the pieces mmgs did not do
        t = pieces[k]
        ft, ch, err = flip_within(allp, t, np.ones(len(t), bool), np.zeros(len(t), np.int64), bound)
        if ch.any():
            flips[k] = (ft, err)

    def assembled() -> tuple[list[IntArray], list[IntArray]]:
        """Per patch: its triangles, and the piece of each (-1: kept)."""
        cur = {k: t for k, t in new.items()} | {k: f[0] for k, f in flips.items()}
        tri_p, tag_p = [], []
        for p in range(n_p):
            keep = np.ones(len(old[p]), bool)
            parts, tags = [], []
            for k in cur:
                if owner[k] == p:
                    keep[where[k]] = False
                    parts.append(cur[k])
                    tags.append(np.full(len(cur[k]), k))
            tri_p.append(np.concatenate([old[p][keep], *parts]).reshape(-1, 3))
            tag_p.append(np.concatenate([np.full(int(keep.sum()), -1), *tags]))
        return tri_p, tag_p

    # no new triangle may cross the rest of the surface (exact test); such a piece is reverted
    rest = [group_tris[g] for g in range(len(group_tris)) if patch_of[g] < 0]
    for _ in range(8):
        tri_p, tag_p = assembled()
        tag = np.concatenate([*tag_p, *(np.full(len(t), -1) for t in rest)])
        # only the pairs with a changed triangle: the others are the input's (apply()'s check()
        # tests the whole surface after)
        hit = self_intersections(allp, np.concatenate([*tri_p, *rest]).reshape(-1, 3).astype(np.int64), among=tag >= 0)
        bad = {int(tag[i]) for i in np.unique(hit)} - {-1}
        if not bad:
            break
        for k in bad:
            if k in new:
                del new[k]
                reasons["crosses the surface"] = reasons.get("crosses the surface", 0) + 1
            else:
                del flips[k]
    # the groups with a changed triangle are replaced (one facet per triangle); the others keep
    # their input facets: an input quad split into two facets would be two facets nearly in
    # one plane (to round-off), where TetGen leaves flat tets
    for p in range(n_p):
        grp = np.repeat(members[p], [len(group_tris[g]) for g in members[p]])  # of old[p]'s triangles
        touched = np.zeros(len(old[p]), bool)
        parts = []
        for k, t in new.items():
            if owner[k] == p:
                touched[where[k]] = True
                parts.append(t)
        for k, (ft, _) in flips.items():
            if owner[k] == p:
                ch = (ft != pieces[k]).any(axis=1)
                touched[where[k][ch]] = True
                parts.append(ft[ch])
        if not touched.any():
            continue
        changed_g = np.unique(grp[touched])
        g0, *others = changed_g.tolist()
        result[g0] = np.concatenate([old[p][~touched & np.isin(grp, changed_g)], *parts]).reshape(-1, 3)
        for g in others:
            result[g] = np.zeros((0, 3), np.int64)
    R.flips += sum(int((f[0] != pieces[k]).any(axis=1).sum()) // 2 for k, f in flips.items())
    done = [outs[k] for k in new]
    if done:
        d = max(max(o.distance) for o in done)
        R.hausdorff = max(R.hausdorff, d)
        R.curved.append(
            f"mmgs remeshed {len(done)} of {len(outs)} pieces of {n_p} curved patches (corners outside "
            f"the interval there {sum(o.out_before for o in done)} -> {sum(o.out_after for o in done)}, "
            f"{sum(o.forced for o in done)} of them forced), measured Hausdorff distance {d:.3g} "
            f"(bound {bound:.3g}), volume changed by {sum(abs(o.volume) for o in done):.3g} "
            f"(bound x area {bound * sum(o.area for o in done):.3g})"
        )
    if flips:
        R.hausdorff = max(R.hausdorff, max(f[1] for f in flips.values()))
    if reasons:
        R.curved.append(
            f"{sum(reasons.values())} curved pieces kept their triangles"
            f"{' (edge-flipped instead)' if flips else ''}: "
            + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
        )


def _assemble(
    plc: PLC,
    allp: FloatArray,
    result: dict[int, IntArray],
    polys: dict[int, list[int]],
    facets_of: list[IntArray],
    R: RemeshResult,
    min_angle: float,
    max_angle: float,
    skip: set[int],
) -> PLC:
    """The PLC with the remeshed groups' facets replaced by their triangles (one facet each),
    the merged ones by their outline."""
    remove = np.zeros(plc.n_facets, bool)
    rows: list[IntArray] = []
    markers: list[IntArray] = []
    for g in polys:
        remove[facets_of[g]] = True
        markers.append(np.full(1, plc.facet_markers[facets_of[g][0]], np.int32))
    for g, tri in result.items():
        remove[facets_of[g]] = True
        rows.append(tri)
        markers.append(np.full(len(tri), plc.facet_markers[facets_of[g][0]], np.int32))
        if g in skip or not len(tri):
            continue  # a curved patch: counted by _curved_stage
        # forced and unfixed angles, for the log
        p = allp[tri]
        ang = []
        for k in range(3):
            u, v = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
            ang.append(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))))
        a = np.stack(ang, axis=1)
        bad = (a < min_angle) | (a > max_angle)
        # forced: below min_angle between two sides (edges of one triangle only) at a corner
        e = np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        _, inv, cnt = np.unique(e, axis=0, return_inverse=True, return_counts=True)
        on_side = (cnt[inv.reshape(-1)] == 1).reshape(-1, 3)  # side k: corners k, k + 1
        both = on_side & np.roll(on_side, 1, axis=1)  # corner k between sides k and k - 1
        forced = bad & both & (a < min_angle)
        R.forced += int(forced.sum())
        R.unfixed += int((bad & ~forced).sum())
    extra = len(allp) - plc.n_points
    changes: dict[str, object] = {"points": allp}
    if plc.point_markers is not None:
        changes["point_markers"] = np.concatenate([plc.point_markers, np.zeros(extra, np.int32)])
    if plc.point_attributes is not None:
        changes["point_attributes"] = np.concatenate(
            [plc.point_attributes, np.zeros((extra, plc.point_attributes.shape[1]))]
        )
    rows = [np.asarray([lp], np.int64) for lp in polys.values()] + rows
    out = _replace_facets(plc.replace(**changes), remove, rows, markers)
    # drop the points no facet uses (inside merged groups, or of an earlier round's triangulation;
    # the input's free points stay)
    used = np.zeros(out.n_points, bool)
    used[: plc.n_points] = True
    used[plc.polygon_vertices] = False
    used[out.polygon_vertices] = True
    if used.all():
        return out
    remap_p = np.cumsum(used) - 1
    ch = dict(points=out.points[used], polygon_vertices=remap_p[out.polygon_vertices])
    if out.point_markers is not None:
        ch["point_markers"] = out.point_markers[used]
    if out.point_attributes is not None:
        ch["point_attributes"] = out.point_attributes[used]
    return out.replace(**ch)
