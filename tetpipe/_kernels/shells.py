"""Triangle surfaces as cells: shells (connected sides bounding one cell), solid angles, winding numbers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._typing import FloatArray, IntArray
from .arrays import unit


@dataclass(frozen=True)
class Fans:
    """A triangle surface's edges with the triangles around each in radial order, and its shells.

    Half-edge ``3 T + k`` runs from ``tris[T, k]`` to ``tris[T, (k + 1) % 3]``;
    side ``2 T`` of triangle ``T`` is its front (the side its normal points
    into), ``2 T + 1`` its back.

    Attributes
    ----------
    edges : (e, 2) int64
        Undirected edges ``(lo, hi)``, sorted.
    he_edge : (3t,) int64
        Edge of each half-edge.
    edge_count : (e,) int64
        Triangles around each edge.
    order : (3t,) int64
        Half-edges sorted by edge, then by angle around it (slot ``i``).
    group_start : (e,) int64
        First slot of each edge in `order`.
    after : (3t,) int64
        The half-edge following slot ``i``'s cyclically around its edge.
    side_shell : (t, 2) int64
        Shell of each triangle's front and back side.
    wedge_shell : (3t,) int64
        Shell of the wedge between slot ``i``'s triangle and the next one.
    n_shells : int
    """

    edges: IntArray
    he_edge: IntArray
    edge_count: IntArray
    order: IntArray
    group_start: IntArray
    after: IntArray
    side_shell: IntArray
    wedge_shell: IntArray
    n_shells: int


def surface_fans(points: FloatArray, tris: IntArray) -> Fans:
    """Sort the triangles around every edge by angle and join the facing sides into shells.

    Around every edge the incident triangles are sorted by angle; the sides of
    two angular neighbours that face the wedge between them are joined.  A
    boundary edge joins a triangle's two sides.  Connected sets of joined sides
    are *shells*: the oriented boundaries of the cells the surface bounds.

    Parameters
    ----------
    points : (n, 3) float64
    tris : (t, 3) int64
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    points = np.asarray(points, np.float64)
    tris = np.asarray(tris, np.int64).reshape(-1, 3)
    t = len(tris)
    he_a = tris.reshape(-1)
    he_b = tris[:, [1, 2, 0]].reshape(-1)
    he_c = tris[:, [2, 0, 1]].reshape(-1)
    he_tri = np.repeat(np.arange(t), 3)
    lo, hi = np.minimum(he_a, he_b), np.maximum(he_a, he_b)
    n = max(len(points), 1)
    ukey, he_edge, count = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    he_edge = he_edge.reshape(-1)
    edges = np.stack([ukey // n, ukey % n], axis=1)
    # angle of each wing around its edge, from the edge's first half-edge's wing
    axis = unit(points[edges[:, 1]] - points[edges[:, 0]])
    ax = axis[he_edge]
    d = points[he_c] - points[edges[he_edge, 0]]
    d -= np.einsum("ij,ij->i", d, ax)[:, None] * ax
    first = np.zeros(len(edges), np.int64)
    first[he_edge[::-1]] = np.arange(len(he_edge))[::-1]
    r1 = unit(d[first])
    r2 = np.cross(axis, r1)
    ang = np.arctan2(np.einsum("ij,ij->i", d, r2[he_edge]), np.einsum("ij,ij->i", d, r1[he_edge]))
    order = np.lexsort((ang, he_edge))
    group_start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    e_sorted = he_edge[order]
    pos = np.arange(len(order))
    last = pos == (group_start + count - 1)[e_sorted]
    after = order[np.where(last, group_start[e_sorted], pos + 1)]
    # the side of slot i's triangle facing increasing angle is its front iff the half-edge runs lo -> hi
    # (its normal (b - a) x (c - a) is the edge's axis x the wing); it faces the next triangle's other side
    along = he_a < he_b
    s_inc = 2 * he_tri[order] + np.where(along[order], 0, 1)
    s_dec = 2 * he_tri[after] + np.where(along[after], 1, 0)
    graph = coo_matrix((np.ones(len(order)), (s_inc, s_dec)), shape=(2 * t, 2 * t))
    n_shells, labels = connected_components(graph, directed=False)
    return Fans(
        edges=edges,
        he_edge=he_edge,
        edge_count=count.astype(np.int64),
        order=order,
        group_start=group_start,
        after=after,
        side_shell=labels.reshape(t, 2).astype(np.int64),
        wedge_shell=labels[s_inc].astype(np.int64),
        n_shells=int(n_shells),
    )


def surface_shells(points: FloatArray, tris: IntArray) -> tuple[IntArray, int]:
    """Split a triangle surface into shells: connected sets of triangle sides bounding one cell.

    See :func:`surface_fans`.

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
    f = surface_fans(points, tris)
    return f.side_shell, f.n_shells


def shell_volumes(points: FloatArray, tris: IntArray, side_shell: IntArray, n_shells: int) -> FloatArray:
    """(n_shells,) volume each shell encloses, signed by the normal pointing out of its cell (Eq. 1: det / 6).

    A back side counts its triangle as it is, a front side reversed (its normal
    points into the cell).  The shell bounding a cell from outside is positive,
    a cavity's or the unbounded outside's negative.  Translation invariant for
    closed shells only: pass points centred on the geometry for round-off.
    """
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    return np.bincount(side_shell[:, 1], vol, n_shells) - np.bincount(side_shell[:, 0], vol, n_shells)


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


# ---------------------------------------------------------------------------- defects of a triangle surface
def _edges(faces: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    key = np.stack([np.minimum(u, v), np.maximum(u, v)], 1)
    uk, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return u, v, uk, inv.reshape(-1), cnt  # type: ignore[return-value]


def _where(points: FloatArray, ids: IntArray, n: int = 3) -> str:
    return ", ".join(f"({a}, {b}) at {tuple(round(float(x), 6) for x in points[a])}" for a, b in ids[:n])


def defects(points: FloatArray, faces: IntArray) -> list[tuple[str, int, str]]:
    """What keeps (points, faces) from being a closed, consistently oriented manifold.

    Returns
    -------
    list of (kind, count, where): kinds ``"open"`` (edges of one triangle),
    ``"non-manifold"`` (edges of more than two), ``"orientation"`` (edges used
    twice in the same direction); `where` names the first few edges by vertex
    ids and the coordinates of their first vertex.
    """
    out = []
    if len(faces) == 0:
        return [("empty", 0, "no triangles")]
    u, v, uk, inv, cnt = _edges(faces)
    if np.any(cnt == 1):
        e = uk[cnt == 1]
        out.append(("open", len(e), _where(points, e)))
    if np.any(cnt > 2):
        e = uk[cnt > 2]
        out.append(("non-manifold", len(e), _where(points, e)))
    d, dc = np.unique(np.stack([u, v], 1), axis=0, return_counts=True)
    if np.any(dc > 1):
        e = d[dc > 1]
        out.append(("orientation", len(e), _where(points, e)))
    return out


def connected_pieces(points: FloatArray, faces: IntArray) -> list[tuple[FloatArray, IntArray]]:
    """The connected pieces of a triangle surface (triangles joined through shared vertices), each re-indexed."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(points)
    e = faces[:, [0, 1, 1, 2]].reshape(-1, 2)
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    fl = lab[faces[:, 0]]
    out = []
    for c in np.unique(fl):
        ff = faces[fl == c]
        keep = np.unique(ff)
        remap = np.full(n, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        out.append((points[keep], remap[ff]))
    return out


def enclosed_volume(points: FloatArray, tris: IntArray) -> float:
    """Signed volume a triangle surface encloses, positive when it is wound outwards (Eq. 1: det[a, b, c] / 6)."""
    p = points[tris]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)
