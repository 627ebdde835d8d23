"""The bpy side of :mod:`tetpipe.blender`: importing bpy, catching Blender's own messages,
reading one object's exact data, and writing an Assembly into a ``.blend`` file.

Private: :mod:`tetpipe.blender` is the adapter users call.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._kernels.arrays import ranges
from ._kernels.polygons import next_in_polygon, polygon_normals
from ._typing import FloatArray, IntArray
from .errors import GeometryError, OpenSurfaceError, OptionError

if TYPE_CHECKING:
    from .geometry import Assembly

#: custom property names read on objects and materials
PROP_MARKER = "tetpipe_marker"
PROP_REGION = "tetpipe_region"
PROP_MAX_VOLUME = "tetpipe_max_volume"
PROP_HOLE = "tetpipe_hole"
#: scene custom property holding the Assembly's name, interface markers and air box (JSON)
PROP_ASSEMBLY = "tetpipe_assembly"
#: point attributes (INT32_2D) holding the float64 bits of x, y, z
CO64 = ("tetpipe_co64_x", "tetpipe_co64_y", "tetpipe_co64_z")

#: a polygon is planar when its vertices lie within this fraction of the
#: object's bounding-box diagonal from its (Newell) plane
PLANAR_TOL = 1e-9

_INSTALL_HINT = (
    "reading and writing Blender scenes needs Blender as a Python module: "
    "`pip install tetpipe[blender]` (bpy; its wheels exist for one Python version per "
    "Blender release, bpy 4.2 to 5.0 for Python 3.11), or run inside Blender"
)


# ---------------------------------------------------------------------------- bpy access
def _bpy() -> Any:
    """The bpy module, imported on first use with its start-up chatter captured.

    (bpy 5.0 wheels are built against numpy 1.x; under numpy 2 its audio module
    prints an import traceback and stays off, which tetpipe does not need.)
    """
    mod = sys.modules.get("bpy")
    if mod is not None:
        return mod
    err: ImportError | None = None
    with _captured():
        try:
            import bpy  # noqa: F401
        except ImportError as exc:
            err = exc
    if err is not None:
        raise OptionError(f"{_INSTALL_HINT} ({err})") from None
    return sys.modules["bpy"]


@contextlib.contextmanager
def _captured() -> Iterator[list[str]]:
    """Send what Blender writes to fds 1 and 2 into a list (one string) instead of the terminal.

    bpy operators log to the process's stdout ("Read blend: ..."); library code
    does not print, so it is captured, and put into error messages instead.
    """
    out: list[str] = []
    try:
        import ctypes

        libc: Any = ctypes.CDLL(None)
        saved = (os.dup(1), os.dup(2))
    except (OSError, AttributeError, TypeError):  # pragma: no cover - no fds, or no C library handle
        yield out
        return
    with tempfile.TemporaryFile() as tmp:
        try:
            _flush(libc)
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            yield out
        finally:
            _flush(libc)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


def _flush(libc: Any) -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(AttributeError, OSError, ValueError):
            stream.flush()
    libc.fflush(None)


def _blender_says(out: list[str], known: str = "") -> str:
    """What Blender printed, for an error message (lines already in `known` left out)."""
    lines = [ln for ln in "".join(out).strip().splitlines() if ln.strip() and ln.strip() not in known]
    text = "\n".join(lines)
    return f"\n--- Blender output ---\n{text[-2000:]}" if text else ""


# ---------------------------------------------------------------------------- object checks
def _planar(points: FloatArray, pv: IntArray, po: IntArray) -> np.ndarray:
    """(p,) bool: polygon vertices within PLANAR_TOL x diagonal of the Newell plane."""
    n = len(po) - 1
    if n == 0:
        return np.zeros(0, bool)
    sz = np.diff(po)
    diag = float(np.linalg.norm(np.ptp(points, axis=0))) if len(points) else 0.0
    a = points[pv]
    normal = polygon_normals(points, pv, po)
    start = po[:-1]
    ok = sz > 0
    cent = np.zeros((n, 3))
    cent[ok] = np.add.reduceat(a, start[ok], axis=0) / sz[ok, None]
    length = np.linalg.norm(normal, axis=1)
    unit = normal / np.where(length > 0, length, 1.0)[:, None]
    poly = np.repeat(np.arange(n), sz)
    dist = np.abs(np.einsum("ij,ij->i", a - cent[poly], unit[poly]))
    worst = np.zeros(n)
    np.maximum.at(worst, poly, dist)
    return (worst <= PLANAR_TOL * diag) & (length > 0)


def _check_closed(name: str, points: FloatArray, pv: IntArray, po: IntArray) -> None:
    """Raise naming object `name` unless its faces form a closed, manifold, consistently wound surface."""
    if len(po) < 2:
        raise GeometryError(f"Blender object {name!r} has no faces (a solid needs a closed surface)")
    u = pv
    v = pv[next_in_polygon(po)]
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    m = int(max(points.shape[0], pv.max() + 1))
    key = lo * m + hi
    uk, cnt = np.unique(key, return_counts=True)

    def where(k: int) -> str:
        a, b = divmod(int(k), m)
        xa = ", ".join(f"{x:.6g}" for x in points[a])
        return f"vertices {a} and {b}, at ({xa})"

    if np.any(cnt == 1):
        bad = uk[cnt == 1]
        pairs = np.stack(np.divmod(bad, m), 1)
        raise OpenSurfaceError(
            f"Blender object {name!r} is not closed: {len(bad)} edges belong to one face only "
            f"(first: the edge between {where(bad[0])}); close it in Blender "
            "(Select > Select All by Trait > Non Manifold, then Face > Fill)",
            points=pairs.reshape(-1),
        )
    if np.any(cnt > 2):
        bad = uk[cnt > 2]
        raise GeometryError(
            f"Blender object {name!r} is not manifold: {len(bad)} edges are shared by more than two faces "
            f"(first: the edge between {where(bad[0])}); split it into separate objects or remove the inner faces"
        )
    dk, dcnt = np.unique(u * m + v, return_counts=True)
    if np.any(dcnt > 1):
        a, b = divmod(int(dk[dcnt > 1][0]), m)
        raise GeometryError(
            f"Blender object {name!r} has inconsistent face orientation: two faces run along the edge "
            f"between vertices {a} and {b} in the same direction; in Edit Mode use Mesh > Normals > "
            "Recalculate Outside"
        )


# ---------------------------------------------------------------------------- reading
def _prop(idblock: Any, key: str) -> Any:
    if idblock is None:
        return None
    try:
        return idblock.get(key)
    except (AttributeError, TypeError):  # pragma: no cover - not an ID with custom properties
        return None


def _as_int(value: Any, what: str) -> int:
    try:
        iv = int(value)
    except (TypeError, ValueError):
        raise GeometryError(f"{what} must be an integer, got {value!r}") from None
    if iv != value and not isinstance(value, bool):
        raise GeometryError(f"{what} must be an integer, got {value!r}")
    return iv


def _exact_coordinates(me: Any, co: FloatArray) -> FloatArray:
    """Replace float32 coordinates by the float64 ones stored by :func:`to_blend`, per vertex,
    where the float64 value still rounds to what Blender holds (the vertex was not moved)."""
    attrs = [me.attributes.get(k) for k in CO64]
    if any(a is None or a.domain != "POINT" or a.data_type != "INT32_2D" for a in attrs):
        return co
    n = len(co)
    exact = np.zeros((n, 3))
    for j, a in enumerate(attrs):
        raw = np.zeros(2 * n, np.int32)
        a.data.foreach_get("value", raw)
        exact[:, j] = raw.view(np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        same = np.all(exact.astype(np.float32) == co.astype(np.float32), axis=1) & np.all(np.isfinite(exact), axis=1)
    out = co.copy()
    out[same] = exact[same]
    return out


def _read_object(ob: Any, depsgraph: Any) -> dict[str, Any]:
    """Arrays of one object's evaluated mesh, in world coordinates, unused vertices dropped."""
    ev = ob.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        n = len(me.vertices)
        co = np.zeros(3 * n)
        me.vertices.foreach_get("co", co)
        co = _exact_coordinates(me, co.reshape(n, 3))
        npoly = len(me.polygons)
        ls = np.zeros(npoly, np.int64)
        lt = np.zeros(npoly, np.int64)
        mi = np.zeros(npoly, np.int64)
        me.polygons.foreach_get("loop_start", ls)
        me.polygons.foreach_get("loop_total", lt)
        me.polygons.foreach_get("material_index", mi)
        lv = np.zeros(len(me.loops), np.int64)
        me.loops.foreach_get("vertex_index", lv)
        me.calc_loop_triangles()
        nt = len(me.loop_triangles)
        tv = np.zeros(3 * nt, np.int64)
        tp = np.zeros(nt, np.int64)
        me.loop_triangles.foreach_get("vertices", tv)
        me.loop_triangles.foreach_get("polygon_index", tp)
    finally:
        ev.to_mesh_clear()
    po = np.concatenate([[0], np.cumsum(lt)])
    pv = lv[ranges(ls, lt)]
    tris = tv.reshape(-1, 3)
    M = np.array([list(r) for r in ob.matrix_world], dtype=np.float64)
    L = M[:3, :3]
    det = float(np.linalg.det(L))
    scale = float(np.abs(L).max()) if L.size else 0.0
    if not math.isfinite(det) or abs(det) <= 1e-12 * max(scale, 1e-300) ** 3:
        raise GeometryError(f"Blender object {ob.name!r}: its transform is singular (a scale of 0?); apply a non-zero scale")
    pts = co @ L.T + M[:3, 3]
    if det < 0:
        # a mirroring transform turns the faces inside out: keep them outward
        sz = np.diff(po)
        rev = np.repeat(po[:-1] + po[1:] - 1, sz) - np.arange(len(pv))
        pv = pv[rev]
        tris = tris[:, ::-1]
    _check_closed(ob.name, pts, pv, po)
    used = np.zeros(n, bool)
    used[pv] = True
    remap = np.cumsum(used) - 1
    return {
        "points": pts[used],
        "vertex_ids": np.flatnonzero(used),
        "polygon_vertices": remap[pv],
        "polygon_offsets": po,
        "triangles": remap[tris],
        "triangle_polygons": tp,
        "material_index": mi,
    }


