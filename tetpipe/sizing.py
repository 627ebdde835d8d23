"""Size fields on an existing mesh: ``tp.refine(mesh, max_volume=...)``.

:func:`refine` runs the TetGen program in refine mode on a
:class:`~tetpipe.mesh.TetMesh` (through the one runner,
:func:`tetpipe.backends.tetgen.run_on_mesh`, that :mod:`tetpipe.optimization`
uses too).  Switches (TetGen 1.5 manual, section 4.2):

- ``-r`` reconstruct the input mesh (``.node``, ``.ele``, ``.face``) and refine it;
  with the ``.face`` file TetGen keeps the boundary and interface triangles as
  subfaces, splits them only into pieces of the same facet and gives the pieces
  the marker of the face they came from;
- ``-a`` bare: per-tet volume bounds from the ``.vol`` file (``-1``: none); a
  new tet inherits the bound of the tet it was cut from;
- ``-A`` the region attribute of the ``.ele`` is carried to every new tet;
- ``-q<radius_edge>/<min_dihedral>`` the quality bounds, as ``tetrahedralize``;
- ``-O<optimize>`` TetGen's mesh optimizer, **0 by default**: its flips and
  smoothing run after the refinement and do not look at the volume bounds
  (measured on the c-magnet and capacitor: tets up to 1.2 x their bound, and a
  radius-edge ratio of 1.25 for a bound of 1.2);
- ``-S<n>`` at most `n` added points when `max_tets` is given, so that a
  budget is a hard stop inside TetGen and not an out-of-memory;
- ``-z`` 0-based, ``-Q`` quiet.

``-Y`` (keep the boundary triangles unsplit) is *not* used: TetGen then cannot
cut a tet whose face lies on the boundary, and the bounds are missed (measured:
tets 25 x their bound on the capacitor).  Boundary points are added on the
input faces, so the region volumes and marker areas stay those of the input to
round-off, and every input point is kept.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._kernels.tets import face_plane_classes, flat_tet_count
from .errors import BackendError, OptionError
from .mesh import TetMesh, signed_volumes

log = logging.getLogger("tetpipe.sizing")

__all__ = ["refine", "volume_bounds", "estimate_tets"]

#: passes of TetGen for a callable `max_volume` before giving up
MAX_PASSES = 8

#: a volume bound: one number, one per tet, or a function of the tet centroids
MaxVolume = float | ArrayLike | Callable[[NDArray[np.float64]], ArrayLike]


def volume_bounds(mesh: TetMesh, max_volume: MaxVolume) -> NDArray[np.float64]:
    """The per-tet volume bounds `max_volume` asks for on `mesh` (inf: none).

    Parameters
    ----------
    mesh : TetMesh
        `m` tets.
    max_volume : float, (m,) array_like or callable
        One bound for every tet, one bound per tet (``inf``: no bound), or a
        function of the (m, 3) float64 tet centroids returning (m,) bounds.

    Returns
    -------
    (m,) float64
        Positive bounds, ``inf`` where none.

    Raises
    ------
    OptionError
        A bound of the wrong shape, NaN, or not positive.
    """
    m = mesh.n_tets
    src = "`max_volume`"
    if callable(max_volume):
        centroids = mesh.points[mesh.tets].mean(axis=1)
        val = max_volume(centroids)
        src = "`max_volume(centroids)`"
    else:
        val = max_volume
    try:
        b = np.asarray(val, dtype=np.float64)
    except (TypeError, ValueError):
        raise OptionError(f"{src} must be a number or an array of numbers, got {type(val).__name__}") from None
    if b.ndim == 0:
        b = np.full(m, float(b))
    if b.shape != (m,):
        raise OptionError(f"{src} must be a number or have shape ({m},) (one bound per tet), got {b.shape}")
    bad = np.flatnonzero(np.isnan(b) | (b <= 0))
    if len(bad):
        raise OptionError(
            f"{src} must be positive (inf: no bound), got {b[bad[0]]!r} at tet {bad[0]} ({len(bad)} such tets)"
        )
    return b


def estimate_tets(mesh: TetMesh, bounds: ArrayLike) -> int:
    """A lower estimate of the number of tets after refining `mesh` to `bounds`.

    The sum over tets of ``ceil(volume / bound)`` (1 where the bound is inf):
    no mesh meeting the bounds has fewer tets; TetGen's has more (its quality
    bounds and the grading between bounds add points).

    Parameters
    ----------
    mesh : TetMesh
    bounds : (m,) float64
        From :func:`volume_bounds`.
    """
    b = np.asarray(bounds, dtype=np.float64)
    v = signed_volumes(mesh.points, mesh.tets)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(np.isfinite(b), np.ceil(v / b), 1.0)
    return int(np.maximum(n, 1.0).sum())


def refine(
    mesh: TetMesh,
    max_volume: MaxVolume,
    *,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    optimize: int = 0,
    max_tets: int | None = None,
    timeout: float | None = None,
) -> TetMesh:
    """Refine `mesh` until every tet meets its volume bound (TetGen ``-r``).

    Every input point is kept (same coordinates), every tet keeps the region
    attribute of the input tets around it, the boundary and interface
    triangles are split in place with their markers (region volumes and marker
    areas unchanged to round-off), and the volume bounds are met:

    - a float: by every tet;
    - an array: TetGen hands a tet's bound on to the new tets made from it
      (never across a boundary or interface face), so each tet meets a bound
      of one input tet of its region -- exactly the region's bound when the array is
      constant per region (``inf`` in a region: no bound there); where bounds
      jump between neighbouring tets, the tets near a jump may meet only the
      larger one (measured: up to 7x the smaller bound);
    - a callable: the bound at every output tet's centroid; TetGen runs again
      on its own output, with the field at the new centroids, until every tet
      meets it (at most :data:`MAX_PASSES` runs; 2 or 3 on the models).

    Parameters
    ----------
    mesh : TetMesh
        `m` tets, with its boundary and interface faces and markers.
    max_volume : float, (m,) array_like or callable
        One bound for all tets, one per tet (``inf``: no bound), or a function
        of the (m, 3) tet centroids returning (m,) bounds.
    radius_edge, min_dihedral : float, optional
        Quality bounds, as :func:`tetpipe.tetrahedralize` (TetGen ``-q``; with
        neither, TetGen's default radius-edge bound 2.0).
    optimize : int
        TetGen's optimization level ``-O`` after refining; 0 (default) keeps the
        volume and quality bounds exactly, higher levels may move past them.
    max_tets : int, optional
        A budget: raise before running TetGen when :func:`estimate_tets`
        exceeds it, and cap TetGen's added points at `max_tets` (``-S``), raising
        when the result is over budget.
    timeout : float, optional
        Seconds for TetGen (default: grows with the estimate, at least 120).

    Returns
    -------
    TetMesh
        ``info``: ``switches``, ``refine`` (``n_tets_in``, ``estimate``,
        ``n_points_added``, ``passes``, ``flat_tet_retries``, ``flat_tets``).
        TetGen 1.5 now and then leaves a numerically flat tet (volume below
        1e-10 x its longest edge cubed); the run is then repeated with 0.9 and
        0.81 x the bounds (still met), and only then with TetGen's optimizer
        (``-O1``, ``-O2``), which may move a tet past its bound by a few percent
        (``optimizer_retry``); ``flat_tets`` counts any left (with a logged
        warning).

    Raises
    ------
    OptionError
        A bad bound (shape, NaN, not positive), a mesh without faces, or a
        refinement over the `max_tets` budget.
    BackendError, BackendTimeout
        TetGen failed or ran past `timeout` (each run has the whole `timeout`),
        or a callable's bound was still missed after :data:`MAX_PASSES` runs.

    Examples
    --------
    >>> import tetpipe as tp
    >>> mesh = tp.tetrahedralize(tp.geometry.MODELS["cube"]().to_plc())
    >>> fine = tp.refine(mesh, max_volume=0.1)
    >>> bool(fine.signed_volumes().max() <= 0.1), round(fine.volume(), 12) == round(mesh.volume(), 12)
    (True, True)
    """
    from .backends import tetgen as tg

    if len(mesh.faces) == 0:
        raise OptionError("`mesh` has no boundary faces: refine needs them to keep the boundary and its markers")
    if not 0 <= int(optimize) <= 10:
        raise OptionError(f"`optimize` must be in 0..10, got {optimize!r}")
    bounds = volume_bounds(mesh, max_volume)
    est = estimate_tets(mesh, bounds)
    if max_tets is not None:
        if int(max_tets) < 1:
            raise OptionError(f"`max_tets` must be >= 1, got {max_tets!r}")
        if est > int(max_tets):
            raise OptionError(
                f"refining to `max_volume` needs at least {est:,} tets, over the budget `max_tets`={int(max_tets):,} "
                "(raise `max_volume` or `max_tets`)"
            )
    quality = "q" + ("" if radius_edge is None else tg.switch_number(radius_edge))
    if min_dihedral is not None:
        quality += "/" + tg.switch_number(min_dihedral)
    budget = "" if max_tets is None else f"S{int(max_tets)}"

    def switches(level: int) -> str:
        return f"r{quality}aAO{level}{budget}zQ"

    if timeout is None:
        # ~2e-5 s per tet on one slow core; TetGen's mesh is a few times the estimate
        timeout = max(120.0, 10 * 2e-5 * 5 * (est + mesh.n_tets))
    # TetGen gets one marker per (marker, plane) class of faces, mapped back after: with one
    # marker for a whole curved surface TetGen 1.5 -r merges its near-coplanar faces into one
    # facet, with one marker per face it left flat tets on the capacitor's planes (measured in
    # fem.adapt); boundaries whose points all lie on one sphere still make TetGen abort after a
    # few adaptive levels (insphere_s assertion: a BackendError)
    markers = np.asarray(mesh.face_markers)
    ids, first = face_plane_classes(mesh.points, mesh.faces, markers)
    out, passes, retries, optimized = mesh.replace(face_markers=ids), 0, 0, False
    while True:
        # TetGen 1.5 -r -O0 leaves, now and then, a numerically flat tet (volume ~1e-17 x edge^3;
        # seen on the capacitor, and on the c-magnet under manifold3d 4.0). Retry first with
        # tighter bounds (0.9, 0.81 x: other Steiner points, the bounds still met), then with
        # TetGen's optimizer (-O1, -O2), which flips it away but may move tets past their bounds
        o = int(optimize)
        attempts = ((1.0, o), (0.9, o), (0.81, o), (1.0, max(o, 1)), (0.9, max(o, 2)))
        for i, (shrink, level) in enumerate(attempts):
            vol = np.where(np.isfinite(bounds), bounds * shrink, -1.0)  # -1: no bound
            cand = tg.run_on_mesh(out, switches(level), float(timeout), volumes=vol, what="TetGen's refinement")
            flat = flat_tet_count(cand.points, cand.tets, cand.signed_volumes())
            if flat == 0 or i == len(attempts) - 1:
                break
            retries += 1
            nxt_shrink, nxt_level = attempts[i + 1]
            log.warning(
                "refine: TetGen's refinement left %d numerically flat tets; running it again with %g x the bounds "
                "and -O%d", flat, nxt_shrink, nxt_level,
            )
        optimized = optimized or level > o
        out = cand
        passes += 1
        added = out.n_points - mesh.n_points
        if max_tets is not None and (out.n_tets > int(max_tets) or added >= int(max_tets)):
            raise OptionError(
                f"refining to `max_volume` made {out.n_tets:,} tets ({added:,} points added, TetGen stops at "
                f"{int(max_tets):,}), over the budget `max_tets`={int(max_tets):,} (raise `max_volume` or `max_tets`)"
            )
        if not callable(max_volume):
            break
        # a size field: TetGen hands a tet's bound to the tets cut from it, so where the
        # field varies a new tet may carry its neighbour's bound; evaluate the field at
        # the new centroids and refine again until every tet meets it there
        bounds = volume_bounds(out, max_volume)
        over = np.count_nonzero(out.signed_volumes() > bounds)
        if over == 0:
            break
        if passes >= MAX_PASSES:
            raise BackendError(
                f"TetGen's refinement left {over:,} tets over `max_volume(centroids)` after {passes} passes "
                "(a size field that varies faster than the mesh can follow?)",
                "",
                "tetgen",
            )
    info = dict(mesh.info)
    info.update(out.info)
    info["refine"] = {
        "n_tets_in": mesh.n_tets, "estimate": est, "n_points_added": added, "passes": passes,
        "flat_tet_retries": retries, "flat_tets": flat, "optimizer_retry": optimized,
    }
    return out.replace(face_markers=markers[first[np.asarray(out.face_markers) - 1]], info=info)
