"""TetGen writers (see :mod:`tetpipe.io.tetgen`): repr precision ('%.17g') so a round trip is exact,
written to a temporary file renamed into place."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write
from .._plc import PLC
from .._typing import ArrayLike
from ..errors import GeometryError

__all__ = ["write_node", "write_ele", "write_mtr", "write_face", "write_poly", "write_smesh"]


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


def write_mtr(path: str | os.PathLike[str], values: ArrayLike) -> Path:
    """Write a TetGen ``.mtr`` file: ``<n> 1`` then one sizing value (target edge length) per node."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    with atomic_write(path) as fh:
        fh.write(f"{len(v)} 1\n")
        np.savetxt(fh, v, fmt="%.17g")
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


