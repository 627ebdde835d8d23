"""Triangle-triangle intersection of a PLC's triangulated surface (used by
:func:`tetpipe.recommendations.check`), moved here unchanged from recommendations.py."""

from __future__ import annotations

import numpy as np

from .._typing import FloatArray, IntArray
from .polygons import plane_basis


def _candidate_pairs(lo: FloatArray, hi: FloatArray, tol: float) -> IntArray:
    """Triangle pairs whose (tol-inflated) bounding boxes overlap: a uniform-grid broad phase.

    Parameters
    ----------
    lo, hi : (t, 3) float64
        Bounding boxes.

    Returns
    -------
    (m, 2) int64, ``i < j``.
    """
    t = len(lo)
    if t < 2:
        return np.zeros((0, 2), np.int64)
    lo = lo - tol
    hi = hi + tol
    gmin = lo.min(axis=0)
    ext = (hi - lo).max(axis=1)
    h = max(float(np.median(ext)), float(np.max(hi.max(axis=0) - gmin)) * 1e-6, 1e-300)
    for _ in range(40):
        c0 = np.floor((lo - gmin) / h).astype(np.int64)
        c1 = np.floor((hi - gmin) / h).astype(np.int64)
        span = c1 - c0 + 1
        cnt = span.prod(axis=1)
        if cnt.sum() <= 16 * t + 1000:
            break
        h *= 1.5
    dims = c1.max(axis=0) + 1
    tri = np.repeat(np.arange(t), cnt)
    local = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    sx, sy = span[tri, 0], span[tri, 1]
    ix = c0[tri, 0] + local % sx
    iy = c0[tri, 1] + (local // sx) % sy
    iz = c0[tri, 2] + local // (sx * sy)
    cell = ix + dims[0] * (iy + dims[1] * iz)
    o = np.argsort(cell, kind="stable")
    cell, tri = cell[o], tri[o]
    starts = np.flatnonzero(np.concatenate([[True], cell[1:] != cell[:-1]]))
    sizes = np.diff(np.concatenate([starts, [len(cell)]]))
    gstart = np.repeat(starts, sizes)
    gsize = np.repeat(sizes, sizes)
    loc = np.arange(len(cell)) - gstart
    npart = gsize - 1 - loc
    total = int(npart.sum())
    if total == 0:
        return np.zeros((0, 2), np.int64)
    first = np.repeat(np.arange(len(cell)), npart)
    off = np.arange(total) - np.repeat(np.cumsum(npart) - npart, npart)
    f2 = first + 1 + off
    i, j = tri[first], tri[f2]
    del f2, off
    # per axis, to keep temporaries one-dimensional: boxes overlap, and the pair is reported only
    # in the cell holding the low corner of the overlap (so each pair once, without np.unique)
    cs = (ix[o], iy[o], iz[o])
    keep = np.ones(len(i), bool)
    for ax in range(3):
        lc, hc = np.ascontiguousarray(lo[:, ax]), np.ascontiguousarray(hi[:, ax])
        lo_i, lo_j = lc[i], lc[j]
        keep &= (lo_i <= hc[j]) & (lo_j <= hc[i])
        corner = np.floor((np.maximum(lo_i, lo_j) - gmin[ax]) / h).astype(np.int64)
        keep &= corner == cs[ax][first]
    i, j = i[keep], j[keep]
    i, j = np.minimum(i, j), np.maximum(i, j)
    return np.stack([i, j], axis=1)


def _seg_tri(P, Q, ps, qs, A, B, C, tol):
    """(m,) bool: segment PQ meets triangle ABC (boundary included), ignoring contacts at shared endpoints."""
    n = np.cross(B - A, C - A)
    nn = np.linalg.norm(n, axis=1)
    nn = np.where(nn > 0, nn, 1.0)
    dP = np.einsum("ij,ij->i", P - A, n) / nn
    dQ = np.einsum("ij,ij->i", Q - A, n) / nn
    cross = ((dP > tol) & (dQ < -tol)) | ((dP < -tol) & (dQ > tol))
    tp = (np.abs(dP) <= tol) & (np.abs(dQ) > tol) & ~ps
    tq = (np.abs(dQ) <= tol) & (np.abs(dP) > tol) & ~qs
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, dP / (dP - dQ), np.where(tq, 1.0, 0.0))
    X = P + s[:, None] * (Q - P)
    cand = cross | tp | tq
    n2 = nn * nn
    w0 = np.einsum("ij,ij->i", np.cross(B - X, C - X), n) / n2
    w1 = np.einsum("ij,ij->i", np.cross(C - X, A - X), n) / n2
    w2 = 1.0 - w0 - w1
    # barycentric slack equal to `tol` measured against the triangle's size
    eps = tol / np.sqrt(nn)
    return cand & (w0 >= -eps) & (w1 >= -eps) & (w2 >= -eps)


def _orient2(a, b, c):
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _coplanar_overlap(T1, T2, shared1, shared2, tol):
    """(m,) bool: coplanar triangles (m, 3, 2) whose interiors overlap."""
    hit = np.zeros(len(T1), bool)
    for i in range(3):
        p1, p2 = T1[:, i], T1[:, (i + 1) % 3]
        L = np.linalg.norm(p2 - p1, axis=1) + 1e-300
        for j in range(3):
            q1, q2 = T2[:, j], T2[:, (j + 1) % 3]
            M = np.linalg.norm(q2 - q1, axis=1) + 1e-300
            a1, a2 = _orient2(p1, p2, q1) / L, _orient2(p1, p2, q2) / L
            b1, b2 = _orient2(q1, q2, p1) / M, _orient2(q1, q2, p2) / M
            hit |= (((a1 > tol) & (a2 < -tol)) | ((a1 < -tol) & (a2 > tol))) & (
                ((b1 > tol) & (b2 < -tol)) | ((b1 < -tol) & (b2 > tol))
            )

    def inside(T, X):
        s = np.sign(_orient2(T[:, 0], T[:, 1], T[:, 2]))
        ok = np.ones(len(T), bool)
        for k in range(3):
            e0, e1 = T[:, k], T[:, (k + 1) % 3]
            L = np.linalg.norm(e1 - e0, axis=1) + 1e-300
            ok &= s * _orient2(e0, e1, X) / L > tol
        return ok

    for k in range(3):
        hit |= ~shared1[:, k] & inside(T2, T1[:, k])
        hit |= ~shared2[:, k] & inside(T1, T2[:, k])
    return hit


