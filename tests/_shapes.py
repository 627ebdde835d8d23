"""Hand-made PLCs for the spine tests (boxes, hollow boxes, two-region boxes)."""

from __future__ import annotations

import numpy as np

import tetpipe as tp

# outward-oriented quads of a box with corners numbered by bits (x, y, z)
BOX_QUADS = np.array(
    [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]], dtype=np.int64
)


def box_points(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    bits = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)
    return lo + bits * (hi - lo)


def box(lo=(0, 0, 0), hi=(1, 1, 1), marker=1) -> tp.PLC:
    return tp.PLC.from_triangles(box_points(lo, hi), BOX_QUADS, np.full(6, marker))


def nested_boxes(hole: bool, regions: bool, inner_max_volume=-1.0, outer_max_volume=-1.0) -> tp.PLC:
    """Outer box [0,4]^3 (marker 1) around inner box [1,3]^3 (marker 2)."""
    pts = np.vstack([box_points((0, 0, 0), (4, 4, 4)), box_points((1, 1, 1), (3, 3, 3))])
    quads = np.vstack([BOX_QUADS, BOX_QUADS + 8])
    markers = np.repeat([1, 2], 6)
    holes = [(2.0, 2.0, 2.0)] if hole else []
    regs = []
    if regions:
        regs = [(0.5, 0.5, 0.5, 1, outer_max_volume)]
        if not hole:
            regs.append((2.0, 2.0, 2.0, 2, inner_max_volume))
    return tp.PLC.from_triangles(pts, quads, markers, holes=holes, regions=regs)


def two_boxes(max_left: float, max_right: float) -> tp.PLC:
    """Two unit boxes side by side sharing the face x = 1 (one facet, marker 3)."""
    x = np.array([0.0, 1.0, 2.0])
    pts = np.array([[xi, y, z] for z in (0.0, 1.0) for y in (0.0, 1.0) for xi in x])

    def v(i, j, k):
        return k * 6 + j * 3 + i

    quads, marks = [], []
    for i, m in ((0, 1), (1, 2)):  # bottom, top, front, back of each box
        quads += [[v(i, 0, 0), v(i, 1, 0), v(i + 1, 1, 0), v(i + 1, 0, 0)], [v(i, 0, 1), v(i + 1, 0, 1), v(i + 1, 1, 1), v(i, 1, 1)]]
        quads += [[v(i, 0, 0), v(i + 1, 0, 0), v(i + 1, 0, 1), v(i, 0, 1)], [v(i, 1, 0), v(i, 1, 1), v(i + 1, 1, 1), v(i + 1, 1, 0)]]
        marks += [m] * 4
    quads += [[v(0, 0, 0), v(0, 0, 1), v(0, 1, 1), v(0, 1, 0)], [v(2, 0, 0), v(2, 1, 0), v(2, 1, 1), v(2, 0, 1)]]
    marks += [1, 2]
    quads.append([v(1, 0, 0), v(1, 1, 0), v(1, 1, 1), v(1, 0, 1)])
    marks.append(3)
    regs = [(0.5, 0.5, 0.5, 1, max_left), (1.5, 0.5, 0.5, 2, max_right)]
    return tp.PLC.from_triangles(pts, np.array(quads), np.array(marks), regions=regs)


def cube_sphere(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere triangulated as an equiangular cube sphere: (6 n^2 + 2, 3) points, outward triangles."""
    t = np.tan(np.linspace(-np.pi / 4, np.pi / 4, n + 1))
    u, v = (a.ravel() for a in np.meshgrid(t, t, indexing="ij"))
    blocks = []
    for ax in range(3):
        for s in (1.0, -1.0):
            p = np.empty((len(u), 3))
            p[:, ax] = s
            p[:, (ax + 1) % 3] = u
            p[:, (ax + 2) % 3] = s * v
            blocks.append(p)
    pts = np.concatenate(blocks)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = (idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel())
    tri = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    tri = np.concatenate([tri + k * len(u) for k in range(6)])
    uq, inv = np.unique(np.round(pts, 12), axis=0, return_inverse=True)  # merge the cube's edges
    tri = inv.reshape(-1)[tri]
    pts = uq / np.linalg.norm(uq, axis=1)[:, None]
    nrm = np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]])
    flip = np.einsum("ij,ij->i", nrm, pts[tri].mean(1)) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return pts, tri


def torus_surface(n: int = 48, m: int = 24, big: float = 1.0, small: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """A torus around z triangulated on an n x m grid: (n m, 3) points, outward triangles."""
    u = 2 * np.pi * np.arange(n) / n
    v = 2 * np.pi * np.arange(m) / m
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rad = big + small * np.cos(vv)
    pts = np.stack([rad * np.cos(uu), rad * np.sin(uu), small * np.sin(vv)], -1).reshape(-1, 3)
    i, j = np.arange(n)[:, None], np.arange(m)[None, :]
    a, b = i * m + j, (i + 1) % n * m + j
    c, d = (i + 1) % n * m + (j + 1) % m, i * m + (j + 1) % m
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return pts, tri


def enclosed_volume(points: np.ndarray, tris: np.ndarray) -> float:
    """Signed volume enclosed by an outward triangle surface (divergence theorem)."""
    p = points[tris]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)
