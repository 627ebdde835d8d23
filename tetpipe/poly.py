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


# ====================================================================== file formats
# TetGen's file formats (TetGen manual, section 5.2): .node, .poly, .smesh, .ele,
# .face, .edge, .neigh.  Readers accept '#' comments and blank lines anywhere and
# 0- or 1-based numbering (decided, as TetGen does, by the first index in the file).
# Writers use repr precision ('%.17g') so a round trip is exact, and write to a
# temporary file that is renamed into place.

import math  # noqa: E402
import os  # noqa: E402
import re  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import NamedTuple  # noqa: E402

from ._io import atomic_write  # noqa: E402
from .errors import PolyFormatError  # noqa: E402

__all__ += [
    "read_poly",
    "write_poly",
    "read_smesh",
    "write_smesh",
    "read_node",
    "write_node",
    "read_ele",
    "write_ele",
    "read_face",
    "write_face",
    "read_edge",
    "read_neigh",
    "NodeData",
    "TableData",
]

_MAX_COUNT = 10**10  # a declared count beyond this is surely garbage
_INT_LIMIT = 2**62  # integer tokens beyond this are garbage (and would overflow int64 arithmetic)


class NodeData(NamedTuple):
    """The content of a ``.node`` file."""

    points: FloatArray  #: (n, 3)
    attributes: FloatArray  #: (n, a)
    markers: Int32Array | None  #: (n,) or None when the file has no marker column
    first_index: int  #: 0 or 1 (numbering base)


class TableData(NamedTuple):
    """The content of a ``.ele``/``.face``/``.edge``/``.neigh`` file (0-based indices)."""

    cells: IntArray  #: (m, k) vertex (or neighbour) ids, 0-based
    attributes: FloatArray  #: (m, a) (``.ele`` attributes; ``.face``/``.edge`` markers as floats)
    first_index: int


def _read_bytes(path: str | os.PathLike[str]) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as exc:
        raise PolyFormatError(f"cannot read file: {exc.strerror or exc}", path) from None


def _strip_comments(data: bytes) -> bytes:
    """Blank out '#' comments, keeping every newline (so line numbers stay right)."""
    i = data.find(b"#")
    if i < 0:
        return data
    j = data.rfind(b"\n", 0, i) + 1  # TetGen's own comment is a trailing line: scan only from it
    return data[:j] + re.sub(rb"#[^\n]*", b"", data[j:])


class _Lines:
    """Non-empty, comment-free lines of a text file with their 1-based line numbers."""

    def __init__(self, data: bytes, path: str):
        self.path = path
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = data[: exc.start].count(b"\n") + 1
            raise PolyFormatError("file is not text (undecodable byte)", path, line) from None
        self.entries: list[tuple[int, list[str]]] = []
        for i, raw in enumerate(text.split("\n")):
            j = raw.find("#")
            if j >= 0:
                raw = raw[:j]
            toks = raw.split()
            if toks:
                self.entries.append((i + 1, toks))
        self.pos = 0
        self.nlines = text.count("\n") + 1
        self.first_tokens = len(self.entries[0][1]) if self.entries and self.entries[0][0] == 1 else 0

    def next(self, what: str) -> tuple[int, list[str]]:
        if self.pos >= len(self.entries):
            raise PolyFormatError(f"unexpected end of file: expected {what}", self.path, self.nlines)
        e = self.entries[self.pos]
        self.pos += 1
        return e

    def take(self, n: int, what: str) -> list[tuple[int, list[str]]]:
        if self.pos + n > len(self.entries):
            have = len(self.entries) - self.pos
            raise PolyFormatError(
                f"unexpected end of file: expected {n} {what} lines, found {have}", self.path, self.nlines
            )
        out = self.entries[self.pos : self.pos + n]
        self.pos += n
        return out

    def at_end(self) -> bool:
        return self.pos >= len(self.entries)


def _int(tok: str, path: str, line: int, what: str) -> int:
    """An integer token (``7``, ``7.0``, ``7e0``); anything else, NaN, inf or > 2**62 is an error."""
    try:
        v = int(tok)
    except ValueError:
        try:
            f = float(tok)
        except ValueError:
            raise PolyFormatError(f"expected an integer ({what}), got {tok!r}", path, line) from None
        if not math.isfinite(f) or f != math.floor(f):
            raise PolyFormatError(f"expected an integer ({what}), got {tok!r}", path, line) from None
        v = int(f)
    if abs(v) >= _INT_LIMIT:
        raise PolyFormatError(f"{what} {tok} is out of range (|value| < 2**62)", path, line)
    return v


