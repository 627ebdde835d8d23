"""Remesh a closed triangulated PLC surface to a mesh size, plane by plane, with Triangle or MMG2D.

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
   same nodes (:func:`split_segments`).
3. Each group is projected on its plane and meshed in 2-D, no point added on a
   segment; new points are put back on the plane: they lie on it to round-off.
   Two meshers (``mesher=``):

   - ``"triangle"``: Shewchuk's Triangle (``-pq<angle>aYY``: a constrained
     Delaunay refinement with a minimum angle and a maximum area), one call per
     group.  A region point in each input triangle marks what is inside the
     group; what Triangle meshes outside it (a hole of the group) is dropped.
     Triangle's licence allows research and non-commercial use only.
   - ``"mmg"``: MMG2D (LGPL) through ``mmgpy`` (MIT): commercially usable.  MMG
     remeshes a mesh rather than a boundary, so each group gets a first mesh that
     needs no 2-D triangulator: every input triangle is fanned from its centroid
     over the pieces of its sides (a triangle with points on its sides is convex
     and its centroid sees every piece: every fan triangle is positive, and holes
     stay holes).  Every piece is a required edge.  Each group is scaled by
     ``1 / size`` (one uniform size, ``hsiz = 1``, serves every group) and put at
     its own place of one 2-D layout, so that one MMG2D call remeshes every group
     (a call per group would pay MMG's set-up hundreds of times).  The pieces'
     vertices carry their layout index + 1 as MMG reference and keep their 3-D
     coordinates.

The result is checked: every edge of the new surface must be shared by as many
triangles as the segment (or input edge) it lies on had, else
:class:`~tetpipe.errors.BackendError` names the group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels.polygons import plane_basis
from ._typing import FloatArray, IntArray
from .errors import BackendError, OptionError

__all__ = ["remesh_groups", "split_segments", "Split", "AREA_FACTOR", "MESHERS", "LAYOUT_GAP"]

#: Triangle's area bound is ``AREA_FACTOR * sqrt(3)/4 * size**2``: Triangle's
#: refined triangles are smaller than their bound, this factor makes their mean
#: edge about `size` (measured on the cube and the motor).
AREA_FACTOR = 1.6

#: The 2-D meshers of :func:`remesh_groups`.
MESHERS = ("triangle", "mmg")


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
    mesher: str = "triangle",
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
        Triangle's minimum angle (``-q``), degrees (``mesher="triangle"`` only).
    mesher : {"triangle", "mmg"}
        The 2-D mesher: Shewchuk's Triangle (non-commercial licence) or MMG2D through
        ``mmgpy`` (LGPL / MIT): :func:`_mesh_mmg`.

    Returns
    -------
    points : (m, 3) float64
        The input points first (unchanged), then the new ones.
    tris : (k, 3) int64
    group : (k,) int64
    """
    size = np.asarray(group_size, np.float64)
    bad = np.flatnonzero(~(np.isfinite(size) & (size > 0)))
    if len(bad):
        raise OptionError(
            f"the surface size must be finite and > 0: groups {bad[:10].tolist()} have {size[bad[:10]].tolist()}"
        )
    group = np.asarray(group, np.int64)
    if len(group) and (group.min() < 0 or group.max() >= len(size)):
        raise OptionError(
            f"`group` must be in 0..{len(size) - 1} (one size per group), got {group.min()}..{group.max()}"
        )
    if mesher not in MESHERS:
        raise OptionError(f"`mesher` must be one of {', '.join(map(repr, MESHERS))}, got {mesher!r}")
    sp = split_segments(points, tris, group, size)
    if mesher == "triangle":
        new_pts, new_tris, new_group = _mesh_triangle(sp, min_angle)
    else:
        new_pts, new_tris, new_group = _mesh_mmg(sp)
    _check_conforming(new_tris, new_group, sp.pu, sp.pv, sp.count[sp.seg_ids][sp.piece_seg])
    return new_pts, new_tris, new_group


