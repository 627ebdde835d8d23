"""Triangle surfaces as files give them (issue 19): the :class:`Surface` every surface reader returns.

What these files do that a mesher must undo, done here once for every format
(:mod:`tetpipe.io.obj`, :mod:`.stl`, :mod:`.ply`, :mod:`.off`):

- vertices are merged by exact position, whatever the file's indexing says
  (OBJ ``f v/vt/vn`` splits vertices at texture seams, STL repeats them per
  triangle);
- polygons with more than three corners are triangulated (a fan when convex in
  their plane, ear clipping otherwise);
- triangles left with a repeated vertex after merging (zero area, two corners at
  one position) are dropped and counted in ``Surface.dropped``.

No trimesh code path: trimesh's OFF reader fails under numpy 2.4, and its OBJ
loader keeps seam-split vertices.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._kernels.polygons import ear_clip, plane_basis, polygon_normals
from .._typing import FloatArray, IntArray
from ..errors import GeometryError

__all__ = ["Surface", "finish_surface", "merge_by_position"]


@dataclass
class Surface:
    """A triangle surface read from a file.

    Attributes
    ----------
    points : (n, 3) float64
        Distinct positions (merged exactly).
    faces : (t, 3) int64
    groups : (t,) int64
        Index into `group_names` per triangle.
    group_names : list of str
    polygon : (t,) int64
        The file's polygon (face) each triangle comes from.
    dropped : int
        Faces dropped because merging left them with a repeated vertex.
    """

    points: FloatArray
    faces: IntArray
    groups: IntArray
    group_names: list[str]
    polygon: IntArray
    dropped: int = 0
    source: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def markers(self) -> IntArray:
        """(t,) int32 facet markers, 1-based group numbers."""
        return (self.groups + 1).astype(np.int32)


# ---------------------------------------------------------------------------- polygons -> triangles
def _fan(k: int) -> IntArray:
    """(k - 2, 3) local triangles fanning a k-gon from its first corner."""
    return np.stack([np.zeros(k - 2, np.int64), np.arange(1, k - 1), np.arange(2, k)], 1)


def _fan_loop(loops: list[FloatArray]) -> IntArray:
    """The ear clipper's fallback (no ear left: a degenerate polygon): fan what is left."""
    return _fan(len(loops[0]))


def _triangulate_polygons(points: FloatArray, polys: list[list[int]] | IntArray) -> tuple[IntArray, IntArray]:
    """Triangles (and their polygon ids) of polygons given as vertex-id lists."""
    if isinstance(polys, np.ndarray):
        if polys.shape[1] == 3:
            return polys.astype(np.int64), np.arange(len(polys), dtype=np.int64)
        by_size = {polys.shape[1]: (np.arange(len(polys)), polys)}
    else:
        sizes = np.fromiter(map(len, polys), np.int64, len(polys))
        by_size = {}
        for k in np.unique(sizes):
            idx = np.flatnonzero(sizes == k)
            by_size[int(k)] = (idx, np.array([polys[i] for i in idx], np.int64).reshape(len(idx), int(k)))
    tris, owner = [], []
    for k, (idx, rows) in by_size.items():
        if k < 3:
            continue  # points and lines are not surface
        if k == 3:
            tris.append(rows)
            owner.append(idx)
            continue
        P = points[rows]  # (m, k, 3)
        nrm = polygon_normals(points, rows.reshape(-1), np.arange(0, rows.size + 1, k))
        convex = np.ones(len(rows), bool)
        for j in range(k):
            c = np.cross(P[:, (j + 1) % k] - P[:, j], P[:, (j + 2) % k] - P[:, (j + 1) % k])
            convex &= np.einsum("ij,ij->i", c, nrm) >= 0
        cv = np.flatnonzero(convex)
        tris.append(rows[cv][:, _fan(k)].reshape(-1, 3))
        owner.append(np.repeat(idx[cv], k - 2))
        bad = np.flatnonzero(~convex)
        if len(bad):  # rare: non-convex n-gons, ear clipping in their plane (counter-clockwise in u, v)
            u, v = plane_basis(nrm[bad])
            for i, ui, vi in zip(bad.tolist(), u, v):
                t = ear_clip(np.stack([P[i] @ ui, P[i] @ vi], 1), fallback=_fan_loop)
                tris.append(rows[i][t])
                owner.append(np.full(len(t), idx[i]))
    if not tris:
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.concatenate(tris).astype(np.int64), np.concatenate(owner).astype(np.int64)


def merge_by_position(points: FloatArray, faces: IntArray) -> tuple[FloatArray, IntArray]:
    """Merge vertices with exactly equal coordinates; returns (unique points, remapped faces).

    ``-0.0`` and ``0.0`` are one position.  Points no face uses are kept (the
    caller may drop them).
    """
    pts = np.asarray(points, np.float64) + 0.0  # -0.0 -> 0.0
    uq, inv = np.unique(pts, axis=0, return_inverse=True)
    return uq, inv.reshape(-1)[faces]


def finish_surface(
    points: FloatArray | list, polys: list[list[int]] | IntArray, groups_per_poly, names: list[str], source: str
) -> Surface:
    """The :class:`Surface` of a file's vertices and polygons: checked, triangulated, merged by position.

    `groups_per_poly` gives each polygon's index into `names`; groups without
    triangles are dropped and the rest renumbered in order of appearance.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if isinstance(polys, np.ndarray) and polys.size and (polys.min() < 0 or polys.max() >= len(points)):
        bad = int(np.flatnonzero((polys < 0).any(1) | (polys >= len(points)).any(1))[0])
        raise GeometryError(f"{source}: face {bad} refers to a vertex outside [0, {len(points)})")
    if not isinstance(polys, np.ndarray):
        for i, p in enumerate(polys):
            if p and (min(p) < 0 or max(p) >= len(points)):
                raise GeometryError(f"{source}: face {i} refers to a vertex outside [0, {len(points)})")
    if not np.all(np.isfinite(points)):
        bad = int(np.flatnonzero(~np.isfinite(points).all(1))[0])
        raise GeometryError(f"{source}: vertex {bad} has a NaN or infinite coordinate")
    tris, owner = _triangulate_polygons(points, polys)
    uq, tris = merge_by_position(points, tris)
    rep = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 2] == tris[:, 0])
    tris, owner = tris[~rep], owner[~rep]
    used = np.zeros(len(uq), bool)
    used[tris.reshape(-1)] = True
    remap = np.cumsum(used) - 1
    g = np.asarray(groups_per_poly, np.int64)[owner] if len(owner) else np.zeros(0, np.int64)
    # keep only groups that have triangles, renumbered in order of appearance
    ug, first = np.unique(g, return_index=True)
    order = ug[np.argsort(first)]
    newid = np.full(max(len(names), 1), -1, np.int64)
    newid[order] = np.arange(len(order))
    names = [names[i] for i in order] if names else ["surface"]
    return Surface(uq[used], remap[tris], newid[g] if len(g) else g, names, owner, int(rep.sum()), source)
