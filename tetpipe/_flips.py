"""Topological tet improvement for :func:`tetpipe.optimization.optimize` (method ``"improve"``).

Three operations, each accepted only when the worst quality (:func:`tet_quality`)
of the tets it makes beats the worst of those it removes, and none ever touches a
protected face -- a face listed in ``mesh.faces``, a face between two regions, or
a face of the boundary of the tet set -- so the boundary, the interfaces and
every region's volume stay exactly as they are:

- the 2-3 flip of an unprotected face shared by two tets;
- edge removal (Shewchuk, "Two discrete optimization algorithms for the
  topological improvement of tetrahedral meshes", 2002): the k tets (3 <= k <= 7)
  around an interior edge replaced by the best of the triangulations of their
  ring (all Catalan(k - 2) of them tried); k = 3 is the 3-2 flip;
- vertex insertion (Klingner & Shewchuk 2007, section 3): a new interior point in
  a bad tet, the cavity of the tets whose circumsphere holds it (grown across
  unprotected faces only), its star, and the new point moved to the best of a few
  positions.

Flips are vectorized: every candidate around the bad tets is evaluated at once
and an independent set of the winners (no two sharing a tet) applied per pass.
Insertion loops in Python over the few bad tets left after the flips (its cost is
measured by ``benchmarks/optimize_speed.py``, not stated here).  All of it runs on
the submesh of the tets sharing a vertex with a bad tet, whose own outer faces
are protected.

:func:`search_smooth` is the vertex smoother that goes with them (a vectorized
pattern search maximizing each star's worst tet, as Stellar's smoothing does
with a gradient); :class:`Stars` is the vertex-star incidence both smoothers use.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from . import _optbuf, _optkernels, _optstuck
from ._kernels.arrays import cross
from .mesh import TET_FACES

log = logging.getLogger(__name__)

# local edges (i, j) of a tet with the other two corners (p, q), (i, j, p, q) an even
# permutation of (0, 1, 2, 3): orient(t[i], t[j], t[p], t[q]) = orient(t) > 0
_EDGES = np.array([[0, 1, 2, 3], [0, 2, 3, 1], [0, 3, 1, 2], [1, 2, 0, 3], [1, 3, 2, 0], [2, 3, 0, 1]])
_EPS = 1e-9  # least quality gain that counts as an improvement
#: the face pairs (i, j) of a tet, one per edge (the dihedral angle between faces i and j)
_PAIR_I, _PAIR_J = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 2, 3, 2, 3, 3])


def tet_quality(p: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(m,) quality of tets with corners ``p`` (m, 4, 3): min(min dihedral / lo, (180 - max) / (180 - hi)).

    1 means the tet meets both bounds; inverted or flat tets get -1.  The
    dihedral angle at the edge between faces i and j is pi minus the angle of
    their outward normals.  Compiled (:mod:`tetpipe._optkernels`) when numba is there.
    """
    if _optkernels.ENABLED:
        return _optkernels.quality_points(p, target)
    # the same arithmetic as np.cross / np.linalg.norm (bit for bit), without their per-call overhead:
    # this runs on a handful of tets at a time, thousands of times per pass
    p0 = p[:, 0]
    e1, e2, e3 = p[:, 1] - p0, p[:, 2] - p0, p[:, 3] - p0
    ns = np.empty((len(p), 4, 3))
    ns[:, 0] = cross(p[:, 2] - p[:, 1], p[:, 3] - p[:, 1])
    n1 = cross(e2, e3)
    vol = np.einsum("ij,ij->i", e1, n1)
    np.negative(n1, out=ns[:, 1])
    np.negative(cross(e3, e1), out=ns[:, 2])
    np.negative(cross(e1, e2), out=ns[:, 3])
    ns /= np.maximum(np.sqrt(np.add.reduce(ns * ns, axis=2, keepdims=True)), 1e-300)
    c = np.clip(-np.einsum("mkd,mkd->mk", ns[:, _PAIR_I], ns[:, _PAIR_J]), -1.0, 1.0)
    ang = np.degrees(np.arccos(c))
    lo, hi = target
    q = np.minimum(ang.min(axis=1) / lo, (180.0 - ang.max(axis=1)) / (180.0 - hi))
    return np.where(vol > 0, q, -1.0)


