"""``pytetwild``: fTetWild in process, through the pytetwild bindings.

fTetWild (Hu et al. 2020) meshes a triangle soup robustly -- self-intersections,
small gaps and near-degenerate input included -- and approximates the boundary
within an envelope of ``epsilon x bounding-box diagonal``.  It knows nothing of
regions, holes or facet markers, so this backend recovers them:

1. The PLC is triangulated (:func:`tetpipe._triangulate.triangulate_plc`) and
   meshed with fTetWild's filtering *off* (``disable_filtering``): the output
   fills a box around the input, with the input surface embedded (tracked)
   within the envelope.
2. Interior faces of that mesh lying on the input surface (all three vertices
   and the centroid within the envelope) cut the tet adjacency graph into
   components (a flood fill).
3. The input surface is split into *shells*: around every edge the incident
   triangles are sorted by angle, and the two triangle sides bounding each wedge
   are joined; each connected set of sides bounds one cell of the PLC.  The
   generalized winding number (van Oosterom & Strackee's solid angle, summed
   with each side's outward orientation) of every shell is 0 or +-1 away from
   it, so the vector of rounded winding numbers identifies the cell a point is
   in -- exactly for a valid PLC, and sensibly for a self-intersecting soup.
   A few tets per component are classified (all of a component's tets when its
   samples disagree); the cell holding a region seed gets its attribute, cells
   holding a hole point and the outside (all winding numbers 0) are removed,
   other enclosed cells get attribute 0, as TetGen does with ``-A``.
4. Boundary and interface triangles get the marker of the nearest input facet
   (exact point-triangle distance; a normal test breaks ties at edges).

Shared options: ``max_volume`` becomes fTetWild's ideal edge length, that of a
regular tet of that volume, ``edge = (6 sqrt(2) V)^(1/3)``; per-region volume
bounds have no fTetWild counterpart besides a sizing field, so the smallest bound
is applied everywhere (recorded in ``info``).  ``radius_edge``/``min_dihedral``
have no counterpart either (fTetWild optimizes the AMIPS energy, ``stop_energy``)
and are ignored with a warning.  fTetWild's own options pass through.

The geometric kernels here (:class:`TriangleLocator`, :func:`closest_points_on_triangles`,
:func:`winding_signatures`, :func:`surface_shells`) are also used by
:mod:`tetpipe.compare`.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from .. import poly
from ..errors import BackendError, BackendUnavailable, OptionError
from ..mesh import TET_FACES, TetMesh, boundary_faces
from . import _isolate
from ._common import edge_length_for_volume, package_available, package_version

__all__ = [
    "tetrahedralize",
    "available",
    "version",
    "edge_length_for_volume",
    "TriangleLocator",
    "closest_points_on_triangles",
    "surface_shells",
    "winding_signatures",
    "region_sizing_field",
]

NAME = "pytetwild"

#: recommendations-check errors this backend copes with (fTetWild meshes within an
#: envelope of the input, so a self-intersecting surface still gives a valid mesh)
TOLERATES = frozenset({"self-intersection"})


def available() -> bool:
    return package_available("pytetwild")


def version() -> str:
    return package_version("pytetwild", "{name} {version} (fTetWild)")


# ============================================================================ geometry kernels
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
            xr = np.repeat(x[todo], cand.shape[1], axis=0)
            tv = self.tris[cand.reshape(-1)]
            cp = closest_points_on_triangles(xr, self.points[tv[:, 0]], self.points[tv[:, 1]], self.points[tv[:, 2]])
            dd = np.linalg.norm(cp - xr, axis=1).reshape(len(todo), -1)
            best = np.argmin(dd, axis=1)
            rows = np.arange(len(todo))
            dist[todo] = dd[rows, best]
            tri[todo] = cand[rows, best]
            closest[todo] = cp.reshape(len(todo), -1, 3)[rows, best]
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


def surface_shells(points: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, int]:
    """Split a triangle surface into shells: connected sets of triangle sides bounding one cell.

    Around every edge the incident triangles are sorted by angle; the sides of
    two angular neighbours that face the wedge between them are joined.  A
    boundary edge joins a triangle's two sides.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64

    Returns
    -------
    side_shell : (t, 2) int64
        Shell of each triangle's front (``[:, 0]``, the side its normal points
        into) and back (``[:, 1]``) side.
    n_shells : int
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    t = len(tris)
    e0 = tris[:, [0, 1, 2]].reshape(-1)
    e1 = tris[:, [1, 2, 0]].reshape(-1)
    opp = tris[:, [2, 0, 1]].reshape(-1)
    owner = np.repeat(np.arange(t), 3)
    lo, hi = np.minimum(e0, e1), np.maximum(e0, e1)
    p_lo, p_hi, p_op = points[lo], points[hi], points[opp]
    d = p_hi - p_lo
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    w = p_op - p_lo
    w -= np.einsum("ij,ij->i", w, d)[:, None] * d
    # group the (triangle, edge) incidences by undirected edge
    order = np.lexsort((hi, lo))
    lo_s, hi_s = lo[order], hi[order]
    start = np.ones(len(order), bool)
    start[1:] = (lo_s[1:] != lo_s[:-1]) | (hi_s[1:] != hi_s[:-1])
    group = np.cumsum(start) - 1
    first = np.flatnonzero(start)
    # angle of each wing around the edge, measured from the group's first wing
    u = w[order][first][group]
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    ds = d[order]
    v = np.cross(ds, u)
    ws = w[order]
    theta = np.arctan2(np.einsum("ij,ij->i", ws, v), np.einsum("ij,ij->i", ws, u))
    o2 = np.lexsort((theta, group))
    inc = order[o2]  # incidences sorted by (edge, angle)
    g = group[o2]
    gstart = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    gend = np.r_[gstart[1:], len(g)]
    nxt = np.arange(len(g)) + 1
    nxt[gend - 1] = gstart  # cyclic successor within the edge's fan
    # which side of the triangle faces increasing angle: front iff n . (d x w) > 0
    tn = np.cross(points[tris[:, 1]] - points[tris[:, 0]], points[tris[:, 2]] - points[tris[:, 0]])
    faces_inc = np.einsum("ij,ij->i", tn[owner], np.cross(d, w)) > 0
    side_inc = 2 * owner + np.where(faces_inc, 0, 1)  # side facing increasing angle
    side_dec = 2 * owner + np.where(faces_inc, 1, 0)
    a_side = side_inc[inc]
    b_side = side_dec[inc[nxt]]
    graph = coo_matrix((np.ones(len(a_side)), (a_side, b_side)), shape=(2 * t, 2 * t))
    n, labels = connected_components(graph, directed=False)
    return labels.reshape(t, 2).astype(np.int64), int(n)


