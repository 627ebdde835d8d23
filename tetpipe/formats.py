"""Saving and loading `TetMesh` in common formats: the public names of :mod:`tetpipe.io`.

TetGen's ``.node``/``.ele``/``.face`` go through tetpipe's own numpy readers and
writers (:mod:`tetpipe.io.tetgen`); XDMF + HDF5 in dolfinx's layout (:mod:`tetpipe.io.xdmf`);
VTU, Gmsh MSH and the rest through meshio.
Region attributes and face markers survive every round trip:

* TetGen: region attribute as the ``.ele`` attribute, markers in ``.face``;
* XDMF: region attribute as ``cell_tags``, markers as ``facet_tags``;
* meshio formats: cell data ``region`` (tets) and ``marker`` (triangles), and for
  Gmsh ``gmsh:physical`` / ``gmsh:geometrical`` (tets: region, triangles: marker).
"""

from __future__ import annotations

from .io import TETGEN_SUFFIXES, load_mesh, register_format, save_mesh

__all__ = ["save_mesh", "load_mesh", "register_format", "TETGEN_SUFFIXES"]
