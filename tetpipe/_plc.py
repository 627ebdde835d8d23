"""The piecewise linear complex (PLC): the input every backend meshes.

Storage is flat (CSR-like), so a surface of a million triangles is a handful of
numpy arrays, never one Python object per triangle:

* polygon ``p`` has vertices ``polygon_vertices[polygon_offsets[p]:polygon_offsets[p+1]]``;
* facet ``f`` is made of polygons ``facet_offsets[f]:facet_offsets[f+1]``
  (TetGen's facet: several polygons, e.g. an outline plus inner segments);
* facet holes are points ``facet_holes[k]`` lying in facet ``facet_hole_facets[k]``.

This mirrors the four parts of TetGen's ``.poly`` file (TetGen manual, section 5.2.2).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._typing import ArrayLike, FloatArray, Int32Array, IntArray
from .errors import GeometryError

__all__ = ["PLC"]


def _as(name: str, value: Any, dtype: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise GeometryError(f"`{name}` must be numeric, got {type(value).__name__}: {exc}") from None
    if arr.size == 0 and len(shape) == 2 and shape[1] is not None:
        arr = arr.reshape(0, shape[1])
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise GeometryError(f"`{name}` must have shape {want}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PLC:
    """A piecewise linear complex in TetGen's sense, stored in flat arrays.

    Parameters
    ----------
    points : (n, 3) float64
        Vertex coordinates.
    polygon_vertices : (s,) int64
        0-based vertex ids of all polygons, concatenated.
    polygon_offsets : (p + 1,) int64
        Start of each polygon in `polygon_vertices` (last entry is ``s``).
    facet_offsets : (f + 1,) int64
        Start of each facet's polygons (last entry is ``p``).
    facet_markers : (f,) int32
        Boundary marker of each facet (0 = none).
    facet_holes : (fh, 3) float64
        Points inside holes of facets.
    facet_hole_facets : (fh,) int64
        Facet each facet-hole point belongs to.
    holes : (h, 3) float64
        Volume hole points: the region containing each is removed.
    regions : (r, 5) float64
        ``x, y, z, attribute, max_volume`` per region seed; ``max_volume <= 0`` means none.
    point_markers : (n,) int32
        Boundary marker of each point (0 = none).
    point_attributes : (n, a) float64
        Per-point attributes (TetGen's node attributes).
    name : str
        Used for file names and reports.
    """

    points: FloatArray  #: (n, 3)
    polygon_vertices: IntArray  #: (s,)
    polygon_offsets: IntArray  #: (p + 1,)
    facet_offsets: IntArray  #: (f + 1,)
    facet_markers: Int32Array  #: (f,)
    facet_holes: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  #: (fh, 3)
    facet_hole_facets: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))  #: (fh,)
    holes: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))  #: (h, 3)
    regions: FloatArray = field(default_factory=lambda: np.zeros((0, 5)))  #: (r, 5)
    point_markers: Int32Array | None = None  #: (n,)
    point_attributes: FloatArray | None = None  #: (n, a)
    name: str = "plc"

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "points", _as("points", self.points, np.float64, (None, 3)))
        s(self, "polygon_vertices", _as("polygon_vertices", self.polygon_vertices, np.int64, (None,)))
        s(self, "polygon_offsets", _as("polygon_offsets", self.polygon_offsets, np.int64, (None,)))
        s(self, "facet_offsets", _as("facet_offsets", self.facet_offsets, np.int64, (None,)))
        nf = max(len(self.facet_offsets) - 1, 0)
        markers = np.zeros(nf, np.int32) if self.facet_markers is None else self.facet_markers
        s(self, "facet_markers", _as("facet_markers", markers, np.int32, (nf,)))
        s(self, "facet_holes", _as("facet_holes", self.facet_holes, np.float64, (None, 3)))
        s(self, "facet_hole_facets", _as("facet_hole_facets", self.facet_hole_facets, np.int64, (len(self.facet_holes),)))
        s(self, "holes", _as("holes", self.holes, np.float64, (None, 3)))
        s(self, "regions", _as("regions", self.regions, np.float64, (None, 5)))
        n = len(self.points)
        if self.point_markers is not None:
            s(self, "point_markers", _as("point_markers", self.point_markers, np.int32, (n,)))
        if self.point_attributes is not None:
            pa = np.asarray(self.point_attributes, dtype=np.float64)
            if pa.ndim == 1:
                pa = pa.reshape(n, -1) if n else pa.reshape(0, 0)
            s(self, "point_attributes", _as("point_attributes", pa, np.float64, (n, None)))
        po, fo = self.polygon_offsets, self.facet_offsets
        if len(po) == 0 or len(fo) == 0:
            raise GeometryError("`polygon_offsets` and `facet_offsets` need at least one entry (0)")
        if po[0] != 0 or po[-1] != len(self.polygon_vertices) or np.any(np.diff(po) < 0):
            raise GeometryError(
                "`polygon_offsets` must start at 0, be non-decreasing and end at len(polygon_vertices)"
            )
        if fo[0] != 0 or fo[-1] != len(po) - 1 or np.any(np.diff(fo) < 0):
            raise GeometryError("`facet_offsets` must start at 0, be non-decreasing and end at the polygon count")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_triangles(
        cls,
        points: ArrayLike,
        triangles: ArrayLike,
        markers: ArrayLike | None = None,
        *,
        holes: ArrayLike = (),
        regions: ArrayLike = (),
        name: str = "plc",
    ) -> PLC:
        """One facet per triangle (or per n-gon row of any fixed width).

        Parameters
        ----------
        points : (n, 3) float
        triangles : (t, k) int
            0-based vertex ids; every row one polygon and one facet.
        markers : (t,) int, optional
        """
        tri = np.asarray(triangles, dtype=np.int64)
        if tri.ndim != 2 or (tri.size and tri.shape[1] < 3):
            raise GeometryError(f"`triangles` must have shape (t, k>=3), got {tri.shape}")
        t, k = tri.shape
        return cls(
            points=points,
            polygon_vertices=tri.reshape(-1),
            polygon_offsets=np.arange(t + 1, dtype=np.int64) * k,
            facet_offsets=np.arange(t + 1, dtype=np.int64),
            facet_markers=np.zeros(t, np.int32) if markers is None else markers,
            holes=np.asarray(holes, dtype=np.float64).reshape(-1, 3),
            regions=np.asarray(regions, dtype=np.float64).reshape(-1, 5),
            name=name,
        )

    @classmethod
    def from_polygons(
        cls,
        points: ArrayLike,
        polygons: Iterable[Sequence[int]],
        markers: ArrayLike | None = None,
        **kwargs: Any,
    ) -> PLC:
        """One facet per polygon; polygons may have different lengths."""
        return cls.from_facets(points, ([p] for p in polygons), markers, **kwargs)

    @classmethod
    def from_facets(
        cls,
        points: ArrayLike,
        facets: Iterable[Sequence[Sequence[int]]],
        markers: ArrayLike | None = None,
        *,
        facet_holes: Sequence[tuple[int, Sequence[float]]] = (),
        holes: ArrayLike = (),
        regions: ArrayLike = (),
        point_markers: ArrayLike | None = None,
        name: str = "plc",
    ) -> PLC:
        """Build from nested lists: ``facets[f]`` is a list of polygons (vertex-id lists).

        `facet_holes` is a sequence of ``(facet_index, (x, y, z))``.
        """
        verts: list[np.ndarray] = []
        poly_len: list[int] = []
        facet_len: list[int] = []
        for polys in facets:
            facet_len.append(len(polys))
            for poly in polys:
                arr = np.asarray(poly, dtype=np.int64).reshape(-1)
                verts.append(arr)
                poly_len.append(len(arr))
        pv = np.concatenate(verts) if verts else np.zeros(0, np.int64)
        po = np.concatenate([[0], np.cumsum(poly_len, dtype=np.int64)])
        fo = np.concatenate([[0], np.cumsum(facet_len, dtype=np.int64)])
        fh_f = np.array([f for f, _ in facet_holes], dtype=np.int64)
        fh_p = np.array([p for _, p in facet_holes], dtype=np.float64).reshape(-1, 3)
        return cls(
            points=points,
            polygon_vertices=pv,
            polygon_offsets=po,
            facet_offsets=fo,
            facet_markers=np.zeros(len(fo) - 1, np.int32) if markers is None else markers,
            facet_holes=fh_p,
            facet_hole_facets=fh_f,
            holes=np.asarray(holes, dtype=np.float64).reshape(-1, 3),
            regions=np.asarray(regions, dtype=np.float64).reshape(-1, 5),
            point_markers=point_markers,
            name=name,
        )

    # ------------------------------------------------------------------ views
    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self.points)

    @property
    def n_facets(self) -> int:
        """Number of facets."""
        return len(self.facet_offsets) - 1

    @property
    def n_polygons(self) -> int:
        """Number of polygons over all facets."""
        return len(self.polygon_offsets) - 1

    @property
    def polygon_sizes(self) -> IntArray:
        """(p,) int64 number of vertices of each polygon."""
        return np.diff(self.polygon_offsets)

    @property
    def polygon_facets(self) -> IntArray:
        """(p,) int64 facet of each polygon."""
        return np.repeat(np.arange(self.n_facets, dtype=np.int64), np.diff(self.facet_offsets))

    def polygon(self, p: int) -> IntArray:
        """Vertex ids of polygon `p`."""
        return self.polygon_vertices[self.polygon_offsets[p] : self.polygon_offsets[p + 1]]

    def facet(self, f: int) -> list[IntArray]:
        """The polygons (vertex-id arrays) of facet `f`."""
        return [self.polygon(p) for p in range(self.facet_offsets[f], self.facet_offsets[f + 1])]

    def polygons_of_size(self, k: int) -> tuple[IntArray, IntArray]:
        """All polygons with exactly `k` vertices as ``(rows (q, k), polygon ids (q,))``."""
        sizes = self.polygon_sizes
        ids = np.flatnonzero(sizes == k)
        starts = self.polygon_offsets[ids]
        rows = self.polygon_vertices[starts[:, None] + np.arange(k)]
        return rows, ids

    @property
    def bounding_box(self) -> FloatArray:
        """(2, 3) float64: min and max corner."""
        if len(self.points) == 0:
            return np.zeros((2, 3))
        return np.stack([self.points.min(axis=0), self.points.max(axis=0)])

    def replace(self, **changes: Any) -> PLC:
        """A copy with some fields changed (`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)

    def equals(self, other: PLC) -> bool:
        """Exact equality of every array and the name-independent content."""
        if not isinstance(other, PLC):
            return False
        for f in dataclasses.fields(self):
            if f.name == "name":
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if a is None or b is None:
                if not (a is None and b is None):
                    # None and all-zero markers are the same thing
                    x = a if a is not None else b
                    if not (x.size == 0 or not np.any(x)):
                        return False
                continue
            if a.shape != b.shape or not np.array_equal(a, b):
                return False
        return True

    def __repr__(self) -> str:
        return (
            f"PLC(name={self.name!r}, points={self.n_points}, facets={self.n_facets}, "
            f"polygons={self.n_polygons}, holes={len(self.holes)}, regions={len(self.regions)})"
        )
