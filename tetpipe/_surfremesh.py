"""Curved parts of a surface remeshed by MMG's surface remesher (``mmgs``) within a Hausdorff bound.

Used by :func:`tetpipe._facetmesh.remesh_planes` (``apply(hausdorff=h)`` with ``h > 0``).

* A *curved patch* is a connected set of small groups (a group of at most
  :data:`MAX_GROUP_TRIANGLES` triangles that is one plane: a triangle or a quad of a
  tessellated curved surface) of one marker, joined across *smooth* edges: manifold edges
  between two groups whose oriented normals differ by less than :data:`SHARP_DEG`.  A
  larger plane is never in a patch (its geometry stays exact).
* In a patch, each triangle with a corner outside the interval and :data:`RINGS` rings
  around it form the *pieces* (:func:`local_pieces`); the rest of the patch stays exactly.
* Each piece is handed to mmgs as an open surface whose *required* edges are its outline,
  every sharp or non-manifold edge inside it, and whose required vertices are theirs; mmgs
  keeps those and remeshes the rest (no ridge detection: the feature edges are the required
  ones), once with each of the options of :func:`_attempts` (each that inserts points also
  with a gentler size gradation, :data:`GRADATION`).
* Each result with corners still outside the interval is also polished
  (:func:`tetpipe._surfpolish.polish`: flips, and free points moved along the input), and so
  is the input piece itself: more candidates, measured like mmgs's.
* Of the accepted results, the one with the fewest triangles among those whose corners outside
  the interval are at most :data:`NEAR_BEST` x the fewest is kept.
* A result is accepted only if every required edge is back with its exact end points,
  the piece is wound as before, fewer corners are outside the interval than before, and
  the distance between the two surfaces measured both ways
  (:class:`tetpipe._kernels.locate.TriangleLocator`, the exact point-triangle distance, at
  every vertex and 15 barycentric samples per triangle) is at most :data:`SAFETY` x `h`
  (if mmgs's smooth surface is too far, its new points are put on the input and measured
  again); else the piece keeps its old triangles (the caller then flips edges within `h`
  there, the previous behaviour), with the reason in the log.
* mmgs is C code in the process: it runs through the one process runner
  (:func:`tetpipe.backends._isolate.call`), so a crash costs the pieces of that call only
  (they are then retried one by one).
"""

from __future__ import annotations

import importlib.util
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ._kernels.locate import TriangleLocator
from ._surfpolish import corner_angles_of, polish
from ._typing import FloatArray, IntArray

__all__ = ["available", "curved_patches", "local_pieces", "remesh_patches", "corner_angles_of", "PatchOutcome"]

#: normals of two neighbouring groups farther apart than this (degrees): a feature edge
SHARP_DEG = 45.0
#: largest group (triangles) counted as a piece of a curved surface (a triangle or a quad)
MAX_GROUP_TRIANGLES = 2
#: rings of triangles (by shared vertex) around each bad one that mmgs may change with it
RINGS = 2
#: mmgs ``hausd`` of the curvature-sized attempts, as fractions of the bound
HAUSD_STEPS = (0.7, 0.5, 0.1)
#: an accepted result with at most this many times the fewest corners outside the interval
#: is as good: the one with the fewest triangles among those is kept
NEAR_BEST = 1.1
#: mmgs's ``hmin`` relative to the median of the triangles' shortest edges, ``hmax`` to that of
#: their longest (no finer, nor much coarser, than the input: the aim is the angles)
H_RANGE = (0.3, 3.0)
#: smallest mmgs ``hausd``, relative to the median shortest edge: below it mmgs refines without
#: end (``hmin`` does not hold it: 1.6 M triangles from 1600 at 2e-5); a bound below what
#: this reaches is then met only by putting the points back on the input, or not at all
HAUSD_FLOOR = 0.02
#: accepted when the sampled distance is at most this fraction of the bound (the samples see
#: the distance between them, not its supremum: margin for the rest)
SAFETY = 0.9
#: relative to the patch's diagonal: an output point this close to an input point is that point
SNAP = 1e-10
#: seconds the isolated mmgs child may take for all patches
TIMEOUT = 600.0
#: mmgs's ``hgrad`` and ``hgradreq`` of the second set of attempts (mmgs's defaults 1.3, 2.3)
GRADATION = 1.1


