"""The tetrahedron's local faces and edges (one table each, used by every stage)."""

from __future__ import annotations

import numpy as np

#: local faces of a tet, each oriented outward for a positively oriented tet (face i is opposite vertex i)
TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)
#: the six local edges of a tet (the P2 edge-dof order)
TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)
#: the three local edges of a triangle
TRI_EDGES = np.array([[0, 1], [1, 2], [0, 2]], dtype=np.int64)

for _t in (TET_FACES, TET_EDGES, TRI_EDGES):
    _t.setflags(write=False)

#: the 6 Kuhn tets of a cube: paths 0 -> a -> b -> 7 through its corners (corner bits x, y, z),
#: each positively oriented
KUHN = np.array([[0, 1, 3, 7], [0, 5, 1, 7], [0, 3, 2, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 6, 4, 7]], dtype=np.int64)
KUHN.setflags(write=False)


def kuhn_grid(lo: np.ndarray, hi: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A conforming tet mesh of the box [lo, hi]: cubes of side ``max(hi - lo) / n``, 6 Kuhn tets each.

    The box is extended on its shorter sides to whole cubes.  Returns the
    (b, 3) float64 grid points and the (6 c, 4) int64 tets (positively oriented
    or not: callers needing an orientation fix it).
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    h = float((hi - lo).max()) / max(int(n), 1)
    dims = np.maximum(np.ceil((hi - lo) / h - 1e-9).astype(np.int64), 1)
    axes = [np.linspace(lo[k], lo[k] + dims[k] * h, dims[k] + 1) for k in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    ny, nz = dims[1] + 1, dims[2] + 1
    ci, cj, ck = (a.ravel() for a in np.meshgrid(*(np.arange(d) for d in dims), indexing="ij"))
    corner = np.stack(
        [((ci + (b & 1)) * ny + cj + ((b >> 1) & 1)) * nz + ck + ((b >> 2) & 1) for b in range(8)], axis=1
    )
    return pts, corner[:, KUHN].reshape(-1, 4)


def flat_tet_count(points: np.ndarray, tets: np.ndarray, volumes: np.ndarray, rel: float = 1e-10) -> int:
    """Tets whose signed `volumes` are below `rel` x their longest edge cubed (numerically flat or inverted)."""
    e = points[tets[:, TET_EDGES[:, 1]]] - points[tets[:, TET_EDGES[:, 0]]]
    longest = np.sqrt((e**2).sum(-1).max(1))
    return int(np.count_nonzero(volumes < rel * longest**3))


def face_plane_classes(points: np.ndarray, faces: np.ndarray, markers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f,) int32 ids 1.. of the (marker, plane) classes of triangles, and the first triangle of each class.

    Two triangles share a class when they have the same marker and lie in one
    plane (unit normal and offset over the points' diagonal equal to 8 digits,
    the normal's largest component made positive).
    """
    t = points[faces]
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    k = np.abs(nrm).argmax(1)
    nrm *= np.sign(nrm[np.arange(len(nrm)), k])[:, None]
    diag = float(np.linalg.norm(np.ptp(points, axis=0))) or 1.0
    off = (nrm * t[:, 0]).sum(1) / diag
    key = np.column_stack([np.asarray(markers, np.float64), np.round(nrm, 8), np.round(off, 8)])
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return (inv.reshape(-1) + 1).astype(np.int32), first
