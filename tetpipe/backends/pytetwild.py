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

The geometry it relies on (the nearest-triangle locator, shells and winding
numbers) lives in :mod:`tetpipe._kernels`, shared with the other stages.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from .. import poly
from .._kernels.locate import TriangleLocator, hausdorff
from .._kernels.shells import surface_shells, winding_signatures
from .._kernels.tets import kuhn_grid
from ..errors import BackendError, BackendUnavailable, OptionError
from ..mesh import TET_FACES, TetMesh, boundary_faces
from ..sizefield import GRID_CELLS, SizeField, evaluate
from . import _isolate
from ._common import compiled_submodule, edge_length_for_volume, package_available, package_version

__all__ = [
    "tetrahedralize",
    "available",
    "version",
    "edge_length_for_volume",
    "region_sizing_field",
]

NAME = "pytetwild"
#: fTetWild meshes the union of intersecting facets
HANDLES_INTERSECTIONS = True

#: recommendations-check errors this backend copes with (fTetWild meshes within an
#: envelope of the input, so a self-intersecting surface still gives a valid mesh)
TOLERATES = frozenset({"self-intersection"})

#: the smallest geometry (largest extent, in units) fTetWild survives: it segfaults on a 3e-7 cube
MIN_EXTENT = 1e-5


def available() -> bool:
    """True when the pytetwild package can be imported here."""
    return package_available("pytetwild")


def version() -> str:
    """The pytetwild package's version, as a display string."""
    return package_version("pytetwild", "{name} {version} (fTetWild)")


# ============================================================================ sizing field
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
    pts, tets = kuhn_grid(lo - pad, hi + pad, n)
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
    PyfTetWildWrapper = compiled_submodule("pytetwild", "PyfTetWildWrapper")  # noqa: N806 - the module's name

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
    size_field: SizeField | None = None,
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
    size_field : SizeField, optional
        From ``tp.tetrahedralize(size=...)``.  A constant (and no region
        bounds) is fTetWild's ideal edge length (with `max_volume`'s: the
        smaller); otherwise the field, capped by the region bounds and
        `max_volume`, is sampled on the grid of :func:`region_sizing_field`
        (:data:`tetpipe.sizefield.GRID_CELLS` cubes along the longest side)
        and given as fTetWild's background mesh, the largest value as its
        ideal edge length.  Not with `sizing_field`, `edge_length_abs` or
        `edge_length_fac`.

    Returns
    -------
    TetMesh
        ``info``: backend, version, the fTetWild options, ``edge_length``,
        ``envelope`` (absolute), ``seconds_backend`` (fTetWild alone),
        ``seconds_isolation``, ``seconds_classify``, ``n_components``,
        ``n_shells``, ``n_tets_background``; the achieved boundary distance
        ``hausdorff_in_to_out`` (largest distance from an input vertex to the
        mesh's boundary and interface faces), ``hausdorff_out_to_in`` (mesh face
        vertices to the input), ``hausdorff`` (the larger) and
        ``hausdorff_relative`` (over the bounding-box diagonal).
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
    if size_field is not None:
        if sizing_field is not None or edge_length_abs is not None or edge_length_fac is not None:
            raise OptionError("`size` sets fTetWild's sizes: leave out `sizing_field`, `edge_length_abs` and `edge_length_fac`")
        cap = edge_length_for_volume(max_volume) if max_volume is not None else math.inf
        if size_field.constant is not None and not np.any(reg_v > 0):
            edge_length_abs = min(size_field.constant, cap)
        else:
            if not optimize:
                raise OptionError("a varying `size` needs optimize=True (fTetWild applies its background mesh while optimizing)")
            edge_default = min(float(size_field.values.max()), cap)
            bp, bt, bv = region_sizing_field(plc, tris, edge_default, max_volume, n=GRID_CELLS)
            bv = np.minimum(bv, evaluate(size_field, bp))
            sizing_field = (bp, bt, bv)
            edge_length_abs = float(bv.max())
            size_note = "`size` applied through fTetWild's background mesh (a grid, capped by the region bounds)"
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
    # the envelope moves the boundary: how far, both ways (input vertices -> mesh surface, mesh -> input)
    d_in, d_out = hausdorff(plc.points, tris, mesh.points, mesh.faces)
    mesh.info.update(
        hausdorff_in_to_out=d_in,
        hausdorff_out_to_in=d_out,
        hausdorff=max(d_in, d_out),
        hausdorff_relative=max(d_in, d_out) / diag,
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
