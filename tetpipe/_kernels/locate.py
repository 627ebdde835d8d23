"""Point location on triangle surfaces: closest points, the exact nearest-triangle locator, rays, inside.

One point-inside-solid test (:func:`inside`, ray parity with a majority of
three rays) and one seed-point search (:func:`seed_inside`) for every stage.
"""

from __future__ import annotations

import math

import numpy as np

from .._typing import FloatArray, IntArray
from .arrays import cross
from .shells import winding_number

RAYS = np.array([[1.0, 0.6180339887498949, 0.41421356237309503], [-0.3090169943749474, 1.0, 0.7320508075688772],
                  [0.2360679774997897, -0.8284271247461902, 1.0]])
RAYS /= np.linalg.norm(RAYS, axis=1, keepdims=True)


def closest_points_on_triangles(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point to each ``x[i]`` on triangle ``(a[i], b[i], c[i])``.

    Ericson, *Real-Time Collision Detection*, 5.1.5 (Voronoi regions of the
    vertices, edges and face), vectorized.

    Parameters
    ----------
    x, a, b, c : (q, 3) float64

    Returns
    -------
    (q, 3) float64
    """
    ab, ac = b - a, c - a
    ap, bp, cp = x - a, x - b, x - c
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = vb / den
        w = vc / den
        out = a + ab * v[:, None] + ac * w[:, None]  # face region
        # later assignments win: reverse of Ericson's test order A, B, AB, C, AC, BC
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out = np.where(m[:, None], b + (c - b) * t[:, None], out)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        out = np.where(m[:, None], a + ac * t[:, None], out)
        m = (d6 >= 0) & (d5 <= d6)
        out = np.where(m[:, None], c, out)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        out = np.where(m[:, None], a + ab * t[:, None], out)
        m = (d3 >= 0) & (d4 <= d3)
        out = np.where(m[:, None], b, out)
        m = (d1 <= 0) & (d2 <= 0)
        out = np.where(m[:, None], a, out)
    bad = ~np.all(np.isfinite(out), axis=1)
    if np.any(bad):  # degenerate (zero-area) triangles: nearest vertex is within the edge bound
        cand = np.stack([a[bad], b[bad], c[bad]], axis=1)
        k = np.argmin(np.linalg.norm(cand - x[bad, None], axis=2), axis=1)
        out[bad] = cand[np.arange(len(k)), k]
    return out


class TriangleLocator:
    """Exact nearest-triangle queries on a triangle surface.

    Every triangle is sampled on a barycentric lattice of spacing at most `h`
    (so any point of a triangle is within ``R = h / sqrt(3)`` of one of its
    samples) and the samples go into a :class:`scipy.spatial.cKDTree`.  A query
    takes the ``k`` nearest samples, computes exact distances to their
    triangles, and doubles ``k`` for the points whose ``k``-th sample is not
    farther than ``best + R`` -- so the answer is the exact nearest triangle.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64
    max_samples : int
        Budget for the lattice samples (sets `h`).
    """

    def __init__(self, points: np.ndarray, tris: np.ndarray, max_samples: int = 1_000_000) -> None:
        from scipy.spatial import cKDTree

        self.points = np.asarray(points, dtype=np.float64)
        self.tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
        if len(self.tris) == 0:
            raise ValueError("`tris` is empty")
        a, b, c = (self.points[self.tris[:, i]] for i in range(3))
        lmax = np.max(
            np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)]),
            axis=0,
        )
        t = len(self.tris)
        # enough samples that a query sees few candidates, few enough to build fast
        budget = int(np.clip(16 * t, 4096, max_samples))
        # sum over triangles of ~ (L/h)^2 / 2 lattice points = budget
        h = math.sqrt(max(float(np.sum(lmax**2)), 1e-300) / (2.0 * budget))
        h = max(h, float(lmax.max()) / 256.0, 1e-300)
        s = np.maximum(np.ceil(lmax / h), 1).astype(np.int64)
        self.radius = float(np.max(lmax / s)) / math.sqrt(3.0) * (1 + 1e-9)
        samples, owner = [], []
        for level in np.unique(s).tolist():
            ids = np.flatnonzero(s == level)
            i, j = np.triu_indices(level + 1)
            j = j - i  # all (i, j) with i + j <= level
            u, v = i / level, j / level
            pts = a[ids, None] + (b - a)[ids, None] * u[None, :, None] + (c - a)[ids, None] * v[None, :, None]
            samples.append(pts.reshape(-1, 3))
            owner.append(np.repeat(ids, len(u)))
        self.samples = np.concatenate(samples)
        self.owner = np.concatenate(owner)
        self.tree = cKDTree(self.samples)

    def query(self, x: np.ndarray, chunk: int = 50_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest triangle of each point.

        Parameters
        ----------
        x : (q, 3) float64

        Returns
        -------
        dist : (q,) float64
        tri : (q,) int64
            Index of the nearest triangle.
        closest : (q, 3) float64
            The closest point on it.
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        q = len(x)
        dist = np.zeros(q)
        tri = np.zeros(q, np.int64)
        closest = np.zeros((q, 3))
        for s0 in range(0, q, chunk):
            sl = slice(s0, min(s0 + chunk, q))
            dist[sl], tri[sl], closest[sl] = self._query(x[sl])
        return dist, tri, closest

    def _query(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = len(x)
        ns = len(self.samples)
        dist = np.full(q, np.inf)
        tri = np.zeros(q, np.int64)
        closest = np.zeros((q, 3))
        todo = np.arange(q)
        k = min(16, ns)
        while len(todo):
            d_s, i_s = self.tree.query(x[todo], k=k)
            d_s, i_s = d_s.reshape(len(todo), -1), i_s.reshape(len(todo), -1)
            cand = self.owner[i_s]  # (r, k)
            r, kk = cand.shape
            # each triangle once per row, in its first column: its other samples give the very same
            # distance, and argmin takes the first column of the least one either way
            order = np.argsort(cand, axis=1, kind="stable")
            sc = np.take_along_axis(cand, order, axis=1)
            first = np.ones((r, kk), bool)
            first[:, 1:] = sc[:, 1:] != sc[:, :-1]
            keep = np.zeros((r, kk), bool)
            np.put_along_axis(keep, order, first, axis=1)
            rr, cc = np.nonzero(keep)
            xr = x[todo][rr]
            tv = self.tris[cand[rr, cc]]
            cpk = closest_points_on_triangles(xr, self.points[tv[:, 0]], self.points[tv[:, 1]], self.points[tv[:, 2]])
            dd = np.full((r, kk), np.inf)
            dd[rr, cc] = np.linalg.norm(cpk - xr, axis=1)
            at = np.zeros((r, kk), np.int64)
            at[rr, cc] = np.arange(len(rr))
            best = np.argmin(dd, axis=1)
            rows = np.arange(r)
            dist[todo] = dd[rows, best]
            tri[todo] = cand[rows, best]
            closest[todo] = cpk[at[rows, best]]
            if k >= ns:
                break
            # unseen samples are at least d_s[:, -1] away; their triangles at least that minus R
            unsure = d_s[:, -1] <= dist[todo] + self.radius
            todo = todo[unsure]
            k = min(2 * k, ns)
        return dist, tri, closest

    def nearest_facing(self, x: np.ndarray, normals: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest triangle, preferring among those within ``nearest + tol`` the one most parallel to `normals`.

        Parameters
        ----------
        x : (q, 3) float64
        normals : (q, 3) float64
        tol : float

        Returns
        -------
        dist : (q,) float64
        tri : (q,) int64
        """
        dist, tri, _ = self.query(x)
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        k = min(32, len(self.samples))
        _, i_s = self.tree.query(x, k=k)
        cand = self.owner[np.asarray(i_s).reshape(len(x), -1)]
        cand = np.concatenate([tri[:, None], cand], axis=1)
        xr = np.repeat(x, cand.shape[1], axis=0)
        tv = self.tris[cand.reshape(-1)]
        p0, p1, p2 = self.points[tv[:, 0]], self.points[tv[:, 1]], self.points[tv[:, 2]]
        dd = np.linalg.norm(closest_points_on_triangles(xr, p0, p1, p2) - xr, axis=1).reshape(cand.shape)
        tn = np.cross(p1 - p0, p2 - p0)
        tn /= np.maximum(np.linalg.norm(tn, axis=1, keepdims=True), 1e-300)
        nn = np.asarray(normals, dtype=np.float64)
        nn = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-300)
        cos = np.abs(np.einsum("ij,ij->i", tn, np.repeat(nn, cand.shape[1], axis=0))).reshape(cand.shape)
        score = np.where(dd <= dist[:, None] + tol, cos, -1.0)
        pick = np.argmax(score, axis=1)
        rows = np.arange(len(x))
        return dd[rows, pick], cand[rows, pick]


