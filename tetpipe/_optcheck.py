"""The checks :func:`tetpipe.optimization.optimize` makes of its output, with small temporaries.

The output of an optimization at millions of tets lives next to its input, so
the checks after it (same boundary, same region volumes) should not add
whole-mesh temporaries on top: region volumes in chunks of tets, and a
chunked row-by-row comparison of the boundary faces that settles the common
case (the very faces in the very order) without sorting the boundary.
"""

from __future__ import annotations

import numpy as np

from .mesh import TetMesh, signed_volumes

__all__ = ["same_face_rows", "region_volumes"]


def same_face_rows(before: TetMesh, after: TetMesh, chunk: int = 1 << 16) -> bool:
    """Whether face i of `after` has the coordinates and marker of face i of `before`, for every i (in chunks).

    Then the sorted :func:`tetpipe.optimization.boundary_key` rows are equal, the boundary vertex
    positions are the same, every face lies on a face of its marker and the
    marker areas are the same sums: what :func:`tetpipe.optimization.boundary_changes` would find,
    without its whole-boundary sorts (``improve`` keeps the faces array as it is).
    """
    if before.faces.shape != after.faces.shape or not np.array_equal(before.face_markers, after.face_markers):
        return False
    for s in range(0, len(before.faces), chunk):
        if not np.array_equal(before.points[before.faces[s : s + chunk]], after.points[after.faces[s : s + chunk]]):
            return False
    return True


def region_volumes(mesh: TetMesh, chunk: int = 1 << 17) -> dict[int, float]:
    """:meth:`TetMesh.region_volumes` in chunks of tets: the same sums without a dozen (m,) temporaries at once."""
    regs = np.unique(mesh.tet_regions)
    sums = np.zeros(len(regs))
    for s in range(0, mesh.n_tets, chunk):
        v = signed_volumes(mesh.points, mesh.tets[s : s + chunk])
        inv = np.searchsorted(regs, mesh.tet_regions[s : s + chunk])
        sums += np.bincount(inv, weights=v, minlength=len(regs))
    return {int(r): float(x) for r, x in zip(regs, sums)}
