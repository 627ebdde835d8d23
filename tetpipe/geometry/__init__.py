"""Solids as parts of an assembly, the paper's models, and surface import.

A :class:`Part` is a named closed solid (a ``manifold3d.Manifold``) with a facet
marker and a region attribute; an :class:`Assembly` is a group of disjoint parts
that may touch.  :meth:`Assembly.to_plc` writes them into ONE conforming
multi-region PLC, the library form of the paper's "meshing of mixed solids"
script (section "Application of the Integration Strategy"):

* coplanar adjacent triangles merge into polygon facets (the paper's first
  recommendation: polygons instead of triangle soup);
* where parts touch, the common surface becomes one interface facet imprinted on
  both sides, so the tet mesh conforms at material interfaces;
* each part gets a region seed strictly inside it (or a hole point, for parts
  that are holes such as the capacitor plates).

>>> import tetpipe as tp
>>> asm = tp.geometry.MODELS["cube"]()
>>> asm.volume
8.0
>>> plc = asm.to_plc()
>>> plc.n_facets, plc.n_points, len(plc.regions)
(6, 8, 1)
"""


from __future__ import annotations

from .model import REL_TOL, Air, Assembly, Part
from .models import MODELS, register_model
from .repair import RepairReport, repair_surface
from .surface import check_surface, from_surface

__all__ = [
    "Part",
    "Assembly",
    "Air",
    "MODELS",
    "from_surface",
    "check_surface",
    "repair_surface",
    "RepairReport",
    "register_model",
    "REL_TOL",
]
