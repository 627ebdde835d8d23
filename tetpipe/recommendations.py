"""The paper's solid-construction recommendations as checks and automatic fixes.

The paper (section "Solid Construction") recommends

1. faces (preferably quadrilaterals) whose internal angles lie in [30, 160] degrees;
2. more vertices along borders and transitions of direction;
3. where angles fall outside that interval, subdividing faces (a quad into four)
   level by level, stopping before the precision limit at which the Delaunay
   algorithm sees superimposed vertices;

and relies on positively oriented simplices (its Eq. 1, det(K) > 0).

:func:`check` turns these, plus the validity conditions TetGen needs, into a
:class:`Report` of :class:`Finding` s.  :func:`apply` performs the fixes.

Topology rule (how non-manifold edges are told from region interfaces)
----------------------------------------------------------------------
The facets are triangulated and, around every edge, the incident triangles are
sorted by angle.  Each wedge between two consecutive triangles is a piece of one
volume cell, so it glues the side of one triangle to the facing side of the
next.  Connected sets of glued triangle sides are *shells* (the oriented
boundaries of cells); their signed volumes come from Eq. 1 (sum of
``det[a, b, c] / 6``).  In each connected piece of surface the shell of most
negative volume faces the outside.  Then

* an edge with one triangle is **open**;
* an edge with three or more triangles is fine when every wedge around it
  belongs to a different shell (an interface meeting the boundary: regions A, B
  and the outside);
* it is **non-manifold** (an error) when an inner shell - the volume of a
  region - meets itself across the edge: a fin or sheet sticking into it;
* it is an **edge contact** (a warning) when the outside shell of a piece meets
  itself there: two solids touching only along the edge.  TetGen meshes that
  and ``Assembly.to_plc()`` produces it for parts that touch along an edge;
* a piece lying inside another piece's volume (a winding-number test on one
  of its points) is *nested*: its outside faces a region, not the void;
* a facet of a top-level piece both of whose sides face the outside shell is
  **dangling** (it bounds no region);
* a facet on the outside shell of a top-level piece is **inverted** when its
  normal points inwards; a surface with both kinds is **inconsistently
  oriented**.  Interface facets between two regions and nested pieces have no
  preferred orientation and are not judged.

Orientation findings are warnings: TetGen reads facets without orientation and
its tetrahedra are positively oriented either way; they matter to consumers that
use windings (STL export, inside tests).  Other validity findings are errors.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from . import _predicates
from ._triangulate import plane_basis, polygon_normals, triangulate_plc
from ._typing import FloatArray, IntArray
from .errors import GeometryError
from .poly import PLC

__all__ = [
    "Finding",
    "Report",
    "ApplyLog",
    "GeometryWarning",
    "check",
    "apply",
    "corner_angles",
    "triangulate_plc",
    "ERROR_KINDS",
    "WARNING_KINDS",
]

log = logging.getLogger(__name__)

Severity = Literal["error", "warning"]

#: finding kinds that make a PLC invalid
ERROR_KINDS = (
    "invalid",
    "nan",
    "coincident-vertices",
    "degenerate-facet",
    "open-edge",
    "non-manifold-edge",
    "dangling-facet",
    "self-intersection",
)
#: finding kinds that are advice (the paper's recommendations, orientation, planarity)
WARNING_KINDS = (
    "edge-contact",
    "near-contact",
    "inverted-orientation",
    "inconsistent-orientation",
    "non-planar-facet",
    "angle",
    "sparse-transition",
)


# ---------------------------------------------------------------------------- report


class GeometryWarning(UserWarning):
    """A PLC meshes but breaks a recommendation (emitted by :meth:`Report.warn`)."""


@dataclass(frozen=True, eq=False)
class Finding:
    """One problem found by :func:`check`.

    Parameters
    ----------
    kind : str
        One of :data:`ERROR_KINDS` or :data:`WARNING_KINDS`.
    severity : {'error', 'warning'}
    ids : (k,) or (k, 2) int64
        What it concerns; see `id_type`.
    reason : str
        One line, readable on its own.
    id_type : str
        ``'facet'``, ``'point'``, ``'edge'`` (rows of two point ids),
        ``'point-pair'`` or ``'facet-pair'``.
    values : (k,) float64, optional
        A measure per id (the worst angle, the turning angle, ...).
    """

    kind: str
    severity: Severity
    ids: np.ndarray
    reason: str
    id_type: str = "facet"
    values: np.ndarray | None = None

    def __str__(self) -> str:
        return f"{self.severity}: {self.kind}: {self.reason}"


@dataclass(frozen=True, eq=False)
class Report:
    """What :func:`check` found.

    Parameters
    ----------
    findings : tuple of Finding
        Errors first.
    volume : float
        Volume enclosed by the outer boundary of each top-level (not nested)
        connected surface piece, independent of facet orientation.
    signed_volume : float
        Sum of ``det[a, b, c] / 6`` over all facet triangles as wound (Eq. 1);
        equals `volume` for an outward-oriented single solid.
    name : str
    stats : dict
        Sizes and tolerances used.
    """

    findings: tuple[Finding, ...]
    volume: float = math.nan
    signed_volume: float = math.nan
    name: str = "plc"
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No findings at all (neither errors nor warnings)."""
        return not self.findings

    @property
    def errors(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity == "error")

    @property
    def warnings(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity == "warning")

    @property
    def kinds(self) -> set[str]:
        """The kinds of all findings."""
        return {f.kind for f in self.findings}

    def __getitem__(self, kind: str) -> Finding:
        for f in self.findings:
            if f.kind == kind:
                return f
        raise KeyError(kind)

    def __contains__(self, kind: object) -> bool:
        return any(f.kind == kind for f in self.findings)

    def __str__(self) -> str:
        head = f"check of {self.name!r}: "
        if self.ok:
            return head + "no findings"
        lines = [head + f"{len(self.errors)} errors, {len(self.warnings)} warnings"]
        lines += [f"  {f}" for f in self.findings]
        return "\n".join(lines)

    def warn(self, stacklevel: int = 2) -> None:
        """Emit every warning finding as a :class:`GeometryWarning`."""
        import warnings

        for f in self.warnings:
            warnings.warn(f"{self.name!r}: {f.kind}: {f.reason}", GeometryWarning, stacklevel=stacklevel + 1)

    def raise_for_errors(self) -> None:
        """Raise :class:`~tetpipe.errors.GeometryError` listing the errors, if any."""
        if self.errors:
            items = "\n".join(f"  - {f.kind}: {f.reason}" for f in self.errors)
            raise GeometryError(f"{self.name!r} is not a valid PLC ({len(self.errors)} errors):\n{items}")


# ---------------------------------------------------------------------------- helpers


def _as_plc(obj: Any) -> PLC:
    if isinstance(obj, PLC):
        return obj
    to_plc = getattr(obj, "to_plc", None)
    if callable(to_plc):
        import inspect

        try:
            takes_check = "check" in inspect.signature(to_plc).parameters
        except (TypeError, ValueError):
            takes_check = False
        # to_plc() may itself run check(); do not run it twice
        plc = to_plc(check=False) if takes_check else to_plc()
        if isinstance(plc, PLC):
            return plc
        raise GeometryError(f"{type(obj).__name__}.to_plc() returned {type(plc).__name__}, not a PLC")
    raise GeometryError(f"expected a PLC or an object with .to_plc() (Part, Assembly), got {type(obj).__name__}")


