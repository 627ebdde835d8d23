"""Reading and writing tet meshes: one module per format family, one suffix registry.

Each format module registers itself (as meshio's ``register_format`` does):
``register_format(name, suffixes, reader, writer)``; :func:`save_mesh` and
:func:`load_mesh` look the suffix up here, and a suffix no module claims goes
through meshio (:mod:`tetpipe.io.generic`: VTU and the rest).

- :mod:`tetpipe.io.tetgen`: ``.node``/``.ele``/``.face`` sets, and the PLC files
  ``.poly``/``.smesh`` (public as :mod:`tetpipe.poly`);
- :mod:`tetpipe.io.gmsh`: Gmsh ``.msh`` 2.2 with physical tags;
- :mod:`tetpipe.io.xdmf`: ``.xdmf`` + ``.h5`` in dolfinx's layout (Grid ``"mesh"``, meshtags
  ``"cell_tags"``, ``"facet_tags"``);
- :mod:`tetpipe.io.generic`: everything else meshio knows.

Region attributes and face markers survive every round trip.

Triangle surfaces, the input of :func:`tetpipe.geometry.from_surface`, are read
as they are by :func:`read_surface`: :mod:`tetpipe.io.obj`, :mod:`tetpipe.io.stl`,
:mod:`tetpipe.io.ply`, :mod:`tetpipe.io.off` (each registers its suffixes with
``register_surface_format``), all returning a :class:`~tetpipe.io._surface.Surface`.

A new format: a module here with ``read(path, **kw) -> TetMesh`` and
``write(mesh, path, **kw) -> Path``, ending in a ``register_format`` call (a
surface format: ``read_surface(path) -> Surface`` and ``register_surface_format``),
and one import line below.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any

from ..errors import GeometryError
from ..mesh import TetMesh
from . import generic, gmsh, obj, off, ply, stl, tetgen, xdmf  # noqa: F401  (each registers its suffixes)
from ._registry import REGISTRY as _REGISTRY
from ._registry import SURFACE_REGISTRY as _SURFACES
from ._registry import register_format, register_surface_format
from ._surface import Surface

__all__ = [
    "save_mesh",
    "load_mesh",
    "read_surface",
    "Surface",
    "register_format",
    "register_surface_format",
    "formats",
    "surface_formats",
    "TETGEN_SUFFIXES",
]

TETGEN_SUFFIXES = tetgen.SUFFIXES

def formats() -> dict[str, str]:
    """suffix -> format name, for the suffixes a module here claims (others go through meshio)."""
    return {s: v[0] for s, v in sorted(_REGISTRY.items())}


def save_mesh(mesh: TetMesh, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write `mesh` to `path` (format by suffix); returns the path written.

    For ``.node``/``.ele``/``.face`` all three files are written beside each other
    (``first_index`` 0 or 1 may be given).  Other suffixes go through meshio; each
    file is written under a temporary name and renamed into place.
    """
    path = Path(path)
    entry = _REGISTRY.get(path.suffix.lower())
    writer = entry[2] if entry is not None and entry[2] is not None else generic.write
    return writer(mesh, path, **kwargs)


def load_mesh(path: str | os.PathLike[str], **kwargs: Any) -> TetMesh:
    """Read a tet mesh; TetGen sets by any of their suffixes (or the base name)."""
    path = Path(path)
    if tetgen.is_tetgen_set(path):
        return tetgen.load_mesh(path, **kwargs)
    entry = _REGISTRY.get(path.suffix.lower())
    reader = entry[1] if entry is not None and entry[1] is not None else generic.read
    return reader(path, **kwargs)



def surface_formats() -> dict[str, str]:
    """suffix -> format name, for the triangle-surface files :func:`read_surface` reads."""
    return {s: v[0] for s, v in sorted(_SURFACES.items())}


def read_surface(path: str | os.PathLike[str]) -> Surface:
    """Read a surface file (OBJ, STL, PLY, OFF) as it is: merged by position, polygons triangulated.

    See :mod:`tetpipe.io._surface`; :func:`tetpipe.geometry.from_surface` makes a
    Part (or, for several bodies, an Assembly) of it.

    Raises
    ------
    GeometryError
        A missing file, an unknown suffix, or a file that cannot be read,
        naming the file and (where known) the line.
    """
    path = Path(path)
    if not path.exists():
        raise GeometryError(f"{path}: no such file")
    entry = _SURFACES.get(path.suffix.lower())
    if entry is None:
        raise GeometryError(f"{path}: unknown surface format {path.suffix!r}; known: {', '.join(sorted(_SURFACES))}")
    try:
        return entry[1](path)
    except GeometryError:
        raise
    except (ValueError, IndexError, KeyError, struct.error, UnicodeDecodeError) as exc:
        raise GeometryError(f"{path}: cannot read the surface ({type(exc).__name__}: {exc})") from None