@dataclass(frozen=True)
class Split:
    """The input surface with its segments split once in 3-D: what every 2-D mesher starts from."""

    points: FloatArray  #: the input points
    tris: IntArray  #: the input triangles
    group: IntArray  #: group of each input triangle
    group_size: FloatArray  #: target edge length of each group
    edges: IntArray  #: unique input edges (sorted pairs)
    inv: IntArray  #: the edge of each triangle side (side ``3 t + k`` is ``tris[t, k] -> tris[t, k + 1]``)
    count: IntArray  #: triangles on each edge
    seg_ids: IntArray  #: the edges that are segments
    seg_row: IntArray  #: row in `seg_ids` of each edge, -1 if none
    n_sub: IntArray  #: pieces of each segment
    pieces_of: IntArray  #: (segments + 1,) first piece of each segment
    pu: IntArray  #: piece ends (global ids), from ``edges[seg, 0]`` to ``edges[seg, 1]``
    pv: IntArray
    piece_seg: IntArray  #: segment row of each piece
    piece_idx: IntArray  #: every group's pieces, in group order ...
    piece_start: IntArray  #: ... group ``g``'s are ``piece_idx[piece_start[g]:piece_start[g + 1]]``
    coords: FloatArray  #: the input points, then the split points
    basis_u: FloatArray  #: (g, 3) in-plane basis of each group, ``(u, v, n)`` right-handed
    basis_v: FloatArray
    centroid: FloatArray  #: centroid of each input triangle
    tri_order: IntArray  #: input triangles sorted by group ...
    tri_start: IntArray  #: ... group ``g``'s are ``tri_order[tri_start[g]:tri_start[g + 1]]``

    @property
    def n_groups(self) -> int:
        """Number of groups."""
        return len(self.group_size)


def split_segments(points: FloatArray, tris: IntArray, group: IntArray, group_size: FloatArray) -> Split:
    """Find the segments of a grouped surface and split each one in 3-D, once for all its groups."""
    points = np.asarray(points, np.float64)
    tris = np.asarray(tris, np.int64)
    group = np.asarray(group, np.int64)
    group_size = np.asarray(group_size, np.float64)
    n_groups = len(group_size)
    edges, inv, owner, count, is_seg = _segments(tris, group)
    seg_ids = np.flatnonzero(is_seg)
    # the size of a segment: the smallest of the groups it bounds
    esize = np.full(len(edges), np.inf)
    np.minimum.at(esize, inv, group_size[group[owner]])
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
    tri_order = np.argsort(group, kind="stable")
    return Split(
        points=points,
        tris=tris,
        group=group,
        group_size=group_size,
        edges=edges,
        inv=inv,
        count=count,
        seg_ids=seg_ids,
        seg_row=seg_row,
        n_sub=n_sub,
        pieces_of=pieces_of,
        pu=pu,
        pv=pv,
        piece_seg=piece_seg,
        piece_idx=piece_idx,
        piece_start=piece_start,
        coords=np.concatenate([points, split_pts]),
        basis_u=basis_u,
        basis_v=basis_v,
        centroid=points[tris].mean(axis=1),
        tri_order=tri_order,
        tri_start=np.searchsorted(group[tri_order], np.arange(n_groups + 1)),
    )


def _mesh_triangle(sp: Split, min_angle: float) -> tuple[FloatArray, IntArray, IntArray]:
    """Each group meshed by Triangle inside its pieces, a region point per input triangle."""
    import triangle

    area = AREA_FACTOR * np.sqrt(3.0) / 4.0 * sp.group_size**2
    coords = sp.coords
    all_pts = [coords]
    n_pts = len(coords)
    out_tris, out_group = [], []
    switches = f"pq{min_angle:g}aAYYzQ"
    for g in range(sp.n_groups):
        gtri = sp.tri_order[sp.tri_start[g] : sp.tri_start[g + 1]]
        if len(gtri) == 0:
            continue
        idx = sp.piece_idx[sp.piece_start[g] : sp.piece_start[g + 1]]
        gverts, local = np.unique(np.r_[sp.pu[idx], sp.pv[idx]], return_inverse=True)
        local = local.reshape(2, -1).T
        u, v = sp.basis_u[g], sp.basis_v[g]
        origin = coords[gverts[0]]
        d = coords[gverts] - origin
        p2 = np.c_[d @ u, d @ v]
        c2 = sp.centroid[gtri] - origin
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
    return new_pts, new_tris, new_group


#: Empty space between two groups of the layout, in units of their size.
LAYOUT_GAP = 4.0

