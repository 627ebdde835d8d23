"""PLY surfaces, ascii and binary (either byte order), faces of any corner count."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._typing import IntArray
from ..errors import GeometryError
from ._registry import register_surface_format
from ._surface import Surface, finish_surface

__all__ = ["read_surface"]


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def read_surface(path: Path) -> Surface:
    """The :class:`~tetpipe.io._surface.Surface` of the file at `path` (see :func:`tetpipe.io.read_surface`)."""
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
    return finish_surface(verts, faces, np.zeros(len(faces), np.int64), ["surface"], str(path))


register_surface_format("ply", [".ply"], read_surface)
