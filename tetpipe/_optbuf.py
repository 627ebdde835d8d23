"""Array updates in place for :func:`tetpipe.optimization.improve`: its peak memory is a few whole-mesh arrays.

A round of ``improve`` replaces a few thousand of a mesh's millions of tets.
Written as ``concatenate([a[keep], new])`` every round holds the old and the new
whole-mesh arrays at once (tets, regions, qualities); :func:`splice` writes the
kept rows forward in the array itself and the new rows after them, in the same
order, so the result is the very same array -- only the memory differs.  The
arrays are allocated with a little room (:data:`ROOM`) so that a round adding
tets does not need a new one.  Gathers and remaps run in chunks of
:data:`CHUNK` rows, so their temporaries stay small too.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CHUNK", "ROOM", "splice", "append", "remap", "part_ids", "room"]

#: rows per chunk of the gathers in place (their temporaries are this many rows)
CHUNK = 1 << 16
#: extra rows allocated when an array must grow: this fraction of its length, at least 4096
ROOM = 1 / 64


def room(a: np.ndarray) -> int:
    """Rows of the buffer `a` starts (``a`` a prefix view of it), or ``len(a)``."""
    b = a.base
    if (
        isinstance(b, np.ndarray)
        and b.base is None
        and b.dtype == a.dtype
        and b.ndim == a.ndim
        and b.shape[1:] == a.shape[1:]
        and b.flags.c_contiguous
        and a.flags.c_contiguous
        and b.ctypes.data == a.ctypes.data
    ):
        return len(b)
    return len(a)


def _grown(a: np.ndarray, n: int) -> np.ndarray:
    """The buffer under `a` as a view of `n` rows, if it has them (else None)."""
    if n <= len(a):
        return a[:n]
    if room(a) >= n:
        return a.base[:n]
    return None


def _gather(a: np.ndarray, keep: np.ndarray, out: np.ndarray) -> int:
    """Write the rows ``a[keep]`` to the front of `out`, in order, chunk by chunk; returns their number.

    `out` may be `a` itself (compaction in place): the rows a chunk of `a` keeps are
    gathered (a copy) before being written at or before the chunk's start, and
    the writes end before the next chunk, so nothing is read after being
    overwritten.  (``np.compress(..., out=)`` buffers the whole output and takes an
    index array of every kept row: twice the memory.)
    """
    pos = 0
    for s in range(0, len(a), CHUNK):
        kk = keep[s : s + CHUNK]
        c = int(np.count_nonzero(kk))
        if out is a and pos == s and c == len(kk):  # rows already in place
            pos += c
            continue
        out[pos : pos + c] = a[s : s + CHUNK][kk]
        pos += c
    return pos


def splice(a: np.ndarray, keep: np.ndarray, add: np.ndarray, inplace: bool, ren: np.ndarray | None = None) -> np.ndarray:
    """``concatenate([a[keep], add])`` (or ``ren[add]`` for `add`); with `inplace`, in `a`'s own memory where it fits.

    `a` must then be the caller's own scratch array (it is overwritten).  Without
    `inplace`, or when `a`'s buffer has no room, a new array with :data:`ROOM` is
    allocated.  With `ren`, the rows of `add` are renumbered chunk by chunk as they are written.
    """
    k = int(np.count_nonzero(keep))
    n = k + len(add)
    if inplace and a.flags.writeable and n <= room(a):
        _gather(a, keep, a)
        out = _grown(a, n)
    else:
        out = np.empty((n + max(4096, int(n * ROOM)),) + a.shape[1:], a.dtype)[:n]
        _gather(a, keep, out)
    if ren is None:
        out[k:] = add
    else:
        for s in range(0, len(add), CHUNK):
            out[k + s : k + s + CHUNK] = ren[add[s : s + CHUNK]]
    return out


def append(a: np.ndarray, add: np.ndarray, inplace: bool) -> np.ndarray:
    """``concatenate([a, add])``, in `a`'s buffer when `inplace` and it has room."""
    return splice(a, np.ones(len(a), bool), add, inplace)


def remap(ren: np.ndarray, a: np.ndarray, inplace: bool) -> np.ndarray:
    """``ren[a]``; with `inplace` (and `a` of `ren`'s dtype), written into `a` chunk by chunk."""
    if not (inplace and a.flags.writeable and a.dtype == ren.dtype):
        return ren[a]
    for s in range(0, len(a), CHUNK):
        a[s : s + CHUNK] = ren[a[s : s + CHUNK]]
    return a


def part_ids(ids: np.ndarray, faces: np.ndarray, n: int, dtype: type = np.int64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A submesh's ids: its tets' vertex ids `ids` (below `n`) compacted, and the faces wholly inside it.

    Returns the sorted distinct ids and `ids` renumbered to their positions (same
    shape as `ids`, of `dtype`): the values ``np.unique(ids, return_inverse=True)``
    gives, by a lookup table instead of a sort; and the rows of `faces` whose three
    vertices are all among them, in the new ids (int64).
    """
    mark = np.zeros(n, bool)
    mark[ids.reshape(-1)] = True
    uniq = np.flatnonzero(mark)
    del mark
    loc = np.full(n, -1, dtype)
    loc[uniq] = np.arange(len(uniq))
    lf = loc[faces].astype(np.int64, copy=False)
    return uniq, loc[ids], lf[(lf >= 0).all(axis=1)]
