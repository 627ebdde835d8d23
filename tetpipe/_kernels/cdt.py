"""Constrained Delaunay triangulation of planar loops, and Delaunay refinement inside them.

:func:`triangulate_loops` triangulates the region that oriented 2-D loops enclose
(positive winding number: outer loops counter-clockwise, holes clockwise) with the
loops' edges as constraints and no new point: the constrained Delaunay
triangulation (CDT), which maximizes the smallest angle over all triangulations of
those points with those edges.  Unlike ear clipping it makes no fan of slivers
along a long side.  With ``min_angle`` it then refines: the circumcentre of a
triangle with an angle below ``min_angle`` is inserted (Chew/Ruppert), except where
that centre lies outside the region or inside the diametral circle of a constraint
edge (which would need a point *on* the boundary: the boundary is never split,
so the caller can keep neighbouring faces conforming).  Triangles whose small
angle sits between two constraint edges at a corner below ``min_angle`` cannot
be improved and are left.

Construction: Qhull's Delaunay triangulation (scipy), points Qhull left out
inserted one by one, each missing constraint recovered by flipping the edges it
crosses (S. W. Sloan, "A fast algorithm for generating constrained Delaunay
triangulations", Computers & Structures 47, 1993), then Lawson flips of the
unconstrained edges.  Orientation signs are exact (:func:`.predicates.orient2d`).
"""

from __future__ import annotations

import math

import numpy as np

from .._typing import FloatArray, IntArray
from .predicates import orient2d

__all__ = ["triangulate_loops"]

#: Shewchuk's a-priori bound for orient2d (as in :mod:`.predicates`)
_O2D_BOUND = (3.0 + 16.0 * 2.0**-53) * 2.0**-53


def _orient(p: FloatArray, a: int, b: int, c: int) -> int:
    """Exact orientation sign of a, b, c: the floating-point value when Shewchuk's bound
    decides it, else :func:`.predicates.orient2d`'s exact fallback."""
    (ax, ay), (bx, by), (cx, cy) = p[a].tolist(), p[b].tolist(), p[c].tolist()
    lhs = (ax - cx) * (by - cy)
    rhs = (ay - cy) * (bx - cx)
    det = lhs - rhs
    if abs(det) > _O2D_BOUND * (abs(lhs) + abs(rhs)):
        return 1 if det > 0 else -1
    return int(orient2d(p[a], p[b], p[c])[0])


def _incircle(p: FloatArray, a: int, b: int, c: int, d: int) -> float:
    """> 0 when d is inside the circle through the counter-clockwise a, b, c (floating point)."""
    (dx, dy) = p[d].tolist()
    (ax, ay), (bx, by), (cx, cy) = ((x - dx, y - dy) for x, y in (p[a].tolist(), p[b].tolist(), p[c].tolist()))
    return (
        (ax * ax + ay * ay) * (bx * cy - cx * by)
        - (bx * bx + by * by) * (ax * cy - cx * ay)
        + (cx * cx + cy * cy) * (ax * by - bx * ay)
    )


def _tri_angles(p: FloatArray, tr: list[int]) -> list[float]:
    """The three angles (degrees) of one triangle, at tr[0], tr[1], tr[2]."""
    q = [p[i].tolist() for i in tr]
    out = []
    for k in range(3):
        (x0, y0), (x1, y1), (x2, y2) = q[k], q[(k + 1) % 3], q[(k + 2) % 3]
        ux, uy, vx, vy = x1 - x0, y1 - y0, x2 - x0, y2 - y0
        out.append(math.degrees(math.atan2(abs(ux * vy - uy * vx), ux * vx + uy * vy)))
    return out