def _int32(tok: str, path: str, line: int, what: str) -> int:
    v = _int(tok, path, line, what)
    if not -(2**31) <= v < 2**31:
        raise PolyFormatError(f"{what} must be a 32-bit integer, got {tok}", path, line)
    return v


def _count(tok: str, path: str, line: int, what: str) -> int:
    v = _int(tok, path, line, what)
    if v < 0 or v > _MAX_COUNT:
        raise PolyFormatError(f"{what} must be a non-negative count, got {tok}", path, line)
    return v


def _float_rows(rows: list[tuple[int, list[str]]], width: int, path: str, what: str) -> FloatArray:
    """Parse equal-width rows of finite numbers; errors name the offending line."""
    if not rows:
        return np.zeros((0, width))
    for line, toks in rows:
        if len(toks) < width:
            raise PolyFormatError(f"expected {width} numbers on a {what} line, got {len(toks)}", path, line)
    flat = [t for _, toks in rows for t in toks[:width]]
    arr: np.ndarray | None
    try:
        arr = np.array(flat, dtype=np.float64)
    except (ValueError, OverflowError):
        arr = None
    if arr is None or not np.isfinite(arr).all():
        # token by token, to name the line (and to accept what Python's float() reads, e.g. "1_0")
        vals = []
        for line, toks in rows:
            for t in toks[:width]:
                try:
                    x = float(t)
                except ValueError:
                    raise PolyFormatError(f"expected a number on a {what} line, got {t!r}", path, line) from None
                if not math.isfinite(x):
                    raise PolyFormatError(f"expected finite numbers on a {what} line, got {t!r}", path, line)
                vals.append(x)
        arr = np.array(vals, dtype=np.float64)
    return arr.reshape(len(rows), width)


def _check_int_column(vals: np.ndarray, path: str, what: str, line_of: Any, lo: int = -(2**31), hi: int = 2**31) -> None:
    """Raise unless the finite float array `vals` (rows, k) holds integers in [lo, hi)."""
    bad = (vals != np.floor(vals)) | (vals < lo) | (vals >= hi)
    if bad.any():
        k = int(np.flatnonzero(bad.reshape(len(vals), -1).any(axis=1))[0])
        v = vals.reshape(len(vals), -1)[k][bad.reshape(len(vals), -1)[k]][0]
        raise PolyFormatError(f"{what} must be an integer in [{lo}, {hi}), got {v:g}", path, line_of(k))


def _check_numbering(idx: np.ndarray, path: str, what: str, line_of: Any) -> int:
    """The first index (0 or 1) of a numbered table; raise unless it is consecutive from there."""
    n = len(idx)
    if n == 0:
        return 0
    if idx[0] not in (0.0, 1.0):
        raise PolyFormatError(f"{what} numbering must start at 0 or 1, got {idx[0]:g}", path, line_of(0))
    first = int(idx[0])
    expect = np.arange(first, first + n, dtype=idx.dtype)
    if not np.array_equal(idx, expect):
        k = int(np.flatnonzero(idx != expect)[0])
        raise PolyFormatError(
            f"{what} numbers must be consecutive from {first}: expected {first + k}, got {idx[k]:g}", path, line_of(k)
        )
    return first


def _node_header(lines: _Lines, path: str) -> tuple[int, int, int, int, int]:
    line, toks = lines.next("the node-list header '<# of points> <dimension> <# of attributes> <markers>'")
    n = _count(toks[0], path, line, "number of points")
    dim = _int(toks[1], path, line, "dimension") if len(toks) > 1 else 3
    nattr = _count(toks[2], path, line, "number of attributes") if len(toks) > 2 else 0
    nmark = _count(toks[3], path, line, "boundary-marker flag") if len(toks) > 3 else 0
    if n and dim != 3:
        raise PolyFormatError(f"only 3D is supported: dimension must be 3, got {dim}", path, line)
    if nmark not in (0, 1):
        raise PolyFormatError(f"boundary-marker flag must be 0 or 1, got {nmark}", path, line)
    return n, dim, nattr, nmark, line


