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

A new format: a module here with ``read(path, **kw) -> TetMesh`` and
``write(mesh, path, **kw) -> Path``, ending in a ``register_format`` call, and
one import line below.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..mesh import TetMesh
from . import generic, gmsh, tetgen, xdmf  # noqa: F401  (each registers its suffixes)
from ._registry import REGISTRY as _REGISTRY
from ._registry import register_format

__all__ = ["save_mesh", "load_mesh", "register_format", "formats", "TETGEN_SUFFIXES"]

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

