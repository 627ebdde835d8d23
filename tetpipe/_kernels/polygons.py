"""Polygons stored CSR-style (``pv`` concatenated vertex ids, ``po`` offsets): cycles, normals, planes.

Also the 2-D pieces every facet triangulator needs: the even-odd point-in-polygon
test and ear clipping.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._typing import FloatArray, IntArray


def polygon_cycle(po: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Next and previous position (within its polygon) of every entry of ``pv``, and its polygon.

    Parameters
    ----------
    po : (p + 1,) int64
        Polygon offsets.

    Returns
    -------
    nxt, prv, poly : (s,) int64
    """
    po = np.asarray(po, np.int64)
    sizes = np.diff(po)
    idx = np.arange(int(po[-1]), dtype=np.int64)
    poly = np.repeat(np.arange(len(sizes)), sizes)
    start = po[:-1][poly]
    size = np.maximum(sizes[poly], 1)
    nxt = start + (idx - start + 1) % size
    prv = start + (idx - start - 1) % size
    return nxt, prv, poly


def next_in_polygon(po: IntArray) -> IntArray:
    """(s,) int64: for each position of ``pv``, the position of the next vertex of its polygon (cyclic)."""
    return polygon_cycle(po)[0]


def polygon_normals(points: FloatArray, pv: IntArray, po: IntArray) -> FloatArray:
    """Newell normals (length = 2 x area) of the CSR polygons ``pv``/``po``.

    Parameters
    ----------
    points : (n, 3) float64
    pv : (s,) int64
        Concatenated polygon vertices.
    po : (p + 1,) int64
        Polygon offsets.

    Returns
    -------
    (p, 3) float64
        Zero for polygons with fewer than 3 vertices.
    """
    sizes = np.diff(po)
    out = np.zeros((len(sizes), 3))
    if len(pv) == 0:
        return out
    nxt, _, poly_of = polygon_cycle(po)
    nz = sizes > 0
    # relative to each polygon's first vertex, for round-off (Newell is translation invariant)
    base = np.zeros((len(sizes), 3))
    base[nz] = points[pv[po[:-1][nz]]]
    a = points[pv] - base[poly_of]
    b = points[pv[nxt]] - base[poly_of]
    cr = np.cross(a, b)
    for k in range(3):
        out[:, k] = np.bincount(poly_of, cr[:, k], minlength=len(sizes))
    out[sizes < 3] = 0.0
    return out


def plane_basis(normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors ``u, v`` with ``(u, v, n)`` right-handed, for (k, 3) or (3,) normals."""
    n = np.asarray(normal, dtype=np.float64)
    single = n.ndim == 1
    n = np.atleast_2d(n)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    nn = np.divide(n, length, out=np.tile([0.0, 0.0, 1.0], (len(n), 1)), where=length > 0)
    helper = np.where(np.abs(nn[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(helper, nn)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(nn, u)
    return (u[0], v[0]) if single else (u, v)


def point_in_polygon(pt: FloatArray, poly: FloatArray) -> bool:
    """Even-odd test of a 2-D point against a 2-D polygon (k, 2)."""
    x, y = pt
    a = poly
    b = np.roll(poly, -1, axis=0)
    cond = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(cond & (x < xs)) % 2)


def signed_area_2d(xy: FloatArray) -> float:
    """Signed area of a 2-D polygon (k, 2): positive when counter-clockwise."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def ear_clip(
    xy: FloatArray, rel_tol: float = 1e-9, fallback: Callable[[list[FloatArray]], IntArray] | None = None
) -> IntArray:
    """Triangulate a simple CCW polygon (k, 2) without zero-area triangles; (k - 2, 3) local ids.

    Greedy ear clipping: among strictly convex corners whose ear holds no other
    vertex (on its boundary included), cut the one with the largest smallest
    angle.  Straight (collinear) vertices are never ear tips, so no triangle is
    flat.  When no ear is left (not simple, or all flat) the rest goes to
    `fallback` (a triangulator of 2-D loops), or the rest is left untriangulated.
    """
    idx = list(range(len(xy)))
    scale = float(np.ptp(xy, axis=0).max()) or 1.0
    tol = rel_tol * scale * scale
    out = []
    while len(idx) > 3:
        pts = xy[idx]
        prv, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        cross = (pts[:, 0] - prv[:, 0]) * (nxt[:, 1] - prv[:, 1]) - (pts[:, 1] - prv[:, 1]) * (nxt[:, 0] - prv[:, 0])
        best, best_q = -1, -1.0
        for i in np.flatnonzero(cross > tol).tolist():
            a, b, c = prv[i], pts[i], nxt[i]
            others = np.delete(pts, [(i - 1) % len(idx), i, (i + 1) % len(idx)], axis=0)
            if len(others):
                d1 = (b[0] - a[0]) * (others[:, 1] - a[1]) - (b[1] - a[1]) * (others[:, 0] - a[0])
                d2 = (c[0] - b[0]) * (others[:, 1] - b[1]) - (c[1] - b[1]) * (others[:, 0] - b[0])
                d3 = (a[0] - c[0]) * (others[:, 1] - c[1]) - (a[1] - c[1]) * (others[:, 0] - c[0])
                if np.any((d1 >= -tol) & (d2 >= -tol) & (d3 >= -tol)):
                    continue
            e = np.array([b - a, c - b, a - c])
            ln = np.linalg.norm(e, axis=1)
            cosines = [-(e[k] @ e[k - 1]) / (ln[k] * ln[k - 1]) for k in range(3)]
            q = float(np.arccos(np.clip(max(cosines), -1, 1)))
            if q > best_q:
                best, best_q = i, q
        if best < 0:
            if fallback is not None:
                rest = fallback([xy[idx]])
                out += [[idx[a], idx[b], idx[c]] for a, b, c in np.asarray(rest).tolist()]
            return np.asarray(out, dtype=np.int64).reshape(-1, 3)
        k = len(idx)
        out.append([idx[(best - 1) % k], idx[best], idx[(best + 1) % k]])
        del idx[best]
    out.append(idx)
    return np.asarray(out, dtype=np.int64).reshape(-1, 3)