def quality_of(points: np.ndarray, tets: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(m,) :func:`tet_quality` of ``points[tets]`` (without the (m, 4, 3) corner array when compiled)."""
    if _optkernels.ENABLED:
        return _optkernels.quality_indexed(points, tets, target)
    return tet_quality(points[tets], target)


def _triangulations(k: int) -> np.ndarray:
    """(Catalan(k - 2), k - 2, 3) int64: every triangulation of the convex polygon 0..k-1, corners ascending."""

    def rec(i: int, j: int) -> list[list[tuple[int, int, int]]]:
        if j - i < 2:
            return [[]]
        out = []
        for m in range(i + 1, j):
            for left in rec(i, m):
                for right in rec(m, j):
                    out.append([(i, m, j), *left, *right])
        return out

    return np.array(rec(0, k - 1), dtype=np.int64).reshape(-1, k - 2, 3)


_TRIS = {k: _triangulations(k) for k in range(3, 8)}


def _pack3(rows: np.ndarray, n: int) -> np.ndarray:
    """int64 key of sorted vertex triples (n < 2,097,152 keeps it in int63)."""
    r = np.sort(rows, axis=-1).astype(np.int64, copy=False)
    return (r[..., 0] * n + r[..., 1]) * n + r[..., 2]


def _member(keys: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``np.isin(keys, table)`` for a sorted, distinct `table`, in chunks (no sort of `keys`)."""
    out = np.zeros(len(keys), bool)
    if len(table) == 0:
        return out
    for s in range(0, len(keys), _optbuf.CHUNK):
        k = keys[s : s + _optbuf.CHUNK]
        pos = np.minimum(np.searchsorted(table, k), len(table) - 1)
        out[s : s + len(k)] = table[pos] == k
    return out


def _edge_keys(tets: np.ndarray, n: int) -> np.ndarray:
    """(m, 6) keys ``min * n + max`` of the edges of `tets` in :data:`_EDGES` order."""
    a, b = tets[:, _EDGES[:, 0]], tets[:, _EDGES[:, 1]]
    return np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)


class _Local:
    """Adjacency of a tet set: face neighbours and which faces are protected."""

    def __init__(
        self,
        pts: np.ndarray,
        tets: np.ndarray,
        reg: np.ndarray,
        prot_keys: np.ndarray,
        target: tuple[float, float],
        n: int,
        q: np.ndarray | None = None,
    ) -> None:
        self.pts, self.tets, self.reg, self.target = pts, tets, reg, target
        m = len(tets)
        self.n = n  # the packing base of vertex keys (> every vertex id)
        key = np.empty(4 * m, np.int64)  # face keys, in chunks of tets (their (c, 4, 3) sorted rows are big)
        for s in range(0, m, _optbuf.CHUNK):
            key[4 * s : 4 * (s + _optbuf.CHUNK)] = _pack3(tets[s : s + _optbuf.CHUNK, TET_FACES], n).reshape(-1)
        order = np.argsort(key, kind="stable")
        # face neighbours: equal keys next to each other in sorted order; in windows of the order (no sorted
        # copy of every key, no index arrays of every pair), the two writes in two passes as one would do them
        C = _optbuf.CHUNK
        nbr = np.full(4 * m, -1, np.int32 if m < 2**29 else np.int64)  # tet ids: int32 holds them
        for first in (True, False):
            for s in range(0, max(4 * m - 1, 0), C):
                o = order[s : s + C + 1]
                j = np.flatnonzero(np.diff(key[o]) == 0)
                if first:
                    nbr[o[j]] = o[j + 1] // 4
                else:
                    nbr[o[j + 1]] = o[j] // 4
        del order
        nbr = nbr.reshape(m, 4)
        prot = nbr < 0
        prot |= _member(key, prot_keys).reshape(m, 4)
        del key
        for s in range(0, m, C):  # faces between two regions
            nb = nbr[s : s + C]
            prot[s : s + C] |= (nb >= 0) & (reg[np.maximum(nb, 0)] != reg[s : s + C, None])
        self.nbr, self.prot = nbr, prot
        self.q = quality_of(pts, tets, target) if q is None else q


def _flip23(L: _Local, bad: np.ndarray):
    """2-3 candidates on the unprotected faces of the `bad` tets: (old tets (c, 2), new tets (c, 3, 4))."""
    t1, f = np.nonzero(~L.prot[bad])
    t1 = bad[t1]
    t2 = L.nbr[t1, f]
    tt = L.tets
    face = np.take_along_axis(tt[t1], TET_FACES[f], axis=1)  # outward from t1
    d = tt[t1, f]
    j = np.argmax(L.nbr[t2] == t1[:, None], axis=1)
    e = tt[t2, j]
    f0, f1, f2 = face.T
    new = np.stack([np.c_[f0, f1, d, e], np.c_[f1, f2, d, e], np.c_[f2, f0, d, e]], axis=1)
    return np.c_[t1, t2], new


#: candidate edges of one edge-removal batch (its arrays are (batch, triangles of the ring, 4))
EDGE_BATCH = 1 << 11


