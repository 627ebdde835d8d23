"""Size fields for meshing: ``tp.tetrahedralize(plc, size=h)``.

A size field is a target **edge length** ``h(x)``, given as

- a float: the same target everywhere;
- a callable ``h(points) -> values``, (n, 3) float64 points to (n,) positive
  finite lengths;
- a :class:`~tetpipe.mesh.TetMesh` with a point field ``"size"``: a background
  mesh, ``h`` linear in each of its tets (outside it: the value at the nearest
  point of the nearest tet).

:func:`resolve` checks the field once, before any backend runs, and turns it
into a :class:`SizeField`: the value (a float) or a background mesh the
backends read (TetGen's ``.b.node/.b.ele/.b.mtr``, Gmsh's post-processing view,
fTetWild's background mesh).  A callable is sampled at the nodes of a grid of
:data:`GRID_CELLS` cubes (6 Kuhn tets each) along the longest side of the PLC's
bounding box, so details of `h` finer than that grid are smoothed out
(linear interpolation between the grid nodes).

The measure of how well a mesh follows a field is
:func:`tetpipe.quality.size_conformity`; :func:`evaluate` gives ``h`` at any
points for it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._kernels.locate import locate_in_tets
from ._kernels.tets import kuhn_grid
from ._typing import FloatArray, IntArray
from .errors import OptionError
from .mesh import TetMesh

__all__ = ["SizeField", "Size", "resolve", "evaluate", "GRID_CELLS"]

#: cubes along the longest side of the bounding box on which a callable field is sampled
GRID_CELLS = 24

#: what ``size=`` accepts
Size = float | Callable[[FloatArray], Any] | TetMesh


@dataclass(frozen=True)
class SizeField:
    """A checked size field: a constant, or a background tet mesh with a value at every node.

    Attributes
    ----------
    constant : float or None
        The target edge length everywhere, or None for a varying field.
    points : (b, 3) float64
    tets : (c, 4) int64
    values : (b,) float64
        The background mesh and its target edge lengths (for a constant: one
        box of 6 tets around the PLC).
    source : str
        ``"float"``, ``"callable"`` or ``"mesh"``.
    """

    constant: float | None
    points: FloatArray
    tets: IntArray
    values: FloatArray
    source: str

    @property
    def smallest(self) -> float:
        """The smallest target edge length of the field."""
        return float(self.values.min())

    def describe(self) -> dict[str, Any]:
        """What goes into ``mesh.info["size"]``: source, range and background size."""
        return {
            "source": self.source,
            "min": float(self.values.min()),
            "max": float(self.values.max()),
            "n_background_points": int(len(self.points)),
            "n_background_tets": int(len(self.tets)),
        }


def _checked(values: Any, n: int, what: str, at: FloatArray | None) -> FloatArray:
    """`values` as (n,) positive finite float64, or an OptionError naming `what` and the first bad point."""
    try:
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise OptionError(f"{what} must return numbers, got {type(values).__name__}") from None
    if v.shape != (n,):
        raise OptionError(f"{what} must have shape ({n},) (one target edge length per point), got {v.shape}")
    bad = np.flatnonzero(~np.isfinite(v) | (v <= 0))
    if len(bad):
        where = "" if at is None else f" at point {at[bad[0]].tolist()}"
        raise OptionError(
            f"{what} must be positive and finite, got {float(v[bad[0]])!r}{where} ({len(bad)} of {n} values bad)"
        )
    return v


def _call(size: Callable[[FloatArray], Any], x: FloatArray) -> FloatArray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    try:
        out = size(x.copy())
    except Exception as exc:  # the user's function: say which call failed
        raise OptionError(f"`size(points)` raised {type(exc).__name__}: {exc}") from exc
    return _checked(out, len(x), "`size(points)`", x)


def _mesh_values(size: TetMesh) -> FloatArray:
    if "size" not in size.point_data:
        have = ", ".join(map(repr, size.point_data)) or "none"
        raise OptionError(f'`size` is a TetMesh without a point field "size" (point fields: {have})')
    v = np.asarray(size.point_data["size"], dtype=np.float64)
    if v.ndim != 1:
        raise OptionError(f'`size.point_data["size"]` must be one value per point, got shape {v.shape}')
    if size.n_tets == 0:
        raise OptionError("`size` is a background TetMesh without tets")
    return _checked(v, size.n_points, '`size.point_data["size"]`', size.points)


def resolve(size: Size, lo: FloatArray, hi: FloatArray) -> SizeField:
    """Check `size` and turn it into a :class:`SizeField` for the box [lo, hi] (the PLC's).

    Raises
    ------
    OptionError
        Not a number, callable or TetMesh; a non-positive, NaN or infinite
        value; a callable's result of the wrong shape; a TetMesh without a
        ``"size"`` point field.
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    pad = 1e-3 * float((hi - lo).max()) + 1e-12  # the grid covers the PLC beyond round-off
    if isinstance(size, TetMesh):
        v = _mesh_values(size)
        return SizeField(None, size.points, size.tets, v, "mesh")
    if callable(size):
        pts, tets = kuhn_grid(lo - pad, hi + pad, GRID_CELLS)
        return SizeField(None, pts, tets, _call(size, pts), "callable")
    if isinstance(size, (bool, np.bool_)) or not isinstance(size, (int, float, np.integer, np.floating)):
        raise OptionError(
            "`size` must be a number, a callable (n, 3) -> (n,) or a TetMesh with a point field \"size\", "
            f"got {type(size).__name__}"
        )
    h = float(size)
    if not (np.isfinite(h) and h > 0):
        raise OptionError(f"`size` must be a positive finite edge length, got {size!r}")
    pts, tets = kuhn_grid(lo - pad, hi + pad, 1)
    return SizeField(h, pts, tets, np.full(len(pts), h), "float")


def evaluate(size: Size | SizeField, x: FloatArray) -> FloatArray:
    """The target edge length `size` asks for at the (n, 3) points `x` (checked: positive and finite).

    A callable is called on `x` itself; a TetMesh (or a resolved varying
    :class:`SizeField`) is interpolated linearly in its tets.
    """
    x = np.asarray(x, np.float64).reshape(-1, 3)
    if isinstance(size, SizeField):
        if size.constant is not None:
            return np.full(len(x), size.constant)
        pts, tets, vals = size.points, size.tets, size.values
    elif isinstance(size, TetMesh):
        pts, tets, vals = size.points, size.tets, _mesh_values(size)
    elif callable(size):
        return _call(size, x)
    else:
        return np.full(len(x), resolve(size, np.zeros(3), np.ones(3)).constant)
    if len(x) == 0:
        return np.zeros(0)
    ti, b = locate_in_tets(pts, tets, x)
    return np.einsum("ij,ij->i", b, vals[tets[ti]])

