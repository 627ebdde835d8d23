"""Repair of real surfaces (issue 19): open, holed, multi-body or self-intersecting input -> a closed manifold.

:func:`repair_surface` takes a triangle surface as read (merged by position) and
returns a closed, consistently oriented, non-self-intersecting surface near it,
with a :class:`RepairReport` of what changed.  Two tools, chosen by what is wrong
(the choice measured on ``../shared/corpus``, see ``docs/notes/issue-19-repair.md``):

1. **Hole filling** for open surfaces whose only defect is boundary edges: each
   boundary loop is triangulated without new vertices, minimizing the patch's
   area (a dynamic program over the loop, as Liepa 2003's first stage).  The
   input's triangles and vertices are kept verbatim, so the Hausdorff distance
   from the input to the result is 0, and tetpipe's exact boundary keeps them in
   the mesh.
2. **Winding-number filtering** (fTetWild through pytetwild, Hu et al. 2020):
   the input (already hole-filled when it was open) is tetrahedralized within an
   envelope of ``epsilon x diagonal`` and the tets whose generalized winding
   number is below 1/2 are dropped; the boundary of what is left is the result.
   Used when the surface intersects itself (after filling, or as read), is
   non-manifold or inconsistently oriented, or when a filled patch crosses the
   surface.  Bodies that overlap merge into their union.

Bodies of zero enclosed volume (a flat sheet once filled) are removed, a body
oriented inwards that lies inside no other body is flipped; both are reported.
Every input vertex must end within ``tolerance`` (1 % of the bounding-box
diagonal by default) of the result, else :class:`~tetpipe.errors.GeometryError`
-- except the vertices that end strictly *inside* the result: where pieces
overlap, their union has no surface there, and those vertices are counted
(``RepairReport.n_swallowed``) instead.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._kernels.locate import hausdorff
from .._kernels.predicates import self_intersections
from .._kernels.shells import connected_pieces, defects, enclosed_volume, winding_number
from .._typing import FloatArray, IntArray
from ..errors import GeometryError

__all__ = [
    "RepairReport",
    "repair_surface",
    "boundary_loops",
    "fill_holes",
    "hausdorff",
    "winding_filter",
]

#: loops longer than this are filled by a fan around their centroid (the dynamic program is cubic in time)
MAX_DP_LOOP = 200


@dataclass
class RepairReport:
    """What :func:`repair_surface` changed.

    Attributes
    ----------
    method : str
        ``"none"`` (already valid), ``"fill"``, ``"winding"`` or ``"fill+winding"``.
    holes_filled : list of int
        Boundary-loop sizes (edges) of the holes filled.
    defects_before : list of (kind, count)
        What was wrong: ``open``, ``non-manifold``, ``orientation``, ``self-intersection``.
    bodies_before, bodies_after : int
        Connected pieces of the input and of the result.
    bodies_removed : list of str
        Bodies removed and why (zero volume).
    bodies_flipped : int
        Bodies oriented inwards that lay inside no other body (their faces reversed).
    hausdorff_in_to_out, hausdorff_out_to_in : float
        Largest distance from an input vertex to the result, and from a result
        vertex to the input surface (absolute).
    n_swallowed : int
        Input vertices that lie inside the result, more than twice fTetWild's
        envelope from its surface: parts of the input inside the union of
        overlapping or self-intersecting pieces (interior surface the union removes).
    hausdorff_kept : float
        Largest distance from the other input vertices to the result (what the
        tolerance bounds).
    diagonal : float
        The input's bounding-box diagonal.
    n_points_before, n_faces_before, n_points_after, n_faces_after : int
    seconds : float
    notes : list of str
    """

    method: str = "none"
    holes_filled: list[int] = field(default_factory=list)
    defects_before: list[tuple[str, int]] = field(default_factory=list)
    bodies_before: int = 1
    bodies_after: int = 1
    bodies_removed: list[str] = field(default_factory=list)
    bodies_flipped: int = 0
    hausdorff_in_to_out: float = 0.0
    hausdorff_out_to_in: float = 0.0
    n_swallowed: int = 0
    hausdorff_kept: float = 0.0
    diagonal: float = 0.0
    n_points_before: int = 0
    n_faces_before: int = 0
    n_points_after: int = 0
    n_faces_after: int = 0
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def changed(self) -> bool:
        """True when the result differs from the input."""
        return self.method != "none" or bool(self.bodies_removed) or self.bodies_flipped > 0

    def as_dict(self) -> dict[str, Any]:
        """The report as plain values (for ``info`` dictionaries and JSON)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    def __str__(self) -> str:
        d = self.diagonal or 1.0
        parts = [f"repair: {self.method}"]
        if self.defects_before:
            parts.append("input: " + ", ".join(f"{n} {k}" for k, n in self.defects_before))
        if self.holes_filled:
            sizes = sorted(self.holes_filled, reverse=True)
            shown = ", ".join(map(str, sizes[:8])) + (", ..." if len(sizes) > 8 else "")
            parts.append(f"{len(sizes)} holes filled (loop edges {shown})")
        if self.bodies_before != self.bodies_after:
            parts.append(f"bodies {self.bodies_before} -> {self.bodies_after}")
        if self.bodies_removed:
            parts.append("removed " + "; ".join(self.bodies_removed))
        if self.bodies_flipped:
            parts.append(f"{self.bodies_flipped} bodies flipped outwards")
        parts.append(
            f"Hausdorff input->result {self.hausdorff_in_to_out / d:.2e}, result->input "
            f"{self.hausdorff_out_to_in / d:.2e} x diagonal"
        )
        if self.n_swallowed:
            parts.append(
                f"{self.n_swallowed} input vertices inside the union (interior surface removed); the others within "
                f"{self.hausdorff_kept / d:.2e} x diagonal"
            )
        parts.append(
            f"{self.n_points_before} -> {self.n_points_after} vertices, {self.n_faces_before} -> "
            f"{self.n_faces_after} triangles, {self.seconds:.2f} s"
        )
        return "; ".join(parts + self.notes)


