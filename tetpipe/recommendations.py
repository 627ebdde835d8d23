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

The topology rule (how non-manifold edges are told from region interfaces,
shells, nesting, dangling and inverted facets) is written out in
:mod:`tetpipe._plctopo`, which computes it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ._fixes import (
    _merge_pairs,
    _refine_transitions,
    _subdivide_level,
    _triangulate_hanging,
)
from ._kernels import predicates
from ._kernels.arrays import ids_text, unit
from ._kernels.polygons import polygon_cycle
from ._kernels.shells import enclosed_volume
from ._plctopo import _nested_components, _sharp_edges, _surface, corner_angles
from ._triangulate import triangulate_plc
from .errors import GeometryError, OptionError
from .poly import PLC
from .validate import validate_plc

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
        """The findings of error severity."""
        return tuple(f for f in self.findings if f.severity == "error")

    @property
    def warnings(self) -> tuple[Finding, ...]:
        """The findings of warning severity."""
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


# ---------------------------------------------------------------------------- check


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
                f"{len(pairs)} point pairs closer than {tol:.3g} ({coincident_tol:g} x diagonal): {ids_text(pairs)}",
                "point-pair",
            )
        )

    S = _surface(plc)
    nf = plc.n_facets
    stats["n_triangles"] = len(S.tris)

    # --- degenerate facets: no area, thinner than tol, or a polygon repeating a vertex
    pv, po = plc.polygon_vertices, plc.polygon_offsets
    nxt, _, poly = polygon_cycle(po)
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
                "degenerate-facet", "error", bad, f"{len(bad)} degenerate facets ({', '.join(why)}): {ids_text(bad)}"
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
                f"{len(open_e)} edges belong to a single facet (the surface is not closed there): {ids_text(open_e)}",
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
                    f"not a region interface): {ids_text(e)}",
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
                    f"though TetGen meshes it): {ids_text(e)}",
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
                    f"{len(df)} facets bound no region (both sides face the outside): {ids_text(df)}",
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
                    f"{-vol:.6g} < 0); their {len(inv_f)} facets: {ids_text(inv_f)}",
                )
            )
        mix_f = np.unique(S.tri_facet[minority])
        if len(mix_f):
            findings.append(
                Finding(
                    "inconsistent-orientation",
                    "warning",
                    mix_f,
                    f"{len(mix_f)} facets are wound against their neighbours on the boundary: {ids_text(mix_f)}",
                )
            )
        volume = float(-S.shell_volume[S.outer_shell[~nested]].sum())
        signed = enclosed_volume(S.points, S.tris)
    else:
        volume = signed = 0.0

    # --- self-intersection
    if self_intersections and t:
        keep = S.dbl_area > 0
        idx = np.flatnonzero(keep)
        # exact: robust predicates (tetpipe._kernels.predicates, issue 19), no tolerance
        hits = idx[predicates.self_intersections(S.points, S.tris[keep])]
        near = idx[predicates.near_contacts(S.points, S.tris[keep], tol)]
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
                        f"(a mesher's tolerance may see them touch): {ids_text(fn_)}",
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
                    f"{len(fp)} facet pairs intersect away from shared edges and vertices: {ids_text(fp)}",
                    "facet-pair",
                )
            )

    # --- planarity (warning: TetGen triangulates facets in their plane)
    if t:
        fn = np.zeros((nf, 3))
        np.add.at(fn, S.tri_facet, S.normals)
        fn = unit(fn)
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
                    f"{len(np_f)} facets have vertices off their plane by up to {fdist[np_f].max():.3g}: {ids_text(np_f)}",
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
                f"(from {lo_v:.3g} to {hi_v:.4g}; recommendation 1): {ids_text(fac)}",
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
                    f"{ratio.max():.3g} x longer than the facets beside them are wide (recommendation 2): {ids_text(se)}",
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
        """Record one change made by :func:`apply`."""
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
    angles: Literal["remesh", "paper"] = "remesh",
    hausdorff: float = 0.0,
    return_log: bool = False,
) -> Any:
    """Apply the paper's three recommendations to a PLC.

    ``angles="remesh"`` (default) keeps recommendation 1: rec. 2's points go in first,
    then coplanar facets (one marker, one plane to `coplanar_tol` x diagonal) merge and
    each plane is triangulated anew by Delaunay refinement (:mod:`tetpipe._facetmesh`):
    no angle is left below `min_angle` (so none above 180 - 2 `min_angle`) but *forced*
    ones, a plane's corner whose wedge between two creases is itself below `min_angle`.
    A facet that is a whole plane and has no corner above `max_angle` stays.  Curved
    surfaces keep their geometry unless `hausdorff` > 0; the log states how far the
    surface moved and counts forced and unfixed angles.  `merge`, `subdivide`,
    `max_levels`, `conform`: ``angles="paper"``, the paper's procedure
    (:mod:`tetpipe._fixes`), which cannot raise a small corner angle.  What is left is
    in ``log.after``.

    Parameters
    ----------
    obj : PLC or object with ``to_plc()``
        A Part/Assembly is converted with ``to_plc()`` and a PLC is returned.
    max_levels : int
        Subdivision levels of recommendation 3 (the paper shows three).
    min_edge : float, optional
        Shortest edge a split may create; default ``1e-3 x`` bounding-box
        diagonal (10^5 times the near-coincidence tolerance).
    hausdorff : float
        ``'remesh'``: curved patches remeshed by mmgs (:mod:`tetpipe._surfremesh`; edge
        flips without mmgpy) within this measured distance of the input (0: never moved).
    conform : {'triangulate', 'insert'}
        ``'paper'`` only: a polygon that received points on its sides stays one
        polygon (``'insert'``) or becomes triangles (TetGen 1.5.0 aborts in
        ``sscoutsegment`` on some long facets with many collinear points).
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
        raise OptionError(
            f"`min_edge` ({min_edge:g}) must be well above the near-coincidence tolerance ({coincident_tol * diag:g})"
        )
    out = plc
    if angles == "remesh":
        from ._facetmesh import remesh_planes

        if transitions:  # first: its points are kept (the remesh may split the pieces further)
            out, ne, npts = _refine_transitions(out, sharp_angle, transition_ratio, min_edge)
            if ne:
                L.add("rec. 2", f"inserted {npts} points along {ne} sharp transition edges")
        kw = dict(coplanar_tol=coplanar_tol, min_edge=min_edge, keep_from=plc.n_points, hausdorff=hausdorff)
        out, r = remesh_planes(out, min_angle, max_angle, **kw)  # type: ignore[arg-type]
        L.add("rec. 1", r.summary())
        merge, subdivide, transitions, conform = False, False, False, "insert"
    elif angles != "paper":
        raise OptionError(f"`angles` must be 'remesh' or 'paper', got {angles!r}")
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

#: reports of PLCs already checked, and whether with the self-intersection test (PLCs are immutable)
_CHECKED: weakref.WeakKeyDictionary[PLC, tuple[Report, bool]] = weakref.WeakKeyDictionary()

#: above this many triangles the (slow) self-intersection test is skipped by the hook
HOOK_SELF_INTERSECTION_MAX_TRIANGLES = 200_000


def ensure_valid(
    plc: PLC,
    *,
    backend: str | None = None,
    tolerate: frozenset[str] | set[str] = frozenset(),
    self_intersections: bool | None = None,
    stacklevel: int = 3,
) -> Report:
    """The one validator before meshing: :func:`~tetpipe.validate.validate_plc`, then :func:`check` once.

    This is what ``tp.tetrahedralize(..., check=True)`` and ``Assembly.to_plc()``
    call before any backend sees the PLC: the cheap structural checks (with
    `backend`) raise their specific errors; then :func:`check`'s errors are
    raised and its warnings emitted.  The report is cached on the (immutable)
    PLC, so meshing it again costs nothing.  Surfaces of more than
    :data:`HOOK_SELF_INTERSECTION_MAX_TRIANGLES` triangles skip the
    self-intersection test unless `self_intersections` is True.

    Parameters
    ----------
    backend : str, optional
        The backend about to run: :func:`~tetpipe.validate.validate_plc` runs
        its full checks for it first.
    tolerate : set of str
        Error kinds the caller's backend copes with (pytetwild meshes
        self-intersecting input within its envelope): reported as warnings.
    self_intersections : bool, optional
        True: always run the triangle-triangle test (backends that would mesh
        intersecting facets silently wrong, ``HANDLES_INTERSECTIONS = False``);
        None: by size.

    Raises
    ------
    GeometryError
        Listing the validity errors.
    """
    if backend is not None:
        validate_plc(plc, backend=backend)
    if self_intersections is None:
        n_tri = int(np.sum(np.maximum(plc.polygon_sizes - 2, 0)))
        self_intersections = n_tri <= HOOK_SELF_INTERSECTION_MAX_TRIANGLES
    cached = _CHECKED.get(plc)
    fresh = cached is None or (self_intersections and not cached[1])
    if fresh:
        report = check(plc, self_intersections=self_intersections)
        _CHECKED[plc] = (report, self_intersections)
    else:
        report = cached[0]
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
