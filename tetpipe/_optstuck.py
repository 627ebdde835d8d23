"""What :func:`tetpipe.optimization.improve` need not try again: failed insertion targets, tets the boundary forces.

Two things keep ``improve`` from spending minutes on tets it cannot mend:

- :class:`InsertMemo` remembers the insertion targets that failed (by their four
  vertex ids) and the last time each vertex changed (moved, or one of its tets
  replaced).  A target that failed :data:`PATIENCE` times (its tries differ by
  their random trial points) is tried again only when a vertex of a tet sharing
  a vertex with it changed since: vertex insertion only looks at that
  neighbourhood (its face-neighbour cavities lie in it; a Bowyer-Watson cavity
  may reach further, which is the approximation made here), so with it unchanged
  the same cavities and qualities come back.
- :func:`forced` finds tets whose bad angle no change of the interior can mend:
  at an edge on the boundary (or on a region interface) where the region's tets
  around it fill a wedge narrower than the minimum dihedral target, every tet
  holding that edge has its dihedral angle there at most the wedge's, and the
  edge stays (the boundary triangles are kept); and tets on a kept boundary
  triangle whose corners are collinear are flat whatever else moves.  Such tets are no insertion
  targets, and ``improve`` stops when only they are left.
"""

from __future__ import annotations

import numpy as np

from ._optbuf import CHUNK
from .mesh import TET_FACES

__all__ = ["InsertMemo", "forced", "edge_dihedrals", "unforced_bad", "left_report"]

# local edges (i, j) of a tet and the two faces (opposite k, l) meeting at it
_E = np.array([[0, 1, 2, 3], [0, 2, 1, 3], [0, 3, 1, 2], [1, 2, 0, 3], [1, 3, 0, 2], [2, 3, 0, 1]])


#: failures of a target (its tries use different random trial points) before an unchanged neighbourhood skips it
PATIENCE = 2


class InsertMemo:
    """Failed insertion targets and per-vertex change stamps, in the point ids of one :func:`_rounds` call.

    Parameters
    ----------
    n : int
        Number of points (more may be added: :meth:`touch` grows the stamps).
    """

    def __init__(self, n: int) -> None:
        self.stamp = np.zeros(n, np.int64)  # when each vertex last changed
        self.clock = 1
        self.failed: dict[bytes, tuple[int, int]] = {}  # sorted vertex ids of a target -> (clock, failures)
        self.skipped = 0

    def touch(self, verts: np.ndarray) -> None:
        """Vertices `verts` (global ids) moved or had a tet replaced."""
        verts = np.asarray(verts, np.int64).reshape(-1)
        if len(verts) == 0:
            return
        top = int(verts.max()) + 1
        if top > len(self.stamp):
            self.stamp = np.r_[self.stamp, np.zeros(top - len(self.stamp), np.int64)]
        self.clock += 1
        self.stamp[verts] = self.clock

    def _keys(self, tets: np.ndarray) -> list[bytes]:
        return [r.tobytes() for r in np.sort(np.asarray(tets, np.int64), axis=1)]

    def unchanged(self, targets: np.ndarray, tets: np.ndarray, tets_global: np.ndarray, n_local: int) -> np.ndarray:
        """(t,) bool: targets (rows of `tets`) that failed before and whose neighbourhood has not changed since.

        `tets` (local ids below `n_local`, with every tet sharing a vertex with a
        target) and `tets_global` (the same tets in the memo's point ids) are the
        part insertion works on.
        """
        out = np.zeros(len(targets), bool)
        if not self.failed or len(targets) == 0:
            return out
        st = self.stamp
        g = tets_global
        tmax = np.where(g < len(st), st[np.minimum(g, len(st) - 1)], self.clock + 1).max(axis=1)
        vmax = np.zeros(n_local, np.int64)
        np.maximum.at(vmax, tets.reshape(-1), np.repeat(tmax, 4))
        near = vmax[tets[targets]].max(axis=1)  # last change among the tets sharing a vertex with the target
        for i, (k, c) in enumerate(zip(self._keys(g[targets]), near.tolist())):
            f = self.failed.get(k)
            out[i] = f is not None and f[1] >= PATIENCE and c <= f[0]
        self.skipped += int(out.sum())
        return out

    def fail(self, tets_global: np.ndarray) -> None:
        """These targets (rows of global vertex ids) were tried and nothing was inserted."""
        for k in self._keys(tets_global):
            self.failed[k] = (self.clock, self.failed.get(k, (0, 0))[1] + 1)


def edge_dihedrals(p: np.ndarray) -> np.ndarray:
    """(m, 6) dihedral angles (degrees) of tets with corners `p` (m, 4, 3) at their edges in :data:`_E` order."""
    out = np.empty((len(p), 6))
    for e, (i, j, k, h) in enumerate(_E):
        u = p[:, j] - p[:, i]
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
        a, b = p[:, k] - p[:, i], p[:, h] - p[:, i]
        a -= np.einsum("ij,ij->i", a, u)[:, None] * u
        b -= np.einsum("ij,ij->i", b, u)[:, None] * u
        c = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        out[:, e] = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    return out