def available() -> bool:
    """True when :mod:`mmgpy` can be imported."""
    return importlib.util.find_spec("mmgpy") is not None


def _edge_table(tris: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Sorted edges (e, 2), the edge of each triangle side (t, 3) and the uses per edge."""
    sides = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key, inv, cnt = np.unique(sides, axis=0, return_inverse=True, return_counts=True)
    return key, inv.reshape(-1, 3), cnt


def _manifold_pairs(tris: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Sorted edges (e, 2), and for every edge two triangles share: its edge id and the (m, 2) pair."""
    key, tedge, cnt = _edge_table(tris)
    owner = np.repeat(np.arange(len(tris)), 3)
    e = tedge.reshape(-1)
    two = cnt[e] == 2
    o = np.argsort(e[two], kind="stable")
    return key, e[two][o][::2], owner[two][o].reshape(-1, 2)


def curved_patches(pts: FloatArray, tris: IntArray, label: IntArray, marker: IntArray) -> IntArray:
    """Patch id per group (-1: not in a curved patch) for triangles `tris` grouped by `label`.

    A group is a candidate when it has at most :data:`MAX_GROUP_TRIANGLES` triangles; two
    candidates of one marker are joined across a manifold edge whose two triangles' normals
    (made consistent across the edge) are less than :data:`SHARP_DEG` apart.  A patch of a
    single group is dropped (nothing to remesh but a plane).
    """
    ng = int(label.max()) + 1 if len(label) else 0
    size = np.bincount(label, minlength=ng)
    cand = size[label] <= MAX_GROUP_TRIANGLES
    key, pair_edge, pair = _manifold_pairs(tris)
    t1, t2 = pair[:, 0], pair[:, 1]
    ok = cand[t1] & cand[t2] & (label[t1] != label[t2]) & (marker[t1] == marker[t2])
    t1, t2 = t1[ok], t2[ok]
    cr = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    nrm = cr / np.maximum(np.linalg.norm(cr, axis=1), 1e-300)[:, None]
    # same winding across the edge: it is traversed in opposite directions by the two triangles
    ek = key[pair_edge][ok]
    same = _direction(tris[t1], ek) == _direction(tris[t2], ek)
    cosang = np.einsum("ij,ij->i", nrm[t1], nrm[t2]) * np.where(same, -1.0, 1.0)
    smooth = cosang > np.cos(np.radians(SHARP_DEG))
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g1, g2 = label[t1[smooth]], label[t2[smooth]]
    graph = coo_matrix((np.ones(len(g1)), (g1, g2)), shape=(ng, ng))
    _, comp = connected_components(graph, directed=False)
    gc = np.bincount(comp, minlength=comp.max() + 1 if len(comp) else 0)
    is_cand = size <= MAX_GROUP_TRIANGLES
    keep = is_cand & (gc[comp] > 1) & (size > 0)
    out = np.full(ng, -1, np.int64)
    _, out[keep] = np.unique(comp[keep], return_inverse=True)
    return out


def local_pieces(pts: FloatArray, tris: IntArray, min_angle: float, max_angle: float) -> list[IntArray]:
    """The parts of a patch that mmgs is given: each triangle with a corner outside the
    interval and :data:`RINGS` rings of triangles around it (sharing a vertex), split into
    edge-connected pieces (ids into `tris`).  The rest of the patch stays exactly."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    a = corner_angles_of(pts, tris)
    sel = ((a < min_angle) | (a > max_angle)).any(axis=1)
    if not sel.any():
        return []
    nv = int(tris.max()) + 1
    vt = coo_matrix(
        (np.ones(3 * len(tris)), (tris.reshape(-1), np.repeat(np.arange(len(tris)), 3))), shape=(nv, len(tris))
    ).tocsr()
    for _ in range(RINGS):
        hot = np.zeros(nv, bool)
        hot[tris[sel].reshape(-1)] = True
        sel = sel | (vt[hot].sum(axis=0).A1 > 0)
    ids = np.flatnonzero(sel)
    sub = tris[ids]
    _, _, pair = _manifold_pairs(sub)
    g = coo_matrix((np.ones(len(pair)), (pair[:, 0], pair[:, 1])), shape=(len(sub), len(sub)))
    _, comp = connected_components(g, directed=False)
    return [ids[comp == c] for c in range(int(comp.max()) + 1)]


def _direction(tri: IntArray, edge: IntArray) -> np.ndarray:
    """+1 where triangle rows run from edge[:, 0] to edge[:, 1], else -1."""
    a, b = edge[:, 0][:, None], edge[:, 1][:, None]
    nxt = np.roll(tri, -1, axis=1)
    fwd = ((tri == a) & (nxt == b)).any(axis=1)
    return np.where(fwd, 1, -1)


def _orient(tris: IntArray, free: np.ndarray) -> IntArray | None:
    """Triangles re-wound so that each edge with ``free`` set is traversed both ways, each
    connected part the way most of its triangles already turn (one odd facet of the input must
    not turn a whole piece against its neighbours); None if not orientable that way."""
    key, tedge, cnt = _edge_table(tris)
    owners: dict[int, list[int]] = {}
    for t, row in enumerate(tedge.tolist()):
        for e in row:
            if free[e]:
                owners.setdefault(e, []).append(t)
    tris = tris.copy()
    flip = np.zeros(len(tris), np.int8)  # 0 unseen, 1 kept, -1 flipped
    part = np.full(len(tris), -1)
    for s in range(len(tris)):
        if flip[s]:
            continue
        flip[s] = 1
        q = deque([s])
        while q:
            t = q.popleft()
            part[t] = s
            row = tris[t] if flip[t] == 1 else tris[t][::-1]
            for e in tedge[t].tolist():
                for u in owners.get(e, ()):
                    if u == t:
                        continue
                    a, b = key[e]
                    d_t = _direction(row[None], key[e][None])[0]
                    if flip[u] == 0:
                        d_u = _direction(tris[u][None], np.array([[a, b]]))[0]
                        flip[u] = 1 if d_u != d_t else -1
                        q.append(u)
                    else:
                        ru = tris[u] if flip[u] == 1 else tris[u][::-1]
                        if _direction(ru[None], np.array([[a, b]]))[0] == d_t:
                            return None
    votes = np.bincount(np.unique(part, return_inverse=True)[1], weights=flip.astype(float))
    flip = flip * np.where(votes < 0, -1, 1)[np.unique(part, return_inverse=True)[1]]
    tris[flip < 0] = tris[flip < 0][:, ::-1]
    return tris


class PatchOutcome:
    """One patch: its new triangles (global ids; new points appended) or why it was kept."""

    def __init__(self, reason: str = "") -> None:
        self.reason = reason  #: empty when accepted
        self.tris: IntArray = np.zeros((0, 3), np.int64)  #: new triangles (global ids)
        self.points: FloatArray = np.zeros((0, 3))  #: new points, ids from the caller's offset
        self.distance = (0.0, 0.0)  #: measured (new -> old, old -> new)
        self.hausd = 0.0  #: mmgs's hausd that passed
        self.out_before = 0  #: corners outside the interval before
        self.out_after = 0
        self.volume = 0.0  #: signed volume between the two surfaces (one winding)
        self.area = 0.0  #: the patch's area before
        self.forced = 0  #: corners left outside that the input forces (a wedge below the interval)


def remesh_patches(
    pts: FloatArray,
    patches: list[IntArray],
    bound: float,
    min_angle: float,
    max_angle: float,
    min_edge: float,
    offset: int,
) -> list[PatchOutcome]:
    """Remesh each patch (triangles with global point ids into `pts`) with mmgs within `bound`.

    New points of accepted patches get ids from `offset` on, in patch order.  A patch that
    cannot be oriented, that mmgs fails on (or crashes on: each patch is then retried alone),
    or whose result fails a check keeps its triangles (``reason`` says why).
    """
    from .backends import _isolate
    from .errors import BackendError

    outs = [PatchOutcome() for _ in patches]
    prepared: list[tuple[int, IntArray, FloatArray, IntArray, IntArray]] = []
    for i, tri in enumerate(patches):
        key, tedge, cnt = _edge_table(tri)
        # required: the outline and non-manifold edges; sharp edges inside the patch too
        free = cnt == 2
        cr = np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]])
        outs[i].area = float(np.linalg.norm(cr, axis=1).sum() / 2)
        ot = _orient(tri, free)
        if ot is None:
            outs[i].reason = "not orientable"
            continue
        nrm = np.cross(pts[ot[:, 1]] - pts[ot[:, 0]], pts[ot[:, 2]] - pts[ot[:, 0]])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
        owner = np.full((len(key), 2), -1)
        for t, row in enumerate(tedge.tolist()):
            for e in row:
                owner[e, 0 if owner[e, 0] < 0 else 1] = t
        both = free & (owner[:, 1] >= 0)
        c = np.einsum("ij,ij->i", nrm[owner[both, 0]], nrm[owner[both, 1]])
        sharp = np.zeros(len(key), bool)
        sharp[np.flatnonzero(both)[c < np.cos(np.radians(SHARP_DEG))]] = True
        req = ~free | sharp
        verts, loc = np.unique(ot, return_inverse=True)
        loc = loc.reshape(-1, 3)
        redges = np.searchsorted(verts, key[req])
        prepared.append((i, verts, pts[verts], loc, redges))
    if not prepared:
        return outs
    opts = dict(bound=bound, min_angle=min_angle, max_angle=max_angle, hmin=min_edge)

    def run(batch: list[tuple[int, IntArray, FloatArray, IntArray, IntArray]]) -> list[dict[str, Any]]:
        arrays: dict[str, np.ndarray] = {}
        for k, (_, _, p, t, e) in enumerate(batch):
            arrays[f"p{k}"], arrays[f"t{k}"], arrays[f"e{k}"] = p, t.astype(np.int32), e.astype(np.int32)
        got, info = _isolate.call(
            f"{__name__}:_kernel", arrays, dict(opts, n=len(batch)), backend="mmgs", timeout=TIMEOUT
        )
        res = []
        for k in range(len(batch)):
            r = dict(info["patches"][k])
            r["q"], r["u"], r["old_id"] = got.get(f"q{k}"), got.get(f"u{k}"), got.get(f"o{k}")
            res.append(r)
        return res

    try:
        results = run(prepared)
    except BackendError as exc:  # a crash (or timeout) in the child: each patch alone
        first = (str(exc).splitlines() or [""])[0]
        results = []
        for item in prepared:
            try:
                results.extend(run([item]))
            except BackendError as exc1:
                results.append({"reason": f"mmgs failed: {(str(exc1).splitlines() or [first])[0][:80]}"})
    nxt = offset
    for (i, verts, _p, _, _), r in zip(prepared, results):
        o = outs[i]
        o.out_before = int(r.get("out_before", 0))
        if r.get("reason"):
            o.reason = r["reason"]
            continue
        q, u = np.asarray(r["q"], np.float64), np.asarray(r["u"], np.int64)
        old = np.asarray(r["old_id"], np.int64)  # per new vertex: local input id or -1
        gid = np.where(old >= 0, verts[np.maximum(old, 0)], -1)
        fresh = old < 0
        gid[fresh] = nxt + np.arange(int(fresh.sum()))
        nxt += int(fresh.sum())
        o.points, o.tris = q[fresh], gid[u]
        o.distance = (float(r["d_new_old"]), float(r["d_old_new"]))
        o.hausd, o.out_after, o.volume = float(r["hausd"]), int(r["out_after"]), float(r["volume"])
        o.forced = int(r["forced"])
    return outs


def _samples(p: FloatArray, t: IntArray) -> FloatArray:
    """Vertices and 15 barycentric points per triangle (a 4 x 4 grid of its barycentric simplex)."""
    w = np.array([[i, j, 4 - i - j] for i in range(5) for j in range(5 - i)], float) / 4.0
    return np.concatenate([p, np.einsum("sk,tkj->tsj", w, p[t]).reshape(-1, 3)])


def _kernel(arrays: dict[str, np.ndarray], options: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Child side: mmgs on each patch (`p{k}` points, `t{k}` oriented triangles, `e{k}` required
    edges, local ids), checked; `q{k}`, `u{k}` back for the accepted ones."""
    import mmgpy

    out: dict[str, np.ndarray] = {}
    info: list[dict[str, Any]] = []
    for k in range(int(options["n"])):
        p, t, e = arrays[f"p{k}"], arrays[f"t{k}"].astype(np.int64), arrays[f"e{k}"].astype(np.int64)
        r = _one_patch(mmgpy, p, t, e, options)
        if "q" in r:
            out[f"q{k}"], out[f"u{k}"], out[f"o{k}"] = r.pop("q"), r.pop("u"), r.pop("old_id")
        info.append(r)
    return out, {"patches": info}


def _one_patch(mmgpy: Any, p: FloatArray, t: IntArray, e: IntArray, o: dict[str, Any]) -> dict[str, Any]:
    """mmgs on one piece with each of :func:`_attempts`' options; the result kept is the one
    with the fewest triangles among the accepted ones (:func:`_assess`) whose corners outside
    the interval are at most :data:`NEAR_BEST` x the fewest any accepted one reaches.  The
    distance (the costly part) is measured in order of corners outside, then of size, only
    where it can change the choice."""
    lo, hi, bound = float(o["min_angle"]), float(o["max_angle"]), float(o["bound"])
    a0 = corner_angles_of(p, t)
    out_before = int(((a0 < lo) | (a0 > hi)).sum())
    r: dict[str, Any] = {"out_before": out_before}
    if out_before == 0:
        r["reason"] = "no corner outside the interval"
        return r
    # mmgs scales the mesh into the unit box and back: kept points come back to round-off
    tol = SNAP * float(np.linalg.norm(np.ptp(p, axis=0)))
    req_v = np.unique(e)
    el = np.linalg.norm(p[t] - p[np.roll(t, 1, axis=1)], axis=2)
    short, long, med = float(np.median(el.min(axis=1))), float(np.median(el.max(axis=1))), float(np.median(el))
    reason = ""
    cands: list[tuple[int, int, int, FloatArray, IntArray, IntArray, float]] = []  # out, tris, order, q, u, old, hausd
    loc_old = TriangleLocator(p, t)

    def outside(q: FloatArray, u: IntArray) -> int:
        a = corner_angles_of(q, u)
        return int(((a < lo) | (a > hi)).sum())

    def add_polished(
        q: FloatArray, u: IntArray, old: IntArray, req: np.ndarray, fixed_e: IntArray, hausd: float, beat: int
    ) -> None:
        """`q`, `u` polished (:func:`tetpipe._surfpolish.polish`): one more candidate if it has
        fewer than `beat` corners outside."""
        q2, u2, old2 = polish(q, u, old, fixed_e, req, loc_old, lo, hi, bound)
        n2 = outside(q2, u2)
        if n2 < beat and not _check(t, e, q2, u2, old2):
            cands.append((n2, len(u2), len(cands), q2, u2, old2, hausd))

    for opts in _attempts(bound, short, long, med, float(o["hmin"])):
        m = mmgpy.MmgMeshS()
        m.set_mesh_size(vertices=len(p), triangles=len(t), edges=len(e))
        m.set_vertices(np.ascontiguousarray(p, np.float64), np.zeros(len(p), np.int64))
        m.set_triangles(np.ascontiguousarray(t, np.int32), np.ones(len(t), np.int64))
        m.set_edges(np.ascontiguousarray(e, np.int32), np.ones(len(e), np.int64))
        m.set_required_edges(np.arange(len(e), dtype=np.int32))
        m.set_required_vertices(req_v.astype(np.int32))
        try:
            st = m.remesh(verbose=-1, angle=0, **opts)
        except Exception as exc:  # mmgs reports failure by exception
            reason = reason or f"mmgs: {type(exc).__name__}: {str(exc)[:60]}"
            continue
        if isinstance(st, dict) and st.get("return_code", 0) not in (0, None):
            reason = reason or f"mmgs returned {st.get('return_code')}"
            continue
        q = np.asarray(m.get_vertices(), np.float64)
        u = np.asarray(m.get_triangles(), np.int64)
        old = _snap(q, p, tol)
        q[old >= 0] = p[old[old >= 0]]  # exactly the input's points
        bad = _check(t, e, q, u, old)
        if bad:
            reason = reason or bad
            continue
        n_out = outside(q, u)
        if n_out >= out_before:
            reason = reason or f"no gain ({out_before} -> {n_out} corners outside)"
            continue
        cands.append((n_out, len(u), len(cands), q, u, old, float(opts["hausd"])))
        if n_out:  # the same result polished
            at = np.full(len(p), -1)
            at[old[old >= 0]] = np.flatnonzero(old >= 0)
            req = np.zeros(len(q), bool)
            req[at[req_v]] = True
            add_polished(q, u, old, req, np.sort(at[e], axis=1), float(opts["hausd"]), n_out)
    # the input itself polished (no mmgs): where mmgs's surface is too far from a coarse input
    add_polished(p, t, np.arange(len(p)), np.isin(np.arange(len(p)), req_v), e, 0.0, out_before)
    if not cands:
        r["reason"] = reason or "no attempt"
        return r
    s_old = _samples(p, t)
    v_old = _volume(p, t)

    def accept(c: tuple[int, int, int, FloatArray, IntArray, IntArray, float]) -> tuple[str, dict[str, Any] | None]:
        _, _, _, q, u, old, hausd = c
        why, got = _assess(q, u, loc_old, p, s_old, lo, hi, out_before, bound)
        if why.startswith("moved"):
            # mmgs follows the smooth surface through the input's normals, which bulges from
            # the input's facets by their sagitta: the new points put on the input instead
            qp = _project(q, u, old, loc_old)
            if qp is None:
                return why + "; projected onto the input: a triangle folds", None
            why2, got = _assess(qp, u, loc_old, p, s_old, lo, hi, out_before, bound)
            if why2:
                return why + "; projected onto the input: " + why2, None
            q = qp
        elif why:
            return why, None
        assert got is not None
        a1, bad1, out_after, d_no, d_on = got
        return "", dict(
            q=q,
            u=u,
            old_id=old,
            d_new_old=d_no,
            d_old_new=d_on,
            hausd=hausd,
            out_after=out_after,
            volume=_volume(q, u) - v_old,
            forced=_forced(t, a0, old[u], a1, bad1, lo),
        )

    whys: list[str] = []

    def measured(i: int) -> dict[str, Any] | None:
        why, got = accept(cands[i])
        whys.append(why)
        return got

    best = _choose([(c[0], c[1]) for c in cands], measured)
    reason = whys[0] if whys and whys[0] else reason  # that of the one with the fewest corners outside
    if best is None:
        r["reason"] = reason
        return r
    r.update(best)
    return r


def _choose(keys: list[tuple[int, int]], measured: Callable[[int], dict[str, Any] | None]) -> dict[str, Any] | None:
    """The result kept among candidates with `keys` (corners outside the interval, triangles):
    ``measured(i)`` is candidate i's accepted result (with its ``out_after``) or None.  In order
    of corners outside (then size) the first accepted one is the best; then the smaller ones
    with at most :data:`NEAR_BEST` x its corners outside are measured, smallest first, and
    the first accepted one wins (none with more, when the best has none outside: the
    interval comes before the size).  Nothing else is measured."""
    order = sorted(range(len(keys)), key=lambda i: (keys[i][0], keys[i][1], i))
    for n, i in enumerate(order):
        got = measured(i)
        if got is None:
            continue
        limit = NEAR_BEST * got["out_after"]
        for j in sorted(
            (j for j in order[n + 1 :] if keys[j][0] <= limit and keys[j][1] < keys[i][1]),
            key=lambda j: (keys[j][1], j),
        ):
            smaller = measured(j)
            if smaller is not None and smaller["out_after"] <= limit:
                return smaller
        return got
    return None


def _snap(q: FloatArray, p: FloatArray, tol: float) -> IntArray:
    """Per point of `q`: the nearest point of `p` within `tol`, or -1.  Candidates by their
    projection on a fixed skew direction (sorted, a window of 2 `tol`), then the distance;
    numpy only, so that the child does not import scipy (seconds per start)."""
    d = np.array([1.0, 2.0**0.5, 3.0**0.5]) / 6.0**0.5
    s = p @ d
    order = np.argsort(s, kind="stable")
    ss = s[order]
    sq = q @ d
    lo = np.searchsorted(ss, sq - tol, "left")
    hi = np.searchsorted(ss, sq + tol, "right")
    best = np.full(len(q), -1, np.int64)
    best_d = np.full(len(q), np.inf)
    for j in range(int((hi - lo).max()) if len(q) and len(p) else 0):
        live = lo + j < hi
        c = order[np.minimum(lo + j, len(p) - 1)]
        dist = np.linalg.norm(q - p[c], axis=1)
        take = live & (dist <= tol) & (dist < best_d)
        best[take], best_d[take] = c[take], dist[take]
    return best


def _volume(p: FloatArray, t: IntArray) -> float:
    """Signed volume under triangles t (one winding): the divergence theorem's sum."""
    return float(np.einsum("ij,ij->i", p[t[:, 0]], np.cross(p[t[:, 1]], p[t[:, 2]])).sum() / 6.0)


def _attempts(bound: float, short: float, long: float, med: float, hmin: float) -> list[dict[str, float]]:
    """mmgs's options, each tried (the choice: :func:`_one_patch`): swaps and moves only; sizes
    near the input's (``hmin`` 0.5 x its median edge, ``hmax`` 2 x, with a loose then a tight
    ``hausd``; ``hmax`` 1 x with the tight one); then curvature sizing (``hausd``
    :data:`HAUSD_STEPS` x the bound, sizes in :data:`H_RANGE`).  Every ``hausd`` is at least
    :data:`HAUSD_FLOOR` x the median shortest edge.  A loose ``hausd`` lets mmgs move farther
    than the bound; the measured distance decides."""
    near = dict(hmin=max(hmin, 0.5 * med), hmax=2.0 * med)
    floor = HAUSD_FLOOR * short
    out: list[dict[str, float]] = [
        dict(noinsert=1, hausd=max(bound, floor)),
        dict(near, hausd=max(4.0 * bound, floor)),
    ]
    if bound > floor:
        out += [dict(near, hausd=bound), dict(near, hmax=1.0 * med, hausd=bound)]
    sized = dict(hmin=max(hmin, H_RANGE[0] * short), hmax=H_RANGE[1] * long)
    for step in HAUSD_STEPS:
        hausd = max(step * bound, floor)
        if all(o.get("hausd") != hausd or "noinsert" in o or o.get("hmin") != sized["hmin"] for o in out):
            out.append(dict(sized, hausd=hausd))
    # each that inserts points again with a gentler size gradation, from the required edges
    # too (their sides are kept, so sizes must grow from them slowly for the angles next to them)
    return out + [dict(o, hgrad=GRADATION, hgradreq=GRADATION) for o in out if "noinsert" not in o]


def _assess(
    q: FloatArray,
    u: IntArray,
    loc_old: TriangleLocator,
    p_old: FloatArray,
    s_old: FloatArray,
    lo: float,
    hi: float,
    out_before: int,
    bound: float,
) -> tuple[str, tuple[FloatArray, np.ndarray, int, float, float] | None]:
    """('', (angles, outside, count, new -> old, old -> new)) if the result gains and stays
    within :data:`SAFETY` x `bound` (sampled both ways), else (why, None)."""
    a1 = corner_angles_of(q, u)
    bad1 = (a1 < lo) | (a1 > hi)
    out_after = int(bad1.sum())
    if out_after >= out_before:
        return f"no gain ({out_before} -> {out_after} corners outside)", None
    loc_new = TriangleLocator(q, u)
    # the vertices first: a cheap reject (they are among the samples)
    d_no, d_on = float(loc_old.query(q)[0].max()), float(loc_new.query(p_old)[0].max())
    if max(d_no, d_on) <= SAFETY * bound:
        d_no = float(loc_old.query(_samples(q, u))[0].max())
        d_on = float(loc_new.query(s_old)[0].max())
    if max(d_no, d_on) > SAFETY * bound:
        return f"moved {max(d_no, d_on):.3g} > {SAFETY * bound:.3g}", None
    return "", (a1, bad1, out_after, d_no, d_on)


def _project(q: FloatArray, u: IntArray, old: IntArray, loc_old: TriangleLocator) -> FloatArray | None:
    """The new points of `q` moved to their closest points on the input; None if a triangle
    turns over."""
    n0 = np.cross(q[u[:, 1]] - q[u[:, 0]], q[u[:, 2]] - q[u[:, 0]])
    fresh = old < 0
    q = q.copy()
    if fresh.any():
        q[fresh] = loc_old.query(q[fresh])[2]
    n1 = np.cross(q[u[:, 1]] - q[u[:, 0]], q[u[:, 2]] - q[u[:, 0]])
    if np.any(np.einsum("ij,ij->i", n0, n1) <= 0):
        return None
    return q


def _forced(t: IntArray, a0: FloatArray, uo: IntArray, a1: FloatArray, bad1: np.ndarray, lo: float) -> int:
    """Corners left outside the interval that the input forces: at an outline vertex whose
    wedge (the patch's angle sum there) is itself below `lo`."""
    k, _, c = _edge_table(t)
    outline = np.unique(k[c == 1])
    wedge = np.bincount(t.reshape(-1), a0.reshape(-1), minlength=int(t.max()) + 1)
    small = np.zeros(len(wedge), bool)
    small[outline] = wedge[outline] < lo
    v = uo.reshape(-1)
    hit = (v >= 0) & small[np.maximum(v, 0)]
    return int((bad1.reshape(-1) & hit & (a1.reshape(-1) < lo)).sum())


def _check(t: IntArray, e: IntArray, q: FloatArray, u: IntArray, old: IntArray) -> str:
    """Why the result `q`, `u` (with `old`: input id of each new vertex or -1) is not acceptable
    for the input `t` with required edges `e`, or ''."""
    if len(u) == 0:
        return "mmgs returned no triangle"
    if np.unique(old[old >= 0]).size != int((old >= 0).sum()):
        return "two output points at one input point"
    req = {(int(a), int(b)) for a, b in e}
    have = {int(x) for x in old[old >= 0]}
    if not {x for ed in req for x in ed} <= have:
        return "a required vertex moved or vanished"
    uo = old[u]  # output triangles in input ids (-1: new point)
    k, _, cnt = _edge_table(u)
    ko = old[k]
    outline = {(min(a, b), max(a, b)) for (a, b) in ko[cnt == 1].tolist()}
    tk, _, tc = _edge_table(t)
    in_outline = {(int(a), int(b)) for a, b in tk[tc == 1]}
    if outline != in_outline:
        return "the outline changed"
    # every required edge is an edge of the output, run in the same direction by a triangle
    kept = {(min(a, b), max(a, b)) for (a, b) in ko.tolist() if a >= 0 and b >= 0}
    if not {(min(a, b), max(a, b)) for a, b in req} <= kept:
        return "a required edge is missing"
    dirs_in = set(map(tuple, np.stack([t, np.roll(t, -1, axis=1)], -1).reshape(-1, 2).tolist()))
    dirs_out = set(map(tuple, np.stack([uo, np.roll(uo, -1, axis=1)], -1).reshape(-1, 2).tolist()))
    for a, b in in_outline:
        fwd_in, fwd_out = (a, b) in dirs_in, (a, b) in dirs_out
        if fwd_in != fwd_out:
            return "the winding changed"
    return ""
