"""Remesh a closed triangulated PLC surface to a mesh size, plane by plane, with Shewchuk's Triangle.

The input is the PLC's facets already triangulated and grouped into planar
*groups* (one group lies in one plane; several facets may share a group).  The
output is a surface mesh of the same groups, conforming across them, with edges
of about the requested size:

1. An edge of the input is a *segment* unless exactly two triangles of one group
   share it (an edge between groups, where three or more triangles meet, or on an
   open rim).  Only segments survive; edges inside a group do not, nor do the
   vertices that only such edges reach.
2. Every segment is split into ``round(length / size)`` equal pieces, with
   ``size`` the smallest of its groups' sizes.  The split points are made once,
   in 3-D, for all the groups that share the segment: the groups meet on the very
   same nodes.
3. Each group is projected on its plane and meshed by Triangle (``-pq<angle>aYY``:
   a constrained Delaunay refinement with a minimum angle and a maximum area, no
   point added on a segment).  A region point in each input triangle marks what is
   inside the group; what Triangle meshes outside it (a hole of the group) is
   dropped.  New points are put back on the plane: they lie on it to round-off.

The result is checked: every edge of the new surface must be shared by as many
triangles as the segment (or input edge) it lies on had, else
:class:`~tetpipe.errors.BackendError` names the group.
"""

from __future__ import annotations

import numpy as np

from ._kernels.polygons import plane_basis
from ._typing import FloatArray, IntArray
from .errors import BackendError

__all__ = ["remesh_groups", "AREA_FACTOR"]

#: Triangle's area bound is ``AREA_FACTOR * sqrt(3)/4 * size**2``: Triangle's
#: refined triangles are smaller than their bound, this factor makes their mean
#: edge about `size` (measured on the cube and the motor).
AREA_FACTOR = 1.6