def _edge_removal(L: _Local, bad: np.ndarray):
    """Edge-removal candidates on the edges of the `bad` tets: yields (old tets (c, k), new tets (c, 2k-4, 4)).

    In batches (by ring size k, then :data:`EDGE_BATCH` edges at a time, in the
    order of the edges' keys), so that only the tets on the candidate edges are
    gathered and no array spans every edge of the tet set.
    """
    tt, n = L.tets, L.n
    m = len(tt)
    cand = np.unique(_edge_keys(tt[bad], n).reshape(-1))
    # every (tet, local edge) of the tet set on a candidate edge, in the order 6 * tet + edge
    flat = np.concatenate(
        [6 * s + np.flatnonzero(_member(_edge_keys(tt[s : s + _optbuf.CHUNK], n).reshape(-1), cand))
         for s in range(0, m, _optbuf.CHUNK)]
        or [np.zeros(0, np.int64)]
    )  # fmt: skip
    tet, e = flat // 6, flat % 6
    del flat
    a, b = tt[tet, _EDGES[e, 0]], tt[tet, _EDGES[e, 1]]
    lp, lq = _EDGES[e, 2], _EDGES[e, 3]
    del e
    sw = a > b
    a, b = np.where(sw, b, a), np.where(sw, a, b)
    lp, lq = np.where(sw, lq, lp), np.where(sw, lp, lq)  # swapping a, b flips the orientation: swap p, q
    del sw
    c, d = tt[tet, lp], tt[tet, lq]
    # protected faces around the edge: (a, b, q) is opposite p, (a, b, p) opposite q
    pr = L.prot[tet, lp] | L.prot[tet, lq]
    del lp, lq
    key = a.astype(np.int64) * n + b
    order = np.argsort(key, kind="stable")
    ks = key[order]
    del key
    s0 = np.searchsorted(ks, cand)
    cnt = np.searchsorted(ks, cand, side="right") - s0
    del ks
    for k in range(3, 8):
        sel = np.flatnonzero(cnt == k)
        for s in range(0, len(sel), EDGE_BATCH):
            occ = order[s0[sel[s : s + EDGE_BATCH]][:, None] + np.arange(k)]  # (ne, k)
            occ = occ[~pr[occ].any(axis=1)]
            if len(occ):
                got = _ring_triangulations(L, k, c[occ], d[occ], tet[occ], a[occ[:, 0]], b[occ[:, 0]])
                if got is not None:
                    yield got


def _ring_triangulations(L: _Local, k: int, C: np.ndarray, D: np.ndarray, T: np.ndarray, A: np.ndarray, B: np.ndarray):
    """The best triangulation of each edge's ring of k tets `T` (edge A-B, tet i spanning C[i] -> D[i]), or None."""
    rows = np.arange(len(T))
    ring = np.zeros((len(T), k), np.int64)
    ring[:, 0], ring[:, 1] = C[:, 0], D[:, 0]
    good = np.ones(len(T), bool)
    for s in range(1, k):
        hit = C == ring[:, s][:, None]
        good &= hit.sum(axis=1) == 1
        nxt = D[rows, np.argmax(hit, axis=1)]
        if s < k - 1:
            ring[:, s + 1] = nxt
        else:
            good &= nxt == ring[:, 0]
    rs = np.sort(ring, axis=1)
    good &= np.all(rs[:, 1:] != rs[:, :-1], axis=1)
    if not np.any(good):
        return None
    ring, T, A, B = ring[good], T[good], A[good], B[good]
    tri = _TRIS[k]  # (nt, k-2, 3)
    # distinct triangles (i < j < l) of the ring and their two tets: (vi, vj, vl, b) and (vi, vl, vj, a)
    uniq, inv = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    inv = inv.reshape(tri.shape[:2])
    V = ring[:, uniq]  # (ne, u, 3)
    up = np.concatenate([V, np.broadcast_to(B[:, None, None], V.shape[:2] + (1,))], axis=2)
    lo = np.concatenate([V[:, :, [0, 2, 1]], np.broadcast_to(A[:, None, None], V.shape[:2] + (1,))], axis=2)
    qu = quality_of(L.pts, up.reshape(-1, 4), L.target).reshape(V.shape[:2])
    ql = quality_of(L.pts, lo.reshape(-1, 4), L.target).reshape(V.shape[:2])
    qt = np.minimum(qu, ql)  # (ne, u)
    qtri = qt[:, inv].min(axis=2)  # (ne, nt)
    best = np.argmax(qtri, axis=1)
    tsel = inv[best]  # (ne, k-2)
    r2 = np.arange(len(ring))[:, None]
    return T, np.concatenate([up[r2, tsel], lo[r2, tsel]], axis=1)  # (ne, 2k-4, 4)