#: MMG2D calls the groups are dealt into (one thread each: MMG releases the GIL).
MMG_PARTS = 2


def _fan(sp: Split) -> tuple[IntArray, IntArray]:
    """Each input triangle fanned from its centroid (id ``len(coords) + t``) over its sides' pieces."""
    tris, edges = sp.tris, sp.edges
    t = len(tris)
    side_a = tris.reshape(-1)
    side_b = tris[:, [1, 2, 0]].reshape(-1)
    row = sp.seg_row[sp.inv]
    n_pieces = np.where(row >= 0, sp.n_sub[np.maximum(row, 0)], 1)
    side_of = np.repeat(np.arange(3 * t), n_pieces)
    j = np.arange(len(side_of)) - np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
    r = row[side_of]
    on_seg = r >= 0
    forward = side_a[side_of] == edges[sp.inv[side_of], 0]
    k = sp.pieces_of[np.maximum(r, 0)] + np.where(forward, j, n_pieces[side_of] - 1 - j)
    k = np.where(on_seg, k, 0)
    u = np.where(on_seg, np.where(forward, sp.pu[k], sp.pv[k]), side_a[side_of])
    v = np.where(on_seg, np.where(forward, sp.pv[k], sp.pu[k]), side_b[side_of])
    fan = np.c_[u, v, len(sp.coords) + side_of // 3]
    return fan, sp.group[side_of // 3]


def _layout(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Offsets putting boxes ``[lo, hi]`` side by side in rows (tallest first), `LAYOUT_GAP` apart."""
    ext = hi - lo + LAYOUT_GAP
    width = max(float(np.sqrt((ext[:, 0] * ext[:, 1]).sum())), float(ext[:, 0].max()))
    off = np.empty_like(lo)
    x = y = row_h = 0.0
    for g in np.argsort(-ext[:, 1], kind="stable").tolist():
        if x > 0 and x + ext[g, 0] > width:
            x, y, row_h = 0.0, y + row_h, 0.0
        off[g] = (x, y)
        x += ext[g, 0]
        row_h = max(row_h, ext[g, 1])
    return off - lo


def _parts(weight: FloatArray, n_parts: int) -> IntArray:
    """Part of each group: the heaviest first, each to the lightest part so far (deterministic)."""
    part = np.zeros(len(weight), np.int64)
    load = np.zeros(n_parts)
    for g in np.argsort(-weight, kind="stable").tolist():
        k = int(np.argmin(load))
        part[g] = k
        load[k] += weight[g]
    return part


def _mesh_mmg(sp: Split) -> tuple[FloatArray, IntArray, IntArray]:
    """Remesh every group of `sp` by MMG2D to its size; points, triangles and group as ``remesh_groups``.

    The groups are dealt into `MMG_PARTS` parts of about equal work (area / size^2), one MMG2D
    call each, run on as many threads (MMG releases the GIL); the parts do not depend on the
    machine, so neither does the result.
    """
    from concurrent.futures import ThreadPoolExecutor

    fan, fan_group = _fan(sp)
    xyz = np.concatenate([sp.coords, sp.centroid])
    origin = sp.centroid[sp.tri_order[np.minimum(sp.tri_start[:-1], len(sp.tris) - 1)]]
    a = sp.points[sp.tris]
    area = 0.5 * np.linalg.norm(np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]), axis=1)
    weight = np.bincount(sp.group, area, minlength=sp.n_groups) / sp.group_size**2
    part = _parts(weight, min(MMG_PARTS, sp.n_groups))
    jobs = [np.flatnonzero(part[fan_group] == k) for k in range(int(part.max()) + 1)]
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        results = list(pool.map(lambda sel: _mmg_call(sp, xyz, origin, fan[sel], fan_group[sel]), jobs))
    pts, out_tris, out_group = [sp.coords], [], []
    n_pts = len(sp.coords)
    for gid, lifted, t, g in results:
        new = gid == -1
        gid[new] = n_pts + np.arange(int(new.sum()))
        n_pts += len(lifted)
        pts.append(lifted)
        out_tris.append(gid[t])
        out_group.append(g)
    return np.concatenate(pts), np.concatenate(out_tris), np.concatenate(out_group)


def _mmg_call(
    sp: Split, xyz: FloatArray, origin: FloatArray, fan: IntArray, fan_group: IntArray
) -> tuple[IntArray, FloatArray, IntArray, IntArray]:
    """One MMG2D call on the fans of some groups, laid out side by side.

    Returns the global id of each output vertex (-1: new, -2: unused), the new ones' 3-D points (in
    order), the triangles (output vertex ids) and their groups.
    """
    import mmgpy

    n_groups = sp.n_groups
    n_ids = len(xyz)
    # layout vertices: one per (group, vertex) pair, grouped by group
    key, local = np.unique(fan_group[:, None] * n_ids + fan, return_inverse=True)
    local = local.reshape(fan.shape)
    vg, vid = key // n_ids, key % n_ids
    first = np.searchsorted(vg, np.arange(n_groups))
    d = xyz[vid] - origin[vg]
    scale = 1.0 / sp.group_size
    p2 = np.c_[np.einsum("ij,ij->i", d, sp.basis_u[vg]), np.einsum("ij,ij->i", d, sp.basis_v[vg])] * scale[vg, None]
    present = np.bincount(vg, minlength=n_groups) > 0
    lo = np.zeros((n_groups, 2))
    hi = np.zeros((n_groups, 2))
    lo[present] = np.minimum.reduceat(p2, first[present], axis=0)
    hi[present] = np.maximum.reduceat(p2, first[present], axis=0)
    off = _layout(lo, hi)
    p2 += off[vg]
    # required edges: the pieces of these groups, in layout ids
    pg = np.repeat(np.arange(n_groups), np.diff(sp.piece_start))
    mine = present[pg]
    pg, pk = pg[mine], sp.piece_idx[mine]
    req = np.c_[np.searchsorted(key, pg * n_ids + sp.pu[pk]), np.searchsorted(key, pg * n_ids + sp.pv[pk])]
    on_piece = np.zeros(len(key), bool)
    on_piece[req.reshape(-1)] = True
    vref = np.where(on_piece, np.arange(len(key)) + 1, 0)

    mesh = mmgpy.MmgMesh2D()
    mesh.set_mesh_size(vertices=len(key), triangles=len(fan), edges=len(req))
    mesh.set_vertices(np.ascontiguousarray(p2), vref.astype(np.int64))
    mesh.set_triangles(local.astype(np.int32), (fan_group + 1).astype(np.int64))
    mesh.set_edges(req.astype(np.int32), np.ones(len(req), np.int64))
    mesh.set_required_edges(np.arange(len(req), dtype=np.int32))
    groups = np.flatnonzero(present)
    try:
        mesh.remesh(hsiz=1.0, verbose=-1, nosurf=1)
    except RuntimeError as exc:
        raise BackendError(f"MMG2D could not remesh planar groups {groups[:10].tolist()}: {exc}", "", "gmsh") from exc
    out_xy, out_ref = mesh.get_vertices_with_refs()
    out_t, out_tref = mesh.get_triangles_with_refs()
    out_t = np.asarray(out_t, np.int64)
    out_group = np.asarray(out_tref, np.int64) - 1
    out_ref = np.asarray(out_ref, np.int64)
    kept = out_ref > 0
    if len(out_t) == 0 or out_t.min() < 0 or out_t.max() >= len(out_xy):
        raise BackendError(f"MMG2D returned no valid triangles for planar groups {groups[:10].tolist()}", "", "gmsh")
    if not np.array_equal(np.unique(out_ref[kept]), np.flatnonzero(on_piece) + 1):
        raise BackendError(f"MMG2D lost vertices of the segments of planar groups {groups[:10].tolist()}", "", "gmsh")
    # each output vertex's group (MMG keeps the groups apart: their layout boxes do not touch)
    og = np.full(len(out_xy), -1, np.int64)
    og[out_t.reshape(-1)] = np.repeat(out_group, 3)
    new = ~kept & (og >= 0)
    gid = np.full(len(out_xy), -2, np.int64)  # -2: a vertex of no triangle (never used)
    gid[kept] = vid[out_ref[kept] - 1]
    gid[new] = -1
    g = og[new]
    q = (np.asarray(out_xy, np.float64)[new] - off[g]) * sp.group_size[g, None]
    lifted = origin[g] + q[:, :1] * sp.basis_u[g] + q[:, 1:2] * sp.basis_v[g]
    return gid, lifted, out_t, out_group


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