# ---------------------------------------------------------------------------- writing
#: display colours of the materials written by to_blend (RGBA, linear)
_PALETTE = np.array(
    [
        [0.80, 0.10, 0.10],
        [0.10, 0.55, 0.15],
        [0.10, 0.25, 0.80],
        [0.85, 0.60, 0.05],
        [0.55, 0.15, 0.70],
        [0.05, 0.65, 0.70],
        [0.60, 0.35, 0.20],
        [0.50, 0.50, 0.50],
    ]
)


def _coplanar_quads(points: FloatArray, tris: IntArray) -> list[list[int]]:
    """Faces for Blender: pairs of coplanar triangles forming a convex quad joined, the rest kept.

    Coplanarity is decided in float64 (the pair's fourth vertex within 1e-12 x
    diagonal of the other triangle's plane), so reading the quad back with
    either diagonal encloses the same volume.
    """
    t = np.asarray(tris, np.int64)
    nt = len(t)
    if nt == 0:
        return []
    diag = float(np.linalg.norm(np.ptp(points, axis=0)))
    p = points[t]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ln = np.linalg.norm(nrm, axis=1)
    unit = nrm / np.where(ln > 0, ln, 1.0)[:, None]
    # directed edges (u -> v) of triangle i at corner j; opposite vertex w
    u = t.reshape(-1)
    v = t[:, [1, 2, 0]].reshape(-1)
    w = t[:, [2, 0, 1]].reshape(-1)
    tid = np.repeat(np.arange(nt), 3)
    n = len(points)
    fwd = u * n + v
    order = np.argsort(fwd)
    rev = v * n + u
    pos = np.searchsorted(fwd[order], rev)
    pos = np.minimum(pos, len(fwd) - 1)
    twin = np.where(fwd[order][pos] == rev, order[pos], -1)
    cand = np.flatnonzero((twin >= 0) & (tid < tid[np.maximum(twin, 0)]))
    a, b = tid[cand], tid[twin[cand]]
    w1, w2 = w[cand], w[twin[cand]]
    uu, vv = u[cand], v[cand]
    dist = np.abs(np.einsum("ij,ij->i", points[w2] - points[uu], unit[a]))
    flat = (ln[a] > 0) & (ln[b] > 0) & (dist <= 1e-12 * diag) & (np.einsum("ij,ij->i", unit[a], unit[b]) > 0)
    # convex: u and v strictly on either side of the other diagonal w1 -> w2
    d = points[w2] - points[w1]
    su = np.einsum("ij,ij->i", np.cross(d, points[uu] - points[w1]), unit[a])
    sv = np.einsum("ij,ij->i", np.cross(d, points[vv] - points[w1]), unit[a])
    tol2 = 1e-9 * ln[a]
    ok = flat & (su * sv < 0) & (np.abs(su) > tol2) & (np.abs(sv) > tol2)
    taken = np.zeros(nt, bool)
    faces: list[list[int]] = []
    for k in np.flatnonzero(ok).tolist():  # greedy matching over candidate pairs only
        i, j = int(a[k]), int(b[k])
        if taken[i] or taken[j]:
            continue
        taken[i] = taken[j] = True
        faces.append([int(uu[k]), int(w2[k]), int(vv[k]), int(w1[k])])
    faces.extend(t[~taken].tolist())
    return faces