def _candidates(L: _Local, bad: np.ndarray):
    """The 2-3 flip candidates, then the edge-removal batches (a generator: no batch outlives its turn)."""
    yield _flip23(L, bad)
    yield from _edge_removal(L, bad)


def flip_pass(L: _Local, bad: np.ndarray, rng: np.random.Generator):
    """One pass of 2-3 flips and edge removals around the `bad` tets; an independent set of the improving ones.

    Returns the indices of the removed tets, the new tets (r, 4), their regions and the number of flips.
    """
    q = L.q
    oid, ot, gain, nid, nt = [], [], [], [], []
    base = 0
    # candidates batch by batch, only the improving ones kept (in the order of the batches)
    for o, nw in _candidates(L, bad):
        if len(o) == 0:
            continue
        qold = q[o].min(axis=1)
        qn = quality_of(L.pts, nw.reshape(-1, 4), L.target).reshape(nw.shape[:2]).min(axis=1)
        acc = qn > qold + _EPS
        o, nw, qn = o[acc], nw[acc], qn[acc]
        del qold, acc
        ids = base + np.arange(len(o))
        base += len(o)
        oid.append(np.repeat(ids, o.shape[1]))
        ot.append(o.reshape(-1))
        gain.append(qn)
        nid.append(np.repeat(ids, nw.shape[1]))
        nt.append(nw.reshape(-1, 4))
    if base == 0:
        return np.zeros(0, np.int64), np.zeros((0, 4), np.int64), np.zeros(0, L.reg.dtype), 0
    oid, ot, nid, nt = map(np.concatenate, (oid, ot, nid, nt))
    # a flip never crosses a protected face, so all its tets are in one region: that of its first old tet
    creg = np.zeros(base, L.reg.dtype)
    creg[oid] = L.reg[ot]
    # priority: the best resulting worst quality, random ties; a candidate wins where it is the best on all its tets
    prio = np.concatenate(gain) + 1e-7 * rng.random(base)
    tbest = np.full(len(L.tets), -np.inf)
    np.maximum.at(tbest, ot, prio[oid])
    lose = np.zeros(base, bool)
    lose[oid[tbest[ot] > prio[oid]]] = True
    win = ~lose
    return ot[win[oid]], nt[win[nid]], creg[nid[win[nid]]], int(win.sum())


