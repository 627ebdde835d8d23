"""STL surfaces, binary and ascii (several ``solid`` blocks: one group each)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from ..errors import GeometryError
from ._registry import register_surface_format
from ._surface import Surface, finish_surface

__all__ = ["read_surface"]


_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)"
_VERTEX = re.compile(rf"vertex\s+({_FLOAT})\s+({_FLOAT})\s+({_FLOAT})", re.IGNORECASE)
_SOLID = re.compile(r"^[ \t]*solid\b[ \t]*(.*)$", re.MULTILINE | re.IGNORECASE)


def read_surface(path: Path) -> Surface:
    """The :class:`~tetpipe.io._surface.Surface` of the file at `path` (see :func:`tetpipe.io.read_surface`)."""
    data = path.read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack("<I", data[80:84])
        if len(data) == 84 + 50 * n:  # binary (an ascii file of exactly this size is implausible)
            rec = np.frombuffer(
                data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), count=n, offset=84
            )
            pts = rec["v"].astype(np.float64).reshape(-1, 3)
            tris = np.arange(3 * n, dtype=np.int64).reshape(-1, 3)
            name = data[:80].split(b"\0", 1)[0].decode("ascii", "replace").strip()
            name = name[5:].strip() if name.lower().startswith("solid") else name
            return finish_surface(pts, tris, np.zeros(n, np.int64), [name or "surface"], str(path))
    text = data.decode("ascii", "replace")
    if not _SOLID.search(text):
        raise GeometryError(f"{path}: neither binary STL (size 84 + 50 n) nor ascii STL ('solid ...')")
    starts = [(m.start(), m.group(1).strip() or f"solid{k}") for k, m in enumerate(_SOLID.finditer(text))]
    pts_l, grp_l, names = [], [], []
    for k, (s, name) in enumerate(starts):
        e = starts[k + 1][0] if k + 1 < len(starts) else len(text)
        v = np.array(_VERTEX.findall(text, s, e), np.float64).reshape(-1, 3)
        if len(v) % 3:
            raise GeometryError(f"{path}: solid {name!r} has {len(v)} vertices, not a multiple of 3")
        gi = names.index(name) if name in names else (names.append(name) or len(names) - 1)
        pts_l.append(v)
        grp_l.append(np.full(len(v) // 3, gi, np.int64))
    pts = np.concatenate(pts_l) if pts_l else np.zeros((0, 3))
    if len(pts) == 0:
        raise GeometryError(f"{path}: no 'vertex' lines in the ascii STL file")
    return finish_surface(pts, np.arange(len(pts), dtype=np.int64).reshape(-1, 3), np.concatenate(grp_l), names, str(path))


register_surface_format("stl", [".stl"], read_surface)