# ---------------------------------------------------------------------------- measures
def _defects(points: FloatArray, faces: IntArray) -> list[tuple[str, int]]:
    """(kind, count) of what keeps the surface from being a closed oriented manifold (the readers' predicate)."""
    return [(k, n) for k, n, _ in defects(points, faces)]


# ---------------------------------------------------------------------------- hole filling
def boundary_loops(faces: IntArray) -> list[IntArray]:
    """Simple cycles of boundary edges, each oriented as the patch that closes it must be.

    A boundary edge ``a -> b`` of a triangle becomes ``b -> a`` in the patch, so a
    loop ``[v0, v1, ...]`` lists the patch's boundary in its own orientation.  A
    vertex where several holes meet is split into several simple loops.
    """
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    key = np.stack([np.minimum(u, v), np.maximum(u, v)], 1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = cnt[inv.reshape(-1)] == 1
    out_edges: dict[int, list[int]] = {}
    for a, c in zip(v[b].tolist(), u[b].tolist()):  # reversed: b -> a
        out_edges.setdefault(a, []).append(c)
    loops: list[IntArray] = []
    for start in list(out_edges):
        while out_edges.get(start):
            path, pos, cur = [start], {start: 0}, start
            while out_edges.get(cur):
                nxt = out_edges[cur].pop()
                if nxt in pos:  # a cycle closes: cut it off, go on from its first vertex
                    i = pos[nxt]
                    loops.append(np.asarray(path[i:], np.int64))
                    for w in path[i + 1 :]:
                        del pos[w]
                    path, cur = path[: i + 1], nxt
                else:
                    pos[nxt] = len(path)
                    path.append(nxt)
                    cur = nxt
    return [lp for lp in loops if len(lp) >= 3]


def _fill_loop(points: FloatArray, loop: IntArray) -> tuple[IntArray, FloatArray]:
    """Triangles (global ids) closing one loop, and new points (a centroid for long loops)."""
    n = len(loop)
    if n == 3:
        return loop[None, :].copy(), np.zeros((0, 3))
    if n > MAX_DP_LOOP:
        c = points[loop].mean(axis=0)
        cid = len(points)
        tri = np.stack([loop, np.roll(loop, -1), np.full(n, cid)], 1)
        return tri, c[None, :]
    P = points[loop]
    d2 = np.sum((P[:, None] - P[None, :]) ** 2, axis=-1)
    cost = np.zeros((n, n))
    arg = np.zeros((n, n), np.int64)
    for span in range(2, n):
        for a in range(0, n - span):
            c = a + span
            ks = np.arange(a + 1, c)
            # triangle (a, k, c): area first (no folds on curved holes); among equal areas (a planar
            # hole) compact triangles; flat ones (collinear loop vertices) only when nothing else is left
            area = 0.5 * np.linalg.norm(np.cross(P[ks] - P[a], P[c] - P[a]), axis=-1)
            l2 = d2[a, ks] + d2[ks, c] + d2[c, a]
            w = area + 0.01 * l2 + np.where(area <= 1e-9 * np.maximum(l2, 1e-300), 1e6 * (l2 + 1.0), 0.0)
            tot = cost[a, ks] + cost[ks, c] + w
            best = int(np.argmin(tot))
            cost[a, c] = tot[best]
            arg[a, c] = ks[best]
    tris = []
    stack = [(0, n - 1)]
    while stack:
        a, c = stack.pop()
        if c - a < 2:
            continue
        m = int(arg[a, c])
        tris.append((loop[a], loop[m], loop[c]))
        stack += [(a, m), (m, c)]
    return np.asarray(tris, np.int64), np.zeros((0, 3))


def fill_holes(points: FloatArray, faces: IntArray) -> tuple[FloatArray, IntArray, list[int]]:
    """Close every boundary loop with a minimum-area triangulation of its vertices.

    Returns
    -------
    points : (n', 3) float64
        The input's points (plus one centroid per loop over ``MAX_DP_LOOP`` edges).
    faces : (t', 3) int64
        The input's triangles, then the patches.
    sizes : list of int
        Edges of each loop filled.
    """
    pts = [np.asarray(points, np.float64)]
    n = len(points)
    new = [np.asarray(faces, np.int64)]
    sizes = []
    for lp in boundary_loops(faces):
        allp = np.vstack(pts) if len(pts) > 1 else pts[0]
        tri, extra = _fill_loop(allp, lp)
        if len(extra):
            tri = np.where(tri == len(allp), n, tri)
            pts.append(extra)
            n += len(extra)
        new.append(tri)
        sizes.append(len(lp))
    return np.vstack(pts), np.vstack(new), sizes


# ---------------------------------------------------------------------------- winding-number filtering
def _winding_kernel(arrays: dict[str, np.ndarray], options: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict]:
    """Worker side: fTetWild with its winding-number filter on; the tets it keeps."""
    from pytetwild import PyfTetWildWrapper

    t0 = time.perf_counter()
    v, t = PyfTetWildWrapper.tetrahedralize_mesh(
        np.array(arrays["points"], dtype=np.float64),
        np.array(arrays["tris"], dtype=np.uint32),
        True,  # optimize
        False,  # skip_simplify: let fTetWild simplify inside the envelope
        float(options["edge_length_fac"]),
        0.0,
        float(options["epsilon"]),
        10.0,  # stop_energy
        False,  # coarsen
        int(options["num_threads"]),
        80,  # num_opt_iter
        6,  # loglevel
        True,  # quiet
        False,  # vtk_ordering
        False,  # disable_filtering: fTetWild's winding-number filter decides
        np.zeros((0, 3)),
        np.zeros((0, 4), np.int32),
        np.zeros(0),
    )
    return {"points": np.asarray(v, np.float64), "tets": np.asarray(t, np.int64)}, {
        "seconds_backend": time.perf_counter() - t0
    }


def winding_filter(
    points: FloatArray,
    faces: IntArray,
    *,
    epsilon: float = 1e-3,
    edge_length_fac: float = 0.05,
    timeout: float | None = None,
) -> tuple[FloatArray, IntArray]:
    """The boundary of fTetWild's winding-number-filtered tet mesh of (points, faces), outward."""
    from ..backends import _isolate
    from ..backends.pytetwild import available
    from ..mesh import TetMesh, boundary_faces

    if not available():
        raise GeometryError(
            "repairing a self-intersecting or non-manifold surface needs pytetwild (pip install pytetwild)"
        )
    opts = {"epsilon": float(epsilon), "edge_length_fac": float(edge_length_fac), "num_threads": 0}
    out, _ = _isolate.call(
        f"{__name__}:_winding_kernel",
        {"points": points, "tris": faces},
        opts,
        backend="pytetwild",
        timeout=timeout,
    )
    if len(out["tets"]) == 0:
        raise GeometryError("repair: fTetWild's winding-number filter kept no tetrahedron (no enclosed volume)")
    m = TetMesh(points=out["points"], tets=out["tets"]).oriented()
    tets = m.tets
    for _ in range(20):  # tets meeting along an edge only: drop them until the boundary is a manifold
        bf, _ = boundary_faces(tets)
        e = np.sort(bf[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        ue, cnt = np.unique(e, axis=0, return_counts=True)
        bad = ue[cnt > 2]
        if len(bad) == 0:
            break
        hit = np.zeros(len(tets), bool)
        for a, b in bad.tolist():
            hit |= np.any(tets == a, axis=1) & np.any(tets == b, axis=1)
        tets = tets[~hit]
        if len(tets) == 0:
            raise GeometryError("repair: fTetWild's filtered mesh has no manifold boundary")
    bf, _ = boundary_faces(tets)
    used = np.unique(bf)
    remap = np.full(len(m.points), -1, np.int64)
    remap[used] = np.arange(len(used))
    return m.points[used], remap[bf]


# ---------------------------------------------------------------------------- bodies
def _tidy_bodies(points: FloatArray, faces: IntArray, diag: float, rep: RepairReport) -> tuple[FloatArray, IntArray]:
    """Remove zero-volume bodies, flip inward bodies that lie inside no other body."""
    bodies = connected_pieces(points, faces)
    vols = [enclosed_volume(p, f) for p, f in bodies]
    keep = []
    for k, ((_, f), vol) in enumerate(zip(bodies, vols)):
        if abs(vol) <= 1e-9 * diag**3:
            rep.bodies_removed.append(f"body {k} ({len(f)} triangles): zero enclosed volume ({vol:.3g})")
            continue
        keep.append(k)
    if not keep:
        raise GeometryError("repair: no body encloses a volume (a flat or degenerate surface)")
    out_p, out_f, off = [], [], 0
    for k in keep:
        p, f = bodies[k]
        if vols[k] < 0:
            inside = any(
                abs(
                    winding_number(
                        p[0],
                        bodies[j][0][bodies[j][1][:, 0]],
                        bodies[j][0][bodies[j][1][:, 1]],
                        bodies[j][0][bodies[j][1][:, 2]],
                    )
                )
                > 0.5
                for j in keep
                if j != k
            )
            if not inside:
                f = f[:, ::-1]
                rep.bodies_flipped += 1
        out_p.append(p)
        out_f.append(f + off)
        off += len(p)
    return np.vstack(out_p), np.vstack(out_f)


def _crossings_near(points: FloatArray, faces: IntArray, boxes: Any, slack: float) -> IntArray:
    """Self-intersecting pairs among the triangles whose boxes meet one of `boxes` (the patches' own boxes).

    The input had none, so a crossing must involve a patch: only the triangles near a patch are tested.
    """
    if boxes is None or len(boxes[0]) == 0:
        return self_intersections(points, faces)
    V = points[faces]
    lo, hi = V.min(axis=1) - slack, V.max(axis=1) + slack
    near = np.zeros(len(faces), bool)
    blo, bhi = boxes
    for s in range(0, len(blo), 256):
        bl, bh = blo[s : s + 256], bhi[s : s + 256]
        near |= np.any(np.all(lo[:, None] <= bh[None], axis=2) & np.all(hi[:, None] >= bl[None], axis=2), axis=1)
    return self_intersections(points, faces[near])


def _swallowed(p0: FloatArray, f0: IntArray, p: FloatArray, fc: IntArray, tol: float, rep: RepairReport) -> None:
    """Count input vertices farther than `tol` from the result and inside it (a union swallowed them);
    ``rep.hausdorff_kept``: the largest distance of the others."""
    from .._kernels.locate import TriangleLocator

    ids = np.unique(f0)
    d = TriangleLocator(p, fc).query(p0[ids])[0]
    far = np.flatnonzero(d > tol)
    rep.hausdorff_kept = float(d.max()) if len(d) else 0.0
    if len(far) == 0:
        return
    a, b, c = p[fc[:, 0]], p[fc[:, 1]], p[fc[:, 2]]
    inside = np.array([abs(winding_number(x, a, b, c)) > 0.5 for x in p0[ids[far]]])
    rep.n_swallowed = int(inside.sum())
    keep = np.ones(len(d), bool)
    keep[far[inside]] = False
    rep.hausdorff_kept = float(d[keep].max()) if np.any(keep) else 0.0


# ---------------------------------------------------------------------------- the entry point
def repair_surface(
    points: FloatArray,
    faces: IntArray,
    *,
    label: str = "surface",
    method: str = "auto",
    epsilon: float = 1e-3,
    tolerance: float = 0.01,
    timeout: float | None = None,
) -> tuple[FloatArray, IntArray, RepairReport]:
    """A closed, manifold, outward, non-self-intersecting surface near (points, faces).

    Parameters
    ----------
    points : (n, 3) float64
    faces : (t, 3) int64
        Vertices merged by position (as :func:`tetpipe.io.read_surface` does).
    label : str
        Name used in messages.
    method : {"auto", "fill", "winding"}
        ``"auto"``: fill holes when the surface is open, then fTetWild's
        winding-number filter only if something is still wrong (self-intersection,
        non-manifold edges, a patch crossing the surface).  ``"fill"`` never
        uses fTetWild (raises when filling is not enough); ``"winding"`` always does
        (after filling).
    epsilon : float
        fTetWild's envelope, relative to the diagonal.
    tolerance : float
        Every input vertex must lie within ``tolerance x diagonal`` of the result,
        except vertices strictly inside it (pieces that overlap: their union has no
        surface there), which are counted in ``report.n_swallowed``.
    timeout : float, optional
        Seconds for the fTetWild child.

    Returns
    -------
    points, faces, report : the repaired surface and a :class:`RepairReport`.

    Raises
    ------
    GeometryError
        When the result would be farther than `tolerance` from the input, or no
        body encloses a volume.
    """
    if method not in ("auto", "fill", "winding"):
        raise GeometryError(f"repair: `method` must be 'auto', 'fill' or 'winding', got {method!r}")
    t0 = time.perf_counter()
    p0 = np.asarray(points, np.float64)
    f0 = np.asarray(faces, np.int64)
    if p0.ndim != 2 or p0.shape[1] != 3 or f0.ndim != 2 or f0.shape[1] != 3 or len(f0) == 0:
        raise GeometryError(f"{label}: repair needs points (n, 3) and faces (t, 3), got {p0.shape}, {f0.shape}")
    if f0.min() < 0 or f0.max() >= len(p0):
        raise GeometryError(f"{label}: repair: a face refers to a point outside [0, {len(p0)})")
    # degenerate faces (a repeated vertex) and exact duplicates carry no surface
    good = (f0[:, 0] != f0[:, 1]) & (f0[:, 1] != f0[:, 2]) & (f0[:, 2] != f0[:, 0])
    f = f0[good]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    lo, hi = p0[np.unique(f0)].min(axis=0), p0[np.unique(f0)].max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    rep = RepairReport(diagonal=diag, n_points_before=len(np.unique(f0)), n_faces_before=len(f0))
    if len(f) < len(f0):
        rep.notes.append(f"{len(f0) - len(f)} degenerate or duplicate triangles dropped")
    rep.bodies_before = len(connected_pieces(p0, f))
    found = _defects(p0, f)
    hits = self_intersections(p0, f) if not any(k in ("non-manifold",) for k, _ in found) else np.zeros((0, 2))
    if len(hits):
        found.append(("self-intersection", len(hits)))
    rep.defects_before = found
    kinds = {k for k, _ in found}
    p, fc = p0, f
    steps = []
    patch_boxes = None
    if "open" in kinds and "non-manifold" not in kinds:
        n_in = len(fc)
        p, fc, sizes = fill_holes(p, fc)
        rep.holes_filled = sizes
        steps.append("fill")
        pp = p[fc[n_in:]]
        patch_boxes = (pp.min(axis=1), pp.max(axis=1))
        p, fc = _tidy_bodies(p, fc, diag, rep)
    need_wn = method == "winding" or bool(kinds & {"non-manifold", "orientation", "self-intersection"})
    if not need_wn and steps:
        if _defects(p, fc) or len(_crossings_near(p, fc, patch_boxes, 1e-9 * diag)):
            need_wn = True
            rep.notes.append("a filled patch crosses the surface or leaves it non-manifold")
    if need_wn:
        if method == "fill":
            raise GeometryError(
                f"{label}: filling holes does not give a valid surface ({', '.join(f'{n} {k}' for k, n in found)}); "
                "use method='auto' (fTetWild's winding-number filter)"
            )
        p, fc = winding_filter(p, fc, epsilon=epsilon, timeout=timeout)
        steps.append("winding")
        p, fc = _tidy_bodies(p, fc, diag, rep)
    rep.method = "+".join(steps) or "none"
    if steps:
        left = _defects(p, fc)
        if left:
            raise GeometryError(
                f"{label}: repair ({rep.method}) left {', '.join(f'{n} {k}' for k, n in left)} edges; "
                "repair the surface in a mesh editor"
            )
        rep.hausdorff_in_to_out, rep.hausdorff_out_to_in = hausdorff(p0, f0[good], p, fc)
        # inside the result and beyond fTetWild's envelope: on a sheet the union removed
        _swallowed(p0, f0[good], p, fc, min(2 * epsilon, tolerance) * diag, rep)
    rep.bodies_after = len(connected_pieces(p, fc))
    rep.n_points_after, rep.n_faces_after = len(np.unique(fc)), len(fc)
    rep.seconds = time.perf_counter() - t0
    if rep.hausdorff_kept > tolerance * diag:
        raise GeometryError(
            f"{label}: the repaired surface is {rep.hausdorff_kept / diag:.3g} x diagonal from an input vertex "
            f"(more than tolerance={tolerance:g}); {rep}"
        )
    if not math.isfinite(rep.hausdorff_out_to_in):
        raise GeometryError(f"{label}: repair produced non-finite coordinates")
    return p, fc, rep