def _self_intersections(pts: FloatArray, tris: IntArray, tol: float, chunk: int = 200_000) -> IntArray:
    """(m, 2) pairs of triangles that intersect other than along shared vertices/edges.

    Parameters
    ----------
    pts : (n, 3) float64
    tris : (t, 3) int64
    tol : float
        Absolute distance below which points count as touching.
    """
    if len(tris) < 2:
        return np.zeros((0, 2), np.int64)
    V = pts[tris]
    cand = _candidate_pairs(V.min(axis=1), V.max(axis=1), tol)
    out = []
    for s in range(0, len(cand), chunk):
        i, j = cand[s : s + chunk, 0], cand[s : s + chunk, 1]
        ti, tj = tris[i], tris[j]
        eq = ti[:, :, None] == tj[:, None, :]  # (m, 3, 3)
        sh1 = eq.any(axis=2)
        sh2 = eq.any(axis=1)
        ns = sh1.sum(axis=1)
        A, B = V[i], V[j]
        n1 = np.cross(A[:, 1] - A[:, 0], A[:, 2] - A[:, 0])
        n2 = np.cross(B[:, 1] - B[:, 0], B[:, 2] - B[:, 0])
        l1, l2 = np.linalg.norm(n1, axis=1), np.linalg.norm(n2, axis=1)
        good = (l1 > 0) & (l2 > 0)
        u1 = n1 / np.where(l1 > 0, l1, 1)[:, None]
        u2 = n2 / np.where(l2 > 0, l2, 1)[:, None]
        d21 = np.abs(np.einsum("mkj,mj->mk", B - A[:, [0]], u1))
        d12 = np.abs(np.einsum("mkj,mj->mk", A - B[:, [0]], u2))
        coplanar = (d21.max(axis=1) <= tol) & (d12.max(axis=1) <= tol)
        hit = ns == 3  # duplicated triangle
        # two triangles sharing an edge meet beyond it only if coplanar and folded onto each other
        m2 = good & (ns == 2) & coplanar
        if m2.any():
            k1 = np.argmin(sh1[m2], axis=1)
            k2 = np.argmin(sh2[m2], axis=1)
            r = np.arange(m2.sum())
            Am = A[m2]
            e = Am[r, (k1 + 1) % 3] - Am[r, (k1 + 2) % 3]
            c1 = Am[r, k1] - Am[r, (k1 + 1) % 3]
            c2 = B[m2][r, k2] - Am[r, (k1 + 1) % 3]
            s1 = np.einsum("ij,ij->i", np.cross(e, c1), u1[m2])
            s2 = np.einsum("ij,ij->i", np.cross(e, c2), u1[m2])
            hit[np.flatnonzero(m2)] = s1 * s2 > 0
        m1 = good & (ns <= 1)
        mc = m1 & coplanar
        if mc.any():
            u, v = plane_basis(u1[mc])
            P1 = np.stack([np.einsum("mkj,mj->mk", A[mc], u), np.einsum("mkj,mj->mk", A[mc], v)], axis=2)
            P2 = np.stack([np.einsum("mkj,mj->mk", B[mc], u), np.einsum("mkj,mj->mk", B[mc], v)], axis=2)
            hit[np.flatnonzero(mc)] = _coplanar_overlap(P1, P2, sh1[mc], sh2[mc], tol)
        # sharing no vertex: all six edges against the other triangle
        mn = np.flatnonzero(good & (ns == 0) & ~coplanar)
        if len(mn):
            An, Bn, s1n, s2n = A[mn], B[mn], sh1[mn], sh2[mn]
            h = np.zeros(len(mn), bool)
            for k in range(3):
                k2 = (k + 1) % 3
                h |= _seg_tri(An[:, k], An[:, k2], s1n[:, k], s1n[:, k2], Bn[:, 0], Bn[:, 1], Bn[:, 2], tol)
                h |= _seg_tri(Bn[:, k], Bn[:, k2], s2n[:, k], s2n[:, k2], An[:, 0], An[:, 1], An[:, 2], tol)
            hit[mn] = h
        # sharing one vertex v: an edge through v meets the other plane only at v (or lies in
        # it, and then an edge opposite v sees the contact), so the opposite edges suffice
        mv = np.flatnonzero(good & (ns == 1) & ~coplanar)
        if len(mv):
            r = np.arange(len(mv))
            k1 = np.argmax(sh1[mv], axis=1)
            k2 = np.argmax(sh2[mv], axis=1)
            Av, Bv = A[mv], B[mv]
            no = np.zeros(len(mv), bool)
            h = _seg_tri(Av[r, (k1 + 1) % 3], Av[r, (k1 + 2) % 3], no, no, Bv[:, 0], Bv[:, 1], Bv[:, 2], tol)
            h |= _seg_tri(Bv[r, (k2 + 1) % 3], Bv[r, (k2 + 2) % 3], no, no, Av[:, 0], Av[:, 1], Av[:, 2], tol)
            hit[mv] = h
        out.append(cand[s : s + chunk][hit])
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


