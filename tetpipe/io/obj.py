"""Wavefront OBJ surfaces: ``v`` and ``f`` lines (``f v/vt/vn`` and negative indices), ``o``/``g`` groups."""

from __future__ import annotations

from pathlib import Path

from ..errors import GeometryError
from ._registry import register_surface_format
from ._surface import Surface, finish_surface

__all__ = ["read_surface"]


def read_surface(path: Path) -> Surface:
    """The :class:`~tetpipe.io._surface.Surface` of the file at `path` (see :func:`tetpipe.io.read_surface`)."""
    text = path.read_text(errors="replace")
    verts: list[list[float]] = []
    polys: list[list[int]] = []
    pgroup: list[int] = []
    names: list[str] = []
    current = -1
    for ln, line in enumerate(text.splitlines(), 1):
        if not line or line[0] == "#":
            continue
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == "v":
            try:
                verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
            except (IndexError, ValueError):
                raise GeometryError(f"{path}:{ln}: a vertex needs three numbers: {line.strip()!r}") from None
        elif tag == "f":
            try:
                ids = [int(tok.split("/", 1)[0]) for tok in parts[1:]]
            except ValueError:
                raise GeometryError(f"{path}:{ln}: cannot read the face {line.strip()!r}") from None
            n = len(verts)
            polys.append([i - 1 if i > 0 else n + i for i in ids])  # negative: relative to the end
            if current < 0:
                names.append("surface")
                current = len(names) - 1
            pgroup.append(current)
        elif tag in ("o", "g"):
            name = " ".join(parts[1:]) or "default"
            current = names.index(name) if name in names else (names.append(name) or len(names) - 1)
    if not polys:
        raise GeometryError(f"{path}: no faces ('f' lines) in the OBJ file")
    return finish_surface(verts, polys, pgroup, names, str(path))


register_surface_format("obj", [".obj"], read_surface)
