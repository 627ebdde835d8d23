"""OFF surfaces: OFF, COFF, NOFF, CNOFF, STOFF (colours and normals ignored; 4D OFF refused)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import GeometryError
from ._registry import register_surface_format
from ._surface import Surface, finish_surface

__all__ = ["read_surface"]


def read_surface(path: Path) -> Surface:
    """The :class:`~tetpipe.io._surface.Surface` of the file at `path` (see :func:`tetpipe.io.read_surface`)."""
    text = path.read_text(errors="replace")
    lines = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise GeometryError(f"{path}: empty OFF file")
    head = lines[0]
    kw = head[0].upper()
    if not re.fullmatch(r"(ST)?C?N?4?OFF", kw):
        raise GeometryError(f"{path}: the first line must be OFF, COFF, NOFF, CNOFF or STOFF, got {head[0]!r}")
    if "4" in kw:
        raise GeometryError(f"{path}: 4D OFF ({head[0]}) is not a surface in 3D")
    counts = head[1:] if len(head) > 1 else lines[1]
    body = lines[1:] if len(head) > 1 else lines[2:]
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise GeometryError(f"{path}: expected 'vertex_count face_count edge_count' after {head[0]}") from None
    if len(body) < nv + nf:
        raise GeometryError(f"{path}: expected {nv} vertex and {nf} face lines, found {len(body)} lines")
    try:
        verts = np.array([ln[:3] for ln in body[:nv]], np.float64)
        polys = [[int(x) for x in ln[1 : 1 + int(ln[0])]] for ln in body[nv : nv + nf]]
    except ValueError as exc:
        raise GeometryError(f"{path}: cannot read the OFF data ({exc})") from None
    return finish_surface(verts, polys, np.zeros(nf, np.int64), ["surface"], str(path))


register_surface_format("off", [".off"], read_surface)