def ray_triangle_params(
    o: FloatArray, d: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:
    """Moller-Trumbore for the ray ``o + t d`` against triangles (a, b, c), all (k, 3).

    Returns per triangle the ray parameter `t`, the barycentric `u`, `v` of the
    crossing of the triangle's plane, and `ok` (the ray is not parallel to it);
    each caller decides what counts as a hit.
    """
    e1, e2 = b - a, c - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-300
    inv = np.zeros_like(det)
    inv[ok] = 1.0 / det[ok]
    s = o - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return t, u, v, ok


def ray_hits(o: FloatArray, d: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray, eps: float = 0.0) -> FloatArray:
    """Ray parameters of all hits of the ray ``o + t d`` with triangles (a, b, c), edges included (within `eps`)."""
    t, u, v, ok = ray_triangle_params(o, d, a, b, c)
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps)
    return t[hit]


def seed_inside(
    tri: FloatArray, obstacles: FloatArray | None = None, n_try: int = 16
) -> FloatArray | None:
    """A point strictly inside the closed outward-oriented triangle surface `tri` (t, 3, 3), or None.

    From the centroids of the largest triangles a ray goes inward; the midpoint
    between the start and the first hit with the surface (or with `obstacles`,
    more triangles (o, 3, 3) that the point must also avoid, e.g. other bodies)
    lies in the cell just behind that triangle.  The widest such chord wins,
    after a generalized-winding-number check against `tri`.  Robust for
    non-convex solids.
    """
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    every = tri if obstacles is None or len(obstacles) == 0 else np.concatenate([tri, obstacles])
    A, B, C = every[:, 0], every[:, 1], every[:, 2]
    cr = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cr, axis=1)
    best, best_len = None, -1.0
    for ti in np.argsort(-area2)[:n_try].tolist():
        if area2[ti] <= 0:
            continue
        nrm = cr[ti] / area2[ti]
        start = (a[ti] + b[ti] + c[ti]) / 3.0
        hits = ray_hits(start, -nrm, A, B, C)
        hits = hits[hits > 1e-9 * math.sqrt(area2[ti])]
        if len(hits) == 0:
            continue
        tmin = float(hits.min())
        if tmin > best_len:
            p = start - nrm * (0.5 * tmin)
            if winding_number(p, a, b, c) > 0.5:
                best, best_len = p, tmin
    return best


