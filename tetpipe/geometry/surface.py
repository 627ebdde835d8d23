"""Surface import: a :class:`~tetpipe.geometry.Part` from a closed triangle surface (file or arrays)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from manifold3d import Error, Manifold, Mesh64

from .._kernels.shells import connected_pieces, defects, enclosed_volume, winding_number
from .._typing import ArrayLike, FloatArray, IntArray
from ..errors import GeometryError, IntersectionError, OpenSurfaceError
from ..io import Surface, read_surface
from .model import Assembly, Part

__all__ = ["from_surface", "check_surface", "defects", "check_closed", "check_intersections", "split_bodies"]

_REPAIR_ADVICE = "pass repair=True to from_surface (tetpipe mesh|check --repair) to close it"


# ---------------------------------------------------------------------------- surface import
def from_surface(
    source: str | Path | tuple[ArrayLike, ArrayLike],
    name: str | None = None,
    *,
    marker: int = 1,
    region_attribute: int = 1,
    max_volume: float | None = None,
    hole: bool = False,
    repair: bool = False,
) -> Part:
    """A Part from a closed triangle surface: a file (STL, OBJ, PLY, OFF) or ``(points, faces)``.

    Parameters
    ----------
    source : path or (points (n, 3) float, faces (t, 3) int)
        Files are read by :func:`tetpipe.io.read_surface` (OBJ, STL ascii and
        binary, PLY, OFF/COFF/NOFF): vertices merged by exact position whatever
        the file's indexing (texture seams), polygons triangulated; an open,
        non-manifold or self-intersecting surface raises naming the defect.  A
        file of several closed bodies gives an :class:`Assembly` (a body inside
        another is a hole when oriented inwards, a region of its own otherwise).
    name : str, optional
        Default: the file stem, or ``"surface"``.
    marker : int
        Facet marker of the surface.  A file with several groups (OBJ ``o``/``g``,
        ascii STL ``solid`` names) gives group ``k`` (in file order) the marker
        ``marker + k``: kept per triangle in ``part.info["face_markers"]``, named in
        ``part.info["groups"]``, and written into the PLC's facets by
        :meth:`Assembly.to_plc` (coplanar triangles merge only within a group).
    repair : bool
        Make an open, holed, multi-body or self-intersecting surface a closed
        manifold first (:func:`tetpipe.geometry.repair.repair_surface`: holes
        filled, fTetWild's winding-number filter where that is not enough); what
        changed is in ``part.info["repair"]`` (a
        :class:`~tetpipe.geometry.repair.RepairReport`, on every part of an
        Assembly).  Every input vertex stays within 1 % of the diagonal.

    Raises
    ------
    GeometryError
        Naming the defect and where: an edge used by one face only (open
        surface), by more than two faces (non-manifold), twice in the same
        direction (inconsistent orientation), an inward orientation, or a
        degenerate face.
    """
    info: dict = {}
    if isinstance(source, (str, Path)):
        path = Path(source)
        surf = read_surface(path)
        label = name or path.stem
        if repair:
            points, faces = surf.points, surf.faces
        else:
            check_closed(surf, label)
            check_intersections(surf, label)
            bodies = split_bodies(surf)
            if len(bodies) > 1:  # several closed bodies: an Assembly (nested ones: holes or regions)
                return assembly_of_bodies(bodies, label, marker, region_attribute, max_volume)  # type: ignore[return-value]
            points, faces = surf.points, surf.faces
            if len(surf.group_names) > 1:  # OBJ o/g groups, STL solids: one marker each, marker + group index
                info["face_markers"] = (int(marker) + surf.groups).astype(np.int32)
                info["groups"] = {n: int(marker) + k for k, n in enumerate(surf.group_names)}
    else:
        try:
            points_in, faces_in = source
        except (TypeError, ValueError):
            raise GeometryError("`source` must be a file path or a (points, faces) pair") from None
        points = np.asarray(points_in, np.float64)
        faces = np.asarray(faces_in, np.int64)
        label = name or "surface"
    if repair:
        from .repair import repair_surface

        points, faces, report = repair_surface(points, faces, label=label)
        info["repair"] = report
        bodies = connected_pieces(points, faces)
        if len(bodies) > 1:
            asm = assembly_of_bodies(bodies, label, marker, region_attribute, max_volume)
            for p in asm.parts:
                p.info["repair"] = report
            return asm  # type: ignore[return-value]
    check_surface(points, faces, label)
    # fresh, writable, contiguous copies: manifold3d refuses read-only buffers
    mesh = Mesh64(
        vert_properties=np.array(points, np.float64, order="C"),
        tri_verts=np.array(faces, np.uint64, order="C"),
        face_id=np.arange(len(faces), dtype=np.uint64),
    )
    solid = Manifold(mesh)
    st = solid.status()
    if st != Error.NoError:
        raise GeometryError(f"{label}: manifold3d rejects the surface ({st.name})")
    if "face_markers" in info:  # the face ids name the file's triangles through every boolean
        info["face_marker_mesh"] = int(np.asarray(solid.to_mesh64().run_original_id)[0])
    return Part(label, solid, marker, region_attribute, max_volume, hole, info)


def check_surface(points: FloatArray, faces: IntArray, label: str = "surface") -> None:
    """Raise :class:`GeometryError` unless (points, faces) is a closed, manifold, outward surface.

    Parameters
    ----------
    points : (n, 3) float64
    faces : (t, 3) int64
    """
    if points.ndim != 2 or points.shape[1] != 3:
        raise GeometryError(f"{label}: `points` must have shape (n, 3), got {points.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise GeometryError(f"{label}: `faces` must have shape (t, 3), got {faces.shape}")
    if len(faces) < 4:
        raise GeometryError(f"{label}: a closed surface needs at least 4 faces, got {len(faces)}")
    if not np.all(np.isfinite(points)):
        raise GeometryError(f"{label}: points have NaN or infinite coordinates")
    if faces.min() < 0 or faces.max() >= len(points):
        bad = int(np.flatnonzero((faces < 0).any(1) | (faces >= len(points)).any(1))[0])
        raise GeometryError(f"{label}: face {bad} refers to a point outside [0, {len(points)})")
    rep = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    if np.any(rep):
        raise GeometryError(
            f"{label}: {int(rep.sum())} degenerate faces repeat a vertex (first: face {int(np.flatnonzero(rep)[0])})"
        )
    u = faces.reshape(-1)
    v = faces[:, [1, 2, 0]].reshape(-1)
    fid = np.repeat(np.arange(len(faces)), 3)
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    key = np.stack([lo, hi], 1)
    uk, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if np.any(cnt == 1):
        e = uk[np.flatnonzero(cnt == 1)]
        f = fid[np.flatnonzero(cnt[inv] == 1)[0]]
        raise GeometryError(
            f"{label}: the surface is not closed: {len(e)} boundary edges "
            f"(first: edge ({e[0, 0]}, {e[0, 1]}) of face {f}); {_REPAIR_ADVICE}"
        )
    if np.any(cnt > 2):
        e = uk[np.flatnonzero(cnt > 2)]
        raise GeometryError(
            f"{label}: the surface is not manifold: {len(e)} edges shared by more than two faces "
            f"(first: edge ({e[0, 0]}, {e[0, 1]})); {_REPAIR_ADVICE}"
        )
    dk = np.stack([u, v], 1)
    ud, dinv, dcnt = np.unique(dk, axis=0, return_inverse=True, return_counts=True)
    if np.any(dcnt > 1):
        bad = np.flatnonzero(dcnt[dinv.reshape(-1)] > 1)
        fa, fb = fid[bad[0]], fid[bad[1]] if len(bad) > 1 else fid[bad[0]]
        e = ud[dinv.reshape(-1)[bad[0]]]
        raise GeometryError(
            f"{label}: inconsistent orientation: faces {fa} and {fb} traverse edge ({e[0]}, {e[1]}) "
            f"in the same direction; {_REPAIR_ADVICE}"
        )
    vol = enclosed_volume(points, faces)
    if vol <= 0:
        raise GeometryError(f"{label}: the surface is oriented inwards (signed volume {vol:.6g}); flip the faces")


def assembly_of_bodies(
    bodies: list[tuple[FloatArray, IntArray]], label: str, marker: int, region_attribute: int, max_volume: float | None
):
    """An Assembly of closed bodies: a body inside another is a hole when it is oriented inwards, else a region.

    Body ``k`` (in file order) is named ``<label>-<k>``, gets facet marker
    ``marker + k`` and region attribute ``region_attribute + k``.  Nested bodies
    are listed first and the Assembly resolves with ``"csg"`` (outer minus inner),
    so the outer body gets a cavity where the inner one is.
    """
    vols = [enclosed_volume(p, f) for p, f in bodies]
    depth = np.zeros(len(bodies), np.int64)
    for i, (p, _) in enumerate(bodies):
        for j, (pj, fj) in enumerate(bodies):
            if i != j and abs(winding_number(p[0], pj[fj[:, 0]], pj[fj[:, 1]], pj[fj[:, 2]])) > 0.5:
                depth[i] += 1
    parts = []
    for k in np.argsort(-depth, kind="stable"):
        p, f = bodies[k]
        hole = vols[k] < 0
        if hole and depth[k] == 0:
            raise GeometryError(
                f"{label}: body {k} is oriented inwards (signed volume {vols[k]:.6g}) but lies inside no other "
                "body; flip its faces"
            )
        part = from_surface(
            (p, f[:, ::-1] if hole else f),
            f"{label}-{k}",
            marker=marker + int(k),
            region_attribute=region_attribute + int(k),
            max_volume=max_volume,
            hole=hole,
        )
        parts.append(part)
    return Assembly(tuple(parts), name=label, resolve="csg")


# ---------------------------------------------------------------------------- defects of a file's surface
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
    if len(surface.faces) == 0:
        return [(surface.points, surface.faces)]
    pieces = connected_pieces(surface.points, surface.faces)
    return [(surface.points, surface.faces)] if len(pieces) <= 1 else pieces
