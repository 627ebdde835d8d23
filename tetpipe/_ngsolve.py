"""`TetMesh` -> ``ngsolve.Mesh``: an adapter at the edge (netgen and ngsolve import here only).

Netgen's mesh model: volume elements carry a domain index (1-based) with a
material name; surface elements carry a face-descriptor index, and each face
descriptor names a boundary condition and the domains on either side
(``domin``, ``domout``; 0 outside).  The conversion makes

* one domain per region attribute k, material ``"region<k>"`` (ascending k);
* one face descriptor per (marker k, domain inside, domain outside), all with
  the boundary name ``"marker<k>"``, so ``mesh.Boundaries("marker1")`` holds
  every face with marker 1, interfaces included;

points and elements go in as numpy arrays (``AddPoints``, ``AddElements``),
no Python loop over elements.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ._kernels.tets import TET_FACES
from .errors import MeshError

if TYPE_CHECKING:  # the adapter takes a TetMesh and never imports mesh.py (which defers to it)
    from .mesh import TetMesh

__all__ = ["to_ngsolve", "to_netgen"]


def _face_sides(mesh: TetMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each face: (first tet, second tet or -1, face oriented outward of the first tet).

    Only tet faces whose three vertices are all vertices of `faces` can match, a
    small share of the 4 m: those are renumbered over the face vertices and packed
    into one int64 key each, so one argsort of a short integer array does the work.
    """
    faces, tets = mesh.faces, mesh.tets
    on = np.zeros(mesh.n_points, bool)
    on[faces.reshape(-1)] = True
    cand_f, cand_t = [], []
    for i in range(4):
        f = tets[:, TET_FACES[i]]
        sel = np.flatnonzero(on[f[:, 0]] & on[f[:, 1]] & on[f[:, 2]])
        cand_f.append(f[sel])
        cand_t.append(sel)
    cf, ct = np.concatenate(cand_f), np.concatenate(cand_t)
    rid = np.cumsum(on) - 1  # face vertex -> 0..nb-1
    nb = np.int64(on.sum())

    dt = np.dtype([("a", np.int64), ("b", np.int64), ("c", np.int64)])

    def key(rows: np.ndarray) -> np.ndarray:
        s = np.sort(rid[rows], axis=1).astype(np.int64)
        if nb < 2_000_000:  # nb^3 < 2^63: one packed int64 per face
            return (s[:, 0] * nb + s[:, 1]) * nb + s[:, 2]
        return np.ascontiguousarray(s).view(dt).reshape(-1)  # pragma: no cover - beyond ~50M tets

    kc, kf = key(cf), key(faces)
    order = np.argsort(kc, kind="stable")
    ks = kc[order]
    pos = np.searchsorted(ks, kf)
    pos[pos == len(ks)] = 0
    if len(kf) and not np.all(ks[pos] == kf):
        bad = int((ks[pos] != kf).sum())
        raise MeshError(f"{bad} faces are not faces of any tet; see TetMesh.validate()")
    first = order[pos]
    nxt = np.minimum(pos + 1, len(ks) - 1)
    has2 = (nxt != pos) & (ks[nxt] == kf)
    second = np.where(has2, ct[order[nxt]], -1)
    return ct[first], second, cf[first]


def to_netgen(mesh: TetMesh) -> Any:
    """A ``netgen.meshing.Mesh`` (dim 3) with the materials and boundary names above."""
    try:
        import netgen.meshing as nm
    except ImportError:  # pragma: no cover - netgen comes with the ngsolve extra
        raise MeshError('to_ngsolve needs NGSolve: `pip install "tetpipe[ngsolve]"` (or `pip install ngsolve`)') from None
    ng = nm.Mesh(dim=3)
    ng.AddPoints(np.ascontiguousarray(mesh.points, dtype=np.float64))
    regions = mesh.regions
    dom = np.searchsorted(regions, mesh.tet_regions) + 1  # netgen domain index of each tet, 1-based
    for i, r in enumerate(regions.tolist(), start=1):
        ng.SetMaterial(i, f"region{r}")
        ng.AddElements(dim=3, index=i, data=np.ascontiguousarray(mesh.tets[dom == i], dtype=np.int32), base=0)
    if len(mesh.faces):
        t1, t2, oriented = _face_sides(mesh)
        din = dom[t1]
        dout = np.where(t2 >= 0, dom[np.maximum(t2, 0)], 0)
        combo = np.stack([mesh.face_markers.astype(np.int64), din, dout], axis=1)
        groups, inv = np.unique(combo, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        for j, (k, di, do) in enumerate(groups.tolist(), start=1):
            ng.Add(nm.FaceDescriptor(surfnr=j, domin=int(di), domout=int(do), bc=j))
            ng.SetBCName(j - 1, f"marker{k}")
            # netgen's surface elements are numbered so that their normal points out of domin
            ng.AddElements(dim=2, index=j, data=np.ascontiguousarray(oriented[inv == j - 1], dtype=np.int32), base=0)
    return ng


def to_ngsolve(mesh: TetMesh) -> Any:
    """An ``ngsolve.Mesh``: materials ``"region<k>"``, boundaries ``"marker<k>"``."""
    try:
        import ngsolve
    except ImportError:  # pragma: no cover - the ngsolve extra
        raise MeshError('to_ngsolve needs NGSolve: `pip install "tetpipe[ngsolve]"` (or `pip install ngsolve`)') from None
    return ngsolve.Mesh(to_netgen(mesh))