def forced(
    points: np.ndarray,
    tets: np.ndarray,
    regions: np.ndarray,
    fixed: np.ndarray,
    cand: np.ndarray,
    lo: float,
    faces: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Which of the tets `cand` have an edge in a boundary wedge narrower than `lo` degrees, or a flat boundary face.

    A tet with a face among `faces` (the kept boundary and interface triangles)
    whose three corners are collinear (area below 1e-12 of its longest edge
    squared) is flat whatever its fourth corner: wedge 0.

    An edge whose ends are both `fixed` (on the boundary or an interface) is
    summed over: the dihedral angles at it of the tets of one region holding it
    add up to 360 degrees inside the region and to the wedge the region fills at
    a boundary edge.  A wedge below `lo` bounds the dihedral angle at that edge
    of every tet there, whatever the interior looks like (an edge with its two
    ends fixed that is not a boundary edge sums to 360 and is never counted; a
    non-manifold edge sums its wedges: counted too rarely, never wrongly).

    Returns
    -------
    mask : (c,) bool
        Forced tets among `cand`.
    wedge : (c,) float
        The narrowest wedge (degrees) at an edge of each (360 where none).
    """
    cand = np.asarray(cand, np.int64)
    wedge = np.full(len(cand), 360.0)
    if len(cand) == 0:
        return np.zeros(0, bool), wedge
    ct = tets[cand]
    ea, eb = ct[:, _E[:, 0]], ct[:, _E[:, 1]]
    both = fixed[ea] & fixed[eb]  # (c, 6)
    if both.any():
        wedge = _wedges(points, tets, regions, ct, regions[cand], both)
    if faces is not None and len(faces):
        wedge[_on_flat_face(points, ct, faces)] = 0.0
    return wedge < lo * (1.0 - 1e-9), wedge


def _wedges(
    points: np.ndarray, tets: np.ndarray, regions: np.ndarray, ct: np.ndarray, cregions: np.ndarray, both: np.ndarray
) -> np.ndarray:
    """(c,) narrowest region wedge at the edges `both` (c, 6) of the tets `ct` (360 where none)."""
    ea, eb = ct[:, _E[:, 0]], ct[:, _E[:, 1]]
    # the tets that may hold those edges: the ones sharing a vertex with a candidate
    vb = np.zeros(len(points), bool)
    vb[ct[both.any(axis=1)].reshape(-1)] = True
    near = np.flatnonzero(vb[tets].any(axis=1))
    nt = tets[near]
    a, b = np.minimum(nt[:, _E[:, 0]], nt[:, _E[:, 1]]), np.maximum(nt[:, _E[:, 0]], nt[:, _E[:, 1]])
    n = np.int64(len(points))
    nreg = regions[near].astype(np.int64)
    rk, rinv = np.unique(nreg, return_inverse=True)
    key = (a.astype(np.int64) * n + b) * len(rk) + rinv.reshape(-1)[:, None]  # (k, 6): edge and region
    ang = edge_dihedrals(points[nt])
    uk, inv = np.unique(key.reshape(-1), return_inverse=True)
    tot = np.bincount(inv.reshape(-1), weights=ang.reshape(-1), minlength=len(uk))
    ca, cb = np.minimum(ea, eb).astype(np.int64), np.maximum(ea, eb).astype(np.int64)
    creg = np.searchsorted(rk, cregions.astype(np.int64))
    ckey = (ca * n + cb) * len(rk) + creg[:, None]
    pos = np.clip(np.searchsorted(uk, ckey), 0, len(uk) - 1)
    w = np.where(both & (uk[pos] == ckey), tot[pos], 360.0)
    return w.min(axis=1)


def _on_flat_face(points: np.ndarray, ct: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(c,) bool: tets `ct` with a face that is a collinear triangle of `faces`."""
    flat = []
    for s in range(0, len(faces), CHUNK):  # in chunks: the faces of a big mesh's boundary are many
        f = faces[s : s + CHUNK]
        p = points[f]
        area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        el = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2).max(axis=1)
        flat.append(f[area <= 1e-12 * el * el])
    flat = np.sort(np.concatenate(flat), axis=1).astype(np.int64)
    if len(flat) == 0:
        return np.zeros(len(ct), bool)
    n = np.int64(len(points))
    fk = np.unique((flat[:, 0] * n + flat[:, 1]) * n + flat[:, 2])
    tf = np.sort(ct[:, TET_FACES], axis=2).astype(np.int64)
    tk = (tf[..., 0] * n + tf[..., 1]) * n + tf[..., 2]
    return np.isin(tk, fk).any(axis=1)


def _fixed_points(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fixed = np.zeros(len(points), bool)
    fixed[faces.reshape(-1)] = True
    return fixed


def unforced_bad(
    points: np.ndarray, tets: np.ndarray, regions: np.ndarray, faces: np.ndarray, q: np.ndarray, lo: float
) -> np.ndarray:
    """(m,) bool: tets below target (``q < 1``) that no boundary wedge forces there (:func:`forced`)."""
    bad = np.flatnonzero(q < 1.0)
    fz, _ = forced(points, tets, regions, _fixed_points(points, faces), bad, lo, faces)
    out = np.zeros(len(q), bool)
    out[bad[~fz]] = True
    return out


def left_report(
    points: np.ndarray, tets: np.ndarray, regions: np.ndarray, faces: np.ndarray, q: np.ndarray, lo: float
) -> dict:
    """What :func:`tetpipe.optimization.improve` reports of the tets left below target (``q < 1``).

    How many, how many with all corners on the boundary, their worst angles, how
    many :func:`forced` and theirs, the narrowest forcing wedge.
    """
    bad = np.flatnonzero(q < 1.0)
    fixed = _fixed_points(points, faces)
    fz, wedge = forced(points, tets, regions, fixed, bad, lo, faces)
    ang = edge_dihedrals(points[tets[bad]])
    corners = fixed[tets[bad]].all(axis=1)

    def worst(sel: np.ndarray) -> list[float]:
        return [float(ang[sel].min()), float(ang[sel].max())] if np.any(sel) else []

    return {
        "left": len(bad),
        "left_all_corners_on_boundary": int(corners.sum()),
        "left_worst": worst(np.ones(len(bad), bool)),
        "forced": int(fz.sum()),
        "forced_worst": worst(fz),
        "forced_narrowest_wedge": float(wedge[fz].min()) if np.any(fz) else None,
    }
