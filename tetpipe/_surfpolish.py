"""Local work on a triangulated surface that raises its angles: edge flips within a distance
bound (:func:`flip_within`) and moves of free points along the input (:func:`polish`).

Used by :mod:`tetpipe._facetmesh` (flips on curved surfaces, ``apply(hausdorff=h)``) and by
:mod:`tetpipe._surfremesh` (mmgs's results, and the input itself, polished before they are
measured).  numpy only: it runs in the mmgs child too.
"""

from __future__ import annotations

import numpy as np

from ._kernels.locate import TriangleLocator, closest_points_on_triangles
from ._typing import FloatArray, IntArray

__all__ = ["corner_angles_of", "flip_within", "polish"]

#: rounds of edge flips and vertex moves on an mmgs result's corners outside the interval
POLISH_ROUNDS = 4
#: the polishing flips' own distance budget, as a fraction of the bound (the measured
#: distance of the result decides)
POLISH_FLIP = 0.25
#: farthest a moved vertex's old place may be from its new triangles, as a fraction of the bound
POLISH_MOVE = 0.5
#: fractions of the way to its ring's centre that a vertex is tried at
POLISH_STEPS = (1.0, 0.5, 0.25)


def corner_angles_of(p: FloatArray, t: IntArray) -> FloatArray:
    """(k, 3) corner angles (degrees) of triangles t of points p."""
    q = p[t]
    out = []
    for k in range(3):
        u, v = q[:, (k + 1) % 3] - q[:, k], q[:, (k + 2) % 3] - q[:, k]
        out.append(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))))
    return np.stack(out, axis=1) if len(t) else np.zeros((0, 3))


def _side(p: FloatArray, q: FloatArray, r: FloatArray, n: FloatArray) -> FloatArray:
    """Signed area of (p, q, r) about the normals n (rows)."""
    return np.einsum("ij,ij->i", np.cross(q - p, r - p), n)


def flip_within(
    pts: FloatArray,
    tris: IntArray,
    single: np.ndarray,
    marker: IntArray,
    bound: float,
    max_passes: int = 50,
    fixed: IntArray | None = None,
) -> tuple[IntArray, np.ndarray, float]:
    """Edge flips between single-triangle facets (a curved, triangulated surface) that raise the
    pair's smallest angle, as long as the surface stays within `bound` of the input.

    The two triangles of a pair and of its flip are graphs over their quad (projected on the
    pair's mean plane, where the quad must be strictly convex); the gap between the two is
    largest where the two diagonals cross, so that gap bounds the flip's Hausdorff distance.
    Each triangle carries the sum of the gaps of the flips that made it (a bound on its
    distance from the input); a flip must keep it at most `bound`.

    `fixed` (sorted point-id pairs) are edges never flipped (required edges).

    Returns the triangles (same count, same order where unflipped), which ones changed, and
    the largest bound reached.
    """
    code_fixed = None if fixed is None or len(fixed) == 0 else np.asarray(fixed, np.int64) @ np.array([len(pts), 1])
    tris = tris.copy()
    err = np.zeros(len(tris))
    changed = np.zeros(len(tris), bool)
    for _ in range(max_passes):
        sides = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        key, inv, cnt = np.unique(sides, axis=0, return_inverse=True, return_counts=True)
        inv = inv.reshape(-1)
        owner = np.repeat(np.arange(len(tris)), 3)
        two = cnt[inv] == 2
        o = np.argsort(inv[two], kind="stable")
        pair = owner[two][o].reshape(-1, 2)
        e = key[inv[two][o][::2]]
        t1, t2 = pair[:, 0], pair[:, 1]
        ok = single[t1] & single[t2] & (marker[t1] == marker[t2])
        if code_fixed is not None:
            ok &= ~np.isin(e @ np.array([len(pts), 1]), code_fixed)
        t1, t2, e = t1[ok], t2[ok], e[ok]
        if len(t1) == 0:
            break
        # the far vertices c (of t1) and d (of t2); old diagonal e = (a, b)
        c = tris[t1].sum(axis=1) - e.sum(axis=1)
        d = tris[t2].sum(axis=1) - e.sum(axis=1)
        a, b = e[:, 0], e[:, 1]
        A, B, C, D = pts[a], pts[b], pts[c], pts[d]
        n = np.cross(B - A, C - A)
        n2 = np.cross(A - B, D - B)
        n = (
            n / np.linalg.norm(n, axis=1)[:, None]
            + n2 / np.linalg.norm(n2, axis=1)[:, None] * np.sign(np.einsum("ij,ij->i", n, n2))[:, None]
        )
        nn = np.linalg.norm(n, axis=1)
        good = nn > 0
        n = n / np.maximum(nn, 1e-300)[:, None]

        # 2-D: the quad strictly convex (c, d on opposite sides of ab, a, b on opposite sides of cd)
        s_c, s_d = _side(A, B, C, n), _side(A, B, D, n)
        s_a, s_b = _side(C, D, A, n), _side(C, D, B, n)
        convex = good & (s_c * s_d < 0) & (s_a * s_b < 0)
        # crossing of the diagonals ab and cd in projection: a + u (b - a) = c + w (d - c)
        u = s_a / np.where(s_a - s_b == 0, 1, s_a - s_b)  # fraction along c -> d where ab crosses
        w = s_c / np.where(s_c - s_d == 0, 1, s_c - s_d)  # fraction along a -> b where cd crosses
        P = A + w[:, None] * (B - A)
        Q = C + u[:, None] * (D - C)
        gap = np.abs(np.einsum("ij,ij->i", P - Q, n))
        new1 = np.c_[c, d, a]
        new2 = np.c_[d, c, b]
        old_min = np.minimum(corner_angles_of(pts, tris[t1]).min(axis=1), corner_angles_of(pts, tris[t2]).min(axis=1))
        new_min = np.minimum(corner_angles_of(pts, new1).min(axis=1), corner_angles_of(pts, new2).min(axis=1))
        new_err = np.maximum(err[t1], err[t2]) + gap
        cand = np.flatnonzero(convex & (new_min > old_min + 1e-9) & (new_err <= bound))
        if len(cand) == 0:
            break
        # one flip per triangle per pass, the largest gains first
        cand = cand[np.argsort(old_min[cand] - new_min[cand])]
        taken = np.zeros(len(tris), bool)
        for i in cand.tolist():
            if taken[t1[i]] or taken[t2[i]]:
                continue
            taken[t1[i]] = taken[t2[i]] = True
            # keep each facet's winding: new triangles wound like t1 (t1 = (a, b, c) in some rotation)
            r = tris[t1[i]].tolist()
            k = r.index(c[i])
            x, y = r[(k + 1) % 3], r[(k + 2) % 3]  # t1 = (c, x, y): its edge x -> y is the diagonal
            tris[t1[i]] = [c[i], x, d[i]]
            tris[t2[i]] = [c[i], d[i], y]
            err[t1[i]] = err[t2[i]] = new_err[i]
            changed[t1[i]] = changed[t2[i]] = True
    return tris, changed, float(err.max()) if len(err) else 0.0


