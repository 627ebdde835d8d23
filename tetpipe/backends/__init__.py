"""Meshing backends: a registry of one-function modules.

Each backend module exposes ``tetrahedralize(plc, **options) -> TetMesh`` and
``available() -> bool`` (plus ``version() -> str``).  Options with one meaning
across backends: ``max_volume``, ``radius_edge``, ``min_dihedral``, ``timeout``;
backend-specific options pass through.  A missing backend is an error only when
it is used (:class:`~tetpipe.errors.BackendUnavailable` with an install hint).

The table of names lives in :mod:`tetpipe.backends._registry` (below the
validator, which reads the facts each backend module states about itself:
``HANDLES_INTERSECTIONS``, ``TOLERATES``, ``MIN_EXTENT``, ``CONFORMING``).
"""

from __future__ import annotations

import time
from typing import Any

from .. import quality, sizefield
from ..errors import OptionError
from ..mesh import TetMesh
from ..poly import PLC
from ._registry import BACKENDS, BackendName, available, fact, get

__all__ = ["BACKENDS", "BackendName", "available", "get", "fact", "tetrahedralize"]


def tetrahedralize(
    plc: Any,
    backend: str = "tetgen",
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    timeout: float | None = None,
    check: bool = True,
    size: Any = None,
    **options: Any,
) -> TetMesh:
    """Tetrahedralize a PLC (or anything with a ``to_plc()``, e.g. an Assembly).

    Parameters
    ----------
    plc : PLC or Assembly
    backend : str
        One of :func:`available`.
    max_volume : float, optional
        Global bound on the tet volume (TetGen ``-a``); region bounds apply too.
    radius_edge : float, optional
        Bound on circumradius / shortest edge (TetGen ``-q``).
    min_dihedral : float, optional
        Bound on the minimum dihedral angle in degrees (TetGen ``-q/``).
    timeout : float, optional
        Seconds before the backend is killed (:class:`~tetpipe.errors.BackendTimeout`).
    check : bool
        Validate the PLC before meshing (``False`` still runs the cheap array
        checks: finite coordinates, indices in range, no empty facets): :func:`tetpipe.validate.validate_plc`
        and the recommendations' validity checks
        (:func:`tetpipe.recommendations.ensure_valid`) raise a
        :class:`~tetpipe.errors.GeometryError` on invalid input; recommendation
        findings become :class:`~tetpipe.recommendations.GeometryWarning` warnings.
    size : float, callable or TetMesh, optional
        Target edge length (:mod:`tetpipe.sizefield`): a number, a function
        ``(n, 3) -> (n,)`` of the points, or a background TetMesh with a point
        field ``"size"``.  Every backend honours it (TetGen ``-m`` with a
        background mesh, Gmsh a post-processing-view field, fTetWild its
        background mesh), together with `max_volume` and the region bounds:
        the tightest of them applies.  Checked before any backend runs.

    Returns
    -------
    TetMesh
        With ``info`` holding the backend, its version, options and seconds;
        with `size`, also ``info["size"]`` (the field's range) and
        ``info["size_conformity"]`` (percentiles of achieved / requested edge
        length, :func:`tetpipe.quality.size_conformity`).

    Raises
    ------
    BackendError
        Also when a TetGen mesh lacks a seeded region or, for a PLC that is one
        closed surface, its volume differs from the enclosed one
        (:func:`tetpipe.validate.check_mesh`; whatever `check` is).
    """
    t0 = time.perf_counter()
    if not isinstance(plc, PLC):
        to_plc = getattr(plc, "to_plc", None)
        if to_plc is None:
            raise OptionError(f"`plc` must be a tetpipe PLC or have a to_plc() method, got {type(plc).__name__}")
        plc = to_plc()
    _check_option("max_volume", max_volume)
    _check_option("radius_edge", radius_edge)
    _check_option("min_dihedral", min_dihedral)
    _check_option("timeout", timeout)
    field = None
    if size is not None:
        lo, hi = plc.bounding_box
        field = sizefield.resolve(size, lo, hi)
        options["size_field"] = field
    mod = get(backend)
    from .. import validate

    if check:
        from .. import recommendations

        recommendations.ensure_valid(
            plc,
            backend=backend,
            tolerate=getattr(mod, "TOLERATES", frozenset()),
            self_intersections=None if getattr(mod, "HANDLES_INTERSECTIONS", True) else True,
            stacklevel=3,
        )
    else:
        # even unchecked, arrays a backend would index out of bounds never reach it
        validate.validate_plc(plc, backend=backend, full=False)
    mesh = mod.tetrahedralize(
        plc, max_volume=max_volume, radius_edge=radius_edge, min_dihedral=min_dihedral, timeout=timeout, **options
    )
    if getattr(mod, "CONFORMING", False):  # TetGen exits normally after losing a facet: say so
        validate.check_mesh(plc, mesh, backend)
    mesh.info["backend"] = backend
    if field is not None:
        mesh.info["size"] = field.describe()
        mesh.info["size_conformity"] = quality.size_conformity(mesh, size).as_dict()
    mesh.info["seconds_total"] = time.perf_counter() - t0
    return mesh


def _check_option(name: str, value: Any) -> None:
    if value is None:
        return
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"`{name}` must be a number, got {value!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise OptionError(f"`{name}` must be a positive finite number, got {value!r}")
