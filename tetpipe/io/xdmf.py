"""XDMF 3 + HDF5 in the layout dolfinx reads: ``x.xdmf`` (XML, light data) + ``x.h5`` (arrays).

The file holds three Grids, each a direct child of ``/Xdmf/Domain``, as
``dolfinx.io.XDMFFile.write_mesh`` / ``write_meshtags`` write them:

* ``"mesh"``: Topology ``Tetrahedron`` (``/Mesh/mesh/topology``, (m, 4) int64) and
  Geometry ``XYZ`` (``/Mesh/mesh/geometry``, (n, 3) float64): what
  ``XDMFFile.read_mesh(name="mesh")`` reads;
* ``"cell_tags"``: the tets again (its Topology names the mesh's dataset, so the
  tets are stored once) and an Attribute ``cell_tags`` with the region attribute
  of each tet (``/MeshTags/cell_tags/Values``, (m, 1) int32);
* ``"facet_tags"``: Topology ``Triangle`` (``/MeshTags/facet_tags/topology``,
  (k, 3) int64) and an Attribute ``facet_tags`` with the face markers
  (``/MeshTags/facet_tags/Values``, (k, 1) int32);

both tag grids read by ``XDMFFile.read_meshtags(mesh, name=...)``.  Each tag
grid also includes the mesh's Geometry (``xi:include``), as dolfinx writes it.
Every array is a contiguous (unchunked) HDF5 dataset, which MPI-IO reads in
slices when dolfinx runs in parallel.

The reader takes this layout (and files dolfinx writes: a Grid ``"mesh"`` with
optional ``"cell_tags"``/``"facet_tags"``, heavy data in HDF5 or inline XML) and
raises :class:`~tetpipe.errors.MeshError` naming the file and what is missing.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path
from ..errors import MeshError
from ..mesh import Handover, TetMesh
from . import generic
from ._registry import register_format

__all__ = ["write", "read", "MESH", "CELL_TAGS", "FACET_TAGS"]

MESH, CELL_TAGS, FACET_TAGS = "mesh", "cell_tags", "facet_tags"


def h5_path(path: str | os.PathLike[str]) -> Path:
    """The heavy-data file beside an ``.xdmf`` (dolfinx's rule: the same name, suffix ``.h5``)."""
    return Path(path).with_suffix(".h5")


# --------------------------------------------------------------------------- write
def write(mesh: TetMesh, path: str | os.PathLike[str]) -> Path:
    """Write `mesh` as ``path`` (XDMF) + the ``.h5`` beside it; returns `path`.

    Each file is written under a temporary name and renamed into place (the
    ``.h5`` first, so a reader never sees an XDMF naming arrays not yet there).
    """
    import h5py

    path = Path(path)
    h5 = h5_path(path)
    m, n, k = mesh.n_tets, mesh.n_points, len(mesh.faces)
    with atomic_path(path) as tmp_xdmf:
        with atomic_path(h5) as tmp_h5:
            # libver="earliest" (h5py's default): readable by the HDF5 1.10 of Debian's dolfinx
            with h5py.File(tmp_h5, "w") as f:
                f.create_dataset("Mesh/mesh/geometry", data=np.asarray(mesh.points))
                f.create_dataset("Mesh/mesh/topology", data=np.asarray(mesh.tets))
                f.create_dataset("MeshTags/cell_tags/Values", data=np.asarray(mesh.tet_regions).reshape(m, 1))
                f.create_dataset("MeshTags/facet_tags/topology", data=np.asarray(mesh.faces).reshape(k, 3))
                f.create_dataset("MeshTags/facet_tags/Values", data=np.asarray(mesh.face_markers).reshape(k, 1))
        tmp_xdmf.write_text(_xml(h5.name, n, m, k), encoding="utf-8")
    return path


def _item(h5name: str, dataset: str, dims: str, number: str, precision: int) -> str:
    return (
        f'<DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">'
        f"{h5name}:{dataset}</DataItem>"
    )


def _xml(h5name: str, n: int, m: int, k: int) -> str:
    topo = _item(h5name, "/Mesh/mesh/topology", f"{m} 4", "Int", 8)
    tets = f'<Topology TopologyType="Tetrahedron" NumberOfElements="{m}" NodesPerElement="4">\n        {topo}\n      </Topology>'
    geo_ref = '<xi:include xpointer="xpointer(/Xdmf/Domain/Grid/Geometry)" />'
    return f"""<?xml version="1.0"?>
<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>
<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <Domain>
    <Grid Name="{MESH}" GridType="Uniform">
      {tets}
      <Geometry GeometryType="XYZ">
        {_item(h5name, "/Mesh/mesh/geometry", f"{n} 3", "Float", 8)}
      </Geometry>
    </Grid>
    <Grid Name="{CELL_TAGS}" GridType="Uniform">
      {geo_ref}
      {tets}
      <Attribute Name="{CELL_TAGS}" AttributeType="Scalar" Center="Cell">
        {_item(h5name, "/MeshTags/cell_tags/Values", f"{m} 1", "Int", 4)}
      </Attribute>
    </Grid>
    <Grid Name="{FACET_TAGS}" GridType="Uniform">
      {geo_ref}
      <Topology TopologyType="Triangle" NumberOfElements="{k}" NodesPerElement="3">
        {_item(h5name, "/MeshTags/facet_tags/topology", f"{k} 3", "Int", 8)}
      </Topology>
      <Attribute Name="{FACET_TAGS}" AttributeType="Scalar" Center="Cell">
        {_item(h5name, "/MeshTags/facet_tags/Values", f"{k} 1", "Int", 4)}
      </Attribute>
    </Grid>
  </Domain>
</Xdmf>
"""


# --------------------------------------------------------------------------- read
_XML_DTYPES = {("Float", "4"): np.float32, ("Float", "8"): np.float64, ("Int", "4"): np.int32, ("Int", "8"): np.int64}


class _Reader:
    """Reads DataItems of one XDMF file, opening each HDF5 file once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.files: dict[Path, Any] = {}

    def close(self) -> None:
        for f in self.files.values():
            f.close()

    def _h5(self, name: str, what: str) -> Any:
        import h5py

        full = (self.path.parent / name).resolve()
        if full not in self.files:
            if not full.exists():
                raise MeshError(
                    f"{self.path.name}: its heavy data file {name} does not exist (looked for {full}); "
                    f"an .xdmf written by tetpipe or dolfinx needs the .h5 beside it"
                )
            try:
                self.files[full] = h5py.File(full, "r")
            except OSError as exc:
                raise MeshError(f"{full.name}: not a readable HDF5 file (truncated or damaged?): {exc}") from None
        return self.files[full]

    def array(self, item: ET.Element | None, what: str) -> np.ndarray:
        """The array of a DataItem; `what` names it in messages (e.g. "Grid 'mesh' Topology")."""
        if item is None:
            raise MeshError(f"{self.path.name}: {what} has no DataItem")
        try:
            dims = tuple(int(d) for d in (item.get("Dimensions") or "").split())
        except ValueError:
            raise MeshError(f"{self.path.name}: {what}: bad Dimensions {item.get('Dimensions')!r}") from None
        fmt = item.get("Format", "XML")
        text = (item.text or "").strip()
        if fmt == "HDF":
            name, sep, dataset = text.partition(":")
            if not sep or not dataset:
                raise MeshError(f"{self.path.name}: {what}: HDF DataItem {text!r} is not 'file.h5:/dataset'")
            f = self._h5(name, what)
            if dataset.strip("/") not in f:
                raise MeshError(
                    f"{name}: no dataset {dataset} (named by {self.path.name}, {what}); "
                    f"the file holds {_datasets(f) or 'no datasets'}"
                )
            try:
                a = f[dataset.strip("/")][()]
            except (OSError, KeyError, ValueError, TypeError) as exc:
                raise MeshError(f"{name}: dataset {dataset} cannot be read (truncated file?): {exc}") from None
        elif fmt == "XML":
            number = item.get("NumberType", item.get("DataType", "Float"))
            dtype = _XML_DTYPES.get((number, item.get("Precision", "4")), np.float64 if number == "Float" else np.int64)
            try:
                a = np.array(text.split(), dtype=dtype)
            except ValueError as exc:
                raise MeshError(f"{self.path.name}: {what}: inline data is not numeric: {exc}") from None
        else:
            raise MeshError(f"{self.path.name}: {what}: DataItem Format {fmt!r} is not read (HDF or XML only)")
        if dims and int(np.prod(dims)) != a.size:
            raise MeshError(
                f"{self.path.name}: {what} says Dimensions {' '.join(map(str, dims))} but its data has {a.size} values"
            )
        return a.reshape(dims) if dims else a


def _datasets(f: Any) -> str:
    names: list[str] = []
    f.visititems(lambda n, o: names.append("/" + n) if hasattr(o, "shape") else None)
    return ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")


def _child(grid: ET.Element, tag: str) -> ET.Element | None:
    return grid.find(tag)


def _cell_type(topology: ET.Element) -> str:
    return topology.get("TopologyType", topology.get("Type", ""))


def grids(path: Path) -> dict[str, ET.Element]:
    """The Grids under ``/Xdmf/Domain`` by Name (parse errors become :class:`MeshError`)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise MeshError(f"{path.name}: not an XML file: {exc}") from None
    except OSError as exc:
        raise MeshError(f"{path}: cannot be read: {exc}") from None
    if root.tag != "Xdmf" or root.find("Domain") is None:
        raise MeshError(f"{path.name}: not an XDMF file (no <Xdmf><Domain>)")
    return {g.get("Name", ""): g for g in root.find("Domain").findall("Grid")}


def read(
    path: str | os.PathLike[str], mesh: str = MESH, cell_tags: str = CELL_TAGS, facet_tags: str = FACET_TAGS
) -> TetMesh:
    """Read a tetpipe/dolfinx XDMF file: the tets of Grid `mesh`, the tags of Grids `cell_tags`, `facet_tags`.

    The names are those of ``XDMFFile.read_mesh(name=...)`` / ``read_meshtags(mesh,
    name=...)``; a tag Grid may be absent, but a Grid of other tags (a Grid with
    an Attribute on triangles or tets) where the named one is missing is a
    :class:`MeshError` naming it, not markers dropped in silence.
    """
    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    gs = grids(path)
    if mesh not in gs:
        raise MeshError(
            f"{path.name}: no Grid named {mesh!r} under /Xdmf/Domain (Grids: {sorted(gs) or 'none'}); "
            "tetpipe and dolfinx write the mesh as Grid 'mesh' (load_mesh(path, mesh=...) reads another name)"
        )
    for name, want, option in ((facet_tags, "triangle", "facet_tags"), (cell_tags, "tetrahedron", "cell_tags")):
        others = [k for k, g in gs.items() if k not in (mesh, cell_tags, facet_tags) and _is_tags(g, want)]
        if name not in gs and others:
            raise MeshError(
                f"{path.name}: no Grid named {name!r} under /Xdmf/Domain, but Grid {others[0]!r} holds "
                f"{want} tags; load_mesh(path, {option}={others[0]!r}) reads them"
            )
    r = _Reader(path)
    try:
        g = gs[mesh]
        topo, geo = _child(g, "Topology"), _child(g, "Geometry")
        if topo is None or geo is None:
            raise MeshError(f"{path.name}: Grid {mesh!r} needs a Topology and a Geometry")
        if _cell_type(topo).lower() != "tetrahedron":
            raise MeshError(f"{path.name}: Grid {mesh!r} has TopologyType {_cell_type(topo)!r}, not 'Tetrahedron'")
        gtype = geo.get("GeometryType", geo.get("Type", "XYZ"))
        if gtype != "XYZ":
            raise MeshError(f"{path.name}: Grid {mesh!r} has GeometryType {gtype!r}, not 'XYZ'")
        tets = r.array(topo.find("DataItem"), f"Grid {mesh!r} Topology")
        points = r.array(geo.find("DataItem"), f"Grid {mesh!r} Geometry")
        if tets.ndim != 2 or tets.shape[1] != 4:
            raise MeshError(f"{path.name}: Grid {mesh!r} Topology must be (m, 4), got {tets.shape}")
        if points.ndim != 2 or points.shape[1] != 3:
            raise MeshError(f"{path.name}: Grid {mesh!r} Geometry must be (n, 3), got {points.shape}")
        tets = tets.astype(np.int64, copy=False)
        if len(tets) and (tets.min() < 0 or tets.max() >= len(points)):
            raise MeshError(f"{path.name}: Grid {mesh!r} Topology has vertex indices outside [0, {len(points)})")
        regions = faces = markers = None
        if cell_tags in gs:
            ent, val = _tags(r, gs[cell_tags], cell_tags, 4)
            same = (ct := _child(gs[cell_tags], "Topology")) is not None and _same_item(ct, topo)
            regions = np.zeros(len(tets), np.int32)
            if same or (ent.shape == tets.shape and np.array_equal(ent, tets)):
                regions[:] = val
            else:  # tags written by another tool: cells in any order, any vertex order
                pos = _find_rows(np.sort(ent, axis=1), np.sort(tets, axis=1))
                if np.any(pos < 0):
                    raise MeshError(f"{path.name}: {int((pos < 0).sum())} cells of Grid {cell_tags!r} are not tets of Grid {mesh!r}")
                regions[pos] = val
        if facet_tags in gs:
            faces, markers = _tags(r, gs[facet_tags], facet_tags, 3)
            if len(faces) and (faces.min() < 0 or faces.max() >= len(points)):
                raise MeshError(f"{path.name}: Grid {facet_tags!r} has vertex indices outside [0, {len(points)})")
    finally:
        r.close()
    out = TetMesh(
        Handover(points.astype(np.float64, copy=False)),
        Handover(tets),
        None if regions is None else Handover(regions),
        None if faces is None else Handover(faces),
        None if markers is None else Handover(markers),
    )
    return out.oriented()


def _is_tags(grid: ET.Element, cell: str) -> bool:
    """Whether `grid` is a meshtags Grid on `cell` ("triangle" or "tetrahedron"): that Topology and an Attribute."""
    topo = _child(grid, "Topology")
    return topo is not None and _cell_type(topo).lower() == cell and grid.find("Attribute") is not None


def _same_item(a: ET.Element, b: ET.Element) -> bool:
    ia, ib = a.find("DataItem"), b.find("DataItem")
    return ia is not None and ib is not None and ia.get("Format") == ib.get("Format") == "HDF" and (ia.text or "").strip() == (ib.text or "").strip()


def _tags(r: _Reader, grid: ET.Element, name: str, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Entities (k, width) int64 and values (k,) int32 of a meshtags Grid."""
    topo = _child(grid, "Topology")
    if topo is None:
        raise MeshError(f"{r.path.name}: Grid {name!r} has no Topology")
    want = {3: "triangle", 4: "tetrahedron"}[width]
    if _cell_type(topo).lower() != want:
        raise MeshError(f"{r.path.name}: Grid {name!r} has TopologyType {_cell_type(topo)!r}, expected {want.title()!r}")
    attr = grid.find("Attribute")
    if attr is None:
        raise MeshError(f"{r.path.name}: Grid {name!r} has no Attribute (the tag values)")
    ent = r.array(topo.find("DataItem"), f"Grid {name!r} Topology")
    val = r.array(attr.find("DataItem"), f"Grid {name!r} Attribute").reshape(-1)
    if ent.ndim != 2 or ent.shape[1] != width or len(val) != len(ent):
        raise MeshError(
            f"{r.path.name}: Grid {name!r}: Topology {ent.shape} and {len(val)} values do not match "
            f"(expected (k, {width}) and k values)"
        )
    return ent.astype(np.int64, copy=False), val.astype(np.int32)


def _find_rows(query: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(q,) position of each row of `query` in `ref` (rows sorted within), -1 if absent."""
    dt = np.dtype([("a", np.int64), ("b", np.int64), ("c", np.int64), ("d", np.int64)][: ref.shape[1]])
    kr = np.ascontiguousarray(ref, dtype=np.int64).view(dt).reshape(-1)
    kq = np.ascontiguousarray(query, dtype=np.int64).view(dt).reshape(-1)
    order = np.argsort(kr, kind="stable")
    ks = kr[order]
    pos = np.searchsorted(ks, kq)
    pos[pos == len(ks)] = 0
    found = ks[pos] == kq if len(ks) else np.zeros(len(kq), bool)
    return np.where(found, order[pos] if len(ks) else -1, -1)


# --------------------------------------------------------------------------- registry
def save(mesh: TetMesh, path: str | os.PathLike[str], layout: str = "dolfinx", **kwargs: Any) -> Path:
    """``.xdmf`` + ``.h5`` for dolfinx; ``layout="meshio"``: meshio's one-grid inline file instead.

    meshio reads one Grid per XDMF file only, so it cannot read the dolfinx layout
    (``TetMesh.load(path).to_meshio()`` hands it over); dolfinx cannot read meshio's.
    """
    path = Path(path)
    if layout == "meshio":
        return generic.write(mesh, path, **kwargs)
    if layout != "dolfinx":
        raise MeshError(f"cannot write {path.name}: `layout` must be 'dolfinx' or 'meshio', got {layout!r}")
    if kwargs:
        raise MeshError(f"cannot write {path.name}: unknown options {sorted(kwargs)} for the dolfinx layout")
    return write(mesh, path)


def load(path: str | os.PathLike[str], **kwargs: Any) -> TetMesh:
    """The dolfinx layout (or several Grids) through :func:`read`; a one-grid meshio file through meshio.

    ``mesh=``, ``cell_tags=``, ``facet_tags=`` name the Grids (see :func:`read`);
    other options go to meshio.
    """
    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    names = {k: kwargs.pop(k) for k in ("mesh", "cell_tags", "facet_tags") if k in kwargs}
    if names and kwargs:
        raise MeshError(f"cannot read {path.name}: Grid names {sorted(names)} and meshio options {sorted(kwargs)} together")
    if not kwargs:
        gs = grids(path)
        if names or MESH in gs or len(gs) != 1:
            return read(path, **names)
    return generic.read(path, **kwargs)


register_format("xdmf", [".xdmf"], load, save)