def polish(
    q: FloatArray,
    u: IntArray,
    old: IntArray,
    fixed_e: IntArray,
    req: np.ndarray,
    loc_old: TriangleLocator,
    lo: float,
    hi: float,
    bound: float,
) -> tuple[FloatArray, IntArray, IntArray]:
    """A surface `q`, `u` (an mmgs result, or the input piece itself; `old`: input id of each
    point or -1) with its corners outside [lo, hi] worked on, :data:`POLISH_ROUNDS` times:
    edge flips that raise the pair's smallest angle (:func:`flip_within` within
    :data:`POLISH_FLIP` x `bound`, never across `fixed_e`), then each vertex of a triangle with
    such a corner that is not required (`req`, per point) moved toward the centre of its ring,
    or toward the apex of the equilateral triangle on a required side of it
    (:data:`POLISH_STEPS` of the way), and put on the input (`loc_old`), where that raises the
    ring's smallest angle, turns no triangle over and leaves the vertex's old place within
    :data:`POLISH_MOVE` x `bound` of its new triangles.  A moved input point becomes a new one
    (``old`` -1).  The distance of the result is measured by the caller."""
    q, old = q.copy(), old.copy()
    one, zero = np.ones(len(u), bool), np.zeros(len(u), np.int64)

    def normals(tri: IntArray) -> FloatArray:
        return np.cross(q[tri[:, 1]] - q[tri[:, 0]], q[tri[:, 2]] - q[tri[:, 0]])

    for _ in range(POLISH_ROUNDS):
        u, flipped, _ = flip_within(q, u, one, zero, POLISH_FLIP * bound, fixed=fixed_e)
        a = corner_angles_of(q, u)
        bad = ((a < lo) | (a > hi)).any(axis=1)
        if not bad.any():
            break
        flat = u.reshape(-1)
        order = np.argsort(flat, kind="stable")
        start = np.searchsorted(flat[order], np.arange(len(q) + 1))
        cand = np.unique(u[bad])
        cand = cand[~req[cand]]
        moved = 0
        for v in cand.tolist():
            ring = order[start[v] : start[v + 1]] // 3
            nb = np.setdiff1d(u[ring], [v])
            n0 = normals(u[ring])
            before = float(corner_angles_of(q, u[ring]).min())
            here = q[v].copy()
            goals = [q[nb].mean(axis=0)]
            for tri in u[ring][bad[ring]]:
                a_, b_ = (int(x) for x in tri if x != v)
                if req[a_] and req[b_]:  # on a required side: the apex of its equilateral triangle
                    m_, s_ = 0.5 * (q[a_] + q[b_]), q[b_] - q[a_]
                    w_ = np.cross(n0.sum(axis=0), s_)
                    w_ *= np.sign(np.dot(w_, here - m_)) or 1.0
                    goals.append(m_ + 0.5 * np.sqrt(3.0) * w_ * np.linalg.norm(s_) / max(np.linalg.norm(w_), 1e-300))
            steps = np.concatenate([here + np.outer(POLISH_STEPS, g - here) for g in goals])
            best, best_x = before + 1e-9, None
            for x in loc_old.query(steps)[2]:
                q[v] = x
                rt = q[u[ring]]
                gone = closest_points_on_triangles(np.repeat(here[None], len(ring), 0), rt[:, 0], rt[:, 1], rt[:, 2])
                if np.all(np.einsum("ij,ij->i", n0, normals(u[ring])) > 0) and (
                    float(np.linalg.norm(gone - here, axis=1).min()) <= POLISH_MOVE * bound
                ):
                    got = float(corner_angles_of(q, u[ring]).min())
                    if got > best:
                        best, best_x = got, x
            q[v] = here if best_x is None else best_x
            if best_x is not None:
                old[v] = -1
                moved += 1
        if not moved and not flipped.any():
            break
    return q, u, old
