"""TetGen's file formats (TetGen manual, section 5.2): .node, .poly, .smesh, .ele, .face, .edge, .neigh.

TetGen's file formats (TetGen manual, section 5.2): .node, .poly, .smesh, .ele,
.face, .edge, .neigh.  Readers accept '#' comments and blank lines anywhere and
0- or 1-based numbering (decided, as TetGen does, by the first index in the file).
Writers use repr precision ('%.17g') so a round trip is exact, and write to a
temporary file that is renamed into place.

A tet mesh is saved and loaded as a ``.node``/``.ele``/``.face`` set
(:func:`save_mesh`, :func:`load_mesh`, registered for those suffixes).
"""

from __future__ import annotations

import math
import os
import re
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .._plc import PLC
from .._typing import FloatArray, Int32Array, IntArray
from ..errors import PolyFormatError
from ..mesh import TetMesh
from ._registry import register_format
from ._tetgen_write import write_ele, write_face, write_mtr, write_node, write_poly, write_smesh

__all__ = [
    "read_poly",
    "write_poly",
    "read_smesh",
    "write_smesh",
    "read_node",
    "write_node",
    "read_ele",
    "write_ele",
    "write_mtr",
    "read_face",
    "write_face",
    "read_edge",
    "read_neigh",
    "NodeData",
    "TableData",
    "save_mesh",
    "load_mesh",
    "SUFFIXES",
]

SUFFIXES = (".node", ".ele", ".face")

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


# ---------------------------------------------------------------------- a tet mesh as a TetGen set
def _base(path: Path) -> Path:
    return path.with_suffix("") if path.suffix in SUFFIXES else path


def save_mesh(mesh: TetMesh, path: str | os.PathLike[str], first_index: int = 0) -> Path:
    """Write `mesh` as ``<base>.node``, ``.ele`` (region attribute) and ``.face`` (markers) beside each other."""
    path = Path(path)
    base = _base(path)
    first = int(first_index)
    write_node(f"{base}.node", mesh.points, first_index=first)
    write_ele(f"{base}.ele", mesh.tets, attributes=mesh.tet_regions.astype(np.int64), first_index=first)
    write_face(f"{base}.face", mesh.faces, markers=mesh.face_markers, first_index=first)
    return path


def is_tetgen_set(path: str | os.PathLike[str]) -> bool:
    """True for a path with a TetGen suffix, or a base name with a ``.ele`` beside it."""
    path = Path(path)
    return path.suffix in SUFFIXES or (not path.suffix and Path(f"{path}.ele").exists())


def load_mesh(path: str | os.PathLike[str]) -> TetMesh:
    """Read a TetGen ``.node``/``.ele`` (and ``.face`` when present) set by any of its suffixes or its base name."""
    base = _base(Path(path))
    nd = read_node(f"{base}.node")
    n = len(nd.points)
    ele = read_ele(f"{base}.ele", node_base=nd.first_index, n_nodes=n)
    faces = markers = None
    if Path(f"{base}.face").exists():
        fc = read_face(f"{base}.face", node_base=nd.first_index, n_nodes=n)
        faces = fc.cells
        markers = fc.attributes[:, 0].astype(np.int32) if fc.attributes.shape[1] else None
    regions = ele.attributes[:, 0].astype(np.int32) if ele.attributes.shape[1] else None
    return TetMesh(nd.points, ele.cells[:, :4], regions, faces, markers).oriented()


register_format("tetgen", SUFFIXES, load_mesh, save_mesh)
