"""The backend registry: names, their modules and install hints, and the facts each module states.

A backend module states what the stages around it need to know as module
attributes (read here with :func:`fact`, so that no other module keeps a table
of backend names):

- ``HANDLES_INTERSECTIONS`` (default True): it meshes facets that cross each other;
- ``TOLERATES`` (default empty): validity findings it meshes anyway;
- ``MIN_EXTENT`` (default: none of its own): the smallest geometry, in units
  across, it survives (:func:`tetpipe.validate.validate_plc`);
- ``CONFORMING`` (default False): its mesh keeps the PLC's boundary exactly, so a
  lost region or volume is its failure (:func:`tetpipe.validate.check_mesh`).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any, Literal

from ..errors import BackendUnavailable, OptionError

__all__ = ["BACKENDS", "BackendName", "available", "get", "fact"]

BackendName = Literal["tetgen", "tetgen-lib", "pytetwild", "gmsh"]

#: backend name -> (module path, install hint)
BACKENDS: dict[str, tuple[str, str]] = {
    "tetgen": (
        "tetpipe.backends.tetgen",
        "install the TetGen program: `apt-get install tetgen` (Debian/Ubuntu), or build it from "
        "https://wias-berlin.de/software/tetgen and put it on PATH or in $TETPIPE_TETGEN",
    ),
    "tetgen-lib": ("tetpipe.backends.tetgen_lib", "install the TetGen 1.6 Python package: `pip install tetgen`"),
    "pytetwild": ("tetpipe.backends.pytetwild", "install fTetWild's Python bindings: `pip install pytetwild`"),
    "gmsh": ("tetpipe.backends.gmsh", "install Gmsh's Python API: `pip install gmsh`"),
}


def get(name: str) -> ModuleType:
    """The backend module called `name`; raises if unknown or not installed."""
    if name not in BACKENDS:
        raise OptionError(f"unknown backend {name!r}; known backends: {', '.join(sorted(BACKENDS))}")
    modname, hint = BACKENDS[name]
    try:
        mod = importlib.import_module(modname)
    except ImportError as exc:
        raise BackendUnavailable(f"backend {name!r} cannot be imported ({exc}); {hint}", backend=name) from None
    if not mod.available():
        raise BackendUnavailable(f"backend {name!r} is not available here; {hint}", backend=name)
    return mod


def available() -> list[str]:
    """Names of the backends usable on this machine, reference (tetgen) first."""
    names = []
    for name, (modname, _) in BACKENDS.items():
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        try:
            ok = bool(mod.available())
        except Exception:  # a broken optional install must not break the listing
            ok = False
        if ok:
            names.append(name)
    return names


def fact(name: str | None, attr: str, default: Any = None) -> Any:
    """The module attribute `attr` of backend `name` (see the module docstring), or `default`.

    An unknown name, a backend whose module cannot be imported, or one that does
    not state the fact gives `default`; the backend need not be installed.
    """
    if name not in BACKENDS:
        return default
    try:
        mod = importlib.import_module(BACKENDS[name][0])
    except ImportError:
        return default
    return getattr(mod, attr, default)