def _node_body(lines: _Lines, n: int, nattr: int, nmark: int, path: str) -> NodeData:
    rows = lines.take(n, "node")
    width = 4 + nattr + nmark
    arr = _float_rows(rows, width, path, "node")
    first = _check_numbering(arr[:, 0], path, "node", lambda k: rows[k][0])
    markers = None
    if nmark:
        _check_int_column(arr[:, 4 + nattr], path, "a node's boundary marker", lambda k: rows[k][0])
        markers = arr[:, 4 + nattr].astype(np.int32)
    return NodeData(np.ascontiguousarray(arr[:, 1:4]), np.ascontiguousarray(arr[:, 4 : 4 + nattr]), markers, first)


def read_node(path: str | os.PathLike[str]) -> NodeData:
    """Read a TetGen ``.node`` file.

    Returns
    -------
    NodeData
        ``points (n, 3)``, ``attributes (n, a)``, ``markers (n,)`` or None, ``first_index``.

    Raises
    ------
    PolyFormatError
        Naming the file and line: malformed header, too few or too many rows,
        non-numeric or non-finite numbers, numbering not consecutive from 0 or 1,
        non-integer markers.
    """
    path = str(path)
    raw = _read_bytes(path)
    lines = _Lines(_strip_comments(_head(raw)), path)
    n, _, nattr, nmark, _ = _node_header(lines, path)
    width = 4 + nattr + nmark
    arr = _fast_table(raw, lines.first_tokens, n, width, np.float64)
    ok = (
        arr is not None
        and bool(np.isfinite(arr).all())
        and arr[0, 0] in (0.0, 1.0)
        and np.array_equal(arr[:, 0], np.arange(arr[0, 0], arr[0, 0] + n))
        and (not nmark or _is_int_column(arr[:, 4 + nattr]))
    )
    if not ok or arr is None:
        # slow path: exact diagnostics with line numbers
        lines = _Lines(_strip_comments(raw), path)
        _node_header(lines, path)
        nd = _node_body(lines, n, nattr, nmark, path)
        _expect_end(lines, path, "node")
        return nd
    first = int(arr[0, 0])
    markers = arr[:, 4 + nattr].astype(np.int32) if nmark else None
    return NodeData(np.ascontiguousarray(arr[:, 1:4]), np.ascontiguousarray(arr[:, 4 : 4 + nattr]), markers, first)


def _is_int_column(vals: np.ndarray, lo: int = -(2**31), hi: int = 2**31) -> bool:
    return not bool(np.any((vals != np.floor(vals)) | (vals < lo) | (vals >= hi)))


def _head(data: bytes, size: int = 65536) -> bytes:
    """The start of `data` up to a line end (enough to hold the header)."""
    if len(data) <= size:
        return data
    j = data.find(b"\n", size)
    return data if j < 0 else data[:j]


_FAST_MIN_ROWS = 64  # below this the line-by-line path is fast enough and checks structure


def _fast_table(data: bytes, n_head: int, rows: int, width: int, dtype: Any) -> np.ndarray | None:
    """Parse a whole table file with numpy in one pass, or return None.

    `data` is the raw file: a header line of `n_head` numbers, then `rows` x
    `width` numbers.  Works on the raw bytes (no copy) when the only comments
    are TetGen's trailing ``# Generated by ...`` line; returns None whenever the
    file is anything but well formed, so that the caller takes the slow path.
    Integers that do not fit int64 (numpy saturates them silently) give None.
    """
    if rows < _FAST_MIN_ROWS or n_head <= 0:
        return None
    total = n_head + rows * width
    if 2 * total - 1 > len(data):  # each number takes a digit and a separator: the data cannot be there
        return None
    for attempt in (data, None):
        if attempt is None:
            if b"#" not in data:
                return None
            attempt = _strip_comments(data)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                arr = np.fromstring(attempt, dtype=dtype, sep=" ", count=total)
            except (ValueError, DeprecationWarning, OverflowError):
                continue
        if arr.size != total:
            continue
        if dtype == np.int64 and (arr.max() == _I64.max or arr.min() == _I64.min):
            return None
        if _tail_matches(attempt, arr[-2 * width :].reshape(2, width)):
            return arr[n_head:].reshape(rows, width)
    return None


_I64 = np.iinfo(np.int64)


def _tail_matches(data: bytes, last_rows: np.ndarray) -> bool:
    """True if the last non-comment lines of `data` are exactly `last_rows` (nothing follows).

    Two rows, so that a duplicated last line is not taken for the last row.
    """
    tail = data[-16384:]
    want = list(last_rows)
    for raw in reversed(tail.split(b"\n")):
        toks = raw.split(b"#", 1)[0].split()
        if not toks:
            continue
        row = want.pop()
        if len(toks) != len(row):
            return False
        try:
            vals = np.array([float(t) for t in toks])
        except ValueError:
            return False
        if not np.array_equal(vals, row.astype(np.float64)):
            return False
        if not want:
            return True
    return False


