"""Robust geometric predicates: exact signs from floating-point input.

Every float is a dyadic rational, so the sign of a determinant of floats is a
well-defined exact quantity.  :func:`orient3d` and :func:`orient2d` evaluate it
in floating point, vectorized, and keep the rows whose value is larger than
Shewchuk's a-priori error bound (``o3derrboundA = (7 + 56 eps) eps``,
``ccwerrboundA = (3 + 16 eps) eps`` times the permanent; J. R. Shewchuk,
"Adaptive precision floating-point arithmetic and fast robust geometric
predicates", 1997, section 4.3); the few rows the filter cannot decide are
recomputed exactly with Python integers (each float split by
``float.as_integer_ratio`` into an integer over a power of two, all of a row
scaled to one common power).

:func:`triangle_pairs_intersect` decides, with these signs only, whether two
triangles meet anywhere other than in the vertices and edges they share
(touching counts: a vertex on another triangle makes the PLC invalid just as a
crossing does), and :func:`self_intersections` runs it over a surface after a
bounding-box broad phase.  This is the one implementation of the
self-intersection test; :func:`tetpipe.recommendations.check` (and so
:mod:`tetpipe.validate`, ``Assembly.to_plc``, ``tetpipe check``) calls it.
:func:`near_contacts` lists the pairs that do *not* intersect but come closer
than a tolerance (near-coincidence: legal, but a mesher's tolerances may see
them as touching).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from numpy.typing import NDArray

__all__ = ["orient3d", "orient2d", "triangle_pairs_intersect", "self_intersections", "near_contacts", "candidate_pairs"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_EPS = 2.0**-53
_O3D_BOUND = (7.0 + 56.0 * _EPS) * _EPS
_O2D_BOUND = (3.0 + 16.0 * _EPS) * _EPS


def _exact_det3(rows: list[list[float]]) -> int:
    """Sign of det [a-d; b-d; c-d] for rows ``a, b, c, d`` (each 3 floats), exactly."""
    (a, b, c, d) = [[Fraction(x) for x in r] for r in rows]
    m = [[a[k] - d[k] for k in range(3)], [b[k] - d[k] for k in range(3)], [c[k] - d[k] for k in range(3)]]
    det = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    return (det > 0) - (det < 0)


def _exact_det2(a: list[float], b: list[float], c: list[float]) -> int:
    a0, a1, b0, b1, c0, c1 = (Fraction(x) for x in (*a, *b, *c))
    det = (a0 - c0) * (b1 - c1) - (a1 - c1) * (b0 - c0)
    return (det > 0) - (det < 0)


def orient3d(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> NDArray[np.int8]:
    """Exact sign of ``det [a - d; b - d; c - d]`` per row.

    Positive when `d` lies below the plane of ``a, b, c`` (``a, b, c`` counter-
    clockwise seen from above), Shewchuk's convention.

    Parameters
    ----------
    a, b, c, d : (m, 3) float64

    Returns
    -------
    (m,) int8 in {-1, 0, 1}
    """
    a, b, c, d = (np.asarray(x, np.float64).reshape(-1, 3) for x in (a, b, c, d))
    ad, bd, cd = a - d, b - d, c - d
    m1 = bd[:, 1] * cd[:, 2] - bd[:, 2] * cd[:, 1]
    m2 = bd[:, 0] * cd[:, 2] - bd[:, 2] * cd[:, 0]
    m3 = bd[:, 0] * cd[:, 1] - bd[:, 1] * cd[:, 0]
    det = ad[:, 0] * m1 - ad[:, 1] * m2 + ad[:, 2] * m3
    A = np.abs
    perm = (
        A(ad[:, 0]) * (A(bd[:, 1] * cd[:, 2]) + A(bd[:, 2] * cd[:, 1]))
        + A(ad[:, 1]) * (A(bd[:, 0] * cd[:, 2]) + A(bd[:, 2] * cd[:, 0]))
        + A(ad[:, 2]) * (A(bd[:, 0] * cd[:, 1]) + A(bd[:, 1] * cd[:, 0]))
    )
    out = np.sign(det).astype(np.int8)
    # NaN fails both comparisons: undecided, and the exact path raises on it (as it should)
    undecided = ~(np.abs(det) > _O3D_BOUND * perm)
    undecided &= perm > 0  # perm == 0: every product is zero, det is exactly 0
    for i in np.flatnonzero(undecided):
        out[i] = _exact_det3([a[i].tolist(), b[i].tolist(), c[i].tolist(), d[i].tolist()])
    return out


def orient2d(a: FloatArray, b: FloatArray, c: FloatArray) -> NDArray[np.int8]:
    """Exact sign of ``det [a - c; b - c]`` per row: 1 when a, b, c turn counter-clockwise.

    Parameters
    ----------
    a, b, c : (m, 2) float64
    """
    a, b, c = (np.asarray(x, np.float64).reshape(-1, 2) for x in (a, b, c))
    lhs = (a[:, 0] - c[:, 0]) * (b[:, 1] - c[:, 1])
    rhs = (a[:, 1] - c[:, 1]) * (b[:, 0] - c[:, 0])
    det = lhs - rhs
    out = np.sign(det).astype(np.int8)
    undecided = ~(np.abs(det) > _O2D_BOUND * (np.abs(lhs) + np.abs(rhs)))
    undecided &= (np.abs(lhs) + np.abs(rhs)) > 0
    for i in np.flatnonzero(undecided):
        out[i] = _exact_det2(a[i].tolist(), b[i].tolist(), c[i].tolist())
    return out


# ---------------------------------------------------------------------------- segments and triangles
def _drop_axis(normal: FloatArray) -> IntArray:
    """Per row the coordinate to drop when projecting a plane with this normal (its largest component)."""
    return np.argmax(np.abs(normal), axis=1)


def _project(p: FloatArray, axis: IntArray) -> FloatArray:
    """(m, 2) the coordinates of `p` (m, 3) other than `axis`, in cyclic order (orientation kept up to sign)."""
    r = np.arange(len(p))
    return np.stack([p[r, (axis + 1) % 3], p[r, (axis + 2) % 3]], axis=1)


def _segments_meet_2d(p: FloatArray, q: FloatArray, r: FloatArray, s: FloatArray) -> NDArray[np.bool_]:
    """Closed segments pq and rs (m, 2) share a point (collinear overlaps included)."""
    o1, o2 = orient2d(p, q, r), orient2d(p, q, s)
    o3, o4 = orient2d(r, s, p), orient2d(r, s, q)
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0)
    # collinear: the 1D intervals overlap (on both coordinates: exact comparisons of floats)
    lo1, hi1 = np.minimum(p, q), np.maximum(p, q)
    lo2, hi2 = np.minimum(r, s), np.maximum(r, s)
    overlap = np.all((lo1 <= hi2) & (lo2 <= hi1), axis=1)
    return np.where(collinear, overlap, proper & ~collinear)


def _point_in_triangle_2d(x: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray) -> NDArray[np.bool_]:
    """`x` in the closed (non-degenerate) triangle abc, all (m, 2)."""
    s = orient2d(a, b, c)
    o1, o2, o3 = orient2d(a, b, x) * s, orient2d(b, c, x) * s, orient2d(c, a, x) * s
    return (o1 >= 0) & (o2 >= 0) & (o3 >= 0)


def _triangles_meet_2d(T1: FloatArray, T2: FloatArray) -> NDArray[np.bool_]:
    """Closed coplanar triangles (m, 3, 2) share a point."""
    hit = np.zeros(len(T1), bool)
    for i in range(3):
        for j in range(3):
            hit |= _segments_meet_2d(T1[:, i], T1[:, (i + 1) % 3], T2[:, j], T2[:, (j + 1) % 3])
    hit |= _point_in_triangle_2d(T1[:, 0], T2[:, 0], T2[:, 1], T2[:, 2])
    hit |= _point_in_triangle_2d(T2[:, 0], T1[:, 0], T1[:, 1], T1[:, 2])
    return hit


def _segment_meets_triangle(P: FloatArray, Q: FloatArray, A: FloatArray, B: FloatArray, C: FloatArray):
    """Closed segment PQ meets the closed triangle ABC (all (m, 3)); exact."""
    sP, sQ = orient3d(A, B, C, P), orient3d(A, B, C, Q)
    inplane = (sP == 0) & (sQ == 0)
    o1, o2, o3 = orient3d(P, Q, A, B), orient3d(P, Q, B, C), orient3d(P, Q, C, A)
    through = ((o1 >= 0) & (o2 >= 0) & (o3 >= 0)) | ((o1 <= 0) & (o2 <= 0) & (o3 <= 0))
    hit = (sP * sQ <= 0) & ~inplane & through
    k = np.flatnonzero(inplane)
    if len(k):
        ax = _drop_axis(np.cross(B[k] - A[k], C[k] - A[k]))
        p, q = _project(P[k], ax), _project(Q[k], ax)
        a, b, c = _project(A[k], ax), _project(B[k], ax), _project(C[k], ax)
        h = _point_in_triangle_2d(p, a, b, c) | _point_in_triangle_2d(q, a, b, c)
        h |= _segments_meet_2d(p, q, a, b) | _segments_meet_2d(p, q, b, c) | _segments_meet_2d(p, q, c, a)
        hit[k] = h
    return hit


def triangle_pairs_intersect(V1: FloatArray, V2: FloatArray, I1: IntArray, I2: IntArray) -> NDArray[np.bool_]:
    """Per row: do triangles `V1`, `V2` meet other than in the vertices and edges they share?

    Parameters
    ----------
    V1, V2 : (m, 3, 3) float64
        Corner coordinates; both triangles non-degenerate (the caller drops
        zero-area ones).
    I1, I2 : (m, 3) int64
        Corner vertex ids (shared corners have equal ids).

    Returns
    -------
    (m,) bool.  Exact: decided with :func:`orient3d` / :func:`orient2d` signs only.
    """
    m = len(V1)
    hit = np.zeros(m, bool)
    if m == 0:
        return hit
    eq = I1[:, :, None] == I2[:, None, :]
    sh1, sh2 = eq.any(axis=2), eq.any(axis=1)
    ns = sh1.sum(axis=1)
    rep = lambda V, k: V[:, k]  # noqa: E731
    # signs of T1's corners against T2's plane and conversely
    s1 = np.stack([orient3d(V2[:, 0], V2[:, 1], V2[:, 2], rep(V1, k)) for k in range(3)], 1)
    s2 = np.stack([orient3d(V1[:, 0], V1[:, 1], V1[:, 2], rep(V2, k)) for k in range(3)], 1)
    coplanar = np.all(s1 == 0, axis=1)
    hit[ns == 3] = True  # the same triangle twice
    # shared edge: only a coplanar fold-over (both third corners on the same side) meets beyond it
    k = np.flatnonzero((ns == 2) & coplanar)
    if len(k):
        r = np.arange(len(k))
        a1 = np.argmin(sh1[k], axis=1)  # T1's corner off the edge
        a2 = np.argmin(sh2[k], axis=1)
        e0, e1 = V1[k][r, (a1 + 1) % 3], V1[k][r, (a1 + 2) % 3]
        ax = _drop_axis(np.cross(V1[k][:, 1] - V1[k][:, 0], V1[k][:, 2] - V1[k][:, 0]))
        o1 = orient2d(_project(e0, ax), _project(e1, ax), _project(V1[k][r, a1], ax))
        o2 = orient2d(_project(e0, ax), _project(e1, ax), _project(V2[k][r, a2], ax))
        hit[k] = o1 * o2 > 0
    # shared vertex v
    k = np.flatnonzero(ns == 1)
    if len(k):
        r = np.arange(len(k))
        v1 = np.argmax(sh1[k], axis=1)
        v2 = np.argmax(sh2[k], axis=1)
        A, B = V1[k], V2[k]
        v = A[r, v1]
        a1, b1 = A[r, (v1 + 1) % 3], A[r, (v1 + 2) % 3]
        a2, b2 = B[r, (v2 + 1) % 3], B[r, (v2 + 2) % 3]
        cop = coplanar[k]
        h = np.zeros(len(k), bool)
        # not coplanar: the intersection is a segment from v; it leaves v exactly when an edge
        # opposite v meets the other triangle (see the module docstring of issue 19's note)
        nc = np.flatnonzero(~cop)
        if len(nc):
            h[nc] = _segment_meets_triangle(a1[nc], b1[nc], B[nc, 0], B[nc, 1], B[nc, 2]) | _segment_meets_triangle(
                a2[nc], b2[nc], A[nc, 0], A[nc, 1], A[nc, 2]
            )
        # coplanar: the two (convex) corner cones at v overlap beyond v iff one holds an edge ray of the other
        cp = np.flatnonzero(cop)
        if len(cp):
            ax = _drop_axis(np.cross(a1[cp] - v[cp], b1[cp] - v[cp]))
            pv, pa1, pb1, pa2, pb2 = (_project(x[cp], ax) for x in (v, a1, b1, a2, b2))

            def in_cone(x, a, b):
                s = orient2d(pv, a, b)
                return (orient2d(pv, a, x) * s >= 0) & (orient2d(pv, x, b) * s >= 0)

            h[cp] = in_cone(pa2, pa1, pb1) | in_cone(pb2, pa1, pb1) | in_cone(pa1, pa2, pb2) | in_cone(pb1, pa2, pb2)
        hit[k] = h
    # nothing shared
    k = np.flatnonzero(ns == 0)
    if len(k):
        sep = (
            np.all(s1[k] > 0, axis=1)
            | np.all(s1[k] < 0, axis=1)
            | np.all(s2[k] > 0, axis=1)
            | np.all(s2[k] < 0, axis=1)
        )
        kk = k[~sep]
        cop = coplanar[kk]
        h = np.zeros(len(kk), bool)
        cp = np.flatnonzero(cop)
        if len(cp):
            A, B = V1[kk[cp]], V2[kk[cp]]
            ax = _drop_axis(np.cross(A[:, 1] - A[:, 0], A[:, 2] - A[:, 0]))
            h[cp] = _triangles_meet_2d(
                np.stack([_project(A[:, j], ax) for j in range(3)], 1),
                np.stack([_project(B[:, j], ax) for j in range(3)], 1),
            )
        nc = np.flatnonzero(~cop)
        if len(nc):
            A, B = V1[kk[nc]], V2[kk[nc]]
            g = np.zeros(len(nc), bool)
            for j in range(3):
                j2 = (j + 1) % 3
                g |= _segment_meets_triangle(A[:, j], A[:, j2], B[:, 0], B[:, 1], B[:, 2])
                g |= _segment_meets_triangle(B[:, j], B[:, j2], A[:, 0], A[:, 1], A[:, 2])
            h[nc] = g
        hit[kk] = h
    return hit


# ---------------------------------------------------------------------------- surfaces
def candidate_pairs(lo: FloatArray, hi: FloatArray, tol: float = 0.0) -> IntArray:
    """(m, 2) triangle pairs ``i < j`` whose (tol-inflated) bounding boxes overlap."""
    from .intersect import _candidate_pairs  # the uniform-grid broad phase, once

    return _candidate_pairs(lo, hi, tol)


def self_intersections(
    points: FloatArray, tris: IntArray, chunk: int = 200_000, *, among: np.ndarray | None = None
) -> IntArray:
    """(m, 2) pairs ``i < j`` of triangles that meet away from shared vertices and edges, exactly.

    Pairs that share one vertex and that a plane through it provably separates are
    dropped before the exact test (:func:`_apart_at_vertex`): they are most of a fine
    surface's candidates and, where several lie in one plane, the exact test's slow path.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64
        Zero-area triangles are skipped (they are a separate finding).
    among : (t,) bool, optional
        Only pairs with at least one of these triangles.
    """
    points = np.asarray(points, np.float64)
    tris = np.asarray(tris, np.int64)
    if len(tris) < 2:
        return np.zeros((0, 2), np.int64)
    V = points[tris]
    area2 = np.linalg.norm(np.cross(V[:, 1] - V[:, 0], V[:, 2] - V[:, 0]), axis=1)
    good = area2 > 0
    # the broad phase is in floating point: inflate the boxes by a few ulps so no touching pair is lost
    span = np.abs(V).max(axis=1)
    slack = 4 * _EPS * span.max(axis=1, keepdims=True)
    cand = candidate_pairs(V.min(axis=1) - slack, V.max(axis=1) + slack, 0.0)
    keep = good[cand[:, 0]] & good[cand[:, 1]]
    if among is not None:
        keep &= among[cand[:, 0]] | among[cand[:, 1]]
    cand = cand[keep]
    cand = cand[~_apart_at_vertex(points, tris, cand)]
    out = []
    for s in range(0, len(cand), chunk):
        c = cand[s : s + chunk]
        h = triangle_pairs_intersect(V[c[:, 0]], V[c[:, 1]], tris[c[:, 0]], tris[c[:, 1]])
        out.append(c[h])
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


def _apart_at_vertex(pts: FloatArray, tris: IntArray, pairs: IntArray) -> np.ndarray:
    """Per pair sharing exactly one vertex v: True when a plane through v provably has the
    other two corners of one triangle strictly on one side and those of the other strictly on
    the other (then they meet only at v: the exact test would say no).  The plane: the
    bisector of the two triangles' directions from v; its signs in floating point, trusted only
    beyond 1e-12 x their magnitude (the rounding error is below 1e-15 x it).  These pairs are
    most of a fine surface's candidates and, where several lie on one input facet, the exact
    predicates' slow path."""
    out = np.zeros(len(pairs), bool)
    t1, t2 = tris[pairs[:, 0]], tris[pairs[:, 1]]
    eq = t1[:, :, None] == t2[:, None, :]
    one = np.flatnonzero(eq.any(axis=2).sum(axis=1) == 1)
    if not len(one):
        return out
    i1, i2 = eq[one].any(axis=2).argmax(axis=1), eq[one].any(axis=1).argmax(axis=1)
    v = pts[t1[one, i1]]
    a1, b1 = pts[t1[one, (i1 + 1) % 3]] - v, pts[t1[one, (i1 + 2) % 3]] - v
    a2, b2 = pts[t2[one, (i2 + 1) % 3]] - v, pts[t2[one, (i2 + 2) % 3]] - v
    u1, u2 = a1 + b1, a2 + b2
    m = u1 / np.linalg.norm(u1, axis=1)[:, None] - u2 / np.linalg.norm(u2, axis=1)[:, None]

    def side(x: FloatArray) -> np.ndarray:
        d = np.einsum("ij,ij->i", x, m)
        sure = np.abs(d) > 1e-12 * np.einsum("ij,ij->i", np.abs(x), np.abs(m))
        return np.where(sure, np.sign(d), 0.0)

    s = np.stack([side(a1), side(b1), -side(a2), -side(b2)], axis=1)
    out[one] = np.all(s > 0, axis=1)
    return out


def near_contacts(points: FloatArray, tris: IntArray, tol: float) -> IntArray:
    """(m, 2) pairs that do not intersect (exactly) but come within `tol` of each other.

    Near-coincidence: a vertex within `tol` of another triangle or two edges within
    `tol`, not across a shared vertex or edge.  The distance test is the tolerant
    one of :mod:`tetpipe._kernels.intersect`; the exact test removes true intersections.
    """
    from .intersect import _self_intersections

    near = _self_intersections(np.asarray(points, np.float64), np.asarray(tris, np.int64), tol)
    if len(near) == 0:
        return near
    V = points[tris]
    exact = triangle_pairs_intersect(V[near[:, 0]], V[near[:, 1]], tris[near[:, 0]], tris[near[:, 1]])
    return near[~exact]
