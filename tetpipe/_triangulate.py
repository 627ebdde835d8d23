"""Triangulate the facets of a PLC (reusable by every module that needs triangles).

Single-polygon facets (the common case: triangles, quads, convex n-gons) are
handled in bulk: triangles pass through, convex polygons without straight
(collinear) vertices are fanned, grouped by size.  Non-convex polygons and
facets made of several polygons (outlines with holes, inner polygons, several
coplanar pieces) go through ``manifold3d.triangulate`` one facet at a time.

Nesting rule for multi-polygon facets: polygon ``Q`` is a child of ``P`` when a
point strictly inside ``Q`` lies inside ``P``; ``P``'s area is ``P`` minus its
direct children.  ``P`` is a hole (left untriangulated) when one of the facet's
hole points lies in that area.  Polygons with fewer than 3 vertices (TetGen's
segments inside a facet) carry no area and are skipped.
"""

from __future__ import annotations

import numpy as np

from ._kernels.polygons import ear_clip, plane_basis, point_in_polygon, polygon_normals, signed_area_2d
from ._typing import FloatArray, IntArray
from .poly import PLC

__all__ = ["triangulate_plc"]


def _fan_convex(points: FloatArray, rows: IntArray, normals: FloatArray, straight_tol: float) -> np.ndarray:
    """(q,) bool: polygon rows (q, k) that are strictly convex (no straight or reflex vertex)."""
    p = points[rows]
    e_in = p - np.roll(p, 1, axis=1)
    e_out = np.roll(p, -1, axis=1) - p
    turn = np.einsum("qkj,qj->qk", np.cross(e_in, e_out), normals)
    scale = np.linalg.norm(e_in, axis=2) * np.linalg.norm(e_out, axis=2) * np.linalg.norm(normals, axis=1)[:, None]
    return np.all(turn > straight_tol * scale, axis=1)


def _triangulate_2d(loops: list[FloatArray]) -> np.ndarray:
    import manifold3d

    if not loops:
        return np.zeros((0, 3), np.int64)
    return np.asarray(manifold3d.triangulate([np.ascontiguousarray(lp) for lp in loops]), dtype=np.int64).reshape(-1, 3)


def _has_flat(xy: FloatArray, t: IntArray, tol: float) -> bool:
    """True when a triangle of `t` (rows into the 2-D loop `xy`) has area <= tol x its longest edge squared."""
    p = xy[t]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    l2 = np.max([np.sum((p[:, i] - p[:, (i + 1) % 3]) ** 2, axis=1) for i in range(3)], axis=0)
    return bool(np.any(area2 <= tol * l2))


def _triangulate_facet(
    plc: PLC, f: int, normals: FloatArray, straight_tol: float = 1e-9
) -> tuple[list[np.ndarray], list[int]]:
    """Triangles (global ids) and their polygon ids for one multi-polygon or non-convex facet."""
    p0, p1 = int(plc.facet_offsets[f]), int(plc.facet_offsets[f + 1])
    polys = [p for p in range(p0, p1) if plc.polygon_offsets[p + 1] - plc.polygon_offsets[p] >= 3]
    if not polys:
        return [], []
    nrm = normals[polys]
    n = nrm[np.argmax(np.linalg.norm(nrm, axis=1))]
    if not np.any(n):
        return [], []
    u, v = plane_basis(n)
    ids = [plc.polygon(p) for p in polys]
    xy = [np.stack([plc.points[i] @ u, plc.points[i] @ v], axis=1) for i in ids]
    areas = np.array([signed_area_2d(c) for c in xy])
    keep = np.abs(areas) > 0
    # a point strictly inside each polygon: centroid of its largest triangle
    inner = []
    for c, a in zip(xy, areas):
        if a == 0:
            inner.append(None)
            continue
        loop = c if a > 0 else c[::-1]
        t = _triangulate_2d([loop])
        if len(t) == 0:
            inner.append(None)
            continue
        tri = loop[t]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        ar = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        inner.append(tri[np.argmax(ar)].mean(axis=0))
    m = len(polys)
    parent = np.full(m, -1)
    for i in range(m):
        if inner[i] is None or not keep[i]:
            continue
        best = -1
        for j in range(m):
            if j != i and keep[j] and abs(areas[j]) > abs(areas[i]) and point_in_polygon(inner[i], xy[j]):
                if best < 0 or abs(areas[j]) < abs(areas[best]):
                    best = j
        parent[i] = best
    hole_pts = plc.facet_holes[plc.facet_hole_facets == f]
    hole_xy = np.stack([hole_pts @ u, hole_pts @ v], axis=1) if len(hole_pts) else np.zeros((0, 2))
    tris: list[np.ndarray] = []
    tri_poly: list[int] = []
    for i in range(m):
        if not keep[i]:
            continue
        children = [j for j in range(m) if parent[j] == i]
        is_hole = False
        for h in hole_xy:
            if point_in_polygon(h, xy[i]) and not any(point_in_polygon(h, xy[j]) for j in children):
                is_hole = True
                break
        if is_hole:
            continue
        loops, gids = [], []
        for j, ccw in [(i, True)] + [(j, False) for j in children]:
            c, g = xy[j], ids[j]
            if (areas[j] > 0) != ccw:
                c, g = c[::-1], g[::-1]
            loops.append(c)
            gids.append(g)
        t = _triangulate_2d(loops)
        if len(t) == 0:
            continue
        if len(loops) == 1 and _has_flat(loops[0], t, straight_tol):
            # manifold3d may cut a near-flat triangle off a polygon with a near-straight vertex (two
            # near-coplanar triangles merged into one facet: TetGen 1.6 then reports an intersection);
            # ear clipping never makes a straight vertex an ear tip
            t2 = ear_clip(loops[0], rel_tol=straight_tol, fallback=_triangulate_2d)
            if len(t2) == len(t) and not _has_flat(loops[0], t2, straight_tol):
                t = t2
        # every triangle of the facet is wound like its largest polygon (normal `n`)
        g = np.concatenate(gids)[t]
        tris.append(g)
        tri_poly.extend([polys[i]] * len(g))
    return tris, tri_poly