def _expect_end(lines: _Lines, path: str, what: str) -> None:
    if not lines.at_end():
        line, toks = lines.next("")
        raise PolyFormatError(f"unexpected data after the last {what}: {' '.join(toks[:6])!r}", path, line)


def _read_table(path: str | os.PathLike[str], kind: str, width_of: Any) -> tuple[np.ndarray, int, Any]:
    """Read a TetGen table file (.ele/.face/.edge/.neigh): header then rows.

    `width_of(header_ints, path, line)` gives ``(n_rows, columns after the index)``.
    Returns the (rows, 1 + columns) array of finite numbers (index column first),
    the first index (0 or 1) and ``line_of(k)``, the line number of row `k`.
    """
    path = str(path)
    raw = _read_bytes(path)
    lines = _Lines(_strip_comments(_head(raw)), path)
    line, toks = lines.next(f"the {kind} header")
    hdr = [_count(t, path, line, f"{kind} header value") for t in toks]
    rows, cols = width_of(hdr, path, line)
    arr = None
    if line == 1:
        arr = _fast_table(raw, len(toks), rows, 1 + cols, np.int64)
        if arr is None:
            arr = _fast_table(raw, len(toks), rows, 1 + cols, np.float64)
            if arr is not None and not np.isfinite(arr).all():
                arr = None
        if arr is not None and not (arr[0, 0] in (0, 1) and np.array_equal(arr[:, 0], np.arange(arr[0, 0], arr[0, 0] + rows))):
            arr = None
    row_lines: list[int] | None = None
    if arr is None:
        lines = _Lines(_strip_comments(raw), path)
        lines.next("header")
        rws = lines.take(rows, kind)
        arr = _float_rows(rws, 1 + cols, path, kind)
        _expect_end(lines, path, kind)
        row_lines = [ln for ln, _ in rws]

    def line_of(k: int) -> int:
        nonlocal row_lines
        if row_lines is None:  # fast path: find the line only when an error needs it
            entries = _Lines(_strip_comments(raw), path).entries
            row_lines = [ln for ln, _ in entries[1 : 1 + rows]]
        return row_lines[k]

    first = _check_numbering(arr[:, 0], path, kind, line_of)
    return arr, first, line_of


