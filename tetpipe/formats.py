"""Saving and loading `TetMesh` in common formats.

TetGen's ``.node``/``.ele``/``.face`` go through tetpipe's own numpy readers and
writers (:mod:`tetpipe.poly`); XDMF through :mod:`tetpipe._xdmf` (``x.xdmf`` + ``x.h5``,
the layout dolfinx reads: Grid ``"mesh"``, meshtags ``"cell_tags"`` and ``"facet_tags"``);
VTU, Gmsh MSH and the rest through meshio.
Region attributes and face markers survive every round trip:

* TetGen: region attribute as the ``.ele`` attribute, markers in ``.face``;
* XDMF: region attribute as ``cell_tags``, markers as ``facet_tags``;
* meshio formats: cell data ``region`` (tets) and ``marker`` (triangles), and for
  Gmsh ``gmsh:physical`` / ``gmsh:geometrical`` (tets: region, triangles: marker).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from . import poly
from ._io import atomic_path
from .errors import MeshError, PolyFormatError
from .mesh import TetMesh

__all__ = ["save_mesh", "load_mesh", "TETGEN_SUFFIXES"]

TETGEN_SUFFIXES = (".node", ".ele", ".face")


def _tetgen_base(path: Path) -> Path:
    return path.with_suffix("") if path.suffix in TETGEN_SUFFIXES else path


def save_mesh(mesh: TetMesh, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write `mesh` to `path` (format by suffix); returns the path written.

    For ``.node``/``.ele``/``.face`` all three files are written beside each other
    (``first_index`` 0 or 1 may be given).  ``.xdmf`` writes ``.xdmf`` + ``.h5`` for
    dolfinx (``layout="meshio"``: meshio's one-grid inline file instead, which
    ``meshio.read`` takes but dolfinx does not).  Other suffixes go through meshio; each
    file is written under a temporary name and renamed into place.
    """
    path = Path(path)
    layout = kwargs.pop("layout", "dolfinx") if path.suffix.lower() == ".xdmf" else None
    if layout not in (None, "dolfinx", "meshio"):
        raise MeshError(f"cannot write {path.name}: `layout` must be 'dolfinx' or 'meshio', got {layout!r}")
    if layout == "dolfinx":
        from . import _xdmf

        if kwargs:
            raise MeshError(f"cannot write {path.name}: unknown options {sorted(kwargs)} for the dolfinx layout")
        return _xdmf.write(mesh, path)
    if path.suffix in TETGEN_SUFFIXES:
        base = _tetgen_base(path)
        first = int(kwargs.pop("first_index", 0))
        poly.write_node(f"{base}.node", mesh.points, first_index=first)
        poly.write_ele(f"{base}.ele", mesh.tets, attributes=mesh.tet_regions.astype(np.int64), first_index=first)
        poly.write_face(f"{base}.face", mesh.faces, markers=mesh.face_markers, first_index=first)
        return path
    import meshio

    m = mesh.to_meshio()
    suffix = path.suffix.lower()
    if suffix == ".msh":
        phys = [np.asarray(r) if t.type == "tetra" else np.asarray(k) for t, r, k in zip(m.cells, m.cell_data["region"], m.cell_data["marker"])]
        # only Gmsh's own tags: meshio cannot read back extra ASCII ElementData
        m.cell_data = {"gmsh:physical": phys, "gmsh:geometrical": [p.copy() for p in phys]}
        kwargs.setdefault("file_format", "gmsh22")
        kwargs.setdefault("binary", False)
    if suffix == ".xdmf":
        kwargs.setdefault("data_format", "XML")  # one self-contained file (no .h5 beside it)
    try:
        with atomic_path(path) as tmp:
            meshio.write(tmp, m, **kwargs) if "file_format" in kwargs else meshio.write(tmp, m, file_format=_meshio_format(suffix), **kwargs)
    except (KeyError, ValueError) as exc:
        raise MeshError(f"cannot write {path.name}: {exc}") from None
    return path


def _meshio_format(suffix: str) -> str | None:
    import meshio

    fmt = meshio._helpers._filetypes_from_path(Path("x" + suffix))  # type: ignore[attr-defined]
    return fmt[0] if fmt else None


def load_mesh(path: str | os.PathLike[str], **kwargs: Any) -> TetMesh:
    """Read a tet mesh; TetGen sets by any of their suffixes (or the base name)."""
    path = Path(path)
    base = _tetgen_base(path)
    if path.suffix in TETGEN_SUFFIXES or (not path.suffix and Path(f"{base}.ele").exists()):
        nd = poly.read_node(f"{base}.node")
        n = len(nd.points)
        ele = poly.read_ele(f"{base}.ele", node_base=nd.first_index, n_nodes=n)
        faces = markers = None
        if Path(f"{base}.face").exists():
            fc = poly.read_face(f"{base}.face", node_base=nd.first_index, n_nodes=n)
            faces = fc.cells
            markers = fc.attributes[:, 0].astype(np.int32) if fc.attributes.shape[1] else None
        regions = ele.attributes[:, 0].astype(np.int32) if ele.attributes.shape[1] else None
        return TetMesh(nd.points, ele.cells[:, :4], regions, faces, markers).oriented()
    import meshio

    if not path.exists():
        raise MeshError(f"{path}: no such file")
    if path.suffix.lower() == ".xdmf" and not kwargs:
        from . import _xdmf

        # the dolfinx layout, or several Grids: tetpipe's reader; one other Grid: meshio's
        gs = _xdmf.grids(path)
        if _xdmf.MESH in gs or len(gs) != 1:
            return _xdmf.read(path)
    try:
        m = meshio.read(path, **kwargs)
    except (Exception, SystemExit) as exc:  # meshio raises anything (even sys.exit) on malformed files
        raise PolyFormatError(f"cannot read mesh ({type(exc).__name__}: {exc})", str(path)) from None
    return TetMesh.from_meshio(m)