def _ids_text(ids: np.ndarray, n: int = 5) -> str:
    ids = np.asarray(ids)
    if ids.ndim == 2:
        items = [f"({a}, {b})" for a, b in ids[:n].tolist()]
    else:
        items = [str(i) for i in ids[:n].tolist()]
    more = f", ... ({len(ids)} in all)" if len(ids) > n else ""
    return ", ".join(items) + more


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _polygon_cycle(po: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Next and previous index (within each polygon) of every entry of polygon_vertices, and its polygon."""
    sizes = np.diff(po)
    s = int(po[-1])
    idx = np.arange(s)
    poly = np.repeat(np.arange(len(sizes)), sizes)
    start = po[:-1][poly]
    size = sizes[poly]
    nxt = start + (idx - start + 1) % np.maximum(size, 1)
    prv = start + (idx - start - 1) % np.maximum(size, 1)
    return nxt, prv, poly


def corner_angles(plc: PLC) -> tuple[FloatArray, IntArray]:
    """Internal angle (degrees) at every polygon vertex, in its polygon's plane.

    Reflex vertices get angles above 180.  Polygons with fewer than 3 vertices
    get nan.

    Returns
    -------
    angles : (s,) float64
        One per entry of ``plc.polygon_vertices``.
    poly : (s,) int64
        Polygon of each entry.
    """
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nxt, prv, poly = _polygon_cycle(po)
    normals = _unit(polygon_normals(plc.points, pv, po))
    p = plc.points[pv]
    e1 = p - plc.points[pv[prv]]
    e2 = plc.points[pv[nxt]] - p
    turn = np.degrees(np.arctan2(np.einsum("ij,ij->i", np.cross(e1, e2), normals[poly]), np.einsum("ij,ij->i", e1, e2)))
    ang = 180.0 - turn
    ang[np.diff(po)[poly] < 3] = np.nan
    return ang, poly


# ---------------------------------------------------------------------------- surface analysis


@dataclass
class _Surface:
    """The triangulated PLC with its edge/shell structure (internal)."""

    points: FloatArray  # (n, 3), centred on the bounding box
    tris: IntArray  # (t, 3)
    tri_facet: IntArray  # (t,)
    normals: FloatArray  # (t, 3), length = 2 x area
    dbl_area: FloatArray  # (t,)
    he_tri: IntArray  # (3t,)
    he_a: IntArray
    he_b: IntArray
    he_c: IntArray  # opposite vertex
    he_edge: IntArray  # (3t,) edge id
    he_pos: np.ndarray  # (3t,) bool: a < b
    edges: IntArray  # (e, 2) lo, hi
    edge_count: IntArray  # (e,)
    order: IntArray  # (3t,) half-edges sorted by edge then angle
    group_start: IntArray  # (e,) start of each edge in `order`
    side_shell: IntArray  # (2t,) shell of side 2T (+, the normal side) and 2T+1 (-)
    wedge_shell: IntArray  # (3t,) shell of the wedge after half-edge order[i]
    shell_volume: FloatArray
    tri_comp: IntArray  # (t,) connected surface piece
    outer_shell: IntArray  # (c,) outside shell of each piece


def _surface(plc: PLC) -> _Surface:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    bb = plc.bounding_box
    pts = plc.points - 0.5 * (bb[0] + bb[1])
    tris, tri_facet = triangulate_plc(plc)
    ok = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    tris, tri_facet = tris[ok], tri_facet[ok]
    t = len(tris)
    a, b, c = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
    normals = np.cross(b - a, c - a)
    dbl_area = np.linalg.norm(normals, axis=1)
    he_a = tris.reshape(-1)
    he_b = tris[:, [1, 2, 0]].reshape(-1)
    he_c = tris[:, [2, 0, 1]].reshape(-1)
    he_tri = np.repeat(np.arange(t), 3)
    lo, hi = np.minimum(he_a, he_b), np.maximum(he_a, he_b)
    key = lo * max(plc.n_points, 1) + hi
    ukey, he_edge, count = np.unique(key, return_inverse=True, return_counts=True)
    he_edge = he_edge.reshape(-1)
    n = max(plc.n_points, 1)
    edges = np.stack([ukey // n, ukey % n], axis=1)
    he_pos = he_a < he_b
    # radial order of the triangles around each edge
    axis = _unit(pts[edges[:, 1]] - pts[edges[:, 0]])
    d = pts[he_c] - pts[edges[he_edge, 0]]
    ax = axis[he_edge]
    d -= np.einsum("ij,ij->i", d, ax)[:, None] * ax
    first = np.zeros(len(edges), np.int64)
    first[he_edge[::-1]] = np.arange(len(he_edge))[::-1]
    r1 = _unit(d[first])
    r2 = np.cross(axis, r1)
    ang = np.arctan2(np.einsum("ij,ij->i", d, r2[he_edge]), np.einsum("ij,ij->i", d, r1[he_edge]))
    order = np.lexsort((ang, he_edge))
    group_start = np.concatenate([[0], np.cumsum(count)[:-1]])
    e_sorted = he_edge[order]
    pos = np.arange(len(order))
    last = pos == (group_start + count - 1)[e_sorted]
    nxt = np.where(last, group_start[e_sorted], pos + 1)
    h0, h1 = order, order[nxt]
    # side facing increasing angle of h0's triangle: + (bit 0) if the half-edge runs along the edge
    n_inc = 2 * he_tri[h0] + np.where(he_pos[h0], 0, 1)
    n_dec = 2 * he_tri[h1] + np.where(he_pos[h1], 1, 0)
    g = coo_matrix((np.ones(len(h0)), (n_inc, n_dec)), shape=(2 * t, 2 * t))
    _, side_shell = connected_components(g, directed=False)
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    side_vol = np.stack([-vol, vol], axis=1).reshape(-1)  # a cell's outward normal is minus the facing side's
    shell_volume = np.bincount(side_shell, side_vol, minlength=side_shell.max() + 1 if t else 0)
    gt = coo_matrix((np.ones(len(h0)), (he_tri[h0], he_tri[h1])), shape=(t, t))
    n_comp, tri_comp = connected_components(gt, directed=False)
    node_comp = np.repeat(tri_comp, 2)
    srt = np.lexsort((shell_volume[side_shell], node_comp))
    firsts = np.concatenate([[True], node_comp[srt][1:] != node_comp[srt][:-1]]) if t else np.zeros(0, bool)
    outer_shell = np.zeros(n_comp, np.int64)
    outer_shell[node_comp[srt][firsts]] = side_shell[srt][firsts]
    wedge_shell = side_shell[n_inc]
    return _Surface(
        points=pts,
        tris=tris,
        tri_facet=tri_facet,
        normals=normals,
        dbl_area=dbl_area,
        he_tri=he_tri,
        he_a=he_a,
        he_b=he_b,
        he_c=he_c,
        he_edge=he_edge,
        he_pos=he_pos,
        edges=edges,
        edge_count=count,
        order=order,
        group_start=group_start,
        side_shell=side_shell,
        wedge_shell=wedge_shell,
        shell_volume=shell_volume,
        tri_comp=tri_comp,
        outer_shell=outer_shell,
    )


def _nested_components(S: _Surface) -> np.ndarray:
    """(c,) bool: surface pieces lying inside another piece's volume (their outside faces a region).

    Each piece's triangles are oriented towards its outside shell and the
    generalized winding number (sum of solid angles, Van Oosterom-Strackee) of
    a point on every other piece is taken against it.
    """
    n_comp = len(S.outer_shell)
    nested = np.zeros(n_comp, bool)
    if n_comp < 2:
        return nested
    outer = S.outer_shell[S.tri_comp]
    plus_out = S.side_shell[0::2] == outer
    minus_out = S.side_shell[1::2] == outer
    sgn = np.where(plus_out & ~minus_out, 1.0, np.where(minus_out & ~plus_out, -1.0, 0.0))
    # a test point on each piece: the centroid of its largest triangle
    o = np.lexsort((-S.dbl_area, S.tri_comp))
    first = o[np.concatenate([[True], S.tri_comp[o][1:] != S.tri_comp[o][:-1]])]
    q = S.points[S.tris[first]].mean(axis=1)  # (c, 3), piece order = S.tri_comp[first] = 0..c-1
    V = S.points[S.tris]
    lo = np.full((n_comp, 3), np.inf)
    hi = np.full((n_comp, 3), -np.inf)
    np.minimum.at(lo, S.tri_comp, V.min(axis=1))
    np.maximum.at(hi, S.tri_comp, V.max(axis=1))
    order = np.argsort(S.tri_comp, kind="stable")
    starts = np.searchsorted(S.tri_comp[order], np.arange(n_comp + 1))
    for d in range(n_comp):
        inside = np.flatnonzero(np.all((q >= lo[d]) & (q <= hi[d]), axis=1))
        inside = inside[inside != d]
        if len(inside) == 0:
            continue
        tri = order[starts[d] : starts[d + 1]]
        for c in inside.tolist():
            a, b, cc = (V[tri, k] - q[c] for k in range(3))
            la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, cc))
            num = np.einsum("ij,ij->i", a, np.cross(b, cc))
            den = (
                la * lb * lc
                + np.einsum("ij,ij->i", a, b) * lc
                + np.einsum("ij,ij->i", a, cc) * lb
                + np.einsum("ij,ij->i", b, cc) * la
            )
            w = np.sum(sgn[tri] * 2.0 * np.arctan2(num, den)) / (4.0 * np.pi)
            nested[c] |= w > 0.5
    return nested


# ---------------------------------------------------------------------------- self-intersection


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


# ---------------------------------------------------------------------------- check


def _facet_widths(plc: PLC, facets: IntArray, origin: FloatArray, axis: FloatArray) -> FloatArray:
    """(k,) largest distance of facet ``facets[i]``'s vertices from the line ``origin[i] + s axis[i]`` (unit axis)."""
    fo, po = plc.facet_offsets, plc.polygon_offsets
    p0, p1 = po[fo[facets]], po[fo[facets + 1]]
    cnt = p1 - p0
    owner = np.repeat(np.arange(len(facets)), cnt)
    at = np.repeat(p0, cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    d = plc.points[plc.polygon_vertices[at]] - origin[owner]
    d -= np.einsum("ij,ij->i", d, axis[owner])[:, None] * axis[owner]
    out = np.zeros(len(facets))
    np.maximum.at(out, owner, np.linalg.norm(d, axis=1))
    return out


def _sharp_edges(
    plc: PLC, S: _Surface, sharp_angle: float, transition_ratio: float
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Edges between two facets turning by more than `sharp_angle` and longer than `transition_ratio` x their width.

    The width of a facet across an edge is the largest distance of its vertices
    from the edge's line (how far the facet reaches away from the transition).

    Returns
    -------
    edges : (k, 2) int64
    turn : (k,) float64, degrees
    ratio : (k,) float64
        Edge length over the narrower adjacent facet's width across it.
    """
    two = np.flatnonzero(S.edge_count == 2)
    h0 = S.order[S.group_start[two]]
    h1 = S.order[S.group_start[two] + 1]
    t0, t1 = S.he_tri[h0], S.he_tri[h1]
    diff = S.tri_facet[t0] != S.tri_facet[t1]
    two, h0, h1, t0, t1 = two[diff], h0[diff], h1[diff], t0[diff], t1[diff]
    n0 = _unit(S.normals[t0])
    n1 = _unit(S.normals[t1])
    flip = S.he_pos[h0] == S.he_pos[h1]  # inconsistently oriented neighbours: compare like with like
    n1[flip] *= -1
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0)))
    sharp = turn > sharp_angle
    e = S.edges[two[sharp]]
    turn, t0, t1 = turn[sharp], t0[sharp], t1[sharp]
    P = plc.points
    vec = P[e[:, 1]] - P[e[:, 0]]
    L = np.linalg.norm(vec, axis=1)
    ax = _unit(vec)
    width = np.minimum(
        _facet_widths(plc, S.tri_facet[t0], P[e[:, 0]], ax), _facet_widths(plc, S.tri_facet[t1], P[e[:, 0]], ax)
    )
    ratio = L / np.where(width > 0, width, np.inf)
    sel = ratio > transition_ratio
    return e[sel], turn[sel], ratio[sel]


def check(
    obj: Any,
    min_angle: float = 30.0,
    max_angle: float = 160.0,
    *,
    coincident_tol: float = 1e-8,
    planar_tol: float = 1e-6,
    sharp_angle: float = 120.0,
    transition_ratio: float = 2.0,
    straight_tol: float = 1e-3,
    self_intersections: bool = True,
) -> Report:
    """Check a PLC (or a Part/Assembly, through ``obj.to_plc()``) before meshing.

    Parameters
    ----------
    obj : PLC or object with ``to_plc()``
    min_angle, max_angle : float
        Recommendation 1: internal angles of facet polygons outside this
        interval (degrees) are warned about.  Straight vertices (within
        `straight_tol` degrees of 180, e.g. points inserted on an edge) are not
        corners and are not judged.
    coincident_tol : float
        Vertices closer than ``coincident_tol x`` bounding-box diagonal are
        near-coincident; facets thinner than that are degenerate.  This is
        also the contact tolerance of the self-intersection test.
    planar_tol : float
        Facet vertices farther than ``planar_tol x`` diagonal from the facet's
        plane make it non-planar (a warning).
    sharp_angle : float
        Recommendation 2: an edge between two facets whose normals turn by more
        than this (degrees; 90 is a cube's edge) is a sharp transition.  It has
        too few vertices when it is longer than `transition_ratio` times the
        width of the narrower facet beside it (the largest distance of its
        vertices from the edge's line).
    self_intersections : bool
        Run the (more expensive) triangle-triangle intersection test.

    Returns
    -------
    Report

    Examples
    --------
    >>> import numpy as np
    >>> from tetpipe.poly import PLC
    >>> pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.]])
    >>> tet = PLC.from_triangles(pts, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    >>> check(tet).ok
    True
    >>> flat = tet.replace(points=pts * [1, 1, 0.1])  # a flat corner: 5.7-degree angles
    >>> r = check(flat)
    >>> r.errors, [f.kind for f in r.warnings], r["angle"].ids.tolist()
    ((), ['angle'], [1, 3])
    >>> print(check(tet.replace(polygon_vertices=tet.polygon_vertices[:9], polygon_offsets=[0, 3, 6, 9],
    ...                         facet_offsets=[0, 1, 2, 3], facet_markers=[0, 0, 0])))  # one face missing
    check of 'plc': 2 errors, 0 warnings
      error: open-edge: 3 edges belong to a single facet (the surface is not closed there): (0, 2), (0, 3), (2, 3)
      error: dangling-facet: 3 facets bound no region (both sides face the outside): 0, 1, 2
    """
    from .validate import validate_plc

    plc = _as_plc(obj)
    findings: list[Finding] = []
    name = plc.name
    try:
        validate_plc(plc)
    except GeometryError as exc:
        kind = "nan" if "NaN" in str(exc) else "invalid"
        return Report((Finding(kind, "error", np.zeros(0, np.int64), str(exc), "point"),), name=name)
    bb = plc.bounding_box
    diag = float(np.linalg.norm(bb[1] - bb[0]))
    tol = coincident_tol * diag
    stats: dict[str, Any] = {"n_points": plc.n_points, "n_facets": plc.n_facets, "diagonal": diag, "tolerance": tol}

    # --- near-coincident vertices
    from scipy.spatial import cKDTree

    pairs = cKDTree(plc.points).query_pairs(tol, output_type="ndarray") if tol > 0 else np.zeros((0, 2), np.int64)
    if len(pairs):
        pairs = np.sort(pairs, axis=1)[np.lexsort((pairs.max(axis=1), pairs.min(axis=1)))]
        findings.append(
            Finding(
                "coincident-vertices",
                "error",
                pairs,
                f"{len(pairs)} point pairs closer than {tol:.3g} ({coincident_tol:g} x diagonal): {_ids_text(pairs)}",
                "point-pair",
            )
        )

    S = _surface(plc)
    nf = plc.n_facets
    stats["n_triangles"] = len(S.tris)

    # --- degenerate facets: no area, thinner than tol, or a polygon repeating a vertex
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nxt, _, poly = _polygon_cycle(po)
    pfacet = plc.polygon_facets[poly]
    size_ok = np.diff(po)[poly] >= 3
    elen = np.linalg.norm(plc.points[pv[nxt]] - plc.points[pv], axis=1)
    fmax = np.zeros(nf)
    np.maximum.at(fmax, pfacet, elen)
    farea = np.bincount(S.tri_facet, S.dbl_area / 2.0, minlength=nf)
    thin = 2.0 * farea <= tol * fmax + 1e-300
    repeat = np.zeros(nf, bool)
    repeat[pfacet[size_ok & (pv == pv[nxt])]] = True
    bad = np.flatnonzero(thin | repeat)
    if len(bad):
        why = []
        if thin.any():
            why.append(f"{int(thin.sum())} with (near) zero area")
        if repeat.any():
            why.append(f"{int(repeat.sum())} repeating a vertex")
        findings.append(
            Finding(
                "degenerate-facet", "error", bad, f"{len(bad)} degenerate facets ({', '.join(why)}): {_ids_text(bad)}"
            )
        )

    # --- topology
    open_e = S.edges[S.edge_count == 1]
    if len(open_e):
        findings.append(
            Finding(
                "open-edge",
                "error",
                open_e,
                f"{len(open_e)} edges belong to a single facet (the surface is not closed there): {_ids_text(open_e)}",
                "edge",
            )
        )
    t = len(S.tris)
    nested = _nested_components(S)
    multi = np.flatnonzero(S.edge_count >= 3)
    if len(multi):
        gid = np.repeat(np.arange(len(S.edges)), S.edge_count)  # edge of each sorted slot
        slot = np.flatnonzero(np.isin(gid, multi))
        m = S.side_shell.max() + 1
        key, cnt = np.unique(gid[slot] * m + S.wedge_shell[slot], return_counts=True)
        twice = cnt > 1
        e_of, sh_of = key // m, key % m
        # which piece each repeated shell bounds: the triangle after the slot
        shell_piece = np.zeros(m, np.int64)
        shell_piece[S.side_shell] = np.repeat(S.tri_comp, 2)
        is_outer = S.outer_shell[shell_piece[sh_of]] == sh_of
        bad_e = np.unique(e_of[twice & ~is_outer])
        touch_e = np.setdiff1d(np.unique(e_of[twice & is_outer]), bad_e)
        if len(bad_e):
            e = S.edges[bad_e]
            findings.append(
                Finding(
                    "non-manifold-edge",
                    "error",
                    e,
                    f"{len(bad_e)} edges where a volume touches itself from the inside (a fin or sheet into it, "
                    f"not a region interface): {_ids_text(e)}",
                    "edge",
                    values=S.edge_count[bad_e].astype(np.float64),
                )
            )
        if len(touch_e):
            e = S.edges[touch_e]
            findings.append(
                Finding(
                    "edge-contact",
                    "warning",
                    e,
                    f"{len(touch_e)} edges where two volumes meet only along the edge (non-manifold, "
                    f"though TetGen meshes it): {_ids_text(e)}",
                    "edge",
                    values=S.edge_count[touch_e].astype(np.float64),
                )
            )
    if t:
        outer = S.outer_shell[S.tri_comp]
        top = ~nested[S.tri_comp]  # pieces whose outside is the outside of everything
        plus_out = S.side_shell[0::2] == outer
        minus_out = S.side_shell[1::2] == outer
        dangling = plus_out & minus_out & top
        df = np.unique(S.tri_facet[dangling])
        if len(df):
            findings.append(
                Finding(
                    "dangling-facet",
                    "error",
                    df,
                    f"{len(df)} facets bound no region (both sides face the outside): {_ids_text(df)}",
                )
            )
        # orientation is judged on top-level pieces only: a nested piece (an interface sphere,
        # a cavity) has no preferred winding
        area = S.dbl_area / 2.0
        good = plus_out & ~minus_out & top
        wrong = minus_out & ~plus_out & top
        a_good = np.bincount(S.tri_comp, area * good, minlength=len(S.outer_shell))
        a_wrong = np.bincount(S.tri_comp, area * wrong, minlength=len(S.outer_shell))
        inverted_comp = (a_wrong > 0) & (a_good == 0)
        mixed = (a_wrong > 0) & (a_good > 0)
        minority = np.where(a_wrong[S.tri_comp] <= a_good[S.tri_comp], wrong, good) & mixed[S.tri_comp]
        inv_f = np.unique(S.tri_facet[inverted_comp[S.tri_comp] & wrong])
        if len(inv_f):
            vol = -S.shell_volume[S.outer_shell[inverted_comp]].sum()
            findings.append(
                Finding(
                    "inverted-orientation",
                    "warning",
                    inv_f,
                    f"{int(inverted_comp.sum())} closed surfaces are wound inwards (enclosed volume by Eq. 1 is "
                    f"{-vol:.6g} < 0); their {len(inv_f)} facets: {_ids_text(inv_f)}",
                )
            )
        mix_f = np.unique(S.tri_facet[minority])
        if len(mix_f):
            findings.append(
                Finding(
                    "inconsistent-orientation",
                    "warning",
                    mix_f,
                    f"{len(mix_f)} facets are wound against their neighbours on the boundary: {_ids_text(mix_f)}",
                )
            )
        volume = float(-S.shell_volume[S.outer_shell[~nested]].sum())
        a, b, c = S.points[S.tris[:, 0]], S.points[S.tris[:, 1]], S.points[S.tris[:, 2]]
        signed = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    else:
        volume = signed = 0.0

    # --- self-intersection
    if self_intersections and t:
        keep = S.dbl_area > 0
        idx = np.flatnonzero(keep)
        # exact: robust predicates (tetpipe._predicates, issue 19), no tolerance
        hits = idx[_predicates.self_intersections(S.points, S.tris[keep])]
        near = idx[_predicates.near_contacts(S.points, S.tris[keep], tol)]
        if len(near):
            fn_ = np.unique(np.sort(S.tri_facet[near], axis=1), axis=0)
            fn_ = fn_[fn_[:, 0] != fn_[:, 1]]
            if len(fn_):
                findings.append(
                    Finding(
                        "near-contact",
                        "warning",
                        fn_,
                        f"{len(fn_)} facet pairs come within {tol:.3g} of each other without meeting "
                        f"(a mesher's tolerance may see them touch): {_ids_text(fn_)}",
                        "facet-pair",
                    )
                )
        if len(hits):
            fp = np.sort(S.tri_facet[hits], axis=1)
            fp = np.unique(fp, axis=0)
            findings.append(
                Finding(
                    "self-intersection",
                    "error",
                    fp,
                    f"{len(fp)} facet pairs intersect away from shared edges and vertices: {_ids_text(fp)}",
                    "facet-pair",
                )
            )

    # --- planarity (warning: TetGen triangulates facets in their plane)
    if t:
        fn = np.zeros((nf, 3))
        np.add.at(fn, S.tri_facet, S.normals)
        fn = _unit(fn)
        anchor = np.zeros((nf, 3))
        anchor[S.tri_facet[::-1]] = S.points[S.tris[::-1, 0]]
        dist = np.abs(np.einsum("ij,ij->i", S.points[pv] - anchor[pfacet], fn[pfacet]))
        fdist = np.zeros(nf)
        np.maximum.at(fdist, pfacet, dist)
        np_f = np.flatnonzero((fdist > planar_tol * diag) & ~thin)
        if len(np_f):
            findings.append(
                Finding(
                    "non-planar-facet",
                    "warning",
                    np_f,
                    f"{len(np_f)} facets have vertices off their plane by up to {fdist[np_f].max():.3g}: {_ids_text(np_f)}",
                    values=fdist[np_f],
                )
            )

    # --- recommendation 1: internal angles
    ang, apoly = corner_angles(plc)
    corner = np.isfinite(ang) & (np.abs(ang - 180.0) > straight_tol)
    out = corner & ((ang < min_angle) | (ang > max_angle))
    if out.any():
        af = plc.polygon_facets[apoly[out]]
        dev = np.where(ang[out] < min_angle, min_angle - ang[out], ang[out] - max_angle)
        worst = np.zeros(nf)
        np.maximum.at(worst, af, dev)
        fac = np.unique(af)
        lo_v, hi_v = ang[out].min(), ang[out].max()
        findings.append(
            Finding(
                "angle",
                "warning",
                fac,
                f"{len(fac)} facets have internal angles outside [{min_angle:g}, {max_angle:g}] degrees "
                f"(from {lo_v:.3g} to {hi_v:.4g}; recommendation 1): {_ids_text(fac)}",
                values=worst[fac],
            )
        )

    # --- recommendation 2: sharp transitions with too few vertices
    if t:
        se, turn, ratio = _sharp_edges(plc, S, sharp_angle, transition_ratio)
        if len(se):
            findings.append(
                Finding(
                    "sparse-transition",
                    "warning",
                    se,
                    f"{len(se)} edges turn by more than {sharp_angle:g} degrees (up to {turn.max():.4g}) yet are up to "
                    f"{ratio.max():.3g} x longer than the facets beside them are wide (recommendation 2): {_ids_text(se)}",
                    "edge",
                    values=turn,
                )
            )

    findings.sort(key=lambda f: (f.severity != "error", (ERROR_KINDS + WARNING_KINDS).index(f.kind)))
    return Report(tuple(findings), volume=volume, signed_volume=signed, name=name, stats=stats)


# ---------------------------------------------------------------------------- apply


@dataclass
class ApplyLog:
    """What :func:`apply` did.

    Parameters
    ----------
    steps : list of (str, str)
        ``(recommendation, what was done)`` in order.
    before, after : Report
        :func:`check` before and after.
    """

    steps: list[tuple[str, str]] = field(default_factory=list)
    before: Report | None = None
    after: Report | None = None

    def add(self, rec: str, what: str) -> None:
        self.steps.append((rec, what))
        log.info("%s: %s", rec, what)

    @property
    def unfixed(self) -> tuple[Finding, ...]:
        """Findings still present after :func:`apply`."""
        return () if self.after is None else self.after.findings

    def __str__(self) -> str:
        lines = ["recommendations applied:"] + [f"  {r}: {w}" for r, w in self.steps]
        if self.after is not None:
            if self.after.ok:
                lines.append("  nothing left to fix")
            else:
                lines.append("  could not fix:")
                lines += [f"    {f}" for f in self.after.findings]
        return "\n".join(lines)


def _new_points(plc: PLC, parents: IntArray, weights: FloatArray) -> PLC:
    """Append points that are weighted combinations of existing ones (markers 0, attributes interpolated).

    Parameters
    ----------
    parents : (q, k) int64
    weights : (q, k) float64
    """
    new = np.einsum("qk,qkj->qj", weights, plc.points[parents])
    pts = np.concatenate([plc.points, new])
    changes: dict[str, Any] = {"points": pts}
    if plc.point_markers is not None:
        changes["point_markers"] = np.concatenate([plc.point_markers, np.zeros(len(new), np.int32)])
    if plc.point_attributes is not None:
        attr = np.einsum("qk,qkj->qj", weights, plc.point_attributes[parents])
        changes["point_attributes"] = np.concatenate([plc.point_attributes, attr])
    return plc.replace(**changes)


def _edge_keys(a: IntArray, b: IntArray, n: int) -> IntArray:
    return np.minimum(a, b) * n + np.maximum(a, b)


def _insert_on_edges(plc: PLC, edges: IntArray, ins: IntArray, ins_offsets: IntArray) -> PLC:
    """Insert points into every polygon side that runs along one of `edges`.

    Parameters
    ----------
    edges : (e, 2) int64
        ``lo < hi`` point ids.
    ins : (s,) int64
        New point ids, edge by edge, ordered from ``lo`` to ``hi``.
    ins_offsets : (e + 1,) int64
    """
    if len(edges) == 0:
        return plc
    n = plc.n_points
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nxt, _, poly = _polygon_cycle(po)
    keys = _edge_keys(edges[:, 0], edges[:, 1], n)
    o = np.argsort(keys)
    ks = keys[o]
    hk = _edge_keys(pv, pv[nxt], n)
    j = np.clip(np.searchsorted(ks, hk), 0, len(ks) - 1)
    hit = (ks[j] == hk) & (np.diff(po)[poly] >= 3)
    e = np.where(hit, o[j], -1)
    m = np.where(hit, np.diff(ins_offsets)[np.maximum(e, 0)], 0)
    cnt = 1 + m
    start = np.cumsum(cnt) - cnt
    out = np.zeros(int(cnt.sum()), np.int64)
    out[start] = pv
    src = np.flatnonzero(m > 0)
    rep = np.repeat(src, m[src])
    k = np.arange(len(rep)) - np.repeat(np.cumsum(m[src]) - m[src], m[src])
    forward = pv[rep] == edges[e[rep], 0]
    mm = m[rep]
    which = ins_offsets[e[rep]] + np.where(forward, k, mm - 1 - k)
    out[start[rep] + 1 + k] = ins[which]
    new_po = np.concatenate([[0], np.cumsum(np.bincount(poly, cnt, minlength=plc.n_polygons))]).astype(np.int64)
    return plc.replace(polygon_vertices=out, polygon_offsets=new_po)


def _replace_facets(plc: PLC, remove: np.ndarray, rows: list[IntArray], markers: list[IntArray]) -> PLC:
    """Drop facets flagged in `remove` and append single-polygon facets ``rows[i]`` (q, k)."""
    keep = np.flatnonzero(~remove)
    fo, po, pv = plc.facet_offsets, plc.polygon_offsets, plc.polygon_vertices
    npf = np.diff(fo)[keep]
    polys = np.repeat(fo[keep], npf) + np.arange(int(npf.sum())) - np.repeat(np.cumsum(npf) - npf, npf)
    ps = np.diff(po)[polys]
    verts = pv[np.repeat(po[polys], ps) + np.arange(int(ps.sum())) - np.repeat(np.cumsum(ps) - ps, ps)]
    add_sizes = [np.full(len(r), r.shape[1], np.int64) for r in rows if len(r)]
    all_sizes = np.concatenate([ps] + add_sizes)
    new_pv = np.concatenate([verts] + [r.reshape(-1) for r in rows if len(r)])
    n_new = sum(len(r) for r in rows)
    new_fo = np.concatenate([[0], np.cumsum(np.concatenate([npf, np.ones(n_new, np.int64)]))])
    new_markers = np.concatenate([plc.facet_markers[keep]] + [np.asarray(m, np.int32) for m in markers if len(m)])
    remap = np.full(plc.n_facets, -1)
    remap[keep] = np.arange(len(keep))
    fh = plc.facet_hole_facets
    fh_keep = remap[fh] >= 0 if len(fh) else np.zeros(0, bool)
    return plc.replace(
        polygon_vertices=new_pv,
        polygon_offsets=np.concatenate([[0], np.cumsum(all_sizes)]),
        facet_offsets=new_fo,
        facet_markers=new_markers,
        facet_holes=plc.facet_holes[fh_keep],
        facet_hole_facets=remap[fh][fh_keep],
    )


def _single_polygon_facets(plc: PLC, k: int) -> tuple[IntArray, IntArray]:
    """Rows (q, k) and facet ids of facets made of exactly one k-gon."""
    rows, pids = plc.polygons_of_size(k)
    one = np.diff(plc.facet_offsets)[plc.polygon_facets[pids]] == 1
    return rows[one], plc.polygon_facets[pids[one]]


def _row_angles(points: FloatArray, rows: IntArray) -> FloatArray:
    """(q, k) internal angles (degrees) of polygons given as rows."""
    p = points[rows]
    e1 = p - np.roll(p, 1, axis=1)
    e2 = np.roll(p, -1, axis=1) - p
    nrm = np.zeros((len(rows), 3))
    for i in range(rows.shape[1]):
        nrm += np.cross(p[:, i], p[:, (i + 1) % rows.shape[1]])
    nrm = _unit(nrm)
    turn = np.arctan2(np.einsum("qkj,qj->qk", np.cross(e1, e2), nrm), np.einsum("qkj,qkj->qk", e1, e2))
    return 180.0 - np.degrees(turn)


def _merge_pairs(plc: PLC, min_angle: float, max_angle: float, coplanar_tol: float, L: ApplyLog) -> PLC:
    """Recommendation 1: merge coplanar triangle pairs into quads whose angles comply."""
    rows, fids = _single_polygon_facets(plc, 3)
    if len(rows) < 2:
        return plc
    n = plc.n_points
    # how many polygon sides run along each edge, over the whole PLC
    pv = plc.polygon_vertices
    nxt, _, poly = _polygon_cycle(plc.polygon_offsets)
    allk = _edge_keys(pv, pv[nxt], n)[np.diff(plc.polygon_offsets)[poly] >= 3]
    uk, uc = np.unique(allk, return_counts=True)
    a, b, c = rows[:, 0], rows[:, 1], rows[:, 2]
    ha = np.concatenate([a, b, c])
    hb = np.concatenate([b, c, a])
    hc = np.concatenate([c, a, b])
    ht = np.tile(np.arange(len(rows)), 3)
    key = _edge_keys(ha, hb, n)
    tot = uc[np.searchsorted(uk, key)]
    o = np.argsort(key, kind="stable")
    ks = key[o]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    h0, h1 = o[same], o[same + 1]
    sel = (tot[h0] == 2) & (ha[h0] == hb[h1]) & (hb[h0] == ha[h1])
    sel &= plc.facet_markers[fids[ht[h0]]] == plc.facet_markers[fids[ht[h1]]]
    h0, h1 = h0[sel], h1[sel]
    t0, t1 = ht[h0], ht[h1]
    P = plc.points
    n0 = _unit(np.cross(P[b] - P[a], P[c] - P[a]))
    cosang = np.einsum("ij,ij->i", n0[t0], n0[t1])
    sinang = np.linalg.norm(np.cross(n0[t0], n0[t1]), axis=1)
    cop = (cosang > 0) & (sinang <= coplanar_tol)
    h0, h1, t0, t1 = h0[cop], h1[cop], t0[cop], t1[cop]
    # triangle (a, b, c) with shared side a->b, neighbour (b, a, d): quad (a, d, b, c)
    quad = np.stack([ha[h0], hc[h1], hb[h0], hc[h0]], axis=1)
    ang = _row_angles(P, quad)
    ok = np.all((ang >= min_angle) & (ang <= max_angle), axis=1)
    quad, t0, t1, ang = quad[ok], t0[ok], t1[ok], ang[ok]
    if len(quad) == 0:
        L.add("rec. 1", "no coplanar triangle pair makes a complying quad")
        return plc
    score = np.minimum(ang - min_angle, max_angle - ang).min(axis=1)
    # greedy matching by rounds: accept pairs that are the best remaining choice of both triangles
    free = np.ones(len(rows), bool)
    alive = np.ones(len(quad), bool)
    chosen = np.zeros(len(quad), bool)
    rank = np.argsort(-score, kind="stable")
    while alive.any():
        cand = rank[alive[rank]]  # best score first
        b0 = np.full(len(rows), -1)
        # the first (best) candidate of each triangle wins: write in reverse so it is written last
        b0[np.stack([t0[cand], t1[cand]], axis=1).reshape(-1)[::-1]] = np.repeat(cand, 2)[::-1]
        acc = cand[(b0[t0[cand]] == cand) & (b0[t1[cand]] == cand)]
        if len(acc) == 0:
            break
        chosen[acc] = True
        free[t0[acc]] = False
        free[t1[acc]] = False
        alive &= free[t0] & free[t1]
    q = np.flatnonzero(chosen)
    remove = np.zeros(plc.n_facets, bool)
    remove[fids[t0[q]]] = True
    remove[fids[t1[q]]] = True
    out = _replace_facets(plc, remove, [quad[q]], [plc.facet_markers[fids[t0[q]]]])
    L.add(
        "rec. 1",
        f"merged {2 * len(q)} coplanar triangles into {len(q)} quads with angles in [{min_angle:g}, {max_angle:g}]",
    )
    return out


def _bad_rows(points: FloatArray, rows: IntArray, min_angle: float, max_angle: float, straight_tol: float):
    """Per row: (has an angle outside the interval, has a straight or reflex vertex, angles)."""
    ang = _row_angles(points, rows)
    straight = np.abs(ang - 180.0) <= straight_tol
    reflex = ang > 180.0 + straight_tol
    bad = np.any(((ang < min_angle) | (ang > max_angle)) & ~straight, axis=1)
    return bad, np.any(straight | reflex, axis=1), ang


def _subdivide_level(
    plc: PLC, min_angle: float, max_angle: float, min_edge: float, straight_tol: float
) -> tuple[PLC, int, int, int, int]:
    """One level of recommendation 3.

    Returns
    -------
    (plc, triangles split in two, triangles split in four, quads split in four, non-complying left alone)
    """
    P = plc.points
    tri, tf = _single_polygon_facets(plc, 3)
    quad, qf = _single_polygon_facets(plc, 4)
    bt, _, at = _bad_rows(P, tri, min_angle, max_angle, straight_tol)
    bq, sq, _ = _bad_rows(P, quad, min_angle, max_angle, straight_tol)

    def shortest(rows: IntArray) -> FloatArray:
        p = P[rows]
        return np.linalg.norm(np.roll(p, -1, axis=1) - p, axis=2).min(axis=1) if len(rows) else np.zeros(0)

    st = bt & (shortest(tri) / 2 >= min_edge)
    sqq = bq & ~sq & (shortest(quad) / 2 >= min_edge)
    tri, tf, at = tri[st], tf[st], at[st]
    quad, qf = quad[sqq], qf[sqq]
    n = plc.n_points
    # rotate triangles so that vertex 0 has the largest angle (it faces the longest edge 1-2)
    k = np.argmax(at, axis=1) if len(tri) else np.zeros(0, np.int64)
    r = np.arange(len(tri))
    tri = np.stack([tri[r, k], tri[r, (k + 1) % 3], tri[r, (k + 2) % 3]], axis=1).reshape(-1, 3)
    # A triangle whose largest angle is too big is cut at the foot of its altitude into two right
    # triangles: that removes the angle.  A split into four keeps a child similar to the parent
    # (midpoint triangles), so it cannot.  The foot must be the only point put on that edge.
    A, B, C = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    BC = C - B
    tt = np.einsum("ij,ij->i", A - B, BC) / np.maximum(np.einsum("ij,ij->i", BC, BC), 1e-300)
    lbc = np.linalg.norm(BC, axis=1)
    alt = (at.max(axis=1) > max_angle) & (np.minimum(tt, 1 - tt) * lbc >= min_edge) if len(tri) else np.zeros(0, bool)
    four = ~alt
    bc_key = _edge_keys(tri[:, 1], tri[:, 2], n)
    four_keys = np.concatenate(
        [_edge_keys(tri[four][:, i], tri[four][:, (i + 1) % 3], n) for i in range(3)]
        + [_edge_keys(quad[:, i], quad[:, (i + 1) % 4], n) for i in range(4)]
    )
    ukb, cb = np.unique(bc_key[alt], return_counts=True)
    shared_alt = np.isin(bc_key, ukb[cb > 1])
    clash = alt & (np.isin(bc_key, four_keys) | shared_alt)
    alt &= ~clash
    four = ~alt
    blocked = int(bt.sum() - st.sum() + bq.sum() - sqq.sum())
    if len(tri) == 0 and len(quad) == 0:
        return plc, 0, 0, 0, blocked
    t4, ta = tri[four], tri[alt]
    he = np.concatenate(
        [np.stack([t4[:, i], t4[:, (i + 1) % 3]], axis=1) for i in range(3)]
        + [np.stack([quad[:, i], quad[:, (i + 1) % 4]], axis=1) for i in range(4)]
    )
    keys = _edge_keys(he[:, 0], he[:, 1], n)
    uk, inv = np.unique(keys, return_inverse=True)
    inv = inv.reshape(-1)
    edges = np.stack([uk // n, uk % n], axis=1)
    mid = n + np.arange(len(uk))
    out = _new_points(plc, edges, np.full((len(uk), 2), 0.5))
    ctr = out.n_points + np.arange(len(quad))
    if len(quad):
        out = _new_points(out, quad, np.full((len(quad), 4), 0.25))
    foot = out.n_points + np.arange(len(ta))
    if len(ta):
        w = tt[alt]
        out = _new_points(out, ta[:, 1:], np.stack([1 - w, w], axis=1))
    nt = len(t4)
    m_ab, m_bc, m_ca = (mid[inv[i * nt : (i + 1) * nt]] for i in range(3))
    a, b, c = t4.T
    kids_t = np.concatenate(
        [
            np.stack([a, m_ab, m_ca], 1),
            np.stack([m_ab, b, m_bc], 1),
            np.stack([m_ca, m_bc, c], 1),
            np.stack([m_ab, m_bc, m_ca], 1),
            np.stack([ta[:, 0], ta[:, 1], foot], 1),
            np.stack([ta[:, 0], foot, ta[:, 2]], 1),
        ]
    )
    off = 3 * nt
    nq = len(quad)
    qm = [mid[inv[off + i * nq : off + (i + 1) * nq]] for i in range(4)]
    qa, qb, qc, qd = quad.T
    kids_q = np.concatenate(
        [
            np.stack([qa, qm[0], ctr, qm[3]], 1),
            np.stack([qm[0], qb, qm[1], ctr], 1),
            np.stack([ctr, qm[1], qc, qm[2]], 1),
            np.stack([qm[3], ctr, qm[2], qd], 1),
        ]
    )
    remove = np.zeros(plc.n_facets, bool)
    remove[tf] = True
    remove[qf] = True
    mk = plc.facet_markers
    tf4, tfa = tf[four], tf[alt]
    out = _replace_facets(
        out, remove, [kids_t, kids_q], [np.concatenate([np.tile(mk[tf4], 4), np.tile(mk[tfa], 2)]), np.tile(mk[qf], 4)]
    )
    # split the same edges on the neighbouring side, so the PLC stays conforming
    e_alt = np.sort(ta[:, 1:], axis=1)
    all_e = np.concatenate([edges, e_alt])
    all_ins = np.concatenate([mid, foot])
    out = _insert_on_edges(out, all_e, all_ins, np.arange(len(all_e) + 1))
    return out, len(ta), nt, nq, blocked


def _ear_clip(xy: FloatArray, rel_tol: float = 1e-9) -> IntArray:
    """Triangulate a simple CCW polygon (k, 2) without zero-area triangles; (k - 2, 3) local ids.

    Greedy ear clipping: among strictly convex corners whose ear holds no other
    vertex (on its boundary included), cut the one with the largest smallest
    angle.  Straight (collinear) vertices are never ear tips, so no triangle is flat.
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
        if best < 0:  # not simple, or all flat: fall back to manifold3d's triangulator
            from ._triangulate import _triangulate_2d

            rest = _triangulate_2d([xy[idx]])
            out += [[idx[a], idx[b], idx[c]] for a, b, c in rest.tolist()]
            return np.asarray(out, dtype=np.int64).reshape(-1, 3)
        k = len(idx)
        out.append([idx[(best - 1) % k], idx[best], idx[(best + 1) % k]])
        del idx[best]
    out.append(idx)
    return np.asarray(out, dtype=np.int64).reshape(-1, 3)


def _triangulate_hanging(plc: PLC, first_new: int, straight_tol: float) -> tuple[PLC, int]:
    """Replace each single-polygon facet that carries a straight vertex added by apply() (id >= `first_new`)
    with one triangle facet per triangle of its triangulation; returns (plc, facets replaced)."""
    ang, poly = corner_angles(plc)
    pv = plc.polygon_vertices
    hang = (np.abs(ang - 180.0) <= straight_tol) & (pv >= first_new)
    one = np.diff(plc.facet_offsets)[plc.polygon_facets] == 1
    polys = np.unique(poly[hang])
    polys = polys[one[polys]]
    if len(polys) == 0:
        return plc, 0
    facets = plc.polygon_facets[polys]
    normals = polygon_normals(plc.points, pv, plc.polygon_offsets)
    tris_l, tf_l = [], []
    for p, f in zip(polys.tolist(), facets.tolist()):
        ids = plc.polygon(p)
        u, v = plane_basis(normals[p])
        xy = np.stack([plc.points[ids] @ u, plc.points[ids] @ v], axis=1)
        t = _ear_clip(xy)
        tris_l.append(ids[t])
        tf_l.append(np.full(len(t), f))
    tris = np.concatenate(tris_l)
    tf = np.concatenate(tf_l)
    remove = np.zeros(plc.n_facets, bool)
    remove[facets] = True
    return _replace_facets(plc, remove, [tris], [plc.facet_markers[tf]]), len(polys)


def _refine_transitions(plc: PLC, sharp_angle: float, transition_ratio: float, min_edge: float) -> tuple[PLC, int, int]:
    """Recommendation 2: put points along sharp, sparse transition edges; returns (plc, edges, points)."""
    S = _surface(plc)
    e, _, ratio = _sharp_edges(plc, S, sharp_angle, transition_ratio)
    if len(e) == 0:
        return plc, 0, 0
    L = np.linalg.norm(plc.points[e[:, 1]] - plc.points[e[:, 0]], axis=1)
    segs = np.ceil(ratio / transition_ratio).astype(np.int64)
    segs = np.minimum(segs, np.maximum(np.floor(L / min_edge).astype(np.int64), 1))
    m = segs - 1
    e, m, segs = e[m > 0], m[m > 0], segs[m > 0]
    if len(e) == 0:
        return plc, 0, 0
    rep = np.repeat(np.arange(len(e)), m)
    k = 1 + np.arange(len(rep)) - np.repeat(np.cumsum(m) - m, m)
    w = k / segs[rep]
    n0 = plc.n_points
    out = _new_points(plc, e[rep], np.stack([1 - w, w], axis=1))
    ins = n0 + np.arange(len(rep))
    out = _insert_on_edges(out, e, ins, np.concatenate([[0], np.cumsum(m)]))
    return out, len(e), len(rep)


def apply(
    obj: Any,
    min_angle: float = 30.0,
    max_angle: float = 160.0,
    *,
    merge: bool = True,
    subdivide: bool = True,
    transitions: bool = True,
    max_levels: int = 3,
    min_edge: float | None = None,
    sharp_angle: float = 120.0,
    transition_ratio: float = 2.0,
    coincident_tol: float = 1e-8,
    coplanar_tol: float = 1e-9,
    straight_tol: float = 1e-3,
    conform: Literal["triangulate", "insert"] = "triangulate",
    return_log: bool = False,
) -> Any:
    """Apply the paper's three recommendations to a PLC.

    In order: recommendation 1 merges pairs of coplanar triangles (same facet
    marker, an edge shared by nothing else) into quads whose four angles lie in
    ``[min_angle, max_angle]``; recommendation 3 splits single-polygon faces
    that still break the interval, level by level: quads into four (edge
    midpoints and centre), triangles into four (edge midpoints), except that a
    triangle whose largest angle exceeds `max_angle` is cut in two at the foot
    of its altitude (two right triangles: a split into four always keeps a
    child similar to the parent, so it can never remove that angle); each new
    edge point is inserted into the neighbouring polygon too, so the PLC stays
    conforming; recommendation 2 puts evenly
    spaced points on sharp transition edges (see :func:`check`) until no
    segment is longer than ``transition_ratio x`` the width beside it.  No
    edge is cut below `min_edge`.  Every new point lies on an existing
    facet's plane, so the volume is unchanged.

    A face keeps its corner angles under subdivision (its corner child has the
    same corner), so rec. 3 cannot raise a small corner angle; it concentrates
    faces there (the paper's Fig. 4).  What is left is in ``log.after``.

    Parameters
    ----------
    obj : PLC or object with ``to_plc()``
        A Part/Assembly is converted with ``to_plc()`` and a PLC is returned.
    max_levels : int
        Subdivision levels of recommendation 3 (the paper shows three).
    min_edge : float, optional
        Shortest edge a split may create; default ``1e-3 x`` bounding-box
        diagonal (10^5 times the near-coincidence tolerance).
    conform : {'triangulate', 'insert'}
        What becomes of a neighbouring polygon that received points on its
        sides (its new vertices are straight, 180 degrees): ``'insert'``
        keeps it as one polygon with those points; ``'triangulate'`` (the
        default) replaces it by triangle facets, because TetGen 1.5.0 aborts
        (assertion in ``sscoutsegment``) on some long facets carrying many
        collinear points.
    return_log : bool
        Also return an :class:`ApplyLog`.

    Returns
    -------
    PLC, or (PLC, ApplyLog) with ``return_log=True``.

    Raises
    ------
    GeometryError
        If the input has validity errors (fix those first; see :func:`check`).
    """
    plc = _as_plc(obj)
    ck = dict(
        min_angle=min_angle,
        max_angle=max_angle,
        coincident_tol=coincident_tol,
        straight_tol=straight_tol,
        sharp_angle=sharp_angle,
        transition_ratio=transition_ratio,
    )
    L = ApplyLog(before=check(plc, **ck))
    L.before.raise_for_errors()
    diag = L.before.stats["diagonal"]
    if min_edge is None:
        min_edge = 1e-3 * diag
    if min_edge <= 10 * coincident_tol * diag:
        from .errors import OptionError

        raise OptionError(
            f"`min_edge` ({min_edge:g}) must be well above the near-coincidence tolerance ({coincident_tol * diag:g})"
        )
    out = plc
    if merge:
        out = _merge_pairs(out, min_angle, max_angle, coplanar_tol, L)
    if subdivide:
        left = 0
        for level in range(1, max_levels + 1):
            out, n2, nt, nq, left = _subdivide_level(out, min_angle, max_angle, min_edge, straight_tol)
            if n2 + nt + nq == 0:
                break
            L.add(
                "rec. 3",
                f"level {level}: split {n2} obtuse triangles in two at the altitude foot, "
                f"{nt} triangles and {nq} quads into four",
            )
        if left:
            L.add(
                "rec. 3",
                f"{left} non-complying faces left alone (below min_edge {min_edge:.3g}, non-convex or not a single triangle/quad)",
            )
    if conform not in ("triangulate", "insert"):
        from .errors import OptionError

        raise OptionError(f"`conform` must be 'triangulate' or 'insert', got {conform!r}")

    def conformed(p: PLC) -> PLC:
        if conform == "insert":
            return p
        p, nh = _triangulate_hanging(p, plc.n_points, straight_tol)
        if nh:
            L.add("conform", f"triangulated {nh} neighbouring polygons that received edge points")
        return p

    out = conformed(out)  # before rec. 2, so that it measures the facets TetGen will see
    if transitions:
        out, ne, npts = _refine_transitions(out, sharp_angle, transition_ratio, min_edge)
        if ne:
            L.add("rec. 2", f"inserted {npts} points along {ne} sharp transition edges")
            out = conformed(out)
    out = out.replace(name=plc.name)
    L.after = check(out, **ck)
    new_err = {f.kind for f in L.after.errors}
    if new_err:  # never hand back something less valid than what came in
        raise GeometryError(
            f"apply() produced an invalid PLC ({', '.join(sorted(new_err))}); this is a bug:\n{L.after}"
        )
    v0, v1 = L.before.volume, L.after.volume
    L.add("volume", f"{v0:.12g} -> {v1:.12g} (relative change {abs(v1 - v0) / max(abs(v0), 1e-300):.2g})")
    return (out, L) if return_log else out


# ---------------------------------------------------------------------------- the pre-meshing hook
import dataclasses  # noqa: E402
import weakref  # noqa: E402

#: reports of PLCs already checked (PLCs are immutable, so a report stays true)
_CHECKED: weakref.WeakKeyDictionary[PLC, Report] = weakref.WeakKeyDictionary()

#: above this many triangles the (slow) self-intersection test is skipped by the hook
HOOK_SELF_INTERSECTION_MAX_TRIANGLES = 200_000


def ensure_valid(plc: PLC, *, tolerate: frozenset[str] | set[str] = frozenset(), stacklevel: int = 3) -> Report:
    """Run :func:`check` on `plc` once: raise its errors, emit its warnings.

    This is what ``tp.tetrahedralize(..., check=True)`` and ``Assembly.to_plc()``
    call before any backend sees the PLC.  The report is cached on the (immutable)
    PLC, so meshing it again costs nothing.  Surfaces of more than
    :data:`HOOK_SELF_INTERSECTION_MAX_TRIANGLES` triangles skip the
    self-intersection test (call :func:`check` yourself for it).

    Parameters
    ----------
    tolerate : set of str
        Error kinds the caller's backend copes with (pytetwild meshes
        self-intersecting input within its envelope): reported as warnings.

    Raises
    ------
    GeometryError
        Listing the validity errors.
    """
    report = _CHECKED.get(plc)
    fresh = report is None
    if report is None:
        n_tri = int(np.sum(np.maximum(plc.polygon_sizes - 2, 0)))
        report = check(plc, self_intersections=n_tri <= HOOK_SELF_INTERSECTION_MAX_TRIANGLES)
        _CHECKED[plc] = report
    shown = report
    if tolerate and any(f.kind in tolerate for f in report.errors):
        shown = dataclasses.replace(
            report,
            findings=tuple(
                dataclasses.replace(f, severity="warning") if f.severity == "error" and f.kind in tolerate else f
                for f in report.findings
            ),
        )
    shown.raise_for_errors()
    if fresh or shown is not report:
        shown.warn(stacklevel=stacklevel)
    return shown
