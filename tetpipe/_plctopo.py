"""The topology of a PLC's surface for :func:`tetpipe.recommendations.check`: the triangulated
facets, the radial order of triangles around each edge, shells (cells' oriented boundaries),
connected pieces and nesting (see the topology rule in :mod:`tetpipe.recommendations`).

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

from dataclasses import dataclass

import numpy as np

from ._kernels.arrays import unit
from ._kernels.polygons import polygon_cycle, polygon_normals
from ._kernels.shells import shell_volumes, surface_fans, winding_number
from ._triangulate import triangulate_plc
from ._typing import FloatArray, IntArray
from .poly import PLC


@dataclass
class _Surface:
    """The triangulated PLC with its edge/shell structure (internal; the fans from :func:`surface_fans`)."""

    points: FloatArray  # (n, 3), centred on the bounding box
    tris: IntArray  # (t, 3)
    tri_facet: IntArray  # (t,)
    normals: FloatArray  # (t, 3), length = 2 x area
    dbl_area: FloatArray  # (t,)
    he_tri: IntArray  # (3t,)
    he_pos: np.ndarray  # (3t,) bool: the half-edge runs lo -> hi along its edge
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
    fans = surface_fans(pts, tris)
    he_tri = np.repeat(np.arange(t), 3)
    side_shell = fans.side_shell.reshape(-1)
    shell_volume = shell_volumes(pts, tris, fans.side_shell, fans.n_shells)
    gt = coo_matrix((np.ones(len(fans.order)), (he_tri[fans.order], he_tri[fans.after])), shape=(t, t))
    n_comp, tri_comp = connected_components(gt, directed=False)
    node_comp = np.repeat(tri_comp, 2)
    srt = np.lexsort((shell_volume[side_shell], node_comp))
    firsts = np.concatenate([[True], node_comp[srt][1:] != node_comp[srt][:-1]]) if t else np.zeros(0, bool)
    outer_shell = np.zeros(n_comp, np.int64)
    outer_shell[node_comp[srt][firsts]] = side_shell[srt][firsts]
    return _Surface(
        points=pts,
        tris=tris,
        tri_facet=tri_facet,
        normals=normals,
        dbl_area=np.linalg.norm(normals, axis=1),
        he_tri=he_tri,
        he_pos=tris.reshape(-1) < tris[:, [1, 2, 0]].reshape(-1),
        edges=fans.edges,
        edge_count=fans.edge_count,
        order=fans.order,
        group_start=fans.group_start,
        side_shell=side_shell,
        wedge_shell=fans.wedge_shell,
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
            w = winding_number(q[c], V[tri, 0], V[tri, 1], V[tri, 2], weights=sgn[tri])
            nested[c] |= w > 0.5
    return nested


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
    nxt, prv, poly = polygon_cycle(po)
    normals = unit(polygon_normals(plc.points, pv, po))
    p = plc.points[pv]
    e1 = p - plc.points[pv[prv]]
    e2 = plc.points[pv[nxt]] - p
    turn = np.degrees(np.arctan2(np.einsum("ij,ij->i", np.cross(e1, e2), normals[poly]), np.einsum("ij,ij->i", e1, e2)))
    ang = 180.0 - turn
    ang[np.diff(po)[poly] < 3] = np.nan
    return ang, poly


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
    n0 = unit(S.normals[t0])
    n1 = unit(S.normals[t1])
    flip = S.he_pos[h0] == S.he_pos[h1]  # inconsistently oriented neighbours: compare like with like
    n1[flip] *= -1
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0)))
    sharp = turn > sharp_angle
    e = S.edges[two[sharp]]
    turn, t0, t1 = turn[sharp], t0[sharp], t1[sharp]
    P = plc.points
    vec = P[e[:, 1]] - P[e[:, 0]]
    L = np.linalg.norm(vec, axis=1)
    ax = unit(vec)
    width = np.minimum(
        _facet_widths(plc, S.tri_facet[t0], P[e[:, 0]], ax), _facet_widths(plc, S.tri_facet[t1], P[e[:, 0]], ax)
    )
    ratio = L / np.where(width > 0, width, np.inf)
    sel = ratio > transition_ratio
    return e[sel], turn[sel], ratio[sel]
