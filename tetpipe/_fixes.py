"""The edits behind :func:`tetpipe.recommendations.apply`: merging triangle pairs into quads,
subdividing faces level by level (recommendation 3), points along sharp transitions
(recommendation 2), and keeping neighbouring facets conforming.

``apply(angles="paper")``, in order: recommendation 1 merges pairs of coplanar triangles
(same facet marker, an edge shared by nothing else) into quads whose four angles lie in
``[min_angle, max_angle]``; recommendation 3 splits single-polygon faces that still break
the interval, level by level: quads into four (edge midpoints and centre), triangles into
four (edge midpoints), except that a triangle whose largest angle exceeds `max_angle` is
cut in two at the foot of its altitude (two right triangles: a split into four always keeps
a child similar to the parent, so it can never remove that angle); each new edge point is
inserted into the neighbouring polygon too, so the PLC stays conforming; recommendation 2
puts evenly spaced points on sharp transition edges until no segment is longer than
``transition_ratio x`` the width beside it.  No edge is cut below `min_edge`.  Every new
point lies on an existing facet's plane, so the volume is unchanged.  A face keeps its
corner angles under subdivision (its corner child has the same corner), so rec. 3 cannot
raise a small corner angle; it concentrates faces there (the paper's Fig. 4).
``apply(angles="remesh")`` uses :func:`_refine_transitions` here and then
:mod:`tetpipe._facetmesh`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ._kernels.arrays import unit
from ._kernels.polygons import ear_clip, plane_basis, polygon_cycle, polygon_normals
from ._plctopo import _sharp_edges, _surface, corner_angles
from ._triangulate import _triangulate_2d
from ._typing import FloatArray, IntArray
from .poly import PLC

if TYPE_CHECKING:
    from .recommendations import ApplyLog


def _new_points(plc: PLC, parents: IntArray, weights: FloatArray) -> PLC:
    """Append points that are weighted combinations of existing ones (markers 0, attributes interpolated).

    Parameters
    ----------
    parents : (q, k) int64
    weights : (q, k) float64
    """
    new = np.einsum("qk,qkj->qj", weights, plc.points[parents])
    pts = np.concatenate([plc.points, new])
    changes: dict[str, Any] = {"points": pts}
    if plc.point_markers is not None:
        changes["point_markers"] = np.concatenate([plc.point_markers, np.zeros(len(new), np.int32)])
    if plc.point_attributes is not None:
        attr = np.einsum("qk,qkj->qj", weights, plc.point_attributes[parents])
        changes["point_attributes"] = np.concatenate([plc.point_attributes, attr])
    return plc.replace(**changes)


def _edge_keys(a: IntArray, b: IntArray, n: int) -> IntArray:
    return np.minimum(a, b) * n + np.maximum(a, b)


def _insert_on_edges(plc: PLC, edges: IntArray, ins: IntArray, ins_offsets: IntArray) -> PLC:
    """Insert points into every polygon side that runs along one of `edges`.

    Parameters
    ----------
    edges : (e, 2) int64
        ``lo < hi`` point ids.
    ins : (s,) int64
        New point ids, edge by edge, ordered from ``lo`` to ``hi``.
    ins_offsets : (e + 1,) int64
    """
    if len(edges) == 0:
        return plc
    n = plc.n_points
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nxt, _, poly = polygon_cycle(po)
    keys = _edge_keys(edges[:, 0], edges[:, 1], n)
    o = np.argsort(keys)
    ks = keys[o]
    hk = _edge_keys(pv, pv[nxt], n)
    j = np.clip(np.searchsorted(ks, hk), 0, len(ks) - 1)
    hit = (ks[j] == hk) & (np.diff(po)[poly] >= 3)
    e = np.where(hit, o[j], -1)
    m = np.where(hit, np.diff(ins_offsets)[np.maximum(e, 0)], 0)
    cnt = 1 + m
    start = np.cumsum(cnt) - cnt
    out = np.zeros(int(cnt.sum()), np.int64)
    out[start] = pv
    src = np.flatnonzero(m > 0)
    rep = np.repeat(src, m[src])
    k = np.arange(len(rep)) - np.repeat(np.cumsum(m[src]) - m[src], m[src])
    forward = pv[rep] == edges[e[rep], 0]
    mm = m[rep]
    which = ins_offsets[e[rep]] + np.where(forward, k, mm - 1 - k)
    out[start[rep] + 1 + k] = ins[which]
    new_po = np.concatenate([[0], np.cumsum(np.bincount(poly, cnt, minlength=plc.n_polygons))]).astype(np.int64)
    return plc.replace(polygon_vertices=out, polygon_offsets=new_po)


def _replace_facets(plc: PLC, remove: np.ndarray, rows: list[IntArray], markers: list[IntArray]) -> PLC:
    """Drop facets flagged in `remove` and append single-polygon facets ``rows[i]`` (q, k)."""
    keep = np.flatnonzero(~remove)
    fo, po, pv = plc.facet_offsets, plc.polygon_offsets, plc.polygon_vertices
    npf = np.diff(fo)[keep]
    polys = np.repeat(fo[keep], npf) + np.arange(int(npf.sum())) - np.repeat(np.cumsum(npf) - npf, npf)
    ps = np.diff(po)[polys]
    verts = pv[np.repeat(po[polys], ps) + np.arange(int(ps.sum())) - np.repeat(np.cumsum(ps) - ps, ps)]
    add_sizes = [np.full(len(r), r.shape[1], np.int64) for r in rows if len(r)]
    all_sizes = np.concatenate([ps] + add_sizes)
    new_pv = np.concatenate([verts] + [r.reshape(-1) for r in rows if len(r)])
    n_new = sum(len(r) for r in rows)
    new_fo = np.concatenate([[0], np.cumsum(np.concatenate([npf, np.ones(n_new, np.int64)]))])
    new_markers = np.concatenate([plc.facet_markers[keep]] + [np.asarray(m, np.int32) for m in markers if len(m)])
    remap = np.full(plc.n_facets, -1)
    remap[keep] = np.arange(len(keep))
    fh = plc.facet_hole_facets
    fh_keep = remap[fh] >= 0 if len(fh) else np.zeros(0, bool)
    return plc.replace(
        polygon_vertices=new_pv,
        polygon_offsets=np.concatenate([[0], np.cumsum(all_sizes)]),
        facet_offsets=new_fo,
        facet_markers=new_markers,
        facet_holes=plc.facet_holes[fh_keep],
        facet_hole_facets=remap[fh][fh_keep],
    )


def _single_polygon_facets(plc: PLC, k: int) -> tuple[IntArray, IntArray]:
    """Rows (q, k) and facet ids of facets made of exactly one k-gon."""
    rows, pids = plc.polygons_of_size(k)
    one = np.diff(plc.facet_offsets)[plc.polygon_facets[pids]] == 1
    return rows[one], plc.polygon_facets[pids[one]]


def _row_angles(points: FloatArray, rows: IntArray) -> FloatArray:
    """(q, k) internal angles (degrees) of polygons given as rows."""
    p = points[rows]
    e1 = p - np.roll(p, 1, axis=1)
    e2 = np.roll(p, -1, axis=1) - p
    nrm = np.zeros((len(rows), 3))
    for i in range(rows.shape[1]):
        nrm += np.cross(p[:, i], p[:, (i + 1) % rows.shape[1]])
    nrm = unit(nrm)
    turn = np.arctan2(np.einsum("qkj,qj->qk", np.cross(e1, e2), nrm), np.einsum("qkj,qkj->qk", e1, e2))
    return 180.0 - np.degrees(turn)


def _merge_pairs(plc: PLC, min_angle: float, max_angle: float, coplanar_tol: float, L: ApplyLog) -> PLC:
    """Recommendation 1: merge coplanar triangle pairs into quads whose angles comply."""
    rows, fids = _single_polygon_facets(plc, 3)
    if len(rows) < 2:
        return plc
    n = plc.n_points
    # how many polygon sides run along each edge, over the whole PLC
    pv = plc.polygon_vertices
    nxt, _, poly = polygon_cycle(plc.polygon_offsets)
    allk = _edge_keys(pv, pv[nxt], n)[np.diff(plc.polygon_offsets)[poly] >= 3]
    uk, uc = np.unique(allk, return_counts=True)
    a, b, c = rows[:, 0], rows[:, 1], rows[:, 2]
    ha = np.concatenate([a, b, c])
    hb = np.concatenate([b, c, a])
    hc = np.concatenate([c, a, b])
    ht = np.tile(np.arange(len(rows)), 3)
    key = _edge_keys(ha, hb, n)
    tot = uc[np.searchsorted(uk, key)]
    o = np.argsort(key, kind="stable")
    ks = key[o]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    h0, h1 = o[same], o[same + 1]
    sel = (tot[h0] == 2) & (ha[h0] == hb[h1]) & (hb[h0] == ha[h1])
    sel &= plc.facet_markers[fids[ht[h0]]] == plc.facet_markers[fids[ht[h1]]]
    h0, h1 = h0[sel], h1[sel]
    t0, t1 = ht[h0], ht[h1]
    P = plc.points
    n0 = unit(np.cross(P[b] - P[a], P[c] - P[a]))
    cosang = np.einsum("ij,ij->i", n0[t0], n0[t1])
    sinang = np.linalg.norm(np.cross(n0[t0], n0[t1]), axis=1)
    cop = (cosang > 0) & (sinang <= coplanar_tol)
    h0, h1, t0, t1 = h0[cop], h1[cop], t0[cop], t1[cop]
    # triangle (a, b, c) with shared side a->b, neighbour (b, a, d): quad (a, d, b, c)
    quad = np.stack([ha[h0], hc[h1], hb[h0], hc[h0]], axis=1)
    ang = _row_angles(P, quad)
    ok = np.all((ang >= min_angle) & (ang <= max_angle), axis=1)
    quad, t0, t1, ang = quad[ok], t0[ok], t1[ok], ang[ok]
    if len(quad) == 0:
        L.add("rec. 1", "no coplanar triangle pair makes a complying quad")
        return plc
    score = np.minimum(ang - min_angle, max_angle - ang).min(axis=1)
    # greedy matching by rounds: accept pairs that are the best remaining choice of both triangles
    free = np.ones(len(rows), bool)
    alive = np.ones(len(quad), bool)
    chosen = np.zeros(len(quad), bool)
    rank = np.argsort(-score, kind="stable")
    while alive.any():
        cand = rank[alive[rank]]  # best score first
        b0 = np.full(len(rows), -1)
        # the first (best) candidate of each triangle wins: write in reverse so it is written last
        b0[np.stack([t0[cand], t1[cand]], axis=1).reshape(-1)[::-1]] = np.repeat(cand, 2)[::-1]
        acc = cand[(b0[t0[cand]] == cand) & (b0[t1[cand]] == cand)]
        if len(acc) == 0:
            break
        chosen[acc] = True
        free[t0[acc]] = False
        free[t1[acc]] = False
        alive &= free[t0] & free[t1]
    q = np.flatnonzero(chosen)
    remove = np.zeros(plc.n_facets, bool)
    remove[fids[t0[q]]] = True
    remove[fids[t1[q]]] = True
    out = _replace_facets(plc, remove, [quad[q]], [plc.facet_markers[fids[t0[q]]]])
    L.add(
        "rec. 1",
        f"merged {2 * len(q)} coplanar triangles into {len(q)} quads with angles in [{min_angle:g}, {max_angle:g}]",
    )
    return out


def _bad_rows(points: FloatArray, rows: IntArray, min_angle: float, max_angle: float, straight_tol: float):
    """Per row: (has an angle outside the interval, has a straight or reflex vertex, angles)."""
    ang = _row_angles(points, rows)
    straight = np.abs(ang - 180.0) <= straight_tol
    reflex = ang > 180.0 + straight_tol
    bad = np.any(((ang < min_angle) | (ang > max_angle)) & ~straight, axis=1)
    return bad, np.any(straight | reflex, axis=1), ang


def _subdivide_level(
    plc: PLC, min_angle: float, max_angle: float, min_edge: float, straight_tol: float
) -> tuple[PLC, int, int, int, int]:
    """One level of recommendation 3.

    Returns
    -------
    (plc, triangles split in two, triangles split in four, quads split in four, non-complying left alone)
    """
    P = plc.points
    tri, tf = _single_polygon_facets(plc, 3)
    quad, qf = _single_polygon_facets(plc, 4)
    bt, _, at = _bad_rows(P, tri, min_angle, max_angle, straight_tol)
    bq, sq, _ = _bad_rows(P, quad, min_angle, max_angle, straight_tol)

    def shortest(rows: IntArray) -> FloatArray:
        p = P[rows]
        return np.linalg.norm(np.roll(p, -1, axis=1) - p, axis=2).min(axis=1) if len(rows) else np.zeros(0)

    st = bt & (shortest(tri) / 2 >= min_edge)
    sqq = bq & ~sq & (shortest(quad) / 2 >= min_edge)
    tri, tf, at = tri[st], tf[st], at[st]
    quad, qf = quad[sqq], qf[sqq]
    n = plc.n_points
    # rotate triangles so that vertex 0 has the largest angle (it faces the longest edge 1-2)
    k = np.argmax(at, axis=1) if len(tri) else np.zeros(0, np.int64)
    r = np.arange(len(tri))
    tri = np.stack([tri[r, k], tri[r, (k + 1) % 3], tri[r, (k + 2) % 3]], axis=1).reshape(-1, 3)
    # A triangle whose largest angle is too big is cut at the foot of its altitude into two right
    # triangles: that removes the angle.  A split into four keeps a child similar to the parent
    # (midpoint triangles), so it cannot.  The foot must be the only point put on that edge.
    A, B, C = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    BC = C - B
    tt = np.einsum("ij,ij->i", A - B, BC) / np.maximum(np.einsum("ij,ij->i", BC, BC), 1e-300)
    lbc = np.linalg.norm(BC, axis=1)
    alt = (at.max(axis=1) > max_angle) & (np.minimum(tt, 1 - tt) * lbc >= min_edge) if len(tri) else np.zeros(0, bool)
    four = ~alt
    bc_key = _edge_keys(tri[:, 1], tri[:, 2], n)
    four_keys = np.concatenate(
        [_edge_keys(tri[four][:, i], tri[four][:, (i + 1) % 3], n) for i in range(3)]
        + [_edge_keys(quad[:, i], quad[:, (i + 1) % 4], n) for i in range(4)]
    )
    ukb, cb = np.unique(bc_key[alt], return_counts=True)
    shared_alt = np.isin(bc_key, ukb[cb > 1])
    clash = alt & (np.isin(bc_key, four_keys) | shared_alt)
    alt &= ~clash
    four = ~alt
    blocked = int(bt.sum() - st.sum() + bq.sum() - sqq.sum())
    if len(tri) == 0 and len(quad) == 0:
        return plc, 0, 0, 0, blocked
    t4, ta = tri[four], tri[alt]
    he = np.concatenate(
        [np.stack([t4[:, i], t4[:, (i + 1) % 3]], axis=1) for i in range(3)]
        + [np.stack([quad[:, i], quad[:, (i + 1) % 4]], axis=1) for i in range(4)]
    )
    keys = _edge_keys(he[:, 0], he[:, 1], n)
    uk, inv = np.unique(keys, return_inverse=True)
    inv = inv.reshape(-1)
    edges = np.stack([uk // n, uk % n], axis=1)
    mid = n + np.arange(len(uk))
    out = _new_points(plc, edges, np.full((len(uk), 2), 0.5))
    ctr = out.n_points + np.arange(len(quad))
    if len(quad):
        out = _new_points(out, quad, np.full((len(quad), 4), 0.25))
    foot = out.n_points + np.arange(len(ta))
    if len(ta):
        w = tt[alt]
        out = _new_points(out, ta[:, 1:], np.stack([1 - w, w], axis=1))
    nt = len(t4)
    m_ab, m_bc, m_ca = (mid[inv[i * nt : (i + 1) * nt]] for i in range(3))
    a, b, c = t4.T
    kids_t = np.concatenate(
        [
            np.stack([a, m_ab, m_ca], 1),
            np.stack([m_ab, b, m_bc], 1),
            np.stack([m_ca, m_bc, c], 1),
            np.stack([m_ab, m_bc, m_ca], 1),
            np.stack([ta[:, 0], ta[:, 1], foot], 1),
            np.stack([ta[:, 0], foot, ta[:, 2]], 1),
        ]
    )
    off = 3 * nt
    nq = len(quad)
    qm = [mid[inv[off + i * nq : off + (i + 1) * nq]] for i in range(4)]
    qa, qb, qc, qd = quad.T
    kids_q = np.concatenate(
        [
            np.stack([qa, qm[0], ctr, qm[3]], 1),
            np.stack([qm[0], qb, qm[1], ctr], 1),
            np.stack([ctr, qm[1], qc, qm[2]], 1),
            np.stack([qm[3], ctr, qm[2], qd], 1),
        ]
    )
    remove = np.zeros(plc.n_facets, bool)
    remove[tf] = True
    remove[qf] = True
    mk = plc.facet_markers
    tf4, tfa = tf[four], tf[alt]
    out = _replace_facets(
        out, remove, [kids_t, kids_q], [np.concatenate([np.tile(mk[tf4], 4), np.tile(mk[tfa], 2)]), np.tile(mk[qf], 4)]
    )
    # split the same edges on the neighbouring side, so the PLC stays conforming
    e_alt = np.sort(ta[:, 1:], axis=1)
    all_e = np.concatenate([edges, e_alt])
    all_ins = np.concatenate([mid, foot])
    out = _insert_on_edges(out, all_e, all_ins, np.arange(len(all_e) + 1))
    return out, len(ta), nt, nq, blocked


def _triangulate_hanging(plc: PLC, first_new: int, straight_tol: float) -> tuple[PLC, int]:
    """Replace each single-polygon facet that carries a straight vertex added by apply() (id >= `first_new`)
    with one triangle facet per triangle of its triangulation; returns (plc, facets replaced)."""
    ang, poly = corner_angles(plc)
    pv = plc.polygon_vertices
    hang = (np.abs(ang - 180.0) <= straight_tol) & (pv >= first_new)
    one = np.diff(plc.facet_offsets)[plc.polygon_facets] == 1
    polys = np.unique(poly[hang])
    polys = polys[one[polys]]
    if len(polys) == 0:
        return plc, 0
    facets = plc.polygon_facets[polys]
    normals = polygon_normals(plc.points, pv, plc.polygon_offsets)
    tris_l, tf_l = [], []
    for p, f in zip(polys.tolist(), facets.tolist()):
        ids = plc.polygon(p)
        u, v = plane_basis(normals[p])
        xy = np.stack([plc.points[ids] @ u, plc.points[ids] @ v], axis=1)
        t = ear_clip(xy, fallback=_triangulate_2d)
        tris_l.append(ids[t])
        tf_l.append(np.full(len(t), f))
    tris = np.concatenate(tris_l)
    tf = np.concatenate(tf_l)
    remove = np.zeros(plc.n_facets, bool)
    remove[facets] = True
    return _replace_facets(plc, remove, [tris], [plc.facet_markers[tf]]), len(polys)


def _refine_transitions(plc: PLC, sharp_angle: float, transition_ratio: float, min_edge: float) -> tuple[PLC, int, int]:
    """Recommendation 2: put points along sharp, sparse transition edges; returns (plc, edges, points)."""
    S = _surface(plc)
    e, _, ratio = _sharp_edges(plc, S, sharp_angle, transition_ratio)
    if len(e) == 0:
        return plc, 0, 0
    L = np.linalg.norm(plc.points[e[:, 1]] - plc.points[e[:, 0]], axis=1)
    segs = np.ceil(ratio / transition_ratio).astype(np.int64)
    segs = np.minimum(segs, np.maximum(np.floor(L / min_edge).astype(np.int64), 1))
    m = segs - 1
    e, m, segs = e[m > 0], m[m > 0], segs[m > 0]
    if len(e) == 0:
        return plc, 0, 0
    rep = np.repeat(np.arange(len(e)), m)
    k = 1 + np.arange(len(rep)) - np.repeat(np.cumsum(m) - m, m)
    w = k / segs[rep]
    n0 = plc.n_points
    out = _new_points(plc, e[rep], np.stack([1 - w, w], axis=1))
    ins = n0 + np.arange(len(rep))
    out = _insert_on_edges(out, e, ins, np.concatenate([[0], np.cumsum(m)]))
    return out, len(e), len(rep)
