"""Every format meshio knows (VTU, XDMF, MEDIT, ...): cell data ``region`` (tets) and ``marker`` (triangles)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .._io import atomic_path
from ..errors import MeshError, PolyFormatError
from ..mesh import TetMesh

__all__ = ["read", "write", "meshio_format"]


def meshio_format(suffix: str) -> str | None:
    """meshio's format name for a suffix (None when meshio does not know it)."""
    import meshio

    fmt = meshio._helpers._filetypes_from_path(Path("x" + suffix))  # type: ignore[attr-defined]
    return fmt[0] if fmt else None


def write_meshio(m: Any, path: Path, **kwargs: Any) -> Path:
    """Write a ``meshio.Mesh`` under a temporary name, renamed into place; meshio's errors become MeshError."""
    import meshio

    try:
        with atomic_path(path) as tmp:
            if "file_format" in kwargs:
                meshio.write(tmp, m, **kwargs)
            else:
                meshio.write(tmp, m, file_format=meshio_format(path.suffix.lower()), **kwargs)
    except (KeyError, ValueError) as exc:
        raise MeshError(f"cannot write {path.name}: {exc}") from None
    return path


def write(mesh: TetMesh, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write `mesh` through meshio, the format by the suffix (``.xdmf``: one self-contained XML file)."""
    path = Path(path)
    if path.suffix.lower() == ".xdmf":
        kwargs.setdefault("data_format", "XML")  # one self-contained file (no .h5 beside it)
    return write_meshio(mesh.to_meshio(), path, **kwargs)


def read(path: str | os.PathLike[str], **kwargs: Any) -> TetMesh:
    """Read a tet mesh through meshio; regions and markers from cell data (see :meth:`TetMesh.from_meshio`)."""
    import meshio

    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    try:
        m = meshio.read(path, **kwargs)
    except (Exception, SystemExit) as exc:  # meshio raises anything (even sys.exit) on malformed files
        raise PolyFormatError(f"cannot read mesh ({type(exc).__name__}: {exc})", str(path)) from None
    return TetMesh.from_meshio(m)
