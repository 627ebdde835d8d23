"""Array helpers used across stages: row membership, histogram counts, id lists, ranges."""

from __future__ import annotations

import numpy as np

from .._typing import FloatArray, IntArray


def rows_in(a: IntArray, b: IntArray) -> np.ndarray:
    """(len(a),) bool: which rows of `a` (sorted int rows of width 3) occur in `b`."""
    if len(b) == 0 or len(a) == 0:
        return np.zeros(len(a), bool)
    hi = int(max(a.max(), b.max())) + 1
    if hi < 2_000_000:  # the packed key fits in int63
        ka = (a[:, 0] * hi + a[:, 1]) * hi + a[:, 2]
        kb = (b[:, 0] * hi + b[:, 1]) * hi + b[:, 2]
    else:
        dt = np.dtype([("a", np.int64), ("b", np.int64), ("c", np.int64)])
        ka = np.ascontiguousarray(a, dtype=np.int64).view(dt).reshape(-1)
        kb = np.ascontiguousarray(b, dtype=np.int64).view(dt).reshape(-1)
    kb = np.unique(kb)
    pos = np.searchsorted(kb, ka)
    pos[pos == len(kb)] = 0
    return kb[pos] == ka


def bin_counts(values: FloatArray, edges: FloatArray) -> IntArray:
    """Histogram counts of `values` in the bins of `edges` (last bin closed on the right, as np.histogram)."""
    k = len(edges) - 1
    if k <= 64:
        # one comparison pass per edge beats a binary search per value for few bins
        below = np.array([np.count_nonzero(values < x) for x in edges], dtype=np.int64)
        counts = np.diff(below)
        counts[-1] += np.count_nonzero(values == edges[-1])
        return counts
    idx = np.searchsorted(edges, values, side="right") - 1
    idx[values == edges[-1]] = k - 1
    ok = (idx >= 0) & (idx < k)
    return np.bincount(idx[ok], minlength=k).astype(np.int64)


def ids_text(ids: np.ndarray, n: int = 5) -> str:
    """'3, 7, 9, ... (12 in all)' or '(1, 2), (2, 3)' for rows of pairs (for error messages)."""
    ids = np.asarray(ids)
    items = [f"({a}, {b})" for a, b in ids[:n].tolist()] if ids.ndim == 2 else [str(i) for i in ids[:n].tolist()]
    more = f", ... ({len(ids)} in all)" if len(ids) > n else ""
    return ", ".join(items) + more


def ranges(starts: IntArray, sizes: IntArray) -> IntArray:
    """Concatenated ``arange(s, s + k)`` for each (s, k), vectorized."""
    sizes = np.asarray(sizes, np.int64)
    tot = int(sizes.sum())
    if tot == 0:
        return np.zeros(0, np.int64)
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return np.repeat(np.asarray(starts, np.int64) - first, sizes) + np.arange(tot)


def unit(v: FloatArray) -> FloatArray:
    """Rows of `v` scaled to length 1 (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise cross product of (..., 3) arrays (faster than np.cross for long arrays)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