class _Mesh:
    """Triangles (counter-clockwise id triples) with an edge -> triangles map."""

    def __init__(self, pts: FloatArray, tris: IntArray) -> None:
        self.p = pts
        self.t: list[list[int] | None] = []
        self.e: dict[tuple[int, int], set[int]] = {}
        self.fixed: set[tuple[int, int]] = set()
        self.inside: dict[int, bool] = {}
        self.born: list[int] = []  # triangles added since the caller last cleared it
        for tr in tris.tolist():
            self.add(tr)

    @staticmethod
    def key(a: int, b: int) -> tuple[int, int]:
        return (a, b) if a < b else (b, a)

    def add(self, tr: list[int], inside: bool = True) -> int:
        i = len(self.t)
        self.t.append(tr)
        self.inside[i] = inside
        self.born.append(i)
        for k in range(3):
            self.e.setdefault(self.key(tr[k], tr[(k + 1) % 3]), set()).add(i)
        return i

    def remove(self, i: int) -> bool:
        tr = self.t[i]
        assert tr is not None
        for k in range(3):
            s = self.e[self.key(tr[k], tr[(k + 1) % 3])]
            s.discard(i)
            if not s:
                del self.e[self.key(tr[k], tr[(k + 1) % 3])]
        self.t[i] = None
        return self.inside.pop(i)

    def quad(self, a: int, b: int) -> tuple[int, int, int, int, int, int] | None:
        """For the edge a-b between two triangles: (t1, t2, c, d, e, f) with t1 = (c, d, e), t2 = (d, c, f)."""
        ts = self.e.get(self.key(a, b), set())
        if len(ts) != 2:
            return None
        t1, t2 = ts
        tr1, tr2 = self.t[t1], self.t[t2]
        assert tr1 is not None and tr2 is not None
        k = tr1.index(a)
        if tr1[(k + 1) % 3] == b:
            c, d = a, b
        else:
            c, d = b, a
            k = tr1.index(c)
        e = tr1[(k + 2) % 3]
        f = next(v for v in tr2 if v != c and v != d)
        return t1, t2, c, d, e, f

    def flip(self, a: int, b: int) -> tuple[int, int] | None:
        """Flip edge a-b if its quad is strictly convex; the new edge, else None."""
        q = self.quad(a, b)
        if q is None:
            return None
        t1, t2, c, d, e, f = q
        if _orient(self.p, e, c, f) <= 0 or _orient(self.p, f, d, e) <= 0:
            return None
        fl = self.remove(t1)
        self.remove(t2)  # an unconstrained edge: both sides in or both out
        self.add([e, c, f], fl)
        self.add([f, d, e], fl)
        return (e, f)

    def legalize(self, stack: list[tuple[int, int]]) -> None:
        """Lawson flips of unconstrained edges that fail the (floating-point) incircle test."""
        guard = 0
        while stack and guard < 100_000:
            guard += 1
            a, b = stack.pop()
            if self.key(a, b) in self.fixed:
                continue
            q = self.quad(a, b)
            if q is None:
                continue
            _, _, c, d, e, f = q
            xs, ys = zip(*(self.p[i].tolist() for i in (c, d, e, f)))
            scale = max(max(xs) - min(xs), max(ys) - min(ys)) ** 4
            if _incircle(self.p, c, d, e, f) > 1e-12 * scale and self.flip(c, d) is not None:
                stack.extend([(e, c), (c, f), (f, d), (d, e)])

    def insert(self, v: int, near: int = -1) -> bool:
        """Insert point v (already in ``p``) into the triangle or edge holding it (walk from `near`)."""
        loc = self.walk(v, near) if near >= 0 else None
        if loc is None:
            loc = self.locate(v)
        if loc is None:
            return False
        i, where = loc
        tr = self.t[i]
        assert tr is not None
        if where < 0:  # strictly inside triangle i
            fl = self.remove(i)
            a, b, c = tr
            for x, y in ((a, b), (b, c), (c, a)):
                self.add([x, y, v], fl)
            self.legalize([(a, b), (b, c), (c, a)])
            return True
        a, b = tr[where], tr[(where + 1) % 3]
        if self.key(a, b) in self.fixed:
            return False  # never split a constraint here (see split_edge)
        self.split_edge(a, b, v)
        return True

    def split_edge(self, a: int, b: int, v: int) -> None:
        """Put point v (on edge a-b) into the edge, splitting its one or two triangles."""
        ts = list(self.e[self.key(a, b)])
        outer = []
        for j in ts:
            tj = self.t[j]
            assert tj is not None
            k = tj.index(a)
            if tj[(k + 1) % 3] == b:
                x, y = a, b
            else:
                x, y = b, a
            z = next(w for w in tj if w != a and w != b)
            fl = self.remove(j)
            self.add([x, v, z], fl)
            self.add([v, y, z], fl)
            outer += [(y, z), (z, x)]
        self.legalize(outer)

    def walk(self, v: int, i: int) -> tuple[int, int] | None:
        """Like :meth:`locate`, walking from triangle i across the edges that face v."""
        p = self.p
        for _ in range(10_000):
            tr = self.t[i]
            if tr is None:
                return None
            s = [_orient(p, tr[k], tr[(k + 1) % 3], v) for k in range(3)]
            neg = [k for k in range(3) if s[k] < 0]
            if not neg:
                zero = [k for k in range(3) if s[k] == 0]
                if len(zero) > 1:
                    return None
                return (i, zero[0]) if zero else (i, -1)
            k = neg[0]
            nb = self.e[self.key(tr[k], tr[(k + 1) % 3])] - {i}
            if not nb:
                return None
            i = next(iter(nb))
        return None

    def locate(self, v: int) -> tuple[int, int] | None:
        """(triangle, -1) holding v strictly inside, (triangle, k) with v on its side k, or None."""
        p = self.p
        live = [i for i, tr in enumerate(self.t) if tr is not None]
        T = np.array([self.t[i] for i in live])
        q = np.broadcast_to(p[v], (len(T), 2))
        s = [orient2d(p[T[:, k]], p[T[:, (k + 1) % 3]], q) for k in range(3)]
        s = np.stack(s, axis=1)
        ok = np.all(s >= 0, axis=1)
        hit = np.flatnonzero(ok)
        if len(hit) == 0:
            return None
        j = hit[0]
        zero = np.flatnonzero(s[j] == 0)
        if len(zero) == 0:
            return live[j], -1
        if len(zero) > 1:
            return None  # on a vertex
        return live[j], int(zero[0])

    def recover(self, a: int, b: int) -> bool:
        """Make a-b an edge (Sloan's flips); False if a point lies on it or recovery fails."""
        if self.key(a, b) in self.e:
            self.fixed.add(self.key(a, b))
            return True
        p = self.p
        crossing: list[tuple[int, int]] = []
        for (x, y), ts in self.e.items():
            if x in (a, b) or y in (a, b) or len(ts) != 2:
                continue
            s1, s2 = _orient(p, a, b, x), _orient(p, a, b, y)
            if s1 * s2 < 0 and _orient(p, x, y, a) * _orient(p, x, y, b) < 0:
                crossing.append((x, y))
            elif (s1 == 0 or s2 == 0) and _orient(p, x, y, a) * _orient(p, x, y, b) <= 0:
                on = x if s1 == 0 else y
                if np.dot(p[on] - p[a], p[on] - p[b]) < 0:
                    return False  # a point on the constraint
        new: list[tuple[int, int]] = []
        guard = 0
        while crossing:
            guard += 1
            if guard > 50 * (len(crossing) + 10) ** 2:
                return False
            x, y = crossing.pop(0)
            got = self.flip(x, y)
            if got is None:
                crossing.append((x, y))
                continue
            e, f = got
            if e in (a, b) or f in (a, b):
                new.append(got)
                continue
            if _orient(p, a, b, e) * _orient(p, a, b, f) < 0 and _orient(p, e, f, a) * _orient(p, e, f, b) < 0:
                crossing.append(got)
            else:
                new.append(got)
        if self.key(a, b) not in self.e:
            return False
        self.fixed.add(self.key(a, b))
        self.legalize([x for x in new if self.key(*x) != self.key(a, b)])
        return True

    def triangles_ids(self) -> list[int]:
        return [i for i, tr in enumerate(self.t) if tr is not None]


