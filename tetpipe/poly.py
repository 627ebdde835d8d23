"""The piecewise linear complex (PLC): the input every backend meshes.

Storage is flat (CSR-like), so a surface of a million triangles is a handful of
numpy arrays, never one Python object per triangle:

* polygon ``p`` has vertices ``polygon_vertices[polygon_offsets[p]:polygon_offsets[p+1]]``;
* facet ``f`` is made of polygons ``facet_offsets[f]:facet_offsets[f+1]``
  (TetGen's facet: several polygons, e.g. an outline plus inner segments);
* facet holes are points ``facet_holes[k]`` lying in facet ``facet_hole_facets[k]``.

This mirrors the four parts of TetGen's ``.poly`` file (TetGen manual, section 5.2.2).

The PLC class is defined in ``tetpipe._plc``; its TetGen files are read and
written by :mod:`tetpipe.io.tetgen`. This module is their public home.
"""

from __future__ import annotations

from ._plc import PLC
from .io.tetgen import (
    NodeData,
    TableData,
    read_edge,
    read_ele,
    read_face,
    read_neigh,
    read_node,
    read_poly,
    read_smesh,
    write_ele,
    write_face,
    write_mtr,
    write_node,
    write_poly,
    write_smesh,
)

__all__ = [
    "PLC",
    "read_poly",
    "write_poly",
    "read_smesh",
    "write_smesh",
    "read_node",
    "write_node",
    "read_ele",
    "write_ele",
    "write_mtr",
    "read_face",
    "write_face",
    "read_edge",
    "read_neigh",
    "NodeData",
    "TableData",
]