def _circumcentres(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Circumcentres (m, 3) and squared circumradii (m,) of tets with corners ``p`` (m, 4, 3)."""
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    bc, ca, ab = cross(b, c), cross(c, a), cross(a, b)
    den = 2.0 * np.einsum("ij,ij->i", a, bc)
    num = (a * a).sum(1)[:, None] * bc + (b * b).sum(1)[:, None] * ca + (c * c).sum(1)[:, None] * ab
    off = num / np.where(np.abs(den) > 1e-300, den, 1e-300)[:, None]
    return p[:, 0] + off, (off * off).sum(1)


def _cavity(L: _Local, t: int, x: np.ndarray, cc: np.ndarray, r2: np.ndarray, used: np.ndarray, cap: int):
    """Tets whose circumsphere holds `x`, grown from `t` across unprotected faces (Bowyer-Watson); None if > cap."""
    cav, stack, seen = [t], [t], {t}
    while stack:
        u = stack.pop()
        for f in range(4):
            if L.prot[u, f]:
                continue
            w = int(L.nbr[u, f])
            if w in seen:
                continue
            seen.add(w)
            dd = x - cc[w]
            if not used[w] and float(dd @ dd) < r2[w] * (1 - 1e-9):
                cav.append(w)
                stack.append(w)
                if len(cav) > cap:
                    return None
    return np.array(cav)


def _star_quality(fp: np.ndarray, xs: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """(c,) worst quality of the star of each point `xs` (c, 3) on the faces `fp` (f, 3, 3)."""
    if _optkernels.ENABLED:
        return _optkernels.star_quality(fp, xs, target)
    P = np.concatenate(
        [
            np.broadcast_to(fp[None], (len(xs),) + fp.shape),
            np.broadcast_to(xs[:, None, None, :], (len(xs), len(fp), 1, 3)),
        ],
        axis=2,
    )
    return tet_quality(P.reshape(-1, 4, 3), target).reshape(len(xs), len(fp)).min(axis=1)


def _best_point(fp: np.ndarray, seed: np.ndarray, mid: np.ndarray, target, rng) -> tuple[float, np.ndarray]:
    """The best apex for the cavity faces `fp`: blends of seed, centroid and mean ideal apex, then a pattern search.

    Compiled in one call when numba is there (:func:`tetpipe._optkernels.best_point`: the same
    random directions, drawn here, and the same arithmetic).
    """
    if _optkernels.ENABLED and len(fp) <= _optkernels.BEST_POINT_MAX_FACES:
        return _optkernels.best_point(fp, seed, mid, rng.normal(size=(4, 16, 3)), target)
    return _best_point_numpy(fp, seed, mid, target, rng)


def _best_point_numpy(fp: np.ndarray, seed: np.ndarray, mid: np.ndarray, target, rng) -> tuple[float, np.ndarray]:
    """:func:`_best_point` in numpy (the compiled one's reference)."""
    cen = fp.mean(axis=1)
    nrm = cross(fp[:, 1] - fp[:, 0], fp[:, 2] - fp[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    el = np.linalg.norm(fp - fp[:, [1, 2, 0]], axis=2).mean(axis=1)
    ideal = (cen + nrm * (np.sqrt(2.0 / 3.0) * el)[:, None]).mean(axis=0)
    al = np.array([0.0, 0.25, 0.5, 0.75, 1.0])[:, None]
    cands = np.concatenate([seed + al * (ideal - seed), mid + al[1:] * (ideal - mid)])
    qc = _star_quality(fp, cands, target)
    k = int(np.argmax(qc))
    best_q, best_x = float(qc[k]), cands[k]
    h = float(el.mean())
    for step in (0.2, 0.1, 0.05, 0.02):
        dirs = rng.normal(size=(16, 3))
        xs = best_x + step * h * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        qc = _star_quality(fp, xs, target)
        k = int(np.argmax(qc))
        if qc[k] > best_q:
            best_q, best_x = float(qc[k]), xs[k]
    return best_q, best_x


def insert_pass(
    L: _Local, targets: np.ndarray, max_cavity: int = 64, max_new: int = 1 << 30, seed: int = 0, fixed=None
):
    """Insert one interior point in each of the `targets` tets where it raises the local worst quality.

    For each target, its centroid and its circumcentre (and, when all its
    corners are `fixed`, the midpoints of its edges) seed Bowyer-Watson cavities;
    the target with one and with two layers of face neighbours are two more; the star of the best point found for each
    (:func:`_best_point`) replaces the cavity when its worst tet beats the
    cavity's worst.  Returns the removed tets, the new tets (referring to new
    points ``len(L.pts) + i``), their regions, the new points (i, 3).
    """
    tt, pts, q = L.tets, L.pts, L.q
    rng = np.random.default_rng(seed)
    cc, r2 = np.empty((len(tt), 3)), np.empty(len(tt))
    for s in range(0, len(tt), _optbuf.CHUNK):  # in chunks: the (m, 4, 3) corners of a big tet set are many
        cc[s : s + _optbuf.CHUNK], r2[s : s + _optbuf.CHUNK] = _circumcentres(pts[tt[s : s + _optbuf.CHUNK]])
    used = np.zeros(len(tt), bool)
    if _optkernels.ENABLED:
        cavity = _optkernels.Cavities(L.prot, L.nbr, cc, r2, used)
    else:

        def cavity(t: int, x: np.ndarray, cap: int) -> np.ndarray | None:
            return _cavity(L, t, x, cc, r2, used, cap)

    rem, new, newp = [], [], []
    for t in targets.tolist():
        if used[t] or len(newp) >= max_new:
            continue
        found = None
        corners = pts[tt[t]]
        seeds = [corners.mean(axis=0), cc[t]]
        if fixed is not None and fixed[tt[t]].all():  # a sliver no smoothing can reach: the edge midpoints too
            seeds += list(0.5 * (corners[_EDGES[:, 0]] + corners[_EDGES[:, 1]]))
        # Bowyer-Watson cavities of the seeds, then the tet with its face neighbours (one and two layers): a flat
        # tet's circumsphere is meaningless, its neighbours are the cavity an off-plane point can see
        cavs = [cavity(t, x0, max_cavity) for x0 in seeds]
        ring = np.array([t])
        for _ in range(2):
            ring = np.unique(np.r_[ring, L.nbr[ring][~L.prot[ring]]])
            cavs.append(ring if len(ring) <= max_cavity and not used[ring].any() else None)
        for cav in cavs:
            if cav is None:
                continue
            inside = np.isin(L.nbr[cav], cav) & ~L.prot[cav]
            ci, cf = np.nonzero(~inside)
            face = np.take_along_axis(tt[cav[ci]], TET_FACES[cf], axis=1)[:, [0, 2, 1]]  # apex on the positive side
            qb, xb = _best_point(
                pts[face], pts[tt[t]].mean(axis=0), pts[np.unique(tt[cav])].mean(axis=0), L.target, rng
            )
            gain = qb - q[cav].min()
            if gain > _EPS and (found is None or gain > found[0]):
                found = (gain, cav, face, xb)
        if found is None:
            continue
        _, cav, face, xb = found
        used[cav] = True
        rem.append(cav)
        new.append(np.c_[face, np.full(len(face), len(pts) + len(newp))])
        newp.append(xb)
    if not rem:
        return np.zeros(0, np.int64), np.zeros((0, 4), np.int64), np.zeros(0, L.reg.dtype), np.zeros((0, 3))
    reg = np.concatenate([np.full(len(x), L.reg[c[0]]) for x, c in zip(new, rem)]).astype(L.reg.dtype)
    return np.concatenate(rem), np.concatenate(new), reg, np.array(newp)


def improve_topology(
    points: np.ndarray,
    tets: np.ndarray,
    regions: np.ndarray,
    faces: np.ndarray,
    target: tuple[float, float],
    *,
    passes: int = 20,
    insert: bool = True,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, int]]:
    """Flips and insertions around the tets below `target`; returns points, tets, regions, faces, counts.

    Only the tets sharing a vertex with a bad tet are taken out and changed; the
    faces in `faces`, region interfaces and the outer faces of that submesh are
    never removed.  Points no tet uses any more (interior points swallowed by an
    insertion cavity) are dropped.
    """
    out = improve_topology_q(points, tets, regions, faces, target, passes=passes, insert=insert, seed=seed)
    return out[:5]


def improve_topology_q(
    points: np.ndarray,
    tets: np.ndarray,
    regions: np.ndarray,
    faces: np.ndarray,
    target: tuple[float, float],
    *,
    q: np.ndarray | None = None,
    passes: int = 20,
    insert: bool = True,
    seed: int = 0,
    keep_points: bool = False,
    memo: _optstuck.InsertMemo | None = None,
    inplace: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, int], np.ndarray]:
    """:func:`improve_topology` that takes the tets' quality `q` (if known) and returns that of its output last.

    The qualities of the tets it does not change are carried over, so a caller
    running rounds pays for the whole mesh once.  With `keep_points`, points no
    tet uses any more stay (the caller drops them), so point ids stay valid.
    With a `memo` (:class:`tetpipe._optstuck.InsertMemo`, point ids those of
    `points`, so with `keep_points`): the vertices of every new tet are stamped,
    targets that failed with the same neighbourhood before and tets forced by a
    boundary wedge (:func:`tetpipe._optstuck.forced`) are not insertion targets,
    and the targets that fail are remembered; ``stats["forced"]`` counts the latter tets.
    With `inplace`, `points`, `tets`, `regions` and `q` are the caller's scratch
    arrays: they are overwritten and the returned arrays may share their memory
    (:func:`tetpipe._optbuf.splice`; the values are the same either way).
    """
    rng = np.random.default_rng(seed)
    if q is None:
        q = quality_of(points, tets, target)
    bad = q < 1.0
    stats = {"flips": 0, "inserted": 0, "removed_points": 0}
    if not np.any(bad):
        return points, tets, regions, faces, stats, q
    vbad = np.zeros(len(points), bool)
    vbad[tets[bad].reshape(-1)] = True
    insub = vbad[tets].any(axis=1)
    sub = np.flatnonzero(insub)
    del vbad
    gids, lt, lf = _optbuf.part_ids(tets[sub], faces, len(points), np.int32)  # local ids < 2**21 (n_cap below)
    lpts = points[gids]
    lreg = regions[sub]
    lq = q[sub]
    del sub
    n_cap = len(gids) + min(len(lt), 200_000)  # room for the inserted points in the packed keys
    if n_cap >= 2_097_152:
        raise ValueError("the submesh of the bad tets has too many vertices for the packed face keys")
    prot_keys = np.unique(_pack3(lf, n_cap))
    fixed = np.zeros(len(gids), bool)
    fixed[lf.reshape(-1)] = True
    n_old = len(gids)

    def local() -> tuple[_Local, np.ndarray]:
        """The tets sharing a vertex with a bad one (their outer faces protected), and their indices in `lt`."""
        vb = np.zeros(len(lpts), bool)
        vb[lt[lq < 1.0].reshape(-1)] = True
        act = np.flatnonzero(vb[lt].any(axis=1))
        if len(act) == len(lt):  # all of them (the first pass): no copies; `apply` comes after the last use
            return _Local(lpts, lt, lreg, prot_keys, target, n_cap, lq), act
        return _Local(lpts, lt[act], lreg[act], prot_keys, target, n_cap, lq[act]), act

    def apply(rem: np.ndarray, add: np.ndarray, reg_of: np.ndarray) -> None:
        nonlocal lt, lreg, lq
        keep = np.ones(len(lt), bool)
        keep[rem] = False
        lt = _optbuf.splice(lt, keep, add, True)
        lreg = _optbuf.splice(lreg, keep, reg_of, True)
        lq = _optbuf.splice(lq, keep, quality_of(lpts, add, target), True)
        if memo is not None:
            memo.touch(glob_of(add))

    def glob_of(local_ids: np.ndarray) -> np.ndarray:
        """Point ids of `points` (the inserted points numbered after them, as in the splice below)."""
        ids = np.asarray(local_ids, np.int64)
        return np.where(ids < n_old, gids[np.minimum(ids, n_old - 1)], len(points) + ids - n_old)

    def flips() -> int:
        done = 0
        for _ in range(passes):
            L, act = local()
            lbad = np.flatnonzero(L.q < 1.0)
            if len(lbad) == 0:
                break
            t0 = time.perf_counter()
            rem, add, nreg, k = flip_pass(L, lbad, rng)
            log.debug(
                "flip pass: %d tets near %d bad, %d flips, %.2f s", len(act), len(lbad), k, time.perf_counter() - t0
            )
            if k == 0:
                break
            apply(act[rem], add, nreg)
            done += k
        return done

    stats["flips"] += flips()
    if insert:
        L, act = local()
        # slivers with all corners on the boundary first (no smoothing can move them), then the other bad tets
        tg = np.flatnonzero(L.q < 1.0)
        tg = tg[np.lexsort((L.q[tg], ~fixed[L.tets[tg]].all(axis=1)))]
        if memo is not None and len(tg):
            fz, _ = _optstuck.forced(lpts, L.tets, L.reg, fixed, tg, target[0], lf)
            stats["forced"] = int(fz.sum())
            tg = tg[~fz & ~memo.unchanged(tg, L.tets, glob_of(L.tets), len(lpts))]
        t0 = time.perf_counter()
        rem, add, reg_new, newp = insert_pass(L, tg, max_new=n_cap - len(lpts), seed=seed, fixed=fixed)
        log.debug("insertion: %d targets, %d points, %.2f s", len(tg), len(newp), time.perf_counter() - t0)
        if memo is not None and len(tg):
            hit = np.zeros(len(L.tets), bool)
            hit[rem] = True
            memo.fail(glob_of(L.tets[tg[~hit[tg]]]))
        if len(newp):
            lpts = np.concatenate([lpts, newp])
            fixed = np.r_[fixed, np.zeros(len(newp), bool)]
            apply(act[rem], add, reg_new)
            stats["inserted"] += len(newp)
            stats["flips"] += flips()
    if stats["flips"] == 0 and stats["inserted"] == 0:  # nothing changed: no whole-mesh copies
        return points, tets, regions, faces, stats, q
    # splice back: the submesh's tets replace those taken out, the inserted points go at the end
    gids = np.r_[gids, len(points) + np.arange(len(lpts) - n_old)]
    if inplace:
        pts = points if len(lpts) == n_old else _optbuf.append(points, lpts[n_old:], True)
    else:
        pts = np.concatenate([points, lpts[n_old:]])
    keep = ~insub
    del insub
    tets_out = _optbuf.splice(tets, keep, lt, inplace, ren=gids)
    reg_out = _optbuf.splice(regions, keep, lreg.astype(regions.dtype), inplace)
    q_out = _optbuf.splice(q, keep, lq, inplace)
    used = np.zeros(len(pts), bool)
    used[tets_out.reshape(-1)] = True
    faces_out = faces
    if not keep_points and not np.all(used):
        ren = np.cumsum(used) - 1
        pts, faces_out = pts[used], ren[faces]
        tets_out = _optbuf.remap(ren, tets_out, True)  # tets_out is this function's own here
    stats["removed_points"] = 0 if keep_points else int((~used).sum())
    return pts, tets_out, reg_out.astype(regions.dtype, copy=False), faces_out, stats, q_out


def search_smooth(
    points: np.ndarray,
    tets: np.ndarray,
    fixed: np.ndarray,
    target: tuple[float, float],
    *,
    sweeps: int = 20,
    seed: int = 0,
) -> tuple[np.ndarray, int]:
    """Move free vertices of bad tets to maximize the worst quality of their star (vectorized pattern search).

    Each sweep takes an independent set (no two in one tet) of the free vertices
    of the tets below `target` and tries, for each, the current point moved by
    three step lengths (fractions of the star's mean edge length) along twelve
    random directions and towards the mean ideal apex of its star; the best
    position is kept when it raises the star's worst tet.  Unlike
    :func:`tetpipe.optimization.smooth` a good tet may get worse, never below the
    star's new worst.  Returns the new points and the number of moves.
    """
    pts = points.copy()
    rng = np.random.default_rng(seed)
    stars = Stars(tets, len(pts))
    q = quality_of(pts, tets, target)
    steps = np.array([0.3, 0.1, 0.03])
    moves = 0
    for _ in range(int(sweeps)):
        sel = stars.independent_bad(q, fixed, rng)
        if len(sel) == 0:
            break
        g = stars.geometry(pts, sel)
        cnt, starts, owner, st, loc, P, el = (g[k] for k in ("cnt", "starts", "owner", "st", "loc", "P", "el"))
        x = pts[sel]
        ideal = np.add.reduceat(g["ideal"], starts, axis=0) / cnt[:, None]
        h = np.add.reduceat(el, starts) / cnt
        dirs = rng.normal(size=(12, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        offs = [(s * h)[:, None] * d for s in steps for d in dirs]
        offs += [al * (ideal - x) for al in (1.0, 0.5, 0.25)]
        cur = np.minimum.reduceat(q[st], starts)
        best_q, best_x = cur.copy(), x.copy()
        for off in offs:
            xn = x + off
            Pn = P.copy()
            Pn[np.arange(len(st)), loc] = xn[owner]
            qn = np.minimum.reduceat(tet_quality(Pn, target), starts)
            better = qn > best_q
            best_q[better] = qn[better]
            best_x[better] = xn[better]
        moved = best_q > cur + _EPS
        if not np.any(moved):
            continue
        moves += int(moved.sum())
        pts[sel[moved]] = best_x[moved]
        touched = np.unique(st[moved[owner]])
        q[touched] = quality_of(pts, tets[touched], target)
    return pts, moves


class Stars:
    """Vertex -> (tet, corner) incidence of a tet array, for the smoothers."""

    def __init__(self, tets: np.ndarray, n: int) -> None:
        self.tets = tets
        flat = tets.reshape(-1)
        self.order = np.argsort(flat, kind="stable")
        self.start = np.searchsorted(flat[self.order], np.arange(n + 1))

    def entries(self, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Star sizes (v,) and the flat entries ``4 * tet + corner`` of the stars of `verts`, star after star."""
        cnt = self.start[verts + 1] - self.start[verts]
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        return cnt, self.order[np.repeat(self.start[verts], cnt) + off]

    def geometry(self, pts: np.ndarray, verts: np.ndarray) -> dict[str, np.ndarray]:
        """What both smoothers need of the stars of `verts` (every vertex has a non-empty star).

        Per star entry: ``st`` (tet), ``loc`` (the vertex's corner in it), ``P`` (the tet's
        corners), ``cen`` (centroid of the opposite face), ``el`` (its mean edge length),
        ``ideal`` (the apex making a regular tet over that face); per vertex: ``cnt``,
        ``starts`` (offsets for ``reduceat``), ``owner`` (the vertex of each entry).
        """
        cnt, ent = self.entries(verts)
        st, loc = ent // 4, ent % 4
        P = pts[self.tets[st]]  # (e, 4, 3)
        a = np.take_along_axis(P, TET_FACES[loc][:, :, None], axis=1)
        cen = a.mean(axis=1)
        nrm = cross(a[:, 2] - a[:, 0], a[:, 1] - a[:, 0])  # towards the vertex (TET_FACES is outward)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        el = np.linalg.norm(a - a[:, [1, 2, 0]], axis=2).mean(axis=1)
        return {
            "cnt": cnt,
            "starts": np.r_[0, np.cumsum(cnt)[:-1]],
            "owner": np.repeat(np.arange(len(verts)), cnt),
            "st": st,
            "loc": loc,
            "P": P,
            "cen": cen,
            "el": el,
            "ideal": cen + nrm * (np.sqrt(2.0 / 3.0) * el)[:, None],
        }

    def independent_bad(self, q: np.ndarray, fixed: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Free vertices of the tets with ``q < 1``, no two in one tet (random priorities)."""
        cand = np.unique(self.tets[q < 1.0].reshape(-1))
        cand = cand[~fixed[cand]]
        if len(cand) == 0:
            return cand
        prio = rng.random(len(cand))
        cnt, ent = self.entries(cand)
        tmax = np.full(len(self.tets), -1.0)
        np.maximum.at(tmax, ent // 4, np.repeat(prio, cnt))
        # a candidate is selected when it has the top priority in every tet of its star
        ok = np.minimum.reduceat(tmax[ent // 4] <= np.repeat(prio, cnt), np.r_[0, np.cumsum(cnt)[:-1]])
        return cand[ok.astype(bool)]
