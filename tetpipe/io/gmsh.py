"""Gmsh ``.msh`` (format 2.2, ASCII by default): tets carry their region, triangles their marker,
as ``gmsh:physical`` and ``gmsh:geometrical`` tags (the only cell data meshio reads back)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..mesh import TetMesh
from . import generic
from ._registry import register_format

__all__ = ["read", "write"]


def write(mesh: TetMesh, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write `mesh` as Gmsh MSH (``file_format="gmsh22"``, ``binary=False`` unless given)."""
    path = Path(path)
    m = mesh.to_meshio()
    phys = [np.asarray(r) if t.type == "tetra" else np.asarray(k) for t, r, k in zip(m.cells, m.cell_data["region"], m.cell_data["marker"])]
    # only Gmsh's own tags: meshio cannot read back extra ASCII ElementData
    m.cell_data = {"gmsh:physical": phys, "gmsh:geometrical": [p.copy() for p in phys]}
    kwargs.setdefault("file_format", "gmsh22")
    kwargs.setdefault("binary", False)
    return generic.write_meshio(m, path, **kwargs)


read = generic.read

register_format("gmsh", [".msh"], read, write)