def _solid_angles(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(q, t) signed solid angle of each triangle seen from each point (van Oosterom & Strackee 1983)."""
    ra = a[None] - x[:, None]
    rb = b[None] - x[:, None]
    rc = c[None] - x[:, None]
    la, lb, lc = (np.linalg.norm(r, axis=2) for r in (ra, rb, rc))
    num = np.einsum("qtk,qtk->qt", ra, np.cross(rb, rc))
    den = (
        la * lb * lc
        + np.einsum("qtk,qtk->qt", ra, rb) * lc
        + np.einsum("qtk,qtk->qt", ra, rc) * lb
        + np.einsum("qtk,qtk->qt", rb, rc) * la
    )
    return 2.0 * np.arctan2(num, den)


def winding_signatures(
    x: np.ndarray, points: np.ndarray, tris: np.ndarray, side_shell: np.ndarray, n_shells: int, chunk: int = 1_000_000
) -> np.ndarray:
    """Rounded generalized winding number of every shell at every point.

    Each side contributes its triangle's solid angle with the orientation
    pointing out of the cell it faces (back side: as is; front side: reversed).

    Parameters
    ----------
    x : (q, 3) float64
    points : (n, 3) float64
    tris : (t, 3) int64
    side_shell : (t, 2) int64
        From :func:`surface_shells`.
    n_shells : int
    chunk : int
        Point-triangle pairs evaluated at once.

    Returns
    -------
    (q, n_shells) int8
    """
    from scipy.sparse import coo_matrix

    t = len(tris)
    rows = np.r_[np.arange(t), np.arange(t)]
    cols = np.r_[side_shell[:, 0], side_shell[:, 1]]
    vals = np.r_[-np.ones(t), np.ones(t)] / (4.0 * math.pi)
    S = coo_matrix((vals, (rows, cols)), shape=(t, n_shells)).tocsr()
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(x), n_shells), np.int8)
    step = max(1, chunk // max(t, 1))
    for s0 in range(0, len(x), step):
        om = _solid_angles(x[s0 : s0 + step], a, b, c)
        out[s0 : s0 + step] = np.rint(np.asarray((S.T @ om.T).T)).astype(np.int8)
    return out


def region_sizing_field(
    plc: poly.PLC, tris: np.ndarray, edge_default: float, max_volume: float | None = None, n: int = 16
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A background mesh carrying each region's target edge length (for fTetWild's ``--bg-mesh``).

    A grid of about `n` cells along the longest side of the (10 % enlarged)
    bounding box, each cell split into 6 Kuhn tets; every grid point gets the
    edge of the regular tet of its cell's volume bound (region ``max_volume``,
    capped by the global `max_volume`), `edge_default` where there is none.

    Returns
    -------
    points : (b, 3) float64
    tets : (c, 4) int32
    values : (b,) float64
    """
    lo, hi = plc.points[np.unique(tris)].min(axis=0), plc.points[np.unique(tris)].max(axis=0)
    pad = 0.1 * (hi - lo).max()
    lo, hi = lo - pad, hi + pad
    h = (hi - lo).max() / n
    dims = np.maximum(np.ceil((hi - lo) / h).astype(int), 1)
    axes = [np.linspace(lo[k], lo[k] + dims[k] * h, dims[k] + 1) for k in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    nx, ny, nz = dims + 1

    def vid(i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
        return (i * ny + j) * nz + k

    ci, cj, ck = (a.ravel() for a in np.meshgrid(*(np.arange(d) for d in dims), indexing="ij"))
    corner = np.stack([vid(ci + (b & 1), cj + ((b >> 1) & 1), ck + ((b >> 2) & 1)) for b in range(8)], axis=1)
    # Kuhn: paths 0 -> a -> b -> 7 through the cube's corners (bits x, y, z)
    kuhn = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])
    tets = corner[:, kuhn].reshape(-1, 4)
    side_shell, n_sh = surface_shells(plc.points, tris)
    sig_p = winding_signatures(pts, plc.points, tris, side_shell, n_sh)
    sig_r = winding_signatures(plc.regions[:, :3], plc.points, tris, side_shell, n_sh)
    values = np.full(len(pts), float(edge_default))
    for sig, reg in zip(sig_r, plc.regions):
        vol = reg[4] if reg[4] > 0 else math.inf
        if max_volume is not None:
            vol = min(vol, max_volume)
        if math.isfinite(vol) and np.any(sig != 0):
            values[np.all(sig_p == sig, axis=1)] = edge_length_for_volume(vol)
    return pts, tets.astype(np.int32), values


# ============================================================================ the backend
def _kernel(arrays: dict[str, np.ndarray], options: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker side: one fTetWild call on the triangle soup."""
    from pytetwild import PyfTetWildWrapper

    _isolate.failure_hook(options)
    bg = arrays.get("bg_points")
    bg_v = np.zeros((0, 3)) if bg is None else np.array(bg, dtype=np.float64)
    bg_t = np.zeros((0, 4), np.int32) if bg is None else np.array(arrays["bg_tets"], dtype=np.int32)
    bg_s = np.zeros(0) if bg is None else np.array(arrays["bg_values"], dtype=np.float64).ravel()
    t0 = time.perf_counter()
    v, t = PyfTetWildWrapper.tetrahedralize_mesh(
        np.array(arrays["points"], dtype=np.float64),
        np.array(arrays["tris"], dtype=np.uint32),
        bool(options["optimize"]),
        not bool(options["simplify"]),
        float(options["edge_length_fac"]),
        float(options["edge_length_abs"]),
        float(options["epsilon"]),
        float(options["stop_energy"]),
        bool(options["coarsen"]),
        int(options["num_threads"]),
        int(options["num_opt_iter"]),
        int(options["loglevel"]),
        bool(options["quiet"]),
        False,  # vtk_ordering
        True,  # disable_filtering: we classify the tets ourselves
        bg_v,
        bg_t,
        bg_s,
    )
    secs = time.perf_counter() - t0
    return {"points": np.asarray(v, np.float64), "tets": np.asarray(t, np.int64)}, {"seconds_backend": secs}


def tetrahedralize(
    plc: poly.PLC,
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    timeout: float | None = None,
    isolate: bool = True,
    epsilon: float = 1e-3,
    edge_length_fac: float | None = None,
    edge_length_abs: float | None = None,
    stop_energy: float = 10.0,
    optimize: bool = True,
    simplify: bool = True,
    coarsen: bool = False,
    num_threads: int = 0,
    num_opt_iter: int = 80,
    sizing_field: tuple[Any, Any, Any] | None = None,
    loglevel: int = 6,
    quiet: bool = True,
    samples_per_component: int = 8,
    _test_hook: str | None = None,
    **unknown: Any,
) -> TetMesh:
    """Mesh `plc` with fTetWild, recovering regions, holes and facet markers.

    Parameters
    ----------
    plc : PLC
    max_volume : float, optional
        Mapped to the ideal edge length ``(6 sqrt(2) max_volume)^(1/3)`` (the
        regular tet of that volume), unless `edge_length_abs`/`edge_length_fac`
        is given.  Without any, the smallest region volume bound is used, and
        without that fTetWild's default (``edge_length_fac=0.05``).
    radius_edge, min_dihedral : float, optional
        No fTetWild counterpart: ignored with a warning.
    timeout : float, optional
        Seconds before the worker is killed (needs ``isolate=True``).
    isolate : bool
        Run fTetWild in a child process (default).
    epsilon : float
        fTetWild's envelope, relative to the bounding-box diagonal.
    edge_length_fac, edge_length_abs : float, optional
        fTetWild's ideal edge length, relative to the diagonal or absolute.
    stop_energy, optimize, simplify, coarsen, num_threads, num_opt_iter, loglevel, quiet
        fTetWild's own options (see ``pytetwild.tetrahedralize``).
    sizing_field : (points (b, 3), tets (c, 4), values (b,)), optional
        Background mesh with target edge lengths (fTetWild's ``--bg-mesh``).
    samples_per_component : int
        Tets classified per flood-fill component (all of them when they disagree).

    Returns
    -------
    TetMesh
        ``info``: backend, version, the fTetWild options, ``edge_length``,
        ``envelope`` (absolute), ``seconds_backend`` (fTetWild alone),
        ``seconds_isolation``, ``seconds_classify``, ``n_components``,
        ``n_shells``, ``n_tets_background``.
    """
    if unknown:
        raise OptionError(f"unknown option(s) for the pytetwild backend: {', '.join(sorted(unknown))}")
    if not available():
        raise BackendUnavailable("pytetwild is not installed: pip install pytetwild", backend=NAME)
    if timeout is not None and not isolate:
        raise OptionError("`timeout` needs isolate=True (an in-process native call cannot be interrupted)")
    if not 0 < float(epsilon) < 1:
        raise OptionError(f"`epsilon` must be in (0, 1), got {epsilon!r}")
    ignored = [n for n, v in (("radius_edge", radius_edge), ("min_dihedral", min_dihedral)) if v is not None]
    if ignored:
        warnings.warn(
            f"pytetwild has no {' / '.join(ignored)} bound (fTetWild optimizes the AMIPS energy; see `stop_energy`); "
            "ignored",
            stacklevel=3,
        )
    from .._triangulate import triangulate_plc
    from .tetgen import default_timeout

    t0 = time.perf_counter()
    tris, tri_facet = triangulate_plc(plc)
    if len(tris) < 4:
        raise BackendError(f"the PLC's facets give only {len(tris)} triangles; a closed surface needs 4", "", NAME)
    t_tri = time.perf_counter() - t0
    lo, hi = plc.points[np.unique(tris)].min(axis=0), plc.points[np.unique(tris)].max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if not diag > 0:
        raise BackendError("the PLC has zero extent", "", NAME)
    size_note = None
    reg_v = plc.regions[:, 4] if len(plc.regions) else np.zeros(0)
    if edge_length_abs is None and edge_length_fac is None:
        if np.any(reg_v > 0) and sizing_field is None and optimize:
            # per-region volume bounds: fTetWild's only local control is a sizing field
            edge_default = edge_length_for_volume(max_volume) if max_volume is not None else 0.05 * diag
            sizing_field = region_sizing_field(plc, tris, edge_default, max_volume)
            # fTetWild only refines below its global ideal edge: make that the coarsest target
            edge_length_abs = float(np.max(sizing_field[2]))
            size_note = "per-region volume bounds applied through a background sizing field"
        elif np.any(reg_v > 0):
            vol = float(reg_v[reg_v > 0].min())
            vol = vol if max_volume is None else min(vol, max_volume)
            edge_length_abs = edge_length_for_volume(vol)
            size_note = "per-region volume bounds: the smallest applied everywhere (no sizing field without optimize)"
        elif max_volume is not None:
            edge_length_abs = edge_length_for_volume(max_volume)
    if edge_length_fac is not None and not 0 < float(edge_length_fac) <= 1:
        raise OptionError(f"`edge_length_fac` must be in (0, 1], got {edge_length_fac!r}")
    if edge_length_abs is not None and not float(edge_length_abs) > 0:
        raise OptionError(f"`edge_length_abs` must be positive, got {edge_length_abs!r}")
    opts: dict[str, Any] = {
        "optimize": optimize,
        "simplify": simplify,
        "edge_length_fac": 0.05 if edge_length_fac is None else float(edge_length_fac),
        "edge_length_abs": 0.0 if edge_length_abs is None else float(edge_length_abs),
        "epsilon": float(epsilon),
        "stop_energy": float(stop_energy),
        "coarsen": coarsen,
        "num_threads": int(num_threads),
        "num_opt_iter": int(num_opt_iter),
        "loglevel": int(loglevel),
        "quiet": bool(quiet),
    }
    info_opts = dict(opts)
    if _test_hook is not None:
        opts["_test_hook"] = _test_hook
    arrays: dict[str, np.ndarray] = {"points": plc.points, "tris": tris}
    if sizing_field is not None:
        if not optimize:
            raise OptionError("a `sizing_field` needs optimize=True (fTetWild applies it while optimizing)")
        bp, bt, bv = (np.asarray(a) for a in sizing_field)
        if bp.ndim != 2 or bp.shape[1] != 3 or bt.ndim != 2 or bt.shape[1] != 4 or bv.shape != (len(bp),):
            raise OptionError("`sizing_field` must be (points (b, 3), tets (c, 4), values (b,))")
        arrays.update(bg_points=bp, bg_tets=bt, bg_values=bv)
    if timeout is None and isolate:
        est_v = max_volume if max_volume is not None else (edge_length_abs or 0.05 * diag) ** 3 / 8.5
        timeout = 3 * default_timeout(plc, est_v)  # fTetWild is several times slower than TetGen
    out, info = _isolate.call(f"{__name__}:_kernel", arrays, opts, backend=NAME, isolate=isolate, timeout=timeout)
    t1 = time.perf_counter()
    envelope = float(epsilon) * diag
    mesh, cinfo = _classify(plc, tris, tri_facet, out["points"], out["tets"], envelope, samples_per_component)
    mesh.info.update(
        info,
        backend=NAME,
        version=version(),
        options=info_opts,
        edge_length=opts["edge_length_abs"] or opts["edge_length_fac"] * diag,
        envelope=envelope,
        seconds_triangulate=t_tri,
        seconds_classify=time.perf_counter() - t1,
        **cinfo,
    )
    if size_note:
        mesh.info["note"] = size_note
    return mesh


def _classify(
    plc: poly.PLC,
    tris: np.ndarray,
    tri_facet: np.ndarray,
    points: np.ndarray,
    tets: np.ndarray,
    envelope: float,
    samples_per_component: int,
) -> tuple[TetMesh, dict[str, Any]]:
    """Regions, holes and markers for fTetWild's unfiltered output (steps 2-4 of the module doc)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(tets) == 0:
        raise BackendError("fTetWild returned no tetrahedra", "", NAME)
    bg = TetMesh(points=points, tets=tets).oriented()
    points, tets = bg.points, bg.tets
    m = len(tets)
    loc = TriangleLocator(plc.points, tris)
    tol = 1.5 * envelope  # fTetWild guarantees envelope distance; margin for round-off
    d_pt, _, _ = loc.query(points)
    near = d_pt <= tol
    # interior faces (shared by two tets) and whether they lie on the input surface
    allf = tets[:, TET_FACES].reshape(-1, 3)
    key = np.sort(allf, axis=1)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    ia = order[:-1][same]
    ib = order[1:][same]
    fa = allf[ia]
    on = np.all(near[fa], axis=1)
    if np.any(on):
        idx = np.flatnonzero(on)
        dc, _, _ = loc.query(points[fa[idx]].mean(axis=1))
        on[idx] = dc <= tol
    ta, tb = ia[~on] // 4, ib[~on] // 4
    graph = coo_matrix((np.ones(len(ta)), (ta, tb)), shape=(m, m))
    n_comp, comp = connected_components(graph, directed=False)
    # sample tets per component
    side_shell, n_shells = surface_shells(plc.points, tris)
    rng = np.random.default_rng(0)
    perm = rng.permutation(m)
    o = perm[np.argsort(comp[perm], kind="stable")]
    cs = comp[o]
    gstart = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    rank = np.arange(m) - np.repeat(gstart, np.diff(np.r_[gstart, m]))
    sample = o[rank < samples_per_component]
    centroid = points[tets].mean(axis=1) if m < 5_000_000 else None

    def cent(ix: np.ndarray) -> np.ndarray:
        return centroid[ix] if centroid is not None else points[tets[ix]].mean(axis=1)

    sig_s = winding_signatures(cent(sample), plc.points, tris, side_shell, n_shells)
    # does each component's sample agree?
    comp_s = comp[sample]
    uniq_s, inv_s = np.unique(sig_s, axis=0, return_inverse=True)
    inv_s = inv_s.reshape(-1)
    lo_ = np.full(n_comp, np.iinfo(np.int64).max)
    hi_ = np.full(n_comp, -1)
    np.minimum.at(lo_, comp_s, inv_s)
    np.maximum.at(hi_, comp_s, inv_s)
    mixed = np.flatnonzero(lo_ != hi_)
    tet_sig_id = lo_[comp]  # signature id per tet (components agree)
    sigs = uniq_s
    n_mixed_tets = 0
    if len(mixed):
        ix = np.flatnonzero(np.isin(comp, mixed))
        n_mixed_tets = len(ix)
        sig_m = winding_signatures(cent(ix), plc.points, tris, side_shell, n_shells)
        allsig, inv_all = np.unique(np.vstack([uniq_s, sig_m]), axis=0, return_inverse=True)
        inv_all = inv_all.reshape(-1)
        tet_sig_id = inv_all[: len(uniq_s)][tet_sig_id]
        tet_sig_id[ix] = inv_all[len(uniq_s) :]
        sigs = allsig
    # label of each signature: -1 outside, -2 hole, else region attribute (0 when unseeded)
    label = np.zeros(len(sigs), np.int64)
    label[~np.any(sigs != 0, axis=1)] = -1

    def match(pts: np.ndarray) -> np.ndarray:
        if len(pts) == 0:
            return np.zeros(0, np.int64)
        sp = winding_signatures(pts, plc.points, tris, side_shell, n_shells)
        eq = np.all(sp[:, None, :] == sigs[None, :, :], axis=2)
        return np.where(eq.any(axis=1), np.argmax(eq, axis=1), -1)

    for s_id, attr in zip(match(plc.regions[:, :3]), plc.regions[:, 3]):
        if s_id >= 0 and label[s_id] != -1:
            label[s_id] = int(attr)
    for s_id in match(plc.holes):
        if s_id >= 0:
            label[s_id] = -2
    tet_label = label[tet_sig_id]
    keep = tet_label >= 0
    if not np.any(keep):
        raise BackendError(
            "no tetrahedron is inside the input surface (an open surface, or holes covering every cell?)", "", NAME
        )
    kt = tets[keep]
    regions = tet_label[keep].astype(np.int32)
    used = np.zeros(len(points), bool)
    used[kt.reshape(-1)] = True
    new = np.cumsum(used) - 1
    pts = points[used]
    kt = new[kt]
    faces, _ = boundary_faces(kt, regions)
    fp = pts[faces]
    fn = np.cross(fp[:, 1] - fp[:, 0], fp[:, 2] - fp[:, 0])
    _, ftri = loc.nearest_facing(fp.mean(axis=1), fn, tol)
    markers = plc.facet_markers[tri_facet[ftri]]
    mesh = TetMesh(points=pts, tets=kt, tet_regions=regions, faces=faces, face_markers=markers)
    info = {
        "n_tets_background": m,
        "n_components": int(n_comp),
        "n_shells": n_shells,
        "n_tets_classified_individually": n_mixed_tets,
    }
    return mesh, info
