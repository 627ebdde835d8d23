"""Validation of a PLC before any backend sees it (cheap, vectorized checks)."""

from __future__ import annotations

import numpy as np

from .errors import GeometryError
from .poly import PLC

__all__ = ["validate_plc"]


def validate_plc(plc: PLC, backend: str | None = None) -> None:
    """Raise :class:`GeometryError` if `plc` cannot be meshed as given.

    Checks finite coordinates, at least 4 points, facet indices in range and
    non-empty polygons.  (The recommendations module adds the geometric checks.)
    """
    n = plc.n_points
    if n < 4:
        raise GeometryError(f"a PLC needs at least 4 points to bound a volume, got {n}")
    finite = np.isfinite(plc.points).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise GeometryError(
            f"{len(bad)} points have NaN or infinite coordinates (first: point {bad[0]} = {plc.points[bad[0]].tolist()})"
        )
    if plc.n_facets == 0:
        raise GeometryError("the PLC has no facets")
    pv = plc.polygon_vertices
    if len(pv) and (pv.min() < 0 or pv.max() >= n):
        bad = np.flatnonzero((pv < 0) | (pv >= n))[0]
        poly = int(np.searchsorted(plc.polygon_offsets, bad, side="right") - 1)
        facet = int(plc.polygon_facets[poly])
        raise GeometryError(f"facet {facet} refers to point {int(pv[bad])}, outside [0, {n})")
    sizes = plc.polygon_sizes
    empty_f = np.flatnonzero(np.diff(plc.facet_offsets) == 0)
    if len(empty_f):
        raise GeometryError(f"{len(empty_f)} facets have no polygon (first: facet {empty_f[0]})")
    if np.any(sizes == 0):
        poly = int(np.flatnonzero(sizes == 0)[0])
        raise GeometryError(f"facet {int(plc.polygon_facets[poly])} has an empty polygon")