def to_blend(assembly: Assembly, path: str | os.PathLike[str], *, quads: bool = True) -> Path:
    """Write an Assembly into a ``.blend``: one mesh object per part, a material per marker.

    Works with the bpy module and inside a running Blender (the open file is
    not touched: the new scene is written with ``bpy.data.libraries.write``
    and removed again).

    Parameters
    ----------
    assembly : Assembly
    path : path
        The ``.blend`` to write.
    quads : bool
        Join coplanar triangle pairs into quads (easier to edit in Blender).

    Returns
    -------
    Path
        `path`.  Each object carries the custom properties ``tetpipe_marker``,
        ``tetpipe_region`` (and ``tetpipe_max_volume``, ``tetpipe_hole``), each
        material ``tetpipe_marker``; hole parts display as wire.  The scene
        keeps the name, interface markers and air box; the float64 coordinates
        ride along as point attributes, so :func:`from_blend` gives back the
        same part volumes.

    Examples
    --------
    >>> import tetpipe as tp
    >>> from tetpipe import blender
    >>> blender.to_blend(tp.geometry.MODELS["c-magnet"](), "c.blend")  # doctest: +SKIP
    """
    bpy = _bpy()
    out = Path(path).resolve()
    made: dict[str, list[Any]] = {"objects": [], "meshes": [], "materials": [], "scenes": []}
    try:
        scene = bpy.data.scenes.new(assembly.name)
        made["scenes"].append(scene)
        mats: dict[int, Any] = {}
        for p in assembly.parts:
            mat = mats.get(p.marker)
            if mat is None:
                mat = bpy.data.materials.new(f"marker {p.marker}")
                made["materials"].append(mat)
                mat[PROP_MARKER] = int(p.marker)
                mat.diffuse_color = (*_PALETTE[len(mats) % len(_PALETTE)], 1.0)
                mats[p.marker] = mat
            pts, tris = p.surface()
            faces = _coplanar_quads(pts, tris) if quads else tris.tolist()
            me = bpy.data.meshes.new(p.name)
            made["meshes"].append(me)
            me.from_pydata(pts.tolist(), [], faces)
            me.update()
            if len(me.vertices) == len(pts):
                for j, key in enumerate(CO64):
                    attr = me.attributes.new(key, "INT32_2D", "POINT")
                    attr.data.foreach_set("value", np.ascontiguousarray(pts[:, j]).view(np.int32))
            me.materials.append(mat)
            ob = bpy.data.objects.new(p.name, me)
            made["objects"].append(ob)
            ob[PROP_MARKER] = int(p.marker)
            ob[PROP_REGION] = int(p.region_attribute)
            if p.max_volume is not None:
                ob[PROP_MAX_VOLUME] = float(p.max_volume)
            if p.hole:
                ob[PROP_HOLE] = True
                ob.display_type = "WIRE"
            scene.collection.objects.link(ob)
        seen = set()
        pairs = []
        for (a, b), m in assembly.interface_markers.items():
            if (b, a) not in seen:
                seen.add((a, b))
                pairs.append([a, b, int(m)])
        air = None
        if assembly.air is not None:
            air = {
                "margin": list(assembly.air.margin),
                "attribute": assembly.air.attribute,
                "marker": assembly.air.marker,
                "max_volume": assembly.air.max_volume,
            }
        scene[PROP_ASSEMBLY] = json.dumps(
            {
                "format": 1,
                "name": assembly.name,
                "parts": [p.name for p in assembly.parts],
                "interface_markers": pairs,
                "air": air,
            }
        )
        with _captured() as said:
            try:
                bpy.data.libraries.write(str(out), {scene}, fake_user=False)
                err = None
            except (OSError, RuntimeError) as exc:
                err = str(exc).strip()
        if err is not None:
            raise GeometryError(f"{out}: Blender cannot write the file ({err}){_blender_says(said, err)}")
    finally:
        for kind in ("scenes", "objects", "meshes", "materials"):
            coll = getattr(bpy.data, kind)
            for idb in made[kind]:
                with contextlib.suppress(ReferenceError, RuntimeError):
                    coll.remove(idb)
    return out
