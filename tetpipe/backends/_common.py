"""Small helpers shared by the in-process backends (availability, versions, sizes)."""

from __future__ import annotations

import importlib.util
import math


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