def triangulate_plc(
    plc: PLC, *, return_polygon: bool = False, straight_tol: float = 1e-9
) -> tuple[IntArray, IntArray] | tuple[IntArray, IntArray, IntArray]:
    """Triangulate every facet of `plc`, keeping each facet's winding.

    Parameters
    ----------
    plc : PLC
    return_polygon : bool
        Also return the polygon each triangle comes from.
    straight_tol : float
        Relative turn below which a polygon vertex counts as straight (such
        polygons are ear-clipped, not fanned, to avoid zero-area triangles).

    Returns
    -------
    tris : (t, 3) int64
        Vertex ids; each triangle is wound like its facet (a single polygon's
        own winding; in a multi-polygon facet, that of its largest polygon).
    tri_facet : (t,) int64
        Facet of each triangle.
    tri_polygon : (t,) int64
        Only with ``return_polygon=True``.

    Examples
    --------
    >>> import numpy as np
    >>> from tetpipe.poly import PLC
    >>> sq = PLC.from_polygons(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.]]), [[0, 1, 2, 3]])
    >>> tris, fac = triangulate_plc(sq)
    >>> tris.tolist(), fac.tolist()
    ([[0, 1, 2], [0, 2, 3]], [0, 0])
    """
    pv, po, fo = plc.polygon_vertices, plc.polygon_offsets, plc.facet_offsets
    sizes = np.diff(po)
    poly_facet = plc.polygon_facets
    polys_per_facet = np.diff(fo)
    single = polys_per_facet[poly_facet] == 1
    normals = polygon_normals(plc.points, pv, po)
    out_t: list[np.ndarray] = []
    out_p: list[np.ndarray] = []
    slow_facets: list[np.ndarray] = [np.unique(poly_facet[~single])]
    for k in np.unique(sizes[single & (sizes >= 3)]):
        ids = np.flatnonzero(single & (sizes == k))
        rows = pv[po[ids][:, None] + np.arange(k)]
        if k == 3:
            out_t.append(rows)
            out_p.append(ids)
            continue
        ok = _fan_convex(plc.points, rows, normals[ids], straight_tol)
        r = rows[ok]
        j = np.arange(1, k - 1)
        fan = np.stack([np.broadcast_to(r[:, [0]], (len(r), k - 2)), r[:, j], r[:, j + 1]], axis=2)
        out_t.append(fan.reshape(-1, 3))
        out_p.append(np.repeat(ids[ok], k - 2))
        slow_facets.append(poly_facet[ids[~ok]])
    for f in np.unique(np.concatenate(slow_facets)).tolist():
        t, tp_ = _triangulate_facet(plc, f, normals, straight_tol)
        if t:
            out_t.append(np.concatenate(t))
            out_p.append(np.asarray(tp_, dtype=np.int64))
    tris = np.concatenate(out_t).astype(np.int64) if out_t else np.zeros((0, 3), np.int64)
    tri_poly = np.concatenate(out_p).astype(np.int64) if out_p else np.zeros(0, np.int64)
    order = np.argsort(tri_poly, kind="stable")
    tris, tri_poly = tris[order], tri_poly[order]
    tri_facet = poly_facet[tri_poly]
    if return_polygon:
        return tris, tri_facet, tri_poly
    return tris, tri_facet
