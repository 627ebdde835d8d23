"""The one suffix table of :mod:`tetpipe.io` (as meshio's ``_helpers``).

Two kinds of file share it: tet meshes (suffix -> format, reader, writer) and the
triangle surfaces geometry is made from (suffix -> format, reader of a
:class:`~tetpipe.io._surface.Surface`).  A suffix may be both (meshio reads a
``.stl`` as a mesh of triangles; :func:`tetpipe.io.read_surface` as a surface).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

Reader = Callable[..., Any]
Writer = Callable[..., Any]

#: suffix (lower case, with the dot) -> (format name, reader, writer) of tet meshes
REGISTRY: dict[str, tuple[str, Reader | None, Writer | None]] = {}
#: suffix (lower case, with the dot) -> (format name, reader) of triangle surfaces
SURFACE_REGISTRY: dict[str, tuple[str, Reader]] = {}


def register_format(name: str, suffixes: Sequence[str], reader: Reader | None, writer: Writer | None) -> None:
    """Claim `suffixes` (with the dot) for a mesh format's `reader` and `writer`."""
    for s in suffixes:
        REGISTRY[s.lower()] = (name, reader, writer)


def register_surface_format(name: str, suffixes: Sequence[str], reader: Reader) -> None:
    """Claim `suffixes` (with the dot) for a surface format's `reader` (``reader(path) -> Surface``)."""
    for s in suffixes:
        SURFACE_REGISTRY[s.lower()] = (name, reader)
