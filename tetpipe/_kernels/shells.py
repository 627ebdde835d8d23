"""Triangle surfaces as cells: shells (connected sides bounding one cell), solid angles, winding numbers."""

from __future__ import annotations

import math

import numpy as np

from .._typing import FloatArray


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


def solid_angles(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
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
        om = solid_angles(x[s0 : s0 + step], a, b, c)
        out[s0 : s0 + step] = np.rint(np.asarray((S.T @ om.T).T)).astype(np.int8)
    return out


def winding_number(p: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray, weights: FloatArray | None = None) -> float:
    """Generalized winding number of one point `p` (3,) against triangles (a, b, c), each (t, 3).

    The sum of the triangles' signed solid angles over 4 pi (van Oosterom &
    Strackee 1983), each optionally multiplied by `weights` (t,) (e.g. +-1 to
    orient the triangles): about 1 inside a closed outward surface, 0 outside.
    """
    om = solid_angles(np.asarray(p, np.float64).reshape(1, 3), a, b, c)[0]
    if weights is not None:
        om = om * weights
    return float(om.sum() / (4.0 * math.pi))
