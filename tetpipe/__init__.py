"""tetpipe: from a 3D solid to a finite-element-ready tetrahedral mesh and a solved field.

The data flow and which module holds what: ``docs/architecture.md``.

>>> import tetpipe as tp
>>> plc = tp.geometry.MODELS["cube"]().to_plc()
>>> plc.n_facets, len(plc.regions)
(6, 1)
>>> tp.check(plc).ok
True
"""

from __future__ import annotations

import importlib
from typing import Any

from . import errors, mesh, poly
from .backends import tetrahedralize
from .errors import (
    BackendError,
    BackendTimeout,
    BackendUnavailable,
    FacetError,
    GeometryError,
    InputError,
    IntersectionError,
    MeshError,
    NestedShellError,
    OpenSurfaceError,
    OptionError,
    PolyFormatError,
    ScaleError,
    SolverError,
    TetpipeError,
)
from .mesh import TetMesh
from .poly import PLC

__version__ = "0.1.0"

__all__ = [
    "PLC",
    "TetMesh",
    "tetrahedralize",
    "errors",
    "mesh",
    "poly",
    "TetpipeError",
    "GeometryError",
    "InputError",
    "FacetError",
    "OpenSurfaceError",
    "ScaleError",
    "NestedShellError",
    "IntersectionError",
    "PolyFormatError",
    "MeshError",
    "OptionError",
    "BackendError",
    "BackendTimeout",
    "BackendUnavailable",
    "SolverError",
    "Part",
    "Assembly",
    "MODELS",
    "from_surface",
    "crosscheck",
    "optimize",
    "refine",
    "sweep",
    "check",
    "measure",
    "solve_laplace",
    "adapt",
]

# Submodules with heavier imports load on first attribute access, so that
# `import tetpipe` stays fast (manifold3d, scipy, matplotlib are not touched).
_LAZY = {
    "geometry", "quality", "fem", "study", "recommendations", "backends", "formats", "io", "plot", "validate",
    "blender", "compare", "optimization", "sizing", "sizefield", "parallel", "cli", "demo", "report", "render",
    "convergence",
}
#: public names that live in a lazily imported submodule: name -> (module, attribute).
#: A module never shares its name with a public function here: importing
#: ``tetpipe.<module>`` rebinds that name on the package.
_LAZY_ATTRS = {
    "Part": ("geometry", "Part"),
    "Assembly": ("geometry", "Assembly"),
    "MODELS": ("geometry", "MODELS"),
    "from_surface": ("geometry", "from_surface"),
    "crosscheck": ("compare", "crosscheck"),
    "optimize": ("optimization", "optimize"),
    "refine": ("sizing", "refine"),
    "sweep": ("parallel", "sweep"),
    "check": ("recommendations", "check"),
    "measure": ("quality", "measure"),
    "solve_laplace": ("fem", "solve_laplace"),
    "adapt": ("fem", "adapt"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY_ATTRS:
        mod, attr = _LAZY_ATTRS[name]
        return getattr(importlib.import_module(f".{mod}", __name__), attr)
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'tetpipe' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names, the lazily loaded ones included (for tab completion and ``dir(tp)``)."""
    return sorted(set(__all__) | _LAZY | {"__version__"})
