"""Surface readers for files as people pass them around (issue 19).

``read_surface(path)`` reads OBJ, STL (ascii and binary), PLY (ascii and binary)
and OFF/COFF/NOFF/CNOFF into one :class:`Surface`: points, triangles, and per
triangle a *group* (OBJ ``o``/``g``, an ascii STL's ``solid`` name, otherwise
one group) that becomes a facet marker.  What these files do that a mesher
must undo:

- vertices are merged by exact position, whatever the file's indexing says
  (OBJ ``f v/vt/vn`` splits vertices at texture seams, STL repeats them per
  triangle);
- polygons with more than three corners are triangulated (a fan when convex in
  their plane, ear clipping otherwise);
- triangles left with a repeated vertex after merging (zero area, two corners at
  one position) are dropped and counted in ``Surface.dropped``.

:func:`defects` lists what keeps the result from being a closed manifold
(boundary edges, edges of more than two triangles, inconsistent orientation)
with ids and coordinates; :func:`check_closed` raises a
:class:`~tetpipe.errors.GeometryError` naming the defect, how many, where and
what to do.  No trimesh code path: trimesh's OFF reader fails under numpy 2.4,
and its OBJ loader keeps seam-split vertices.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import GeometryError, IntersectionError, OpenSurfaceError

__all__ = ["Surface", "read_surface", "merge_by_position", "defects", "check_closed", "READERS"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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
        nrm = np.cross(P, np.roll(P, -1, axis=1)).sum(axis=1)  # Newell's normal
        convex = np.ones(len(rows), bool)
        for j in range(k):
            c = np.cross(P[:, (j + 1) % k] - P[:, j], P[:, (j + 2) % k] - P[:, (j + 1) % k])
            convex &= np.einsum("ij,ij->i", c, nrm) >= 0
        fan = np.stack([np.zeros(k - 2, np.int64), np.arange(1, k - 1), np.arange(2, k)], 1)
        cv = np.flatnonzero(convex)
        tris.append(rows[cv][:, fan].reshape(-1, 3))
        owner.append(np.repeat(idx[cv], k - 2))
        for i in np.flatnonzero(~convex):  # rare: non-convex n-gons, ear clipping in their plane
            t = _ear_clip(P[i], nrm[i])
            tris.append(rows[i][t])
            owner.append(np.full(len(t), idx[i]))
    if not tris:
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.concatenate(tris).astype(np.int64), np.concatenate(owner).astype(np.int64)


def _ear_clip(P: FloatArray, normal: FloatArray) -> IntArray:
    """(k-2, 3) local triangles of one simple polygon (k, 3) with Newell normal `normal`."""
    from .._kernels.polygons import plane_basis

    u, v = plane_basis(normal[None, :] / max(np.linalg.norm(normal), 1e-300))
    xy = np.stack([P @ u[0], P @ v[0]], 1)
    idx = list(range(len(P)))
    out = []

    def cross(o, a, b):
        return (xy[a, 0] - xy[o, 0]) * (xy[b, 1] - xy[o, 1]) - (xy[a, 1] - xy[o, 1]) * (xy[b, 0] - xy[o, 0])

    guard = 0
    while len(idx) > 3 and guard < 10 * len(P) ** 2:
        guard += 1
        n = len(idx)
        for j in range(n):
            a, b, c = idx[j - 1], idx[j], idx[(j + 1) % n]
            if cross(a, b, c) <= 0:
                continue
            if any(
                cross(a, b, q) >= 0 and cross(b, c, q) >= 0 and cross(c, a, q) >= 0 for q in idx if q not in (a, b, c)
            ):
                continue
            out.append((a, b, c))
            idx.pop(j)
            break
        else:  # no ear (degenerate polygon): fan the rest
            out.extend((idx[0], idx[i], idx[i + 1]) for i in range(1, len(idx) - 1))
            idx = idx[:3]
            break
    if len(idx) == 3:
        out.append(tuple(idx))
    return np.array(out, np.int64).reshape(-1, 3)


def merge_by_position(points: FloatArray, faces: IntArray) -> tuple[FloatArray, IntArray]:
    """Merge vertices with exactly equal coordinates; returns (unique points, remapped faces).

    ``-0.0`` and ``0.0`` are one position.  Points no face uses are kept (the
    caller may drop them).
    """
    pts = np.asarray(points, np.float64) + 0.0  # -0.0 -> 0.0
    uq, inv = np.unique(pts, axis=0, return_inverse=True)
    return uq, inv.reshape(-1)[faces]


def _finish(points, polys, groups_per_poly, names, source) -> Surface:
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


# ---------------------------------------------------------------------------- formats
def _read_obj(path: Path) -> Surface:
    text = path.read_text(errors="replace")
    verts: list[list[float]] = []
    polys: list[list[int]] = []
    pgroup: list[int] = []
    names: list[str] = []
    current = -1
    for ln, line in enumerate(text.splitlines(), 1):
        if not line or line[0] == "#":
            continue
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == "v":
            try:
                verts.append([float(parts[1]), float(parts[2]), float(parts[3])])
            except (IndexError, ValueError):
                raise GeometryError(f"{path}:{ln}: a vertex needs three numbers: {line.strip()!r}") from None
        elif tag == "f":
            try:
                ids = [int(tok.split("/", 1)[0]) for tok in parts[1:]]
            except ValueError:
                raise GeometryError(f"{path}:{ln}: cannot read the face {line.strip()!r}") from None
            n = len(verts)
            polys.append([i - 1 if i > 0 else n + i for i in ids])  # negative: relative to the end
            if current < 0:
                names.append("surface")
                current = len(names) - 1
            pgroup.append(current)
        elif tag in ("o", "g"):
            name = " ".join(parts[1:]) or "default"
            current = names.index(name) if name in names else (names.append(name) or len(names) - 1)
    if not polys:
        raise GeometryError(f"{path}: no faces ('f' lines) in the OBJ file")
    return _finish(verts, polys, pgroup, names, str(path))


_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)"
_VERTEX = re.compile(rf"vertex\s+({_FLOAT})\s+({_FLOAT})\s+({_FLOAT})", re.IGNORECASE)
_SOLID = re.compile(r"^[ \t]*solid\b[ \t]*(.*)$", re.MULTILINE | re.IGNORECASE)


def _read_stl(path: Path) -> Surface:
    data = path.read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack("<I", data[80:84])
        if len(data) == 84 + 50 * n:  # binary (an ascii file of exactly this size is implausible)
            rec = np.frombuffer(
                data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), count=n, offset=84
            )
            pts = rec["v"].astype(np.float64).reshape(-1, 3)
            tris = np.arange(3 * n, dtype=np.int64).reshape(-1, 3)
            name = data[:80].split(b"\0", 1)[0].decode("ascii", "replace").strip()
            name = name[5:].strip() if name.lower().startswith("solid") else name
            return _finish(pts, tris, np.zeros(n, np.int64), [name or "surface"], str(path))
    text = data.decode("ascii", "replace")
    if not _SOLID.search(text):
        raise GeometryError(f"{path}: neither binary STL (size 84 + 50 n) nor ascii STL ('solid ...')")
    starts = [(m.start(), m.group(1).strip() or f"solid{k}") for k, m in enumerate(_SOLID.finditer(text))]
    pts_l, grp_l, names = [], [], []
    for k, (s, name) in enumerate(starts):
        e = starts[k + 1][0] if k + 1 < len(starts) else len(text)
        v = np.array(_VERTEX.findall(text, s, e), np.float64).reshape(-1, 3)
        if len(v) % 3:
            raise GeometryError(f"{path}: solid {name!r} has {len(v)} vertices, not a multiple of 3")
        gi = names.index(name) if name in names else (names.append(name) or len(names) - 1)
        pts_l.append(v)
        grp_l.append(np.full(len(v) // 3, gi, np.int64))
    pts = np.concatenate(pts_l) if pts_l else np.zeros((0, 3))
    if len(pts) == 0:
        raise GeometryError(f"{path}: no 'vertex' lines in the ascii STL file")
    return _finish(pts, np.arange(len(pts), dtype=np.int64).reshape(-1, 3), np.concatenate(grp_l), names, str(path))


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def _read_ply(path: Path) -> Surface:
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise GeometryError(f"{path}: not a PLY file (no 'ply' ... 'end_header')")
    nl = data.find(b"\n", end)
    header = data[:end].decode("ascii", "replace").splitlines()
    body = data[nl + 1 :]
    fmt = "ascii"
    elements: list[tuple[str, int, list[tuple]]] = []
    for line in header:
        p = line.split()
        if not p:
            continue
        if p[0] == "format":
            fmt = p[1]
        elif p[0] == "element":
            elements.append((p[1], int(p[2]), []))
        elif p[0] == "property" and elements:
            if p[1] == "list":
                elements[-1][2].append(("list", p[4], _PLY_TYPES[p[2]], _PLY_TYPES[p[3]]))
            else:
                elements[-1][2].append(("scalar", p[2], _PLY_TYPES[p[1]]))
    verts = None
    faces: list[list[int]] | IntArray = []
    if fmt == "ascii":
        lines = body.decode("ascii", "replace").split("\n")
        row = 0
        for name, count, props in elements:
            chunk = lines[row : row + count]
            row += count
            if name == "vertex":
                names = [q[1] for q in props]
                tab = np.array([ln.split()[: len(names)] for ln in chunk], np.float64).reshape(count, len(names))
                verts = tab[:, [names.index("x"), names.index("y"), names.index("z")]]
            elif name == "face":
                li = [i for i, q in enumerate(props) if q[0] == "list"][0]
                out = []
                for ln in chunk:
                    tok = ln.split()
                    pos = 0
                    for i, q in enumerate(props):
                        if q[0] == "list":
                            k = int(tok[pos])
                            if i == li:
                                out.append([int(x) for x in tok[pos + 1 : pos + 1 + k]])
                            pos += 1 + k
                        else:
                            pos += 1
                faces = out
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        off = 0
        for name, count, props in elements:
            if all(q[0] == "scalar" for q in props):
                dt = np.dtype([(q[1], bo + q[2]) for q in props])
                tab = np.frombuffer(body, dt, count=count, offset=off)
                off += dt.itemsize * count
                if name == "vertex":
                    verts = np.stack([tab["x"], tab["y"], tab["z"]], 1).astype(np.float64)
                continue
            # a list property: fast path when every face has the same corner count
            if len(props) == 1 and count:
                _, _, ct, it = props[0]
                k = int(np.frombuffer(body, bo + ct, count=1, offset=off)[0])
                dt = np.dtype([("k", bo + ct), ("v", bo + it, (k,))])
                if off + dt.itemsize * count <= len(body):
                    tab = np.frombuffer(body, dt, count=count, offset=off)
                    if np.all(tab["k"] == k):
                        off += dt.itemsize * count
                        if name == "face":
                            faces = tab["v"].astype(np.int64)
                        continue
            out = []
            for _ in range(count):
                for q in props:
                    if q[0] == "scalar":
                        off += np.dtype(q[2]).itemsize
                    else:
                        k = int(np.frombuffer(body, bo + q[2], count=1, offset=off)[0])
                        off += np.dtype(q[2]).itemsize
                        ids = np.frombuffer(body, bo + q[3], count=k, offset=off)
                        off += np.dtype(q[3]).itemsize * k
                        if name == "face" and q[1] in ("vertex_indices", "vertex_index"):
                            out.append(ids.astype(np.int64).tolist())
            if name == "face":
                faces = out
    if verts is None:
        raise GeometryError(f"{path}: the PLY file has no vertex element with x, y, z")
    if len(faces) == 0:
        raise GeometryError(f"{path}: the PLY file has no faces")
    return _finish(verts, faces, np.zeros(len(faces), np.int64), ["surface"], str(path))


def _read_off(path: Path) -> Surface:
    text = path.read_text(errors="replace")
    lines = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise GeometryError(f"{path}: empty OFF file")
    head = lines[0]
    kw = head[0].upper()
    if not re.fullmatch(r"(ST)?C?N?4?OFF", kw):
        raise GeometryError(f"{path}: the first line must be OFF, COFF, NOFF, CNOFF or STOFF, got {head[0]!r}")
    if "4" in kw:
        raise GeometryError(f"{path}: 4D OFF ({head[0]}) is not a surface in 3D")
    counts = head[1:] if len(head) > 1 else lines[1]
    body = lines[1:] if len(head) > 1 else lines[2:]
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise GeometryError(f"{path}: expected 'vertex_count face_count edge_count' after {head[0]}") from None
    if len(body) < nv + nf:
        raise GeometryError(f"{path}: expected {nv} vertex and {nf} face lines, found {len(body)} lines")
    try:
        verts = np.array([ln[:3] for ln in body[:nv]], np.float64)
        polys = [[int(x) for x in ln[1 : 1 + int(ln[0])]] for ln in body[nv : nv + nf]]
    except ValueError as exc:
        raise GeometryError(f"{path}: cannot read the OFF data ({exc})") from None
    return _finish(verts, polys, np.zeros(nf, np.int64), ["surface"], str(path))


#: suffix -> reader
READERS = {".obj": _read_obj, ".stl": _read_stl, ".ply": _read_ply, ".off": _read_off}


def read_surface(path: str | Path) -> Surface:
    """Read a surface file (OBJ, STL, PLY, OFF) as it is: see the module docstring."""
    path = Path(path)
    if not path.exists():
        raise GeometryError(f"{path}: no such file")
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        raise GeometryError(f"{path}: unknown surface format {path.suffix!r}; known: {', '.join(sorted(READERS))}")
    try:
        return reader(path)
    except GeometryError:
        raise
    except (ValueError, IndexError, KeyError, struct.error, UnicodeDecodeError) as exc:
        raise GeometryError(f"{path}: cannot read the surface ({type(exc).__name__}: {exc})") from None


# ---------------------------------------------------------------------------- defects
def _edges(faces: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    key = np.stack([np.minimum(u, v), np.maximum(u, v)], 1)
    uk, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return u, v, uk, inv.reshape(-1), cnt  # type: ignore[return-value]


def _where(points: FloatArray, ids: IntArray, n: int = 3) -> str:
    return ", ".join(f"({a}, {b}) at {tuple(round(float(x), 6) for x in points[a])}" for a, b in ids[:n])


def defects(points: FloatArray, faces: IntArray) -> list[tuple[str, int, str]]:
    """What keeps (points, faces) from being a closed, consistently oriented manifold.

    Returns
    -------
    list of (kind, count, where): kinds ``"open"`` (edges of one triangle),
    ``"non-manifold"`` (edges of more than two), ``"orientation"`` (edges used
    twice in the same direction); `where` names the first few edges by vertex
    ids and the coordinates of their first vertex.
    """
    out = []
    if len(faces) == 0:
        return [("empty", 0, "no triangles")]
    u, v, uk, inv, cnt = _edges(faces)
    if np.any(cnt == 1):
        e = uk[cnt == 1]
        out.append(("open", len(e), _where(points, e)))
    if np.any(cnt > 2):
        e = uk[cnt > 2]
        out.append(("non-manifold", len(e), _where(points, e)))
    d, dc = np.unique(np.stack([u, v], 1), axis=0, return_counts=True)
    if np.any(dc > 1):
        e = d[dc > 1]
        out.append(("orientation", len(e), _where(points, e)))
    return out


_ADVICE = {
    "open": "the surface is not closed: {n} boundary edges (edges of one triangle only), e.g. {w}",
    "non-manifold": "the surface is not manifold: {n} edges shared by more than two triangles, e.g. {w}",
    "orientation": "inconsistent orientation: {n} edges traversed twice in the same direction, e.g. {w}",
    "empty": "the file has no triangles",
}


def check_closed(surface: Surface, label: str) -> None:
    """Raise a GeometryError naming every defect (count, ids, coordinates) and what to do."""
    found = defects(surface.points, surface.faces)
    if not found:
        return
    lines = [_ADVICE[k].format(n=n, w=w) for k, n, w in found]
    raise OpenSurfaceError(
        f"{label}: " + "; ".join(lines) + ". Vertices were merged by exact position; close the surface "
        "(fill its holes, remove extra sheets) in a mesh editor, or pass repair=True to from_surface "
        "(tetpipe mesh|check --repair)"
    )


def check_intersections(surface: Surface, label: str) -> None:
    """Raise an IntersectionError when triangles meet away from shared edges (exact predicates)."""
    from .._kernels.predicates import self_intersections

    hits = self_intersections(surface.points, surface.faces)
    if len(hits) == 0:
        return
    c = surface.points[surface.faces[hits[:3].reshape(-1)]].mean(axis=1).reshape(-1, 2, 3).mean(axis=1)
    where = ", ".join(
        f"triangles {a} and {b} near {tuple(round(float(x), 6) for x in p)}" for (a, b), p in zip(hits[:3], c)
    )
    raise IntersectionError(
        f"{label}: the surface intersects itself: {len(hits)} triangle pairs meet away from shared edges and "
        f"vertices (exact test), e.g. {where}. Separate or unite the touching parts in a mesh editor, mesh it "
        "with backend='pytetwild' (meshes the union), or pass repair=True to from_surface "
        "(tetpipe mesh|check --repair)",
        facets=np.unique(hits),
    )


# ---------------------------------------------------------------------------- several bodies
def split_bodies(surface: Surface) -> list[tuple[FloatArray, IntArray]]:
    """The surface's connected pieces (triangles joined through shared vertices), each (points, faces)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = surface.faces
    n = len(surface.points)
    e = f[:, [0, 1, 1, 2]].reshape(-1, 2)
    k, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    face_lab = lab[f[:, 0]]
    used = np.unique(face_lab)
    if len(used) <= 1:
        return [(surface.points, f)]
    out = []
    for c in used:
        ff = f[face_lab == c]
        keep = np.unique(ff)
        remap = np.full(n, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        out.append((surface.points[keep], remap[ff]))
    return out