def _segments(tris: IntArray, group: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray, np.ndarray]:
    """Unique edges, the edge of each triangle side, the triangle of each side, the triangles on each
    edge, and which edges are segments."""
    t = len(tris)
    sides = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges, inv = np.unique(sides, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    owner = np.repeat(np.arange(t), 3)
    count = np.bincount(inv, minlength=len(edges))
    gmin = np.full(len(edges), np.iinfo(np.int64).max)
    gmax = np.full(len(edges), -1)
    np.minimum.at(gmin, inv, group[owner])
    np.maximum.at(gmax, inv, group[owner])
    is_seg = (count != 2) | (gmin != gmax)
    return edges, inv, owner, count, is_seg


def remesh_groups(
    points: FloatArray,
    tris: IntArray,
    group: IntArray,
    group_size: FloatArray,
    *,
    min_angle: float = 33.0,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Remesh every planar group of a triangle surface to its size.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64
        Triangles, oriented alike within a group.
    group : (t,) int64
        Group of each triangle, ``0..g-1``; a group lies in one plane.
    group_size : (g,) float64
        Target edge length of each group (> 0).
    min_angle : float
        Triangle's minimum angle (``-q``), degrees.

    Returns
    -------
    points : (m, 3) float64
        The input points first (unchanged), then the new ones.
    tris : (k, 3) int64
    group : (k,) int64
    """
    import triangle

    points = np.asarray(points, np.float64)
    tris = np.asarray(tris, np.int64)
    group = np.asarray(group, np.int64)
    n_groups = len(group_size)
    edges, inv, owner, count, is_seg = _segments(tris, group)
    seg_ids = np.flatnonzero(is_seg)
    # the size of a segment: the smallest of the groups it bounds
    esize = np.full(len(edges), np.inf)
    np.minimum.at(esize, inv, np.asarray(group_size, np.float64)[group[owner]])
    a, b = points[edges[seg_ids, 0]], points[edges[seg_ids, 1]]
    length = np.linalg.norm(b - a, axis=1)
    n_sub = np.maximum(1, np.rint(length / esize[seg_ids])).astype(np.int64)
    # split points: segment k gets n_sub[k] - 1 new points, numbered after the input's
    n_new = n_sub - 1
    start = len(points) + np.r_[0, np.cumsum(n_new)[:-1]]
    k_of = np.repeat(np.arange(len(seg_ids)), n_new)
    j = np.arange(int(n_new.sum())) - np.repeat(np.cumsum(n_new) - n_new, n_new) + 1
    frac = (j / n_sub[k_of])[:, None]
    split_pts = a[k_of] + frac * (b[k_of] - a[k_of])
    # the chain of each segment as pieces (u, v) in global ids
    piece_seg = np.repeat(np.arange(len(seg_ids)), n_sub)
    pos = np.arange(int(n_sub.sum())) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    first_new = start[piece_seg] - 1  # id of split point j is first_new + j
    pu = np.where(pos == 0, edges[seg_ids[piece_seg], 0], first_new + pos)
    pv = np.where(pos == n_sub[piece_seg] - 1, edges[seg_ids[piece_seg], 1], first_new + pos + 1)
    # the groups each segment bounds (one row per (segment, group) pair)
    seg_row = np.full(len(edges), -1)
    seg_row[seg_ids] = np.arange(len(seg_ids))
    side_seg = seg_row[inv]
    keep = side_seg >= 0
    pair = np.unique(np.c_[group[owner[keep]], side_seg[keep]], axis=0)
    pieces_of = np.r_[0, np.cumsum(n_sub)]

    # every group's pieces, in group order: the pieces of each (group, segment) pair
    pair_n = n_sub[pair[:, 1]]
    piece_idx = np.repeat(pieces_of[pair[:, 1]], pair_n) + (
        np.arange(int(pair_n.sum())) - np.repeat(np.cumsum(pair_n) - pair_n, pair_n)
    )
    piece_start = np.searchsorted(np.repeat(pair[:, 0], pair_n), np.arange(n_groups + 1))
    # each group's plane: the summed normal of its triangles, an in-plane basis
    cr = np.cross(points[tris[:, 1]] - points[tris[:, 0]], points[tris[:, 2]] - points[tris[:, 0]])
    normal = np.stack([np.bincount(group, cr[:, k], minlength=n_groups) for k in range(3)], axis=1)
    basis_u, basis_v = plane_basis(normal)
    centroid = points[tris].mean(axis=1)
    area = AREA_FACTOR * np.sqrt(3.0) / 4.0 * np.asarray(group_size, np.float64) ** 2
    tri_order = np.argsort(group, kind="stable")
    tri_start = np.searchsorted(group[tri_order], np.arange(n_groups + 1))

    all_pts = [points, split_pts]
    n_pts = len(points) + len(split_pts)
    coords = np.concatenate(all_pts)
    out_tris, out_group = [], []
    switches = f"pq{min_angle:g}aAYYzQ"
    for g in range(n_groups):
        gtri = tri_order[tri_start[g] : tri_start[g + 1]]
        if len(gtri) == 0:
            continue
        idx = piece_idx[piece_start[g] : piece_start[g + 1]]
        gverts, local = np.unique(np.r_[pu[idx], pv[idx]], return_inverse=True)
        local = local.reshape(2, -1).T
        u, v = basis_u[g], basis_v[g]
        origin = coords[gverts[0]]
        d = coords[gverts] - origin
        p2 = np.c_[d @ u, d @ v]
        c2 = centroid[gtri] - origin
        regions = np.c_[c2 @ u, c2 @ v, np.ones(len(gtri)), np.full(len(gtri), area[g])]
        res = triangle.triangulate({"vertices": p2, "segments": local, "regions": regions}, switches)
        rv, rt = res.get("vertices"), res.get("triangles")
        if rt is None or len(rt) == 0 or len(rv) < len(p2):
            raise BackendError(f"Triangle could not mesh planar group {g} ({len(gtri)} input triangles)", "", "gmsh")
        inside = np.asarray(res["triangle_attributes"]).reshape(-1) > 0.5
        rt = np.asarray(rt, np.int64)[inside]
        gid = np.empty(len(rv), np.int64)
        gid[: len(p2)] = gverts
        extra = np.asarray(rv[len(p2) :], np.float64)
        gid[len(p2) :] = n_pts + np.arange(len(extra))
        if len(extra):
            all_pts.append(origin + extra[:, :1] * u + extra[:, 1:2] * v)
            n_pts += len(extra)
        out_tris.append(gid[rt])
        out_group.append(np.full(len(rt), g, np.int64))
    new_pts = np.concatenate(all_pts)
    new_tris = np.concatenate(out_tris) if out_tris else np.zeros((0, 3), np.int64)
    new_group = np.concatenate(out_group) if out_group else np.zeros(0, np.int64)
    _check_conforming(new_tris, new_group, pu, pv, count[seg_ids][piece_seg])
    return new_pts, new_tris, new_group


def _check_conforming(tris: IntArray, group: IntArray, pu: IntArray, pv: IntArray, want: IntArray) -> None:
    """Every new edge must be shared as the input edge it lies on was (2 inside a group, the segment's count on it)."""
    if len(tris) == 0:
        return
    sides = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    seg = np.sort(np.c_[pu, pv], axis=1)
    n = int(max(sides.max(), seg.max())) + 1  # keys a * n + b: the models' node counts stay far below 3e9
    side_key = sides[:, 0] * n + sides[:, 1]
    ekey, inv, cnt = np.unique(side_key, return_inverse=True, return_counts=True)
    skey = seg[:, 0] * n + seg[:, 1]
    order = np.argsort(skey)
    skey_s, want_s = skey[order], want[order]
    at = np.minimum(np.searchsorted(skey_s, ekey), len(skey_s) - 1)
    on_seg = skey_s[at] == ekey
    want_e = np.where(on_seg, want_s[at], 2)
    bad = cnt != want_e
    at2 = np.minimum(np.searchsorted(ekey, skey), len(ekey) - 1)
    missing = ekey[at2] != skey
    if bad.any() or missing.any():
        owner = np.repeat(np.arange(len(tris)), 3)
        where = group[owner[bad[inv.reshape(-1)]]]
        raise BackendError(
            f"the remeshed surface does not conform: {int(bad.sum())} edges with the wrong number of triangles, "
            f"{int(missing.sum())} segment pieces missing (groups {sorted(set(where.tolist()))[:10]})",
            "",
            "gmsh",
        )
