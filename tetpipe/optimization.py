"""Mesh optimization after meshing: better dihedral angles, same boundary, same regions.

``tp.optimize(mesh, method=...)`` takes a :class:`~tetpipe.mesh.TetMesh` from any
backend and returns a new one whose boundary and interface triangles are the
input's (same vertex positions, same triangles, same markers) and whose regions
fill the same volumes; only interior vertices move, tets are flipped and, with
TetGen, interior Steiner points may be added.

Methods
-------
``"improve"`` (default)
    tetpipe's own topological improvement; see below.
``"tetgen"``
    The TetGen program in refine mode on the mesh: ``.node``, ``.ele`` (region
    attribute) and ``.face`` (markers) in, ``-r`` (reconstruct), ``-YY`` (no
    boundary or interface face is split or changed), ``-q<radius_edge>`` with a
    loose bound (TetGen 1.5 runs its optimizer only after a quality pass; the
    loose bound asks for no refinement), ``-O<level>/7`` (flips, smoothing,
    vertex insertion/deletion; TetGen 1.5 manual, section 4.2.3) and
    ``-o/<max_dihedral>`` (the dihedral angle above which a tet is improved).
    Several ``rounds`` repeat it on its own output.
``"gmsh"``
    Gmsh's tet optimizer (``gmsh.model.mesh.optimize("")``: edge swaps and
    smoothing on the gamma quality) on a discrete model of the mesh: one volume
    per region, one surface per (marker, neighbouring regions); boundary nodes
    are classified on the surfaces, so they do not move.  Run in a child process
    (:mod:`tetpipe.backends._isolate`) unless ``isolate=False``.  (Gmsh's
    ``"Netgen"`` optimizer is not offered: on a discrete model it keeps the old
    tets next to the new ones -- measured: every region volume doubled.)

The boundary after optimization is the same surface: the same boundary vertices
at the same positions, every face on a face of the same marker before, the same
marker areas (checked, :func:`boundary_changes`; a violation raises).  TetGen may
flip boundary triangles inside a facet (``-YY`` forbids splitting, not 2-2
flips), so ``info["boundary"]["same_triangles"]`` says whether the triangles are
the very same ones too; Gmsh keeps them.

``"smooth"``
    tetpipe's own vectorized smoothing (:func:`smooth`): interior vertices of
    tets below the dihedral targets move towards the mean ideal apex of their
    star (or their neighbours' mean) when that raises their star's worst tet;
    no flips (chain it with ``"tetgen"`` for those).

``"improve"``
    tetpipe's own topological improvement (:func:`improve`, :mod:`tetpipe._flips`):
    2-3 flips, edge removal (3-2, 4-4, 5-6, 6-8, 7-10 with the best triangulation
    of the ring) and interior vertex insertion (first in slivers whose corners are
    all on the boundary), alternated with :func:`smooth` and a pattern-search
    smoother; never across a boundary or interface face, so the very same
    boundary triangles are kept.  The dihedral kernels are compiled with numba
    when it is installed (:mod:`tetpipe._optkernels`, extra ``fast``; numpy
    otherwise), and every step works on the bad tets' neighbourhood only
    (its speed is measured in ``benchmarks/optimize_speed.py``, not stated here).

Methods chain: ``method=("tetgen", "smooth", "gmsh", "tetgen")``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import _flips, _optbuf, _optcheck, _optstuck
from .errors import BackendError, BackendUnavailable, OptionError
from .mesh import Handover, TetMesh

log = logging.getLogger(__name__)

__all__ = ["optimize", "smooth", "improve", "METHODS", "boundary_key", "boundary_changes"]

METHODS = ("tetgen", "gmsh", "smooth", "improve")


def boundary_key(mesh: TetMesh) -> tuple[np.ndarray, np.ndarray]:
    """Boundary and interface triangles as sorted coordinate rows, with their markers.

    Two meshes have the same boundary when both arrays are equal: the triangles'
    vertex coordinates (each triangle's three points sorted, then the rows
    sorted) and the marker of each row.

    Returns
    -------
    rows : (k, 9) float64
    markers : (k,) int32
    """
    p = mesh.points[mesh.faces]  # (k, 3, 3)
    # each triangle's points in lexicographic order: three compare-exchanges in place (a sorting network;
    # the rows come out as a lexsort of the three points gives them, without its index and gathered copies)
    for i, j in ((0, 1), (1, 2), (0, 1)):
        a, b = p[:, i], p[:, j]
        gt = (a[:, 0] > b[:, 0]) | (a[:, 0] == b[:, 0]) & (
            (a[:, 1] > b[:, 1]) | (a[:, 1] == b[:, 1]) & (a[:, 2] > b[:, 2])
        )
        a[gt], b[gt] = b[gt], a[gt].copy()
    p = p.reshape(-1, 9)
    r = np.lexsort(p.T[::-1])
    return p[r], mesh.face_markers[r]


def optimize(
    mesh: TetMesh,
    method: str | Sequence[str] = "improve",
    *,
    level: int = 9,
    max_dihedral: float = 140.0,
    rounds: int = 1,
    radius_edge: float = 100.0,
    niter: int = 1,
    sweeps: int = 30,
    min_target: float = 15.0,
    max_target: float = 150.0,
    timeout: float | None = None,
    isolate: bool = True,
) -> TetMesh:
    """Improve the dihedral angles of `mesh`, keeping its boundary and regions.

    Parameters
    ----------
    mesh : TetMesh
        With ``faces``/``face_markers`` on its boundary and region interfaces
        (every backend's output has them).
    method : {"tetgen", "gmsh", "smooth", "improve"} or sequence of them
        See the module docstring; a sequence runs one after the other.
    level : int
        TetGen's optimization level ``-O`` (0-9).
    max_dihedral : float
        TetGen's ``-o/``: tets with a larger dihedral angle (degrees) are improved.
    rounds : int
        TetGen runs on its own output.
    radius_edge : float
        TetGen's ``-q`` bound in refine mode; the default asks for no refinement.
    niter : int
        Gmsh optimizer iterations.
    sweeps, min_target, max_target
        For ``"smooth"`` and ``"improve"`` (:func:`smooth`, :func:`improve`):
        sweeps, and the dihedral bounds (degrees) a tet should meet.
    timeout : float, optional
        Seconds per run before the optimizer is killed.
    isolate : bool
        Run Gmsh in a child process.

    Returns
    -------
    TetMesh
        ``info["optimize"]``: list of steps (method, switches, seconds, points
        added); ``info["boundary"]``: :func:`boundary_changes` against `mesh`.

    Raises
    ------
    BackendError
        The optimizer failed, or changed the boundary or a region volume.
    """
    methods = [method] if isinstance(method, str) else list(method)
    for m in methods:
        if m not in METHODS:
            raise OptionError(f"`method` must be one of {', '.join(map(repr, METHODS))}, got {m!r}")
    if not 0 <= int(level) <= 9:
        raise OptionError(f"`level` must be in 0..9, got {level!r}")
    if not 60.0 < float(max_dihedral) < 180.0:
        raise OptionError(f"`max_dihedral` must be in (60, 180) degrees, got {max_dihedral!r}")
    if int(rounds) < 1 or int(niter) < 1:
        raise OptionError("`rounds` and `niter` must be >= 1")
    if len(mesh.faces) == 0:
        raise OptionError("`mesh` has no boundary faces: optimization needs them to keep the boundary")
    steps = list(mesh.info.get("optimize", []))
    vol0 = _optcheck.region_volumes(mesh)
    out = mesh
    for m in methods:
        t0 = time.perf_counter()
        if m == "tetgen":
            for _ in range(int(rounds)):
                out, sw = _tetgen(out, int(level), float(max_dihedral), float(radius_edge), timeout)
                steps.append({"method": m, "switches": sw, "seconds": time.perf_counter() - t0})
                t0 = time.perf_counter()
        elif m == "smooth":
            out = smooth(out, sweeps=int(sweeps), target=(float(min_target), float(max_target)))
            steps.append({"method": m, "sweeps": int(sweeps), "seconds": time.perf_counter() - t0})
        elif m == "improve":
            out, st = improve(out, sweeps=int(sweeps), target=(float(min_target), float(max_target)))
            steps.append({"method": m, "sweeps": int(sweeps), "seconds": time.perf_counter() - t0, **st})
        else:
            out = _gmsh(out, "", int(niter), timeout, isolate)
            steps.append({"method": m, "niter": int(niter), "seconds": time.perf_counter() - t0})
        steps[-1]["points_added"] = out.n_points - mesh.n_points
    changes = _check_same(mesh, out, vol0)
    info = dict(mesh.info)
    info["optimize"] = steps
    info["boundary"] = changes
    # the arrays are immutable (read-only): the new mesh shares them instead of copying them
    keep = {f: Handover(getattr(out, f)) for f in ("points", "tets", "tet_regions", "faces", "face_markers")}
    return out.replace(info=info, **keep)


def boundary_changes(before: TetMesh, after: TetMesh) -> dict[str, Any]:
    """How the boundary and interfaces of `after` differ from those of `before`.

    Returns
    -------
    dict
        ``same_triangles`` (the very same triangles and markers, :func:`boundary_key`),
        ``same_vertices`` (the same boundary vertex positions), ``max_distance``
        (largest distance of an `after` face centroid from a `before` face of
        the same marker, relative to the bounding-box diagonal), ``max_area_change``
        (largest relative change of a marker's area).
    """
    from ._kernels.locate import TriangleLocator

    if _optcheck.same_face_rows(before, after):  # the very triangles in the very order: all of the below follows
        return {"same_triangles": True, "same_vertices": True, "max_distance": 0.0, "max_area_change": 0.0}
    k0, k1 = boundary_key(before), boundary_key(after)
    same_tris = k0[0].shape == k1[0].shape and np.array_equal(k0[0], k1[0]) and np.array_equal(k0[1], k1[1])
    del k0, k1
    v0 = np.unique(before.points[np.unique(before.faces)], axis=0)
    v1 = np.unique(after.points[np.unique(after.faces)], axis=0)
    same_v = v0.shape == v1.shape and np.array_equal(v0, v1)
    lo, hi = before.points.min(axis=0), before.points.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    dist = 0.0
    # the very same triangles and markers: every face of `after` is one of `before`
    # (distance 0); else measure each face's distance from the old faces of its marker
    for m in [] if same_tris else np.unique(np.r_[before.face_markers, after.face_markers]).tolist():
        f0, f1 = before.faces[before.face_markers == m], after.faces[after.face_markers == m]
        if len(f0) == 0 or len(f1) == 0:
            dist = np.inf
            break
        d, _, _ = TriangleLocator(before.points, f0).query(after.points[f1].mean(axis=1))
        dist = max(dist, float(d.max()) / diag)
    a0, a1 = before.marker_areas(), after.marker_areas()
    area = max((abs(a1.get(m, 0.0) - a) / a for m, a in a0.items() if a > 0), default=0.0)
    if sorted(a0) != sorted(a1):
        area = np.inf
    return {
        "same_triangles": bool(same_tris),
        "same_vertices": bool(same_v),
        "max_distance": dist,
        "max_area_change": area,
    }


def _check_same(before: TetMesh, after: TetMesh, vol0: dict[int, float]) -> dict[str, Any]:
    ch = boundary_changes(before, after)
    if not ch["same_vertices"] or ch["max_distance"] > 1e-12 or ch["max_area_change"] > 1e-12:
        raise BackendError(f"the optimizer changed the boundary or interfaces: {ch}", "", "optimize")
    vol1 = _optcheck.region_volumes(after)
    scale = max(abs(v) for v in vol0.values())
    if sorted(vol1) != sorted(vol0) or any(abs(vol1[r] - vol0[r]) > 1e-9 * scale for r in vol0):
        raise BackendError(f"the optimizer changed the region volumes: {vol0} -> {vol1}", "", "optimize")
    return ch


# ----------------------------------------------------------------------------- TetGen
def _tetgen(
    mesh: TetMesh, level: int, max_dihedral: float, radius_edge: float, timeout: float | None
) -> tuple[TetMesh, str]:
    from .backends import tetgen as tg

    # -r refine a mesh, -YY keep boundary and interface faces, -A keep attributes,
    # -q<loose>: TetGen 1.5 optimizes only after a quality pass, -O<level>/7 all
    # operations, -o/<angle> the dihedral bound the optimizer aims at, -z 0-based, -Q quiet
    sw = f"rYYAq{tg.switch_number(radius_edge)}O{level}/7o/{tg.switch_number(max_dihedral)}zQ"
    if timeout is None:
        timeout = max(120.0, 1e-4 * mesh.n_tets)
    res = tg.run_on_mesh(mesh, sw, timeout, what="TetGen's optimizer")
    return res, "-" + sw


# ----------------------------------------------------------------------------- Gmsh
def _gmsh(mesh: TetMesh, name: str, niter: int, timeout: float | None, isolate: bool) -> TetMesh:
    from .backends import _isolate
    from .backends import gmsh as gb

    if not gb.available():
        raise BackendUnavailable("gmsh is not installed: pip install gmsh", backend="gmsh")
    if timeout is not None and not isolate:
        raise OptionError("`timeout` needs isolate=True (an in-process native call cannot be interrupted)")
    regions, treg = np.unique(mesh.tet_regions, return_inverse=True)
    treg = treg.reshape(-1).astype(np.int64)
    # the regions on the two sides of every face (the same twice on a boundary face)
    from .mesh import TET_FACES

    allf = np.sort(mesh.tets[:, TET_FACES].reshape(-1, 3), axis=1)
    fk = np.sort(mesh.faces, axis=1)
    keys = np.r_[allf, fk]
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    nf = len(allf)
    lo = np.full(inv.max() + 1, np.iinfo(np.int64).max)
    hi = np.full(inv.max() + 1, -1)
    tr = np.repeat(treg, 4)
    np.minimum.at(lo, inv[:nf], tr)
    np.maximum.at(hi, inv[:nf], tr)
    fi = inv[nf:]
    skey = np.c_[mesh.face_markers, lo[fi], hi[fi]]
    _, surf = np.unique(skey, axis=0, return_inverse=True)
    arrays = {
        "points": mesh.points,
        "tets": mesh.tets,
        "tet_vol": treg,
        "faces": mesh.faces,
        "face_surf": surf.reshape(-1).astype(np.int64),
        "surf_vols": np.unique(skey, axis=0)[:, 1:],
    }
    opts = {"method": name, "niter": niter}
    out, _ = _isolate.call(
        "tetpipe.optimization:_gmsh_kernel", arrays, opts, backend="gmsh", isolate=isolate, timeout=timeout
    )
    pts, tets, faces = out["points"], out["tets"], out["faces"]
    used = np.zeros(len(pts), bool)
    used[tets.reshape(-1)] = True
    new = np.cumsum(used) - 1
    return TetMesh(
        points=pts[used],
        tets=new[tets],
        tet_regions=regions[out["tet_vol"]].astype(np.int32),
        faces=new[faces],
        face_markers=np.unique(skey, axis=0)[out["face_surf"], 0].astype(np.int32),
    ).oriented()


def _gmsh_kernel(
    arrays: dict[str, np.ndarray], options: dict[str, Any]
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Child side: the mesh as a discrete Gmsh model, optimized; points keep their numbering."""
    import gmsh

    from .backends import gmsh as gb

    pts, tets, treg = arrays["points"], np.asarray(arrays["tets"], np.int64), np.asarray(arrays["tet_vol"], np.int64)
    faces, fsurf, svols = np.asarray(arrays["faces"], np.int64), arrays["face_surf"], arrays["surf_vols"]
    n = len(pts)
    n_vol, n_surf = int(treg.max()) + 1, len(svols)
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("tetpipe-optimize")
        for s in range(n_surf):
            gmsh.model.addDiscreteEntity(2, s + 1)
        for v in range(n_vol):
            bnd = [s + 1 for s in range(n_surf) if v in (svols[s, 0], svols[s, 1])]
            gmsh.model.addDiscreteEntity(3, v + 1, bnd)
        node_ent = np.zeros(n, np.int64)  # surface tag of boundary nodes, 0 inside
        node_ent[faces.reshape(-1)] = np.repeat(fsurf + 1, 3)
        node_vol = np.zeros(n, np.int64)
        node_vol[tets.reshape(-1)] = np.repeat(treg + 1, 4)
        for s in range(n_surf):
            ids = np.flatnonzero(node_ent == s + 1)
            gmsh.model.mesh.addNodes(2, s + 1, ids + 1, pts[ids].reshape(-1))
        for v in range(n_vol):
            ids = np.flatnonzero((node_ent == 0) & (node_vol == v + 1))
            gmsh.model.mesh.addNodes(3, v + 1, ids + 1, pts[ids].reshape(-1))
        for s in range(n_surf):
            gmsh.model.mesh.addElementsByType(s + 1, 2, [], (faces[fsurf == s] + 1).reshape(-1))
        for v in range(n_vol):
            gmsh.model.mesh.addElementsByType(v + 1, 4, [], (tets[treg == v] + 1).reshape(-1))
        t0 = time.perf_counter()
        gmsh.model.mesh.optimize(options["method"], force=True, niter=int(options["niter"]))
        secs = time.perf_counter() - t0
        got = gb.read_mesh(gmsh, [(v, v + 1) for v in range(n_vol)], [(f, f + 1) for f in range(n_surf)])
        gmsh.model.remove()
    finally:
        if own:
            gmsh.finalize()
    out = {
        "points": got["points"],
        "tets": got["tets"],
        "tet_vol": got["tet_label"],
        "faces": got["faces"],
        "face_surf": got["face_label"],
    }
    return out, {"seconds_backend": secs}


# ----------------------------------------------------------------------------- own smoothing
_tet_quality = _flips.tet_quality


def smooth(mesh: TetMesh, *, sweeps: int = 30, target: tuple[float, float] = (15.0, 150.0), seed: int = 0) -> TetMesh:
    """Relocate interior vertices of bad tets to raise their worst neighbour (vectorized).

    Every sweep takes the interior vertices of the tets below `target` (min and
    max dihedral, degrees), an independent set of them (no two in one tet, by
    random priority), and tries for each a few positions between it and two
    targets -- the mean of the ideal apexes over its star (the point making
    each tet regular on its opposite face) and the mean of its neighbours --
    keeping the one that most raises the worst quality of its star while no
    tet of the star ends below its own former quality (or the target): no
    tet gets worse than it was unless it stays within the bounds.  Boundary
    and interface vertices never move, tets are not changed: the boundary and
    the regions stay exactly as they are.

    Parameters
    ----------
    mesh : TetMesh
    sweeps : int
    target : (float, float)
        The dihedral bounds a tet should meet.
    seed : int
        Of the random priorities.

    Returns
    -------
    TetMesh
    """
    pts = mesh.points.copy()
    tets = mesh.tets
    fixed = np.zeros(len(pts), bool)
    fixed[mesh.faces.reshape(-1)] = True
    # also fix vertices of region interfaces / boundary the faces may not list
    from .mesh import boundary_faces

    fixed[boundary_faces(tets, mesh.tet_regions)[0].reshape(-1)] = True
    stars = _flips.Stars(tets, len(pts))
    rng = np.random.default_rng(seed)
    q = _flips.quality_of(pts, tets, target)
    alphas = np.array([1.0, 0.6, 0.3, 0.1])
    for _ in range(int(sweeps)):
        sel = stars.independent_bad(q, fixed, rng)
        if len(sel) == 0:
            break
        # the stars of the selected vertices, with the ideal apex over each opposite face
        g = stars.geometry(pts, sel)
        cnt, starts, owner, st, loc, P = (g[k] for k in ("cnt", "starts", "owner", "st", "loc", "P"))
        x = pts[sel]
        k = np.maximum(cnt, 1)[:, None]
        t_ideal = np.add.reduceat(g["ideal"], starts, axis=0) / k
        t_lap = np.add.reduceat(g["cen"], starts, axis=0) / k
        cur = np.minimum.reduceat(q[st], starts)
        floor = np.minimum(q[st], 1.0)  # no tet may end below its own quality (or the target)
        best_q, best_x = cur.copy(), x.copy()
        for tgt in (t_ideal, t_lap):
            for al in alphas:
                xn = x + al * (tgt - x)
                Pn = P.copy()
                Pn[np.arange(len(st)), loc] = xn[owner]
                qe = _tet_quality(Pn, target)
                qn = np.minimum.reduceat(qe, starts)
                keep = np.minimum.reduceat(qe - floor, starts) >= -1e-12
                better = keep & (qn > best_q + 1e-9)
                best_q[better] = qn[better]
                best_x[better] = xn[better]
        moved = best_q > cur + 1e-9
        if not np.any(moved):
            continue
        pts[sel[moved]] = best_x[moved]
        touched = np.unique(st[moved[owner]])
        q[touched] = _flips.quality_of(pts, tets[touched], target)
    return mesh.replace(points=pts)


def improve(
    mesh: TetMesh,
    *,
    rounds: int = 8,
    sweeps: int = 30,
    target: tuple[float, float] = (15.0, 150.0),
    insert: bool = True,
    search: bool = True,
    seed: int = 0,
) -> tuple[TetMesh, dict[str, Any]]:
    """Flips, edge removal and vertex insertion around the tets below `target`, alternated with :func:`smooth`.

    Each round runs :func:`tetpipe._flips.improve_topology` (2-3 flips and edge
    removal until none improves, insertion of an interior point in each bad tet
    whose corners are all on the boundary, flips again) and then :func:`smooth`;
    rounds stop after :data:`ROUND_PATIENCE` in a row leave no fewer tets below
    `target` and no better a worst one.  Insertion does not try a target again that failed while
    nothing next to it has changed since (:class:`tetpipe._optstuck.InsertMemo`),
    nor tets a boundary wedge forces below the minimum target.  The tets' quality is
    computed once and carried along (only changed tets are evaluated again), and
    every step works on the bad tets' neighbourhood only.  When tets are still
    below `target`, up to :data:`WIDEN` more passes aim at a raised target (1 to 4
    degrees higher, 2 to 8 lower), so that the neighbours of a stuck tet can
    change too; each works on the tets within :data:`WIDEN_RINGS` vertex rings of
    the stuck ones that are not forced (then up to :data:`WIDEN` more on twice
    as many rings), and is kept only when fewer tets are left below `target`
    and the worst is no worse; :data:`WIDEN_PATIENCE` passes in a row not kept
    end the passes on that many rings.  Every change raises
    the worst quality of the tets it replaces, never removes a face of
    ``mesh.faces`` or a face between two regions: the boundary triangles, their
    markers and the region volumes stay the same.

    Returns
    -------
    TetMesh
    dict
        ``rounds``, ``flips``, ``inserted``, ``removed_points`` (interior points
        swallowed by an insertion cavity), ``widened`` (raised-target passes kept),
        ``widen_rejected``, ``skipped`` (insertion targets not tried again: they
        failed before and their neighbourhood had not changed), ``outside_before``
        and ``left`` (tets outside `target` before and after),
        ``left_all_corners_on_boundary`` (of those left: no interior vertex to
        move), ``left_worst`` ([min, max] dihedral of those left), ``forced``
        (of those left: in a boundary wedge narrower than the minimum target, so
        no interior change can mend them, :func:`tetpipe._optstuck.forced`),
        ``forced_worst``, ``forced_narrowest_wedge`` (degrees).
    """
    total = {
        "rounds": 0,
        "flips": 0,
        "inserted": 0,
        "removed_points": 0,
        "moves": 0,
        "widened": 0,
        "widen_rejected": 0,
        "skipped": 0,
    }
    arrs = _Arrays(mesh.points, mesh.tets, mesh.tet_regions, mesh.faces, own=False, own_points=False)
    q = _flips.quality_of(arrs.points, arrs.tets, target)
    total["outside_before"] = int(np.count_nonzero(q < 1.0))
    arrs, q = _rounds(arrs, q, target, rounds, sweeps, insert, search, seed, total)
    lo, hi = target
    # stuck: aim higher, so that the bad tets' neighbours join the working set and the flips
    # and insertions around a stuck tet can use them; only the tets within `rings` vertex
    # rings of the stuck ones take part (the rest of the mesh is within `target` and stays
    # as it is), first WIDEN_RINGS, then twice as many if tets are still left outside; a pass
    # is kept only when it leaves fewer tets outside `target` and no worse a worst one
    # tets forced by a boundary wedge (:func:`tetpipe._optstuck.forced`) are left out: when only they are
    # left, there is nothing to widen for
    for rings in (WIDEN_RINGS, 2 * WIDEN_RINGS):
        rejected = 0
        for k in range(1, WIDEN + 1):
            free = _optstuck.unforced_bad(arrs.points, arrs.tets, arrs.regions, arrs.faces, q, lo)
            if not np.any(free):
                break
            st = dict.fromkeys(total, 0)
            raised = (lo + k, hi - 2 * k)
            sd = seed + 100 * k + 1000 * rings
            cand = _widened(arrs, q, free, target, raised, rings, rounds, sweeps, insert, search, sd, st)
            if cand is None:
                total["widen_rejected"] += 1
                rejected += 1
                if WIDEN_PATIENCE and rejected >= WIDEN_PATIENCE:  # raised targets that do not help: try more rings
                    break
                continue
            rejected = 0
            arrs, q = cand
            for key in st:
                total[key] += st[key]
            total["widened"] += 1
    arrs = arrs.drop_unused()
    total["removed_points"] = mesh.n_points + total["inserted"] - len(arrs.points)
    total.update(_optstuck.left_report(arrs.points, arrs.tets, arrs.regions, arrs.faces, q, lo))
    # the arrays are this function's own (or the input's, read-only): no defensive copies
    out = mesh.replace(
        points=Handover(arrs.points),
        tets=Handover(arrs.tets),
        tet_regions=Handover(arrs.regions),
        faces=Handover(arrs.faces),
        face_markers=Handover(mesh.face_markers),
    )
    return out, total


#: passes of :func:`improve` with a raised target when tets are left below it
WIDEN = 4
#: raised-target passes not kept, in a row, that end the passes on that many rings (0: never)
WIDEN_PATIENCE = 2
#: rounds in a row that leave no fewer tets outside the target and no better a worst one: the rounds stop (0: never)
ROUND_PATIENCE = 2
#: a smoothing move longer than this fraction of the longest edge of the vertex's star counts as a change of
#: the neighbourhood of the insertion targets next to it (:class:`tetpipe._optstuck.InsertMemo`)
MOVED = 0.05
#: vertex rings around the stuck tets that a raised-target pass works on (then twice as many)
WIDEN_RINGS = 3


class _Arrays:
    """The arrays :func:`improve` changes (points, tets, regions, faces), without a TetMesh's copies per step.

    `own` (tets, regions), `own_points`: :func:`improve`'s own scratch arrays (not
    the input mesh's), so the steps update them in place (:mod:`tetpipe._optbuf`).
    """

    def __init__(
        self,
        points: np.ndarray,
        tets: np.ndarray,
        regions: np.ndarray,
        faces: np.ndarray,
        own: bool = True,
        own_points: bool | None = None,
    ) -> None:
        self.points, self.tets, self.regions, self.faces = points, tets, regions, faces
        self.own, self.own_points = own, own if own_points is None else own_points

    def drop_unused(self) -> _Arrays:
        """Without the points no tet uses (interior points swallowed by an insertion cavity)."""
        used = np.zeros(len(self.points), bool)
        used[self.tets.reshape(-1)] = True
        if used.all():
            return self
        ren = np.cumsum(used) - 1
        tets = _optbuf.remap(ren, self.tets, self.own)
        return _Arrays(self.points[used], tets, self.regions, ren[self.faces], self.own, True)


def _rounds(
    arrs: _Arrays,
    q: np.ndarray,
    target: tuple[float, float],
    rounds: int,
    sweeps: int,
    insert: bool,
    search: bool,
    seed: int,
    total: dict[str, int],
) -> tuple[_Arrays, np.ndarray]:
    """Up to `rounds` rounds of topology changes and smoothing toward `target`; counts added to `total`.

    `q` is the tets' quality toward `target`; it is kept up to date (only the
    tets a round changes are evaluated again) and returned with the arrays.
    Points no tet uses any more are kept (dropped at the end of :func:`improve`).
    """
    memo = _optstuck.InsertMemo(len(arrs.points))
    idle = 0  # rounds in a row without progress
    for r in range(int(rounds)):
        t0 = time.perf_counter()
        before = (int(np.count_nonzero(q < 1.0)), float(q.min()) if len(q) else 1.0)
        pts, tets, reg, faces, st, q = _flips.improve_topology_q(
            arrs.points,
            arrs.tets,
            arrs.regions,
            arrs.faces,
            target,
            q=q,
            insert=insert,
            seed=seed + r,
            keep_points=True,
            memo=memo,
            inplace=arrs.own and arrs.own_points,
        )
        # new arrays (ours to update in place from now on), or the same ones when nothing changed
        arrs = _Arrays(pts, tets, reg, faces, arrs.own or tets is not arrs.tets, arrs.own_points or pts is not arrs.points)
        t1 = time.perf_counter()
        arrs, q, mv, moved = _smooth_near_bad(arrs, q, target, sweeps, seed + r + 1, search)
        memo.touch(moved)
        log.debug(
            "round %d: %s, topology %.2f s, smoothing %.2f s, %d moves, %d targets skipped",
            r, st, t1 - t0, time.perf_counter() - t1, mv, memo.skipped,
        )  # fmt: skip
        total["rounds"] += 1
        total["moves"] += mv
        for k in ("flips", "inserted"):
            total[k] += st[k]
        total["skipped"] = total.get("skipped", 0) + memo.skipped
        memo.skipped = 0
        if st["flips"] == 0 and st["inserted"] == 0 and mv == 0:
            break
        # no progress: no fewer tets outside `target` and no better a worst one
        after = (int(np.count_nonzero(q < 1.0)), float(q.min()) if len(q) else 1.0)
        idle = idle + 1 if after[0] >= before[0] and after[1] <= before[1] + _flips._EPS else 0
        if ROUND_PATIENCE and idle >= ROUND_PATIENCE:
            break
    return arrs, q


def _near(tets: np.ndarray, n: int, seed_tets: np.ndarray, rings: int) -> np.ndarray:
    """(m,) bool: the tets sharing a vertex with `seed_tets` (bool), grown `rings` times."""
    sel = seed_tets
    for _ in range(int(rings)):
        vb = np.zeros(n, bool)
        vb[tets[sel].reshape(-1)] = True
        sel = vb[tets].any(axis=1)
    return sel


def _widened(
    arrs: _Arrays,
    q: np.ndarray,
    free: np.ndarray,
    target: tuple[float, float],
    raised: tuple[float, float],
    rings: int,
    rounds: int,
    sweeps: int,
    insert: bool,
    search: bool,
    seed: int,
    total: dict[str, int],
) -> tuple[_Arrays, np.ndarray] | None:
    """A raised-target pass on the tets within `rings` vertex rings of the `free` ones (below `target`, not forced).

    Returns the new arrays and quality, or None when the pass leaves no fewer tets
    below `target` or a worse worst one.

    The part's outer faces are protected and its outer vertices fixed (as for any
    submesh of :func:`tetpipe._flips.improve_topology_q`), so the rest of the mesh
    is untouched and the part's new tets fill exactly the old ones.
    """
    bad = q < 1.0
    part = _near(arrs.tets, len(arrs.points), free, rings)
    sub = np.flatnonzero(part)
    gids, lt, lf = _optbuf.part_ids(arrs.tets[sub], arrs.faces, len(arrs.points))
    sa = _Arrays(arrs.points[gids], lt, arrs.regions[sub], lf)
    sq = _flips.quality_of(sa.points, sa.tets, raised)
    sa, _ = _rounds(sa, sq, raised, rounds, sweeps, insert, search, seed, total)
    qn = _flips.quality_of(sa.points, sa.tets, target)
    if not ((qn < 1.0).sum() < bad.sum() and qn.min() >= q.min()):
        return None
    # splice back: the part's first len(gids) points are the old ones (moved or not), the rest are new
    n0, ng = len(arrs.points), len(gids)
    pts = _optbuf.append(arrs.points, sa.points[ng:], arrs.own_points)  # a new array unless ours
    pts[gids] = sa.points[:ng]
    glob = np.r_[gids, n0 + np.arange(len(sa.points) - ng)]
    keep = ~part
    tets = _optbuf.splice(arrs.tets, keep, glob[sa.tets], arrs.own)
    regions = _optbuf.splice(arrs.regions, keep, sa.regions.astype(arrs.regions.dtype), arrs.own)
    return _Arrays(pts, tets, regions, arrs.faces), _optbuf.splice(q, keep, qn, True)


def _smooth_near_bad(
    arrs: _Arrays, q: np.ndarray, target: tuple[float, float], sweeps: int, seed: int, search: bool
) -> tuple[_Arrays, np.ndarray, int, np.ndarray]:
    """:func:`smooth` (then :func:`tetpipe._flips.search_smooth`) on the tets sharing a vertex with a bad tet.

    The submesh's outer vertices stay fixed, so every vertex that moves has its
    whole star in it: the same as smoothing the whole mesh, at the cost of the
    bad tets' neighbourhood only.  `q` (the tets' quality) is updated on that
    submesh and returned, with the number of moves and the ids of the points that moved.
    """
    bad = q < 1.0
    if not np.any(bad):
        return arrs, q, 0, np.zeros(0, np.int64)
    tets = arrs.tets
    sub = np.flatnonzero(_near(tets, len(arrs.points), bad, 1))
    gids, lt, lf = _optbuf.part_ids(tets[sub], arrs.faces, len(arrs.points))
    part = TetMesh(points=arrs.points[gids], tets=Handover(lt), tet_regions=arrs.regions[sub], faces=lf)
    part = smooth(part, sweeps=sweeps, target=target, seed=seed)
    moves = 0
    pts = part.points
    if search:
        pts, moves = _flips.search_smooth(pts, part.tets, _fixed(part), target, sweeps=sweeps, seed=seed)
    # moved for insertion's memo: by more than MOVED of the longest edge of the vertex's star (smaller moves
    # hardly change what an insertion next to it finds)
    d = np.linalg.norm(pts - arrs.points[gids], axis=1)
    p4 = pts[part.tets]
    el = np.linalg.norm(p4[:, [0, 0, 0, 1, 1, 2]] - p4[:, [1, 2, 3, 2, 3, 3]], axis=2).max(axis=1)
    h = np.zeros(len(gids))
    np.maximum.at(h, part.tets.reshape(-1), np.repeat(el, 4))
    moved = gids[d > MOVED * h]
    out = arrs.points if arrs.own_points else arrs.points.copy()
    out[gids] = pts
    # q is improve's own (computed there, spliced in place): updated in place
    q[sub] = _flips.quality_of(out, tets[sub], target)
    return _Arrays(out, tets, arrs.regions, arrs.faces, arrs.own, True), q, moves, moved


def _fixed(mesh: TetMesh) -> np.ndarray:
    """(n,) bool: vertices on the boundary or on a region interface (listed in ``faces`` or not)."""
    from .mesh import boundary_faces

    fixed = np.zeros(mesh.n_points, bool)
    fixed[mesh.faces.reshape(-1)] = True
    fixed[boundary_faces(mesh.tets, mesh.tet_regions)[0].reshape(-1)] = True
    return fixed