def inside(q: FloatArray, tri: FloatArray) -> np.ndarray:
    """(k,) bool: points `q` (k, 3) inside the closed triangle soup `tri` (t, 3, 3), by ray parity.

    Three rays per point (Moller-Trumbore), majority vote, so that a ray grazing
    an edge or vertex does not decide alone.  A fan-triangulated planar polygon
    covers each point of its plane a number of times with the parity of the
    even-odd rule, which is all a parity test needs.
    """
    if len(q) == 0 or len(tri) == 0:
        return np.zeros(len(q), bool)
    a = tri[:, 0]
    e1, e2 = tri[:, 1] - a, tri[:, 2] - a
    votes = np.zeros(len(q), np.int64)
    chunk = max(1, 2_000_000 // len(tri))
    for d in RAYS:
        p = cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = det != 0
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        for s in range(0, len(q), chunk):
            t = q[s : s + chunk, None, :] - a[None]
            u = np.einsum("kij,ij->ki", t, p) * inv
            qv = cross(t, e1)
            v = (qv @ d) * inv
            w = np.einsum("kij,ij->ki", qv, e2) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (w > 0)
            votes[s : s + chunk] += hit.sum(axis=1) % 2
    return votes >= 2


def hausdorff(points_a: FloatArray, faces_a: IntArray, points_b: FloatArray, faces_b: IntArray) -> tuple[float, float]:
    """One-sided vertex Hausdorff distances: (max over A's vertices of the distance to surface B, and B -> A).

    Exact point-triangle distances through :class:`TriangleLocator`; the
    vertices of each surface are its samples (as ``mesh.info`` and repair report them).
    """
    fa, fb = np.asarray(faces_a, np.int64), np.asarray(faces_b, np.int64)
    va, vb = np.asarray(points_a, np.float64)[np.unique(fa)], np.asarray(points_b, np.float64)[np.unique(fb)]
    d_ab = float(TriangleLocator(points_b, fb).query(va)[0].max())
    d_ba = float(TriangleLocator(points_a, fa).query(vb)[0].max())
    return d_ab, d_ba


def locate_in_tets(points: FloatArray, tets: IntArray, x: FloatArray, k: int = 16) -> tuple[IntArray, FloatArray]:
    """The tet of the mesh (`points`, `tets`) holding each point `x`, and its barycentric coordinates.

    Among the `k` tets with the nearest centroids, the one whose smallest
    barycentric coordinate is largest (>= 0: inside).  Outside the mesh (or where
    none of the `k` holds the point): a tet at the nearest mesh point, with
    coordinates 1 there and 0 elsewhere (the nearest node's value, not an
    extrapolation).
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points, np.float64)
    t = np.asarray(tets, np.int64)
    x = np.asarray(x, np.float64).reshape(-1, 3)
    k = int(min(k, len(t)))
    tree = cKDTree(p[t].mean(axis=1))
    _, cand = tree.query(x, k=k)
    cand = np.asarray(cand).reshape(len(x), k)
    best_t = np.zeros(len(x), np.int64)
    best_b = np.zeros((len(x), 4))
    best_m = np.full(len(x), -np.inf)
    for j in range(k):
        tj = t[cand[:, j]]
        a = p[tj[:, 0]]
        m = np.stack([p[tj[:, 1]] - a, p[tj[:, 2]] - a, p[tj[:, 3]] - a], axis=2)  # (n, 3, 3) columns
        ok = np.abs(np.linalg.det(m)) > 0
        lam = np.zeros((len(x), 3))
        if np.any(ok):
            lam[ok] = np.linalg.solve(m[ok], (x - a)[ok][:, :, None])[:, :, 0]
        b = np.c_[1.0 - lam.sum(axis=1), lam]
        mn = np.where(ok, b.min(axis=1), -np.inf)
        better = mn > best_m
        best_m[better], best_t[better], best_b[better] = mn[better], cand[better, j], b[better]
    out = best_m < -1e-12
    if np.any(out):
        used = np.unique(t)
        _, near = cKDTree(p[used]).query(x[out])
        node = used[np.asarray(near)]
        # a tet holding that node: the first one in the tet list
        first = np.full(len(p), -1, np.int64)
        flat = t.reshape(-1)
        first[flat[::-1]] = np.repeat(np.arange(len(t)), 4)[::-1]
        ti = first[node]
        best_t[out] = ti
        best_b[out] = (t[ti] == node[:, None]).astype(np.float64)
    return best_t, best_b