def _winding(q: FloatArray, loops: list[FloatArray]) -> IntArray:
    """Winding number of points q (m, 2) about the oriented closed loops (crossings of rightward rays)."""
    a = np.concatenate(loops)
    b = np.concatenate([np.roll(lp, -1, axis=0) for lp in loops])
    w = np.zeros(len(q), np.int64)
    step = max(1, 2_000_000 // max(len(a), 1))
    for s in range(0, len(q), step):
        x, y = q[s : s + step, :1], q[s : s + step, 1:]
        up = (a[:, 1] <= y) & (b[:, 1] > y)
        down = (a[:, 1] > y) & (b[:, 1] <= y)
        side = (b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (x - a[:, 0]) * (b[:, 1] - a[:, 1])
        w[s : s + step] = (up & (side > 0)).sum(1) - (down & (side < 0)).sum(1)
    return w


def _classify(M: _Mesh, loops: list[FloatArray]) -> None:
    """Inside flags by region: triangles joined across unconstrained edges share one; a region
    reaching the hull through an unconstrained edge is outside, the others take the winding
    number of their largest triangle's centroid (a sliver along a loop, between two of its
    nearly collinear sides, goes with the region beyond its third edge)."""
    tt = M.triangles_ids()
    region = {i: -1 for i in tt}
    out_regions, reps = set(), []
    for s in tt:
        if region[s] >= 0:
            continue
        r = len(reps)
        region[s] = r
        stack, members = [s], []
        while stack:
            i = stack.pop()
            members.append(i)
            tr = M.t[i]
            assert tr is not None
            for k in range(3):
                key = M.key(tr[k], tr[(k + 1) % 3])
                if key in M.fixed:
                    continue
                nb = M.e[key] - {i}
                if not nb:
                    out_regions.add(r)
                for j in nb:
                    if region[j] < 0:
                        region[j] = r
                        stack.append(j)
        T = np.array([M.t[i] for i in members], np.int64)
        P = M.p[T]
        ar = np.abs(
            (P[:, 1, 0] - P[:, 0, 0]) * (P[:, 2, 1] - P[:, 0, 1])
            - (P[:, 1, 1] - P[:, 0, 1]) * (P[:, 2, 0] - P[:, 0, 0])
        )
        reps.append(P[int(np.argmax(ar))].mean(axis=0))
    win = _winding(np.array(reps).reshape(-1, 2), loops) > 0
    for i in tt:
        M.inside[i] = bool(win[region[i]]) and region[i] not in out_regions


def _angles(p: FloatArray, T: IntArray) -> FloatArray:
    """(t, 3) angles (degrees) at each corner."""
    a, b, c = p[T[:, 0]], p[T[:, 1]], p[T[:, 2]]
    out = []
    for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
        u, v = y - x, z - x
        cr = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        out.append(np.degrees(np.arctan2(np.abs(cr), np.einsum("ij,ij->i", u, v))))
    return np.stack(out, axis=1)


def _circumcentre(p: FloatArray, tr: list[int]) -> FloatArray:
    a, b, c = p[tr[0]], p[tr[1]], p[tr[2]]
    b, c = b - a, c - a
    d = 2.0 * (b[0] * c[1] - b[1] * c[0])
    bb, cc = b @ b, c @ c
    return a + np.array([(c[1] * bb - b[1] * cc) / d, (b[0] * cc - c[0] * bb) / d])


def triangulate_loops(
    loops: list[FloatArray],
    *,
    min_angle: float = 0.0,
    max_points: int = 0,
    split_sides: bool = False,
    min_length: float = 0.0,
) -> tuple[FloatArray, IntArray, IntArray, FloatArray] | None:
    """Constrained Delaunay triangulation of the region inside oriented loops, optionally refined.

    Parameters
    ----------
    loops : list of (k, 2) float64
        Closed loops (first vertex not repeated); outer ones counter-clockwise,
        holes clockwise.  Vertices are numbered loop after loop; loop edge ``j``
        runs from vertex ``j`` to the next one of its loop.
    min_angle : float
        With ``> 0``, insert points until no triangle has an angle below it,
        except where a small corner between two sides prevents it, or the points
        would come closer than `min_length`.
    max_points : int
        Most points to add (default: 20 x the loop vertices).
    split_sides : bool
        Allow points on the loop edges (Ruppert: a side whose diametral circle
        holds a vertex, or would hold a centre to insert, is split at the middle
        of its piece).  Off: only interior points (the sides stay as they are).
    min_length : float
        No side piece is split below this length (in the loops' units).

    Returns
    -------
    (points, triangles, side, t) or None
        ``points`` starts with the loop vertices, in order; ``triangles`` are
        counter-clockwise ids; for every added point, the loop edge it lies on
        (``side``, -1 inside) and its parameter ``t`` along it (0 at the edge's
        first vertex; halves, quarters, ...: the same on every face sharing the
        edge).  None when a loop edge cannot be recovered (a vertex lies on
        another loop's edge) or the input is degenerate.
    """
    import heapq

    from scipy.spatial import Delaunay, QhullError

    loops = [np.asarray(lp, np.float64).reshape(-1, 2) for lp in loops]
    loops = [lp for lp in loops if len(lp)]
    if not loops:
        return None
    pts = np.concatenate(loops)
    n = len(pts)
    if n < 3 or len(np.unique(pts, axis=0)) < n:
        return None
    # work in a normalized frame (the incircle test and the refinement scale with it)
    lo = pts.min(axis=0)
    scale = float(np.ptp(pts, axis=0).max()) or 1.0
    cap = max_points if max_points > 0 else 20 * n
    p = np.zeros((n + cap, 2))
    p[:n] = (pts - lo) / scale
    try:
        dt = Delaunay(p[:n])
    except QhullError:
        return None
    T = np.asarray(dt.simplices, np.int64)
    flip = orient2d(p[T[:, 0]], p[T[:, 1]], p[T[:, 2]]) < 0
    T[flip] = T[flip][:, ::-1]
    T = T[orient2d(p[T[:, 0]], p[T[:, 1]], p[T[:, 2]]) > 0]
    M = _Mesh(p, T)
    used = np.zeros(n, bool)
    used[T.reshape(-1)] = True
    for v in np.flatnonzero(~used).tolist():
        if not M.insert(v):
            return None
    starts = np.cumsum([0] + [len(lp) for lp in loops])
    segs = [(int(s + i), int(s + (i + 1) % (e - s))) for s, e in zip(starts[:-1], starts[1:]) for i in range(e - s)]
    for a, b in segs:
        if not M.recover(a, b):
            return None
    norm_loops = [p[s:e] for s, e in zip(starts[:-1], starts[1:])]
    _classify(M, norm_loops)
    side = np.full(n + cap, -1, np.int64)
    tpar = np.zeros(n + cap)
    # side pieces: (a, b) -> (loop edge, t at a, t at b)
    pieces: dict[tuple[int, int], tuple[int, float, float]] = {(a, b): (j, 0.0, 1.0) for j, (a, b) in enumerate(segs)}
    m = n
    # each loop vertex ends the edge before it; pairs of sides meeting at a corner below 60 degrees
    prev_edge = np.concatenate([np.roll(np.arange(s, e), 1) for s, e in zip(starts[:-1], starts[1:])])
    corner = _angles(p[:n], np.c_[np.arange(n), np.array([b for _, b in segs]), prev_edge])[:, 0]
    sharp_pairs = [(int(prev_edge[v]), v) for v in np.flatnonzero(corner < 60.0).tolist()]
    if min_angle > 0:
        min_len = min_length / scale
        heap: list[tuple[float, int]] = []
        state = {"arr": None}

        def piece_arrays() -> tuple[list[tuple[int, int]], FloatArray, FloatArray]:
            if state["arr"] is None:
                keys = list(pieces)
                ab = np.array(keys, np.int64).reshape(-1, 2)
                mid = 0.5 * (p[ab[:, 0]] + p[ab[:, 1]])
                r2 = 0.25 * ((p[ab[:, 0]] - p[ab[:, 1]]) ** 2).sum(1)
                state["arr"] = (keys, mid, r2)
            return state["arr"]

        def encroached(c: FloatArray) -> list[tuple[int, int]]:
            keys, mid, r2 = piece_arrays()
            hit = np.flatnonzero(((mid - c) ** 2).sum(1) < r2 * (1 - 1e-9))
            return [keys[i] for i in hit.tolist()]

        def split(key: tuple[int, int]) -> bool:
            nonlocal m
            a, b = key
            j, t0, t1 = pieces[key]
            if m >= n + cap or np.sqrt(((p[a] - p[b]) ** 2).sum()) < 2 * min_len:
                return False
            tm = 0.5 * (t0 + t1)
            ea, eb = segs[j]
            p[m] = p[ea] + tm * (p[eb] - p[ea])
            del pieces[key]
            M.fixed.discard(M.key(a, b))
            M.fixed.update({M.key(a, m), M.key(m, b)})  # before the flips that follow the split
            M.born = []
            M.split_edge(a, b, m)
            pieces[(a, m)] = (j, t0, tm)
            pieces[(m, b)] = (j, tm, t1)
            side[m], tpar[m] = j, tm
            state["arr"] = None
            m += 1
            push(M.born)
            return True

        def sides_of(v: int) -> set[int]:
            return {int(side[v])} if v >= n else {v, int(prev_edge[v])}

        def forced(tr: list[int], k: int) -> bool:
            """The small angle at corner k sits between two sides at a sharp input corner, or
            the edge opposite it joins the two sides of one (below 60 degrees: the lens beside
            it, which no refinement removes; Miller, Pav and Walkington's rule, as in
            Triangle).  Where the corner itself is at least `min_angle`, only when the two ends
            are at equal distances from it, as Triangle asks: else one more point fixes it."""
            v, x, y = tr[k], tr[(k + 1) % 3], tr[(k + 2) % 3]
            if M.key(v, x) in M.fixed and M.key(v, y) in M.fixed:
                return True
            sx, sy = sides_of(x), sides_of(y)
            for a, b in sharp_pairs:  # sides a (ending at the corner vertex b) and b
                if (a in sx and b in sy) or (a in sy and b in sx):
                    if corner[b] < min_angle:
                        return True
                    dx, dy = np.linalg.norm(p[x] - p[b]), np.linalg.norm(p[y] - p[b])
                    if abs(dx - dy) <= 1e-3 * max(dx, dy):
                        return True
            return False

        def push(ids: list[int]) -> None:
            for i in ids:
                tr = M.t[i]
                if tr is None or not M.inside.get(i, False):
                    continue
                ang = _tri_angles(p, tr)
                k = ang.index(min(ang))
                if ang[k] >= min_angle or forced(tr, k):
                    continue
                heapq.heappush(heap, (float(ang[k]), i))

        if split_sides:  # sides whose diametral circle holds a vertex (Ruppert's first step)
            changed = True
            while changed and m < n + cap:
                changed = False
                keys, mid, r2 = piece_arrays()
                d2 = ((mid[:, None, :] - p[None, :m]) ** 2).sum(2)
                ab = np.array(keys, np.int64)
                d2[np.arange(len(keys)), ab[:, 0]] = np.inf
                d2[np.arange(len(keys)), ab[:, 1]] = np.inf
                for i in np.flatnonzero((d2 < r2[:, None] * (1 - 1e-9)).any(axis=1)).tolist():
                    if keys[i] in pieces and split(keys[i]):
                        changed = True
        push(M.triangles_ids())
        while heap and m < n + cap:
            _, i = heapq.heappop(heap)
            tr = M.t[i]
            if tr is None:
                continue
            c = _circumcentre(p, tr)
            if not np.all(np.isfinite(c)):
                continue
            enc = encroached(c)
            if enc:
                if split_sides and any([split(k) for k in enc if k in pieces]):
                    if M.t[i] is not None:
                        heapq.heappush(heap, (0.0, i))
                continue
            if _winding(c[None], norm_loops)[0] <= 0:
                continue
            keys, mid, r2 = piece_arrays()
            if min_len > 0 and np.min(((p[:m] - c) ** 2).sum(1)) < min_len**2:
                continue
            p[m] = c
            M.born = []
            if M.insert(m, near=i):
                m += 1
                push(M.born)
    out = np.array([tr for i, tr in enumerate(M.t) if tr is not None and M.inside[i]], np.int64).reshape(-1, 3)
    return p[:m] * scale + lo, out, side[n:m], tpar[n:m]
