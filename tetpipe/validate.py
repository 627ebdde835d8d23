"""Validation of a PLC before any backend sees it (cheap, vectorized checks).

:func:`validate_plc` runs, in this order, and raises on the first problem found:

1. **arrays** (:class:`~tetpipe.errors.InputError`): at least 4 points, finite
   point/hole/region coordinates, at least one facet, no facet without a
   polygon, no empty polygon, polygon and facet-hole indices in range;
2. **scale** (:class:`~tetpipe.errors.ScaleError`): an offset that swamps the
   extent (``|centre| / extent > MAX_OFFSET_RATIO``), flat or very thin geometry
   (thickness along the principal axes ``< MIN_THICKNESS_RATIO x`` largest
   extent: TetGen ``-pq`` runs for minutes on a 1 x 1 x 1e-6 box, pytetwild
   returns nothing), and sizes outside what the backend survives
   (:data:`MIN_EXTENT`, or the larger ``MIN_EXTENT`` a backend module states);
3. **facets** (:class:`~tetpipe.errors.FacetError`): degenerate facets (zero area:
   collinear or repeated vertices) and the same facet given twice (same vertex
   set, in any order or orientation);
4. **closed surface** (:class:`~tetpipe.errors.OpenSurfaceError`): every polygon
   edge must be used by at least two facets;
5. **nested shells** (:class:`~tetpipe.errors.NestedShellError`): a closed shell
   inside another one needs a hole point or a region seed inside it;

Facets crossing each other are found by :func:`tetpipe.recommendations.check`
(its triangle-triangle test), which :func:`tetpipe.recommendations.ensure_valid`
runs after these checks: the one validator ``tp.tetrahedralize`` calls.

Decisions
---------
*Edges used by three or more facets are accepted.*  The parity rule "every edge
is used by an even number of facets" rejects valid multi-region PLCs: where an
interface meets the boundary (two boxes sharing a face) each edge of the
shared face is used by three facets.  Telling a non-manifold edge from an
interface needs the facets' radial order around the edge;
:func:`tetpipe.recommendations.check` does that (with self-intersection and
near-coincident vertices), on a triangulated surface, which is too slow to run
before every meshing call.

*Nested shells without a hole or seed are an error, not a warning.*  Both
TetGen and pytetwild then fill the cavity and return a mesh whose volume is
silently wrong for the hollow solid the user most likely meant (a hollow
sphere's cavity), and a solid split by an inner surface whose two parts get the
same region attribute serves no purpose.  Add a hole point (cavity) or a region
seed (own region) inside the inner shell, or pass ``check=False``.

*Internal (dangling) facets are rejected.*  TetGen accepts facets floating inside
a closed volume as constraints, but an open edge is far more often a hole in the
surface (TetGen then exits 0 and writes no mesh).  ``check=False`` skips the
checks.

*Facet orientation is not judged*: TetGen reads facets unoriented, and
``recommendations.check`` reports inverted or inconsistent windings as warnings.

Inner polygons of multi-polygon facets (holes or embedded polygons: which one
depends on the facet-hole points) are not required to be closed by other
facets, since an embedded polygon's edges are interior to its facet.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._kernels import locate
from ._kernels.arrays import cross, ids_text
from ._kernels.polygons import polygon_cycle, polygon_normals
from ._typing import FloatArray
from .backends._registry import fact
from .errors import BackendError, FacetError, InputError, NestedShellError, OpenSurfaceError, ScaleError
from .poly import PLC

if TYPE_CHECKING:
    from .mesh import TetMesh

__all__ = [
    "validate_plc",
    "check_mesh",
    "MAX_OFFSET_RATIO",
    "MIN_THICKNESS_RATIO",
    "MIN_EXTENT",
    "MAX_EXTENT",
]

#: ``|bounding-box centre| / largest extent`` above this leaves too few significant digits
MAX_OFFSET_RATIO = 1e9
#: smallest extent (along the principal axes) / largest extent below this is "flat"
MIN_THICKNESS_RATIO = 1e-5
#: smallest largest-extent floating point handles; a backend module may state a larger
#: ``MIN_EXTENT`` of its own (:func:`tetpipe.backends.fact`), which then applies
MIN_EXTENT = 1e-30
#: largest coordinate extent (volumes and quality measures use up to 6th powers)
MAX_EXTENT = 1e30

# relative tolerance for "zero area": 2 x area <= _AREA_EPS x sum of squared edge lengths
# (a sliver of height h and base b has 2A / sum l^2 ~ h / 2b: only h/b < ~2e-12 is flagged)
_AREA_EPS = 1e-12


def validate_plc(plc: PLC, backend: str | None = None, *, full: bool | None = None) -> None:
    """Raise a :class:`~tetpipe.errors.GeometryError` subclass if `plc` cannot be meshed as given.

    Parameters
    ----------
    plc : PLC
    backend : str, optional
        The backend about to run (some limits are backend specific).
    full : bool, optional
        Run every check (arrays, scale, facets, closed surface, nested shells);
        ``False``: the array checks only.  Default: full when `backend` is given
        (as :func:`tetpipe.tetrahedralize` does), arrays only otherwise (as
        :func:`tetpipe.recommendations.check` expects before its own analysis).

    Raises
    ------
    InputError, ScaleError, FacetError, OpenSurfaceError, NestedShellError
        The message names the problem, the point/facet ids and a fix; the
        exception's ``points`` and ``facets`` attributes list all ids involved.

    Examples
    --------
    >>> import numpy as np
    >>> from tetpipe.poly import PLC
    >>> pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.]])
    >>> validate_plc(PLC.from_triangles(pts, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]), "tetgen")
    >>> validate_plc(PLC.from_triangles(pts, [[0, 2, 1], [0, 1, 3], [1, 2, 3]]), "tetgen")
    Traceback (most recent call last):
    ...
    tetpipe.errors.OpenSurfaceError: the surface is not closed: 3 edges are used by a single facet ...
    """
    _check_arrays(plc)
    if full is None:
        full = backend is not None
    if not full:
        return
    _check_scale(plc, backend)
    geo = _Geometry(plc)
    _check_facets(plc, geo)
    _check_closed(plc, geo)
    _check_nesting(plc, geo)


# ---------------------------------------------------------------------------- 1. arrays
def _check_arrays(plc: PLC) -> None:
    n = plc.n_points
    if n < 4:
        raise InputError(
            f"a PLC needs at least 4 points to bound a volume, got {n}; "
            "check that the surface was loaded (an empty file or selection gives 0)"
        )
    finite = np.isfinite(plc.points).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise InputError(
            f"{len(bad)} points have NaN or infinite coordinates (first: point {bad[0]} = "
            f"{plc.points[bad[0]].tolist()}; points {ids_text(bad)}); fix or remove them before meshing",
            points=bad,
        )
    for name, arr in (("hole", plc.holes), ("region seed", plc.regions[:, :3]), ("facet-hole", plc.facet_holes)):
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if len(bad):
            raise InputError(f"{name} point {bad[0]} has NaN or infinite coordinates {arr[bad[0]].tolist()}")
    if not np.isfinite(plc.regions[:, 3:]).all():
        bad = int(np.flatnonzero(~np.isfinite(plc.regions[:, 3:]).all(axis=1))[0])
        raise InputError(f"region {bad} has a NaN or infinite attribute or volume bound {plc.regions[bad].tolist()}")
    if plc.n_facets == 0:
        raise InputError("the PLC has no facets: nothing bounds a volume (was the surface empty?)")
    empty_f = np.flatnonzero(np.diff(plc.facet_offsets) == 0)
    if len(empty_f):
        raise InputError(
            f"{len(empty_f)} facets have no polygon (facets {ids_text(empty_f)}); remove them", facets=empty_f
        )
    sizes = plc.polygon_sizes
    if np.any(sizes == 0):
        polys = np.flatnonzero(sizes == 0)
        fac = np.unique(plc.polygon_facets[polys])
        raise InputError(f"{len(fac)} facets have an empty polygon (facets {ids_text(fac)}); remove them", facets=fac)
    pv = plc.polygon_vertices
    if len(pv) and (pv.min() < 0 or pv.max() >= n):
        where = np.flatnonzero((pv < 0) | (pv >= n))
        polys = np.searchsorted(plc.polygon_offsets, where, side="right") - 1
        fac = np.unique(plc.polygon_facets[polys])
        raise InputError(
            f"facet {fac[0]} refers to point {int(pv[where[0]])}, outside [0, {n}) "
            f"({len(where)} such references, in facets {ids_text(fac)}); point ids are 0-based indices into `points`",
            facets=fac,
        )
    fhf = plc.facet_hole_facets
    if len(fhf) and (fhf.min() < 0 or fhf.max() >= plc.n_facets):
        bad = int(np.flatnonzero((fhf < 0) | (fhf >= plc.n_facets))[0])
        raise InputError(f"facet-hole point {bad} belongs to facet {int(fhf[bad])}, outside [0, {plc.n_facets})")


# ---------------------------------------------------------------------------- 2. scale
def _check_scale(plc: PLC, backend: str | None) -> None:
    pts = plc.points  # all of them: TetGen inserts unused points as mesh vertices too
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ext = hi - lo
    big = float(ext.max())
    centre = 0.5 * (lo + hi)
    off = float(np.abs(centre).max())
    if big == 0.0 or off / big > MAX_OFFSET_RATIO:
        ratio = "inf" if big == 0.0 else f"{off / big:.3g}"
        raise ScaleError(
            f"the coordinates' offset swamps their extent: the bounding box is centred at {centre.tolist()} but "
            f"only {big:.3g} wide (ratio {ratio} > {MAX_OFFSET_RATIO:g}), leaving too few significant digits "
            f"for meshing; translate the geometry to the origin (points - {centre.tolist()}), mesh, and shift the "
            "mesh points back"
        )
    own = fact(backend, "MIN_EXTENT")
    floor = MIN_EXTENT if own is None else max(float(own), MIN_EXTENT)
    if big < floor or big > MAX_EXTENT:
        which = f"backend {backend!r}" if own is not None else "floating point"
        raise ScaleError(
            f"the geometry is {big:.3g} units across, outside what {which} handles "
            f"([{floor:g}, {MAX_EXTENT:g}]); scale it to units where it measures between 1e-3 and 1e6 "
            f"(e.g. micrometres instead of metres), mesh, and scale the mesh points back"
        )
    # thickness along the point cloud's thinnest principal axis too (catches rotated slabs);
    # the axis from a subsample (cheap), the extent along it from every point (exact)
    c = pts - centre
    sub = c[:: max(1, len(c) // 100_000)]
    cov = np.array([[float(sub[:, i] @ sub[:, j]) for j in range(3)] for i in range(3)])
    axis = np.linalg.eigh(cov)[1][:, 0]
    proj = c @ axis
    thick = float(proj.max() - proj.min())
    thin = min(thick, float(ext.min()))
    if thin < MIN_THICKNESS_RATIO * big:
        if thick > ext.min():
            axis = np.eye(3)[int(np.argmin(ext))]
        raise ScaleError(
            f"the geometry is {'flat' if thin == 0 else 'extremely thin'}: {thin:.3g} thick along "
            f"{np.round(axis, 6).tolist()} but {big:.3g} across (ratio {thin / big:.3g} < {MIN_THICKNESS_RATIO:g}); "
            "quality meshing would need ~(extent/thickness)^2 tetrahedra and may never finish. Check the units of "
            "that axis, give the part a real thickness, or model it as a 2D/shell problem"
        )


# ---------------------------------------------------------------------------- shared geometry
class _Geometry:
    """Per-polygon areas and squared edge lengths, edge uses and fan triangles, computed once.

    A PLC of triangles, one per facet (the common case, a million of them for
    an imported surface), takes a fast path on (t, 3) rows.
    """

    def __init__(self, plc: PLC):
        pv, po = plc.polygon_vertices, plc.polygon_offsets
        sizes = plc.polygon_sizes
        pts = plc.points
        self.triangles_only = bool(np.all(sizes == 3)) and plc.n_polygons == plc.n_facets
        if self.triangles_only:
            rows = pv.reshape(-1, 3)
            a, b, c = pts[rows[:, 0]], pts[rows[:, 1]], pts[rows[:, 2]]
            ab, ac = b - a, c - a
            cr = cross(ab, ac)
            self.area2 = np.sqrt(np.einsum("ij,ij->i", cr, cr))
            bc = c - b
            self.len2 = np.einsum("ij,ij->i", ab, ab) + np.einsum("ij,ij->i", ac, ac) + np.einsum("ij,ij->i", bc, bc)
            self.repeat = (rows[:, 0] == rows[:, 1]) | (rows[:, 1] == rows[:, 2]) | (rows[:, 2] == rows[:, 0])
            self.edge_a = rows.T.reshape(-1)  # edge k of every triangle, k = 0, 1, 2
            self.edge_b = rows[:, [1, 2, 0]].T.reshape(-1)
            self.edge_poly = np.tile(np.arange(len(rows)), 3)
            self.fan = rows
            self.fan_poly = np.arange(len(rows))
        else:
            nxt, _, poly = polygon_cycle(po)
            self.area2 = np.linalg.norm(polygon_normals(pts, pv, po), axis=1)
            e = pts[pv[nxt]] - pts[pv]
            self.len2 = np.bincount(poly, np.einsum("ij,ij->i", e, e), minlength=len(sizes))
            real = sizes[poly] >= 3
            self.repeat = np.zeros(len(sizes), bool)
            self.repeat[poly[(pv == pv[nxt]) & real]] = True
            self.edge_a, self.edge_b, self.edge_poly = pv[real], pv[nxt[real]], poly[real]
            idx = np.arange(len(pv))
            pos = idx - po[:-1][poly]
            j = idx[(pos >= 1) & (pos <= sizes[poly] - 2)]
            self.fan = np.stack([pv[po[:-1][poly[j]]], pv[j], pv[j + 1]], axis=1)
            self.fan_poly = poly[j]


# ---------------------------------------------------------------------------- 3. facets
def _check_facets(plc: PLC, geo: _Geometry) -> None:
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nf = plc.n_facets
    sizes = plc.polygon_sizes
    # a facet is degenerate if all of its area polygons (>= 3 vertices) have (near) zero
    # area, or if one of them repeats a vertex consecutively
    real = sizes >= 3
    flat_poly = real & (geo.area2 <= _AREA_EPS * geo.len2)
    bad_poly = flat_poly | (geo.repeat & real)
    if not bad_poly.any():
        degenerate = np.zeros(0, np.int64)
    elif geo.triangles_only:
        degenerate = np.flatnonzero(bad_poly)
    else:
        pfacet = plc.polygon_facets
        n_real = np.bincount(pfacet[real], minlength=nf)
        n_flat = np.bincount(pfacet[flat_poly], minlength=nf)
        rep = np.zeros(nf, bool)
        rep[pfacet[geo.repeat & real]] = True
        degenerate = np.flatnonzero(((n_real > 0) & (n_flat == n_real)) | rep)
    if len(degenerate):
        f0 = int(degenerate[0])
        verts = np.concatenate(plc.facet(f0))
        why = "has zero area (its vertices are collinear or coincide)"
        if len(np.unique(verts)) < len(verts):
            why = "repeats a vertex"
        raise FacetError(
            f"{len(degenerate)} degenerate facets (facets {ids_text(degenerate)}): facet {f0} with points "
            f"{verts[:12].tolist()} {why}; remove these facets or fix their vertex lists",
            facets=degenerate,
            points=np.unique(verts),
        )
    # the same facet twice: compare sorted vertex sets of single-polygon facets, by size
    single = np.flatnonzero(np.diff(plc.facet_offsets) == 1)
    ssize = sizes[plc.facet_offsets[single]]  # size of each single-polygon facet's polygon
    n = plc.n_points
    for k in np.unique(ssize[ssize >= 3]).tolist():
        fac = single[ssize == k]
        start = po[plc.facet_offsets[fac]]  # the facet's only polygon
        rows = np.sort(pv.reshape(-1, 3) if geo.triangles_only else pv[start[:, None] + np.arange(k)], axis=1)
        if k == 3 and n < 2**21:  # pack the three ids into one int64: one sort instead of a lexsort
            packed = (rows[:, 0] << 42) | (rows[:, 1] << 21) | rows[:, 2]
            if np.all(np.diff(np.sort(packed)) != 0):
                continue
        order = np.lexsort(rows.T[::-1])
        srows = rows[order]
        same = np.all(srows[1:] == srows[:-1], axis=1)
        if same.any():
            i = int(np.flatnonzero(same)[0])
            a, b = sorted((int(fac[order[i]]), int(fac[order[i + 1]])))
            dup = np.unique(np.concatenate([fac[order[1:][same]], fac[order[:-1][same]]]))
            raise FacetError(
                f"the same facet is given twice: facets {a} and {b} both have points {plc.facet(a)[0].tolist()} "
                f"({len(dup)} facets take part in duplicates: {ids_text(dup)}); remove one of each pair (an interface "
                "between two regions is one facet, listed once)",
                facets=dup,
            )


# ---------------------------------------------------------------------------- 4. closed
def _check_closed(plc: PLC, geo: _Geometry) -> None:
    n = plc.n_points
    a, b = geo.edge_a, geo.edge_b
    key = np.minimum(a, b) * n + np.maximum(a, b)
    sk = np.sort(key)
    if len(sk) == 0:
        return
    # keys used exactly once
    lone = np.ones(len(sk), bool)
    eq = sk[1:] == sk[:-1]
    lone[1:] &= ~eq
    lone[:-1] &= ~eq
    if not lone.any():
        return
    once = sk[lone]
    use = np.flatnonzero(np.isin(key, once))
    if not geo.triangles_only and np.any(np.diff(plc.facet_offsets) > 1):
        # the outline of a multi-polygon facet is its largest polygon; the others may be holes or
        # embedded polygons (decided by facet-hole points), whose edges need no second facet
        pfacet = plc.polygon_facets
        fmax = np.zeros(plc.n_facets)
        np.maximum.at(fmax, pfacet, geo.area2)
        outer = geo.area2 >= fmax[pfacet]
        use = use[outer[geo.edge_poly[use]]]
        if len(use) == 0:
            return
    e = np.stack([np.minimum(a[use], b[use]), np.maximum(a[use], b[use])], axis=1)
    e = e[np.lexsort((e[:, 1], e[:, 0]))]
    fac = np.unique(plc.polygon_facets[geo.edge_poly[use]])
    raise OpenSurfaceError(
        f"the surface is not closed: {len(e)} edges are used by a single facet (edges as point pairs: "
        f"{ids_text(e)}; in facets {ids_text(fac)}). Close the surface there (every boundary edge of a solid is "
        "shared by at least two facets), split facets at T-junctions so that they meet at shared vertices "
        "and edges, or pass check=False if they are internal facets TetGen should embed",
        points=e.reshape(-1),
        facets=fac,
    )


# ---------------------------------------------------------------------------- 5. nesting
def _check_nesting(plc: PLC, geo: _Geometry) -> None:
    tris = geo.fan
    if len(tris) == 0:
        return
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    # shells: connected pieces of the surface (through shared vertices; two shells touching at a
    # vertex count as one, which can only hide a nesting, never invent one)
    n = plc.n_points
    a = [tris[:, 0], tris[:, 1]]
    b = [tris[:, 1], tris[:, 2]]
    if not geo.triangles_only:  # the polygons of one facet belong to one shell
        pv, po, fo = plc.polygon_vertices, plc.polygon_offsets, plc.facet_offsets
        a.append(pv[po[:-1]])
        b.append(pv[po[fo[:-1]]][plc.polygon_facets])
    a, b = np.concatenate(a), np.concatenate(b)
    idx = np.int32 if n < 2**31 else np.int64
    g = csr_matrix((np.ones(len(a), np.int8), (a.astype(idx), b.astype(idx))), shape=(n, n))
    _, plab = connected_components(g, directed=False)
    tlab = plab[tris[:, 0]]
    shells, tshell = np.unique(tlab, return_inverse=True)
    m = len(shells)
    if m < 2:
        return
    order = np.argsort(tshell, kind="stable")
    bounds = np.searchsorted(tshell[order], np.arange(m + 1))
    T = plc.points[tris[order]]  # (t, 3, 3), grouped by shell
    lo = np.minimum.reduceat(T.min(axis=1), bounds[:-1], axis=0)
    hi = np.maximum.reduceat(T.max(axis=1), bounds[:-1], axis=0)
    # a probe on each shell: centroid of its largest triangle (not a vertex another shell might share)
    area = np.linalg.norm(cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    best = np.lexsort((-area, tshell[order]))[bounds[:-1]]
    probe = T[best].mean(axis=1)

    def tri_of(i: int) -> FloatArray:
        return T[bounds[i] : bounds[i + 1]]

    # children[i]: shells lying inside shell i (bounding boxes first, then ray parity); sparse,
    # since a porous part may hold thousands of shells
    children: dict[int, np.ndarray] = {}
    parents: dict[int, list[int]] = {}
    for i in range(m):
        cand = np.flatnonzero(np.all(lo[i] <= lo, axis=1) & np.all(hi[i] >= hi, axis=1))
        cand = cand[cand != i]
        if len(cand):
            kids = cand[locate.inside(probe[cand], tri_of(i))]
            if len(kids):
                children[i] = kids
                for j in kids.tolist():
                    parents.setdefault(j, []).append(i)
    if not parents:
        return
    seeds = np.vstack([plc.holes, plc.regions[:, :3]])
    seed_in: dict[int, np.ndarray] = {}  # per nested shell: which seeds lie inside it

    def seeds_in(j: int) -> np.ndarray:
        if j not in seed_in:
            box = np.all((seeds >= lo[j]) & (seeds <= hi[j]), axis=1)
            inside = np.zeros(len(seeds), bool)
            inside[box] = locate.inside(seeds[box], tri_of(j))
            seed_in[j] = inside
        return seed_in[j]

    pfacet = plc.polygon_facets
    for j in sorted(parents):
        # a seed counts for shell j if j is the innermost shell around it
        own = seeds_in(j).copy()
        inner = children.get(j, np.zeros(0, np.int64))
        for k in inner.tolist():
            if own.any():
                own &= ~seeds_in(k)
        if own.any():
            continue
        outer = parents[j][0]
        fac = np.unique(pfacet[geo.fan_poly[tshell == j]])
        ofac = np.unique(pfacet[geo.fan_poly[tshell == outer]])
        hint = ""
        centre = 0.5 * (lo[j] + hi[j])
        if locate.inside(centre[None], tri_of(j))[0] and not any(
            locate.inside(centre[None], tri_of(k))[0] for k in inner
        ):
            hint = f" (e.g. {np.round(centre, 12).tolist()}, the centre of its bounding box)"
        raise NestedShellError(
            f"a closed shell (facets {ids_text(fac)}) lies inside another (facets {ids_text(ofac)}) with no hole point and "
            "no region seed inside it, so the mesher would silently fill it as part of the outer solid. Add a "
            f"point inside it{hint} to `holes` to make it a cavity, or to `regions` to mesh it as a region of "
            "its own; or pass check=False if filling it is intended",
            facets=fac,
        )


#: relative difference between a mesh's volume and its PLC's enclosed volume that raises.
#: A lost facet opens the surface and takes the whole shell (a difference of 100 %);
#: without -Y TetGen merges facets meeting at nearly 180 degrees and re-triangulates
#: them, which moves a bent surface a little (1e-5 relative seen on a Catmull-Clark cube)
VOLUME_RTOL = 1e-3


def check_mesh(plc: PLC, mesh: TetMesh, backend: str | None = None) -> None:
    """Raise a :class:`~tetpipe.errors.BackendError` if a boundary-conforming mesh lost part of `plc`.

    TetGen exits normally when its facet triangulation loses triangles: the surface is
    then open and the region behind it is carved away as exterior.  Two checks:

    * every region seed's attribute (``plc.regions[:, 3]``) has tets, when the mesh
      carries region attributes (TetGen ``-A`` in ``mesh.info["switches"]``);
    * for a PLC that is one closed, consistently oriented surface without volume
      holes, the mesh volume equals the enclosed volume (relative :data:`VOLUME_RTOL`);
      skipped with TetGen ``-c`` (the mesh fills the convex hull).
    """
    sw = str(mesh.info.get("switches", "")).lstrip("-")
    letters = {c for c in sw if c.isalpha()}
    if len(plc.regions) and "A" in letters:
        have = set(np.unique(mesh.tet_regions).tolist())
        lost = [k for k, r in enumerate(plc.regions) if int(r[3]) not in have]
        if lost:
            where = "; ".join(
                f"region {int(plc.regions[k, 3])} (seed {k} at {', '.join(f'{x:.6g}' for x in plc.regions[k, :3])})"
                for k in lost
            )
            raise BackendError(
                f"the mesh has no tets in {where}: the backend removed that region, because the seed lies "
                "in a volume hole or outside the surface, or because a facet around it was lost in the "
                "facet triangulation (the surface opened and the region went as exterior)",
                "",
                backend,
            )
    if "c" in letters or len(plc.holes):
        return
    v_plc = _closed_surface_volume(plc)
    if v_plc is None:
        return
    v_mesh = float(mesh.signed_volumes().sum())
    if abs(v_mesh - v_plc) > VOLUME_RTOL * max(abs(v_plc), 1e-300):
        raise BackendError(
            f"the mesh volume {v_mesh:.9g} differs from the volume {v_plc:.9g} enclosed by the PLC "
            "(part of the domain was removed as exterior: a facet was lost or the surface is open)",
            "",
            backend,
        )


def _closed_surface_volume(plc: PLC) -> float | None:
    """Enclosed volume if the facets form one closed, consistently oriented surface, else None.

    Every directed polygon edge must be used once and its reverse once, and the facets
    must be connected through their edges (one shell); the volume is then the
    divergence-theorem sum of the polygons' area vectors (holes of a facet wind the
    other way, so they subtract).
    """
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    if len(pv) == 0:
        return None
    nxt_pos, _, _ = polygon_cycle(po)
    a, b = pv, pv[nxt_pos]
    n = plc.n_points
    fwd = a * n + b
    if len(np.unique(fwd)) != len(fwd) or not np.array_equal(np.sort(fwd), np.sort(b * n + a)):
        return None
    poly_of = np.repeat(np.arange(len(po) - 1), np.diff(po))
    facet_of = plc.polygon_facets[poly_of]
    order = np.argsort(np.minimum(a, b) * n + np.maximum(a, b), kind="stable")
    pairs = facet_of[order].reshape(-1, 2)  # each undirected edge twice: its two facets
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nf = plc.n_facets
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(nf, nf))
    if connected_components(g, directed=False)[0] != 1:
        return None
    p = plc.points
    area2 = polygon_normals(p, pv, po)  # twice the area vector of each polygon (Newell)
    first = pv[np.minimum(po[:-1], len(pv) - 1)]
    return abs(float(np.einsum("ij,ij->", p[first], area2) / 6.0))