def _to_ids(vals: np.ndarray, base: int, n_nodes: int | None, path: str, kind: str, line_of: Any) -> IntArray:
    if vals.dtype.kind == "f":
        _check_int_column(vals, path, f"a {kind}'s vertex id", line_of, -(2**53), 2**53)
        vals = vals.astype(np.int64)
    ids = vals - base
    if ids.size and (ids.min() < 0 or (n_nodes is not None and ids.max() >= n_nodes)):
        bad = int(np.flatnonzero((ids < 0) | ((ids >= n_nodes) if n_nodes is not None else False))[0] // ids.shape[1])
        hi = f"{base + n_nodes - 1}" if n_nodes is not None else "..."
        raise PolyFormatError(f"{kind} {bad + base} refers to a node outside [{base}, {hi}]", path, line_of(bad))
    return ids


def read_ele(path: str | os.PathLike[str], node_base: int | None = None, n_nodes: int | None = None) -> TableData:
    """Read a TetGen ``.ele`` file (4- or 10-node tets, optional attributes).

    Parameters
    ----------
    node_base : int, optional
        Numbering base of the matching ``.node`` file (default: this file's own).
    n_nodes : int, optional
        Number of nodes, to check the ids.
    """
    k = 4

    def width(h: list[int], path: str, line: int) -> tuple[int, int]:
        nonlocal k
        if len(h) < 2:
            raise PolyFormatError("expected '<# of tetrahedra> <nodes per tet> [<# of attributes>]'", path, line)
        if h[1] not in (4, 10):
            raise PolyFormatError(f"nodes per tetrahedron must be 4 or 10, got {h[1]}", path, line)
        k = h[1]
        return h[0], h[1] + (h[2] if len(h) > 2 else 0)

    path = str(path)
    arr, first, line_of = _read_table(path, "tetrahedron", width)
    base = first if node_base is None else node_base
    ids = _to_ids(arr[:, 1 : 1 + k], base, n_nodes, path, "tetrahedron", line_of)
    return TableData(ids, arr[:, 1 + k :].astype(np.float64), first)


def _marked_width(items: str, n_ids: int) -> Any:
    """Header check of a ``.face``/``.edge`` file: '<# of items> [<boundary marker (0 or 1)>]'."""

    def width(h: list[int], path: str, line: int) -> tuple[int, int]:
        if not h:
            raise PolyFormatError(f"expected '<# of {items}> <boundary marker (0 or 1)>'", path, line)
        mark = h[1] if len(h) > 1 else 0
        if mark not in (0, 1):
            raise PolyFormatError(f"boundary-marker flag must be 0 or 1, got {mark}", path, line)
        return h[0], n_ids + mark

    return width


def read_face(path: str | os.PathLike[str], node_base: int | None = None, n_nodes: int | None = None) -> TableData:
    """Read a TetGen ``.face`` file; ``attributes[:, 0]`` holds the markers (if any).

    TetGen may append two adjacent-tet columns (``-nn``); they are dropped.
    """

    path = str(path)
    arr, first, line_of = _read_table(path, "face", _marked_width("faces", 3))
    base = first if node_base is None else node_base
    ids = _to_ids(arr[:, 1:4], base, n_nodes, path, "face", line_of)
    _check_int_column(arr[:, 4:], path, "a face's boundary marker", line_of)
    return TableData(ids, arr[:, 4:].astype(np.float64), first)


def read_edge(path: str | os.PathLike[str], node_base: int | None = None, n_nodes: int | None = None) -> TableData:
    """Read a TetGen ``.edge`` file; ``attributes[:, 0]`` holds the markers (if any)."""

    path = str(path)
    arr, first, line_of = _read_table(path, "edge", _marked_width("edges", 2))
    base = first if node_base is None else node_base
    ids = _to_ids(arr[:, 1:3], base, n_nodes, path, "edge", line_of)
    _check_int_column(arr[:, 3:], path, "an edge's boundary marker", line_of)
    return TableData(ids, arr[:, 3:].astype(np.float64), first)


def read_neigh(path: str | os.PathLike[str], base: int | None = None) -> TableData:
    """Read a TetGen ``.neigh`` file: 4 neighbour tets per tet, -1 where none (0-based)."""

    def width(h: list[int], path: str, line: int) -> tuple[int, int]:
        if not h:
            raise PolyFormatError("expected '<# of tetrahedra> <4>'", path, line)
        return h[0], 4

    path = str(path)
    arr, first, line_of = _read_table(path, "neighbour", width)
    b = first if base is None else base
    vals = arr[:, 1:5]
    if vals.dtype.kind == "f":
        _check_int_column(vals, path, "a neighbour id", line_of, -1, 2**53)
    raw = vals.astype(np.int64)
    if raw.size and raw.min() < -1:
        raise PolyFormatError("a neighbour id must be -1 (none) or a tetrahedron number", path, line_of(int(np.flatnonzero((raw < -1).any(axis=1))[0])))
    # TetGen writes -1 for "no neighbour" whatever the base
    ids = np.where(raw < 0, -1, raw - b)
    return TableData(ids, np.zeros((len(ids), 0)), first)


# ---------------------------------------------------------------------- writers
def _write_rows(fh: Any, first: int, cols: list[np.ndarray]) -> None:
    """Write numbered rows: index then the given int/float columns, fast (savetxt)."""
    n = len(cols[0]) if cols else 0
    if n == 0:
        return
    idx = np.arange(first, first + n, dtype=np.int64)[:, None]
    parts = [idx] + [c.reshape(n, -1) for c in cols]
    if all(p.dtype.kind in "iu" for p in parts):
        np.savetxt(fh, np.hstack(parts), fmt="%d")
        return
    fmts = []
    for p in parts:
        fmts += ["%d" if p.dtype.kind in "iu" else "%.17g"] * p.shape[1]
    np.savetxt(fh, np.hstack([p.astype(np.float64) for p in parts]), fmt=fmts)


def write_node(
    path: str | os.PathLike[str],
    points: ArrayLike,
    attributes: ArrayLike | None = None,
    markers: ArrayLike | None = None,
    first_index: int = 0,
) -> Path:
    """Write a TetGen ``.node`` file (atomically, exact '%.17g' coordinates)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with atomic_write(path) as fh:
        _write_node_section(fh, pts, attributes, markers, first_index)
    return Path(path)


def _write_node_section(fh: Any, pts: np.ndarray, attributes: Any, markers: Any, first: int) -> None:
    attr = np.zeros((len(pts), 0)) if attributes is None else np.asarray(attributes, np.float64).reshape(len(pts), -1)
    cols: list[np.ndarray] = [pts, attr]
    fh.write(f"{len(pts)} 3 {attr.shape[1]} {0 if markers is None else 1}\n")
    if markers is not None:
        cols.append(np.asarray(markers, dtype=np.int64).reshape(-1, 1))
    _write_rows(fh, first, cols)


def write_ele(
    path: str | os.PathLike[str], tets: ArrayLike, attributes: ArrayLike | None = None, first_index: int = 0
) -> Path:
    """Write a TetGen ``.ele`` file; `tets` are 0-based and shifted by `first_index`."""
    t = np.asarray(tets, dtype=np.int64)
    attr = None if attributes is None else np.asarray(attributes).reshape(len(t), -1)
    with atomic_write(path) as fh:
        fh.write(f"{len(t)} {t.shape[1] if t.ndim == 2 else 4} {0 if attr is None else attr.shape[1]}\n")
        cols = [t + first_index] + ([] if attr is None else [attr])
        _write_rows(fh, first_index, cols)
    return Path(path)


def write_face(
    path: str | os.PathLike[str], faces: ArrayLike, markers: ArrayLike | None = None, first_index: int = 0
) -> Path:
    """Write a TetGen ``.face`` file; `faces` are 0-based and shifted by `first_index`."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    with atomic_write(path) as fh:
        fh.write(f"{len(f)} {0 if markers is None else 1}\n")
        cols = [f + first_index] + ([] if markers is None else [np.asarray(markers, np.int64).reshape(-1, 1)])
        _write_rows(fh, first_index, cols)
    return Path(path)


def _write_polys_section(fh: Any, plc: PLC, first: int, smesh: bool, markers: bool | None = None) -> None:
    nf = plc.n_facets
    has_marks = bool(np.any(plc.facet_markers)) if markers is None else bool(markers)
    fh.write(f"# Part 2 - facet list\n{nf} {1 if has_marks else 0}\n")
    sizes = plc.polygon_sizes
    npoly = np.diff(plc.facet_offsets)
    nholes = np.bincount(plc.facet_hole_facets, minlength=nf) if len(plc.facet_hole_facets) else np.zeros(nf, int)
    verts = plc.polygon_vertices + first
    simple = smesh or (np.all(npoly == 1) and not np.any(nholes))
    k = int(sizes[0]) if len(sizes) else 0
    if simple and len(sizes) and np.all(sizes == k):
        # fast path: one polygon per facet, all of the same size
        rows = verts.reshape(-1, k)
        body = np.hstack([np.full((nf, 1), k, np.int64), rows] + ([plc.facet_markers.reshape(-1, 1).astype(np.int64)] if (smesh and has_marks) else []))
        if smesh:
            np.savetxt(fh, body, fmt="%d")
        else:
            head = np.column_stack([np.ones(nf, np.int64), np.zeros(nf, np.int64), plc.facet_markers.astype(np.int64)])
            if not has_marks:
                head = head[:, :1]
            # interleave header and polygon lines
            lines_h = [" ".join(map(str, r)) for r in head.tolist()]
            lines_p = [" ".join(map(str, r)) for r in body.tolist()]
            out = [None] * (2 * nf)
            out[0::2] = lines_h
            out[1::2] = lines_p
            fh.write("\n".join(out))
            fh.write("\n")
        return
    hole_order = np.argsort(plc.facet_hole_facets, kind="stable")
    hole_start = np.concatenate([[0], np.cumsum(nholes)])
    out: list[str] = []
    po, fo = plc.polygon_offsets, plc.facet_offsets
    for f in range(nf):
        if not smesh:
            out.append(f"{npoly[f]} {nholes[f]} {plc.facet_markers[f]}" if has_marks or nholes[f] else f"{npoly[f]}")
        for p in range(fo[f], fo[f + 1]):
            line = f"{sizes[p]} " + " ".join(map(str, verts[po[p] : po[p + 1]].tolist()))
            if smesh and has_marks:
                line += f" {plc.facet_markers[f]}"
            out.append(line)
        if not smesh:
            for j, h in enumerate(hole_order[hole_start[f] : hole_start[f + 1]]):
                x, y, z = plc.facet_holes[h].tolist()
                out.append(f"{j + first} {x!r} {y!r} {z!r}")
    fh.write("\n".join(out))
    if out:
        fh.write("\n")


def _write_tail(fh: Any, plc: PLC, first: int) -> None:
    fh.write(f"# Part 3 - hole list\n{len(plc.holes)}\n")
    for i, (x, y, z) in enumerate(plc.holes.tolist()):
        fh.write(f"{i + first} {x!r} {y!r} {z!r}\n")
    fh.write(f"# Part 4 - region list\n{len(plc.regions)}\n")
    for i, (x, y, z, a, v) in enumerate(plc.regions.tolist()):
        fh.write(f"{i + first} {x!r} {y!r} {z!r} {a!r} {v!r}\n")


def write_poly(
    plc: PLC, path: str | os.PathLike[str], first_index: int = 1, markers: bool | None = None
) -> Path:
    """Write `plc` as a TetGen ``.poly`` file (all four parts; atomic; exact floats).

    Parameters
    ----------
    first_index : int
        0 or 1: numbering base written to the file (TetGen reads it from the first node).
    markers : bool, optional
        Write the facet-marker column; default: only if some marker is non-zero.
        (Without it TetGen marks every boundary face 1.)
    """
    if first_index not in (0, 1):
        raise ValueError(f"`first_index` must be 0 or 1, got {first_index}")
    with atomic_write(path) as fh:
        fh.write(f"# {plc.name}: written by tetpipe\n# Part 1 - node list\n")
        _write_node_section(fh, plc.points, plc.point_attributes, plc.point_markers, first_index)
        _write_polys_section(fh, plc, first_index, smesh=False, markers=markers)
        _write_tail(fh, plc, first_index)
    return Path(path)


def write_smesh(plc: PLC, path: str | os.PathLike[str], first_index: int = 1) -> Path:
    """Write `plc` as a TetGen ``.smesh`` file (polygons only: facets with several
    polygons or facet holes cannot be expressed and raise :class:`GeometryError`)."""
    if np.any(np.diff(plc.facet_offsets) != 1) or len(plc.facet_holes):
        raise GeometryError("a .smesh file holds one polygon per facet and no facet holes; use write_poly")
    with atomic_write(path) as fh:
        fh.write(f"# {plc.name}: written by tetpipe\n# Part 1 - node list\n")
        _write_node_section(fh, plc.points, plc.point_attributes, plc.point_markers, first_index)
        _write_polys_section(fh, plc, first_index, smesh=True)
        _write_tail(fh, plc, first_index)
    return Path(path)


# ---------------------------------------------------------------------- .poly / .smesh readers
def read_poly(path: str | os.PathLike[str]) -> PLC:
    """Read a TetGen ``.poly`` file (all four parts).

    A node count of 0 means the points come from the ``.node`` file of the same name.
    Raises :class:`PolyFormatError` naming the file, the line and what was expected.
    """
    return _read_plc(path, smesh=False)


def read_smesh(path: str | os.PathLike[str]) -> PLC:
    """Read a TetGen ``.smesh`` file (facets as single polygons with optional markers)."""
    return _read_plc(path, smesh=True)


def _read_plc(path: str | os.PathLike[str], smesh: bool) -> PLC:
    path = str(path)
    lines = _Lines(_read_bytes(path), path)
    n, _, nattr, nmark, hline = _node_header(lines, path)
    if n == 0:
        node_path = os.path.splitext(path)[0] + ".node"
        if not os.path.exists(node_path):
            raise PolyFormatError(f"node count is 0 but there is no {os.path.basename(node_path)} beside it", path, hline)
        nd = read_node(node_path)
    else:
        nd = _node_body(lines, n, nattr, nmark, path)
    base = nd.first_index
    n = len(nd.points)

    line, toks = lines.next("the facet-list header '<# of facets> <boundary markers (0 or 1)>'")
    nf = _count(toks[0], path, line, "number of facets")
    fmark = _count(toks[1], path, line, "boundary-marker flag") if len(toks) > 1 else 0
    if fmark not in (0, 1):
        raise PolyFormatError(f"boundary-marker flag must be 0 or 1, got {fmark}", path, line)
    if nf > len(lines.entries):
        raise PolyFormatError(f"declares {nf} facets but the file has only {len(lines.entries)} lines", path, line)

    poly_rows: list[tuple[int, list[str]]] = []
    npoly = np.zeros(nf, np.int64)
    markers = np.zeros(nf, np.int32)
    fh_facet: list[int] = []
    fh_rows: list[tuple[int, list[str]]] = []
    for f in range(nf):
        if smesh:
            line, toks = lines.next(f"facet {f + base}: '<# of corners> <corner 1> ...'")
            k = _count(toks[0], path, line, "number of corners")
            if k == 0:
                raise PolyFormatError(f"facet {f + base} has no corners", path, line)
            if len(toks) < 1 + k:
                raise PolyFormatError(f"facet {f + base} declares {k} corners but lists {len(toks) - 1}", path, line)
            if fmark:
                if len(toks) < 2 + k:
                    raise PolyFormatError(f"facet {f + base} is missing its boundary marker", path, line)
                markers[f] = _int32(toks[1 + k], path, line, "boundary marker")
            poly_rows.append((line, toks[: 1 + k]))
            npoly[f] = 1
            continue
        line, toks = lines.next(f"facet {f + base}: '<# of polygons> [# of holes] [boundary marker]'")
        p = _count(toks[0], path, line, "number of polygons")
        h = _count(toks[1], path, line, "number of facet holes") if len(toks) > 1 else 0
        if fmark and len(toks) > 2:
            markers[f] = _int32(toks[2], path, line, "boundary marker")
        if p == 0:
            raise PolyFormatError(f"facet {f + base} has no polygon", path, line)
        npoly[f] = p
        for line, toks in lines.take(p, f"polygon (of facet {f + base})"):
            k = _count(toks[0], path, line, "number of corners")
            if k == 0:
                raise PolyFormatError(f"a polygon of facet {f + base} has no corners", path, line)
            if len(toks) < 1 + k:
                raise PolyFormatError(f"polygon declares {k} corners but lists {len(toks) - 1}", path, line)
            poly_rows.append((line, toks[: 1 + k]))
        for row in lines.take(h, f"facet-hole (of facet {f + base})"):
            fh_rows.append(row)
            fh_facet.append(f)

    sizes = np.array([len(t) - 1 for _, t in poly_rows], dtype=np.int64)
    flat = [t for _, toks in poly_rows for t in toks[1:]]
    try:
        pv = np.array(flat, dtype=np.int64)
    except (ValueError, OverflowError):  # token by token: names the line, reads "7.0" and "7e0" too
        pv = np.array([_int(t, path, line, "vertex index") for line, toks in poly_rows for t in toks[1:]], np.int64)
    pv -= base
    if len(pv) and (pv.min() < 0 or pv.max() >= n):
        bad = int(np.flatnonzero((pv < 0) | (pv >= n))[0])
        row = int(np.searchsorted(np.cumsum(sizes), bad, side="right"))
        raise PolyFormatError(
            f"vertex index {pv[bad] + base} is out of range [{base}, {base + n - 1}]", path, poly_rows[row][0]
        )
    fhp = _float_rows(fh_rows, 4, path, "facet hole")[:, 1:]

    holes = np.zeros((0, 3))
    regions = np.zeros((0, 5))
    if not lines.at_end():
        line, toks = lines.next("the hole-list header")
        nh = _count(toks[0], path, line, "number of holes")
        holes = _float_rows(lines.take(nh, "hole"), 4, path, "hole")[:, 1:]
        if not lines.at_end():
            line, toks = lines.next("the region-list header")
            nr = _count(toks[0], path, line, "number of regions")
            rrows = lines.take(nr, "region")
            for line, toks in rrows:
                if len(toks) < 5:
                    raise PolyFormatError(
                        f"expected '<region #> <x> <y> <z> <attribute> [<max volume>]', got {len(toks)} numbers", path, line
                    )
            padded = [(ln, t[:6] if len(t) >= 6 else t[:5] + ["-1"]) for ln, t in rrows]
            regions = _float_rows(padded, 6, path, "region")[:, 1:]
            _expect_end(lines, path, "region")
    return PLC(
        points=nd.points,
        polygon_vertices=pv,
        polygon_offsets=np.concatenate([[0], np.cumsum(sizes)]),
        facet_offsets=np.concatenate([[0], np.cumsum(npoly)]),
        facet_markers=markers,
        facet_holes=fhp,
        facet_hole_facets=np.array(fh_facet, dtype=np.int64),
        holes=holes,
        regions=regions,
        point_markers=nd.markers,
        point_attributes=nd.attributes if nd.attributes.shape[1] else None,
        name=Path(path).stem,
    )
