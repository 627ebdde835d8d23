"""Small helpers shared by the backends (availability, versions, sizes, unused nodes)."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np


def package_available(module: str) -> bool:
    """True if the Python package `module` can be imported (without importing it)."""
    return importlib.util.find_spec(module) is not None


def package_version(dist: str, template: str = "{name} {version}") -> str:
    """The installed version of distribution `dist`, formatted; "unknown" if not found."""
    try:
        from importlib.metadata import version
    except ImportError:  # pragma: no cover
        return "unknown"
    try:
        return template.format(name=dist, version=version(dist))
    except Exception:
        return "unknown"


def compiled_submodule(package: str, name: str) -> ModuleType:
    """``package.name``, a compiled extension, loaded without running ``package/__init__.py``.

    pytetwild's ``__init__`` imports pyvista and VTK (1.5-2.5 s on a small machine), which an
    isolated backend run would pay in every child process for a module it never uses.  Falls
    back to the plain import where the extension file is not found beside the package.
    """
    full = f"{package}.{name}"
    if full in sys.modules:
        return sys.modules[full]
    spec = importlib.util.find_spec(package)  # locates the package; runs nothing
    for folder in (spec.submodule_search_locations or []) if spec else []:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = Path(folder) / f"{name}{suffix}"
            if path.is_file():
                sub = importlib.util.spec_from_file_location(full, path)
                if sub is None or sub.loader is None:
                    break
                mod = importlib.util.module_from_spec(sub)
                sub.loader.exec_module(mod)
                sys.modules[full] = mod  # a later ``import package`` finds this very module
                return mod
    return importlib.import_module(full)


def edge_length_for_volume(volume: float) -> float:
    """Edge of the regular tetrahedron of `volume`: ``V = a^3 / (6 sqrt 2)``."""
    return float((6.0 * math.sqrt(2.0) * float(volume)) ** (1.0 / 3.0))


def drop_unused(points: Any, tets: Any, faces: Any, markers: Any, used: Any = None) -> tuple[Any, Any, Any, Any]:
    """Remove the points no tet uses (renumbering tets and faces; faces on a removed point go).

    `faces`/`markers` may be None; `used` (bool per point) is computed when not given.
    Returns the inputs themselves when every point is used.
    """
    if used is None:
        used = np.zeros(len(points), bool)
        used[np.asarray(tets).reshape(-1)] = True
    if used.all():
        return points, tets, faces, markers
    new = np.cumsum(used) - 1
    points, tets = points[used], new[tets]
    if faces is not None:
        keep = used[faces].all(axis=1)
        faces = new[faces[keep]]
        markers = None if markers is None else markers[keep]
    return points, tets, faces, markers
