"""The exceptions tetpipe raises.

Every failure a user can cause raises a subclass of :class:`TetpipeError`, with a
message that says what was wrong and where.
"""

from __future__ import annotations

__all__ = [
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
]


class TetpipeError(Exception):
    """Base class of every error tetpipe raises on purpose."""


class GeometryError(TetpipeError, ValueError):
    """A solid, surface or PLC is invalid (open, self-intersecting, overlapping...)."""


class _LocatedGeometryError(GeometryError):
    """A :class:`GeometryError` that also carries the offending ids.

    Parameters
    ----------
    message : str
        What is wrong, where, and how to fix it.
    points : sequence of int, optional
        0-based point ids involved (all of them, not only those in the message).
    facets : sequence of int, optional
        0-based facet ids involved.
    """

    def __init__(self, message: str, *, points: object = None, facets: object = None):
        self.points = [] if points is None else [int(i) for i in points]
        self.facets = [] if facets is None else [int(i) for i in facets]
        super().__init__(message)


class InputError(_LocatedGeometryError):
    """The PLC's arrays are unusable: too few points, NaN/inf, facet indices out of range, empty facets."""


class FacetError(_LocatedGeometryError):
    """Degenerate (zero-area, collinear) facets, or the same facet given twice."""


class OpenSurfaceError(_LocatedGeometryError):
    """The surface is not closed: some edges are used by a single facet (``points`` lists them in pairs)."""


class ScaleError(_LocatedGeometryError):
    """Coordinates whose scale defeats floating point or the meshers (thin, offset or tiny geometry)."""


class NestedShellError(_LocatedGeometryError):
    """A closed shell lies inside another with no hole point and no region seed inside it.

    Meshing would silently fill the cavity; ``facets`` lists the inner shell's facets.
    """


class IntersectionError(_LocatedGeometryError):
    """Facets intersect away from shared edges and vertices (overlapping or self-intersecting solids)."""


class PolyFormatError(TetpipeError, ValueError):
    """A TetGen file (.poly, .smesh, .node, .ele, .face, ...) is malformed.

    Parameters
    ----------
    message : str
        What was expected.
    path : str, optional
        The file.
    line : int, optional
        1-based line number where the problem was found.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        self.path = None if path is None else str(path)
        self.line = line
        self.reason = message
        where = ""
        if self.path is not None:
            where = self.path
            if line is not None:
                where += f", line {line}"
            where += ": "
        elif line is not None:
            where = f"line {line}: "
        super().__init__(where + message)


class MeshError(TetpipeError, ValueError):
    """A :class:`~tetpipe.mesh.TetMesh` breaks its contract (see ``TetMesh.validate``)."""


class OptionError(TetpipeError, ValueError):
    """An option passed to a tetpipe function has a wrong type or value."""


class BackendError(TetpipeError, RuntimeError):
    """A meshing backend failed; ``output`` holds what the backend printed."""

    def __init__(self, message: str, output: str = "", backend: str | None = None):
        self.output = output
        self.backend = backend
        text = message
        if output:
            tail = output.strip()
            if len(tail) > 4000:
                tail = "...\n" + tail[-4000:]
            text += "\n--- backend output ---\n" + tail
        super().__init__(text)


class BackendTimeout(BackendError, TimeoutError):
    """A meshing backend ran past its ``timeout`` and was killed."""


class BackendUnavailable(BackendError):
    """A backend's program or Python package is not installed here."""


class SolverError(TetpipeError, RuntimeError):
    """The FEM problem is ill-posed (no Dirichlet data, floating region) or did not converge."""
