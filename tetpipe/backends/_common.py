"""Small helpers shared by the backends (availability, versions, sizes, unused nodes)."""

from __future__ import annotations

import importlib.util
import math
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
