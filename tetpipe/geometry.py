"""Solids as parts of an assembly, the paper's models, and surface import.

A :class:`Part` is a named closed solid (a ``manifold3d.Manifold``) with a facet
marker and a region attribute; an :class:`Assembly` is a group of disjoint parts
that may touch.  :meth:`Assembly.to_plc` writes them into ONE conforming
multi-region PLC, the library form of the paper's "meshing of mixed solids"
script (section "Application of the Integration Strategy"):

* coplanar adjacent triangles merge into polygon facets (the paper's first
  recommendation: polygons instead of triangle soup);
* where parts touch, the common surface becomes one interface facet imprinted on
  both sides, so the tet mesh conforms at material interfaces;
* each part gets a region seed strictly inside it (or a hole point, for parts
  that are holes such as the capacitor plates).

>>> import tetpipe as tp
>>> asm = tp.geometry.MODELS["cube"]()
>>> asm.volume
8.0
>>> plc = asm.to_plc()
>>> plc.n_facets, plc.n_points, len(plc.regions)
(6, 8, 1)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from manifold3d import CrossSection, Error, Manifold, Mesh64

from . import _plcbuild as _pb
from ._manifold import even_odd
from ._typing import ArrayLike, FloatArray, IntArray
from .errors import GeometryError
from .poly import PLC

__all__ = ["Part", "Assembly", "Air", "MODELS", "from_surface", "register_model", "from_blend"]

#: relative tolerance (of the assembly's bounding-box diagonal) for coincidence
REL_TOL = 1e-9


# ---------------------------------------------------------------------------- parts
@dataclass(frozen=True, eq=False)
class Part:
    """A named closed solid.

    Parameters
    ----------
    name : str
        Used in messages and reports.
    solid : manifold3d.Manifold
        A valid, non-empty manifold (status ``NoError``).
    marker : int
        Facet marker of the part's surface where it touches no other part.
    region_attribute : int
        TetGen region attribute of its tets (``TetMesh.tet_regions``).
    max_volume : float, optional
        Region volume bound (TetGen ``-a`` per region); None for none.
    hole : bool
        If True the part is a volume hole: its inside is not meshed, only its
        surface is kept (with `marker`), e.g. the capacitor plates.
    """

    name: str
    solid: Manifold
    marker: int = 1
    region_attribute: int = 1
    max_volume: float | None = None
    hole: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.solid, Manifold):
            raise GeometryError(
                f"part {self.name!r}: `solid` must be a manifold3d.Manifold, got {type(self.solid).__name__}"
            )
        st = self.solid.status()
        if st != Error.NoError:
            raise GeometryError(f"part {self.name!r}: the solid is not a valid manifold ({st.name})")
        if self.solid.is_empty():
            raise GeometryError(f"part {self.name!r}: the solid is empty")
        if self.max_volume is not None and not (float(self.max_volume) > 0 and math.isfinite(self.max_volume)):
            raise GeometryError(f"part {self.name!r}: `max_volume` must be a positive number, got {self.max_volume!r}")
        object.__setattr__(self, "marker", int(self.marker))
        object.__setattr__(self, "region_attribute", int(self.region_attribute))

    @property
    def volume(self) -> float:
        """Volume of the solid."""
        return float(self.solid.volume())

    @property
    def bounding_box(self) -> FloatArray:
        """(2, 3) float64: min and max corner."""
        b = self.solid.bounding_box()
        return np.array([b[:3], b[3:]], dtype=np.float64)

    def surface(self) -> tuple[FloatArray, IntArray]:
        """The triangle surface: points (n, 3) float64 and outward triangles (t, 3) int64."""
        m = self.solid.to_mesh64()
        return np.asarray(m.vert_properties, np.float64)[:, :3].copy(), np.asarray(m.tri_verts, np.int64)

    def replace(self, **changes: Any) -> Part:
        """A copy with some fields changed."""
        fields = {k: getattr(self, k) for k in ("name", "solid", "marker", "region_attribute", "max_volume", "hole")}
        fields.update(changes)
        return Part(**fields)

    def __repr__(self) -> str:
        kind = "hole" if self.hole else f"region={self.region_attribute}"
        return f"Part({self.name!r}, volume={self.volume:.6g}, marker={self.marker}, {kind})"


@dataclass(frozen=True)
class Air:
    """An enclosing air box: the bounding box grown by `margin` on every side.

    Parameters
    ----------
    margin : (3,) float64
        Gap per axis between the parts' bounding box and the box.
    attribute : int
        Region attribute of the air.
    marker : int
        Facet marker of the box's six faces.
    max_volume : float, optional
        Region volume bound of the air.
    """

    margin: tuple[float, float, float]
    attribute: int
    marker: int
    max_volume: float | None = None


# ---------------------------------------------------------------------------- assembly
@dataclass(frozen=True, eq=False)
class Assembly:
    """Disjoint, possibly touching parts meshed together into one conforming mesh.

    Parameters
    ----------
    parts : sequence of Part
        Names must be distinct.
    name : str
    resolve : {None, "csg"}
        None: overlapping parts are an error naming both.  ``"csg"``: each part
        is cut by the parts listed before it (later minus earlier), so they touch.
    interface_markers : dict, optional
        ``{(name_a, name_b): marker}`` for the common surface of two touching
        parts; defaults are listed by :meth:`interface_marker`.
    air : Air, optional
        Set by :meth:`with_air`.

    Raises
    ------
    GeometryError
        Two parts overlap (and `resolve` is None), a name repeats, a part
        vanishes under ``resolve="csg"``.
    """

    parts: tuple[Part, ...]
    name: str = "assembly"
    resolve: str | None = None
    interface_markers: dict[tuple[str, str], int] = field(default_factory=dict)
    air: Air | None = None

    def __post_init__(self) -> None:
        parts = tuple(self.parts)
        if not parts:
            raise GeometryError("an Assembly needs at least one part")
        for p in parts:
            if not isinstance(p, Part):
                raise GeometryError(f"`parts` must hold tetpipe Part objects, got {type(p).__name__}")
        names = [p.name for p in parts]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise GeometryError(f"part names must be distinct; repeated: {', '.join(map(repr, dup))}")
        if self.resolve not in (None, "csg"):
            raise GeometryError(f"`resolve` must be None or 'csg', got {self.resolve!r}")
        if self.resolve == "csg":
            parts = _resolve_csg(parts)
        else:
            _check_overlaps(parts)
        object.__setattr__(self, "parts", parts)
        im = {}
        for (a, b), m in dict(self.interface_markers).items():
            if a not in names or b not in names:
                raise GeometryError(f"`interface_markers` names an unknown part: {(a, b)!r}")
            im[(a, b)] = im[(b, a)] = int(m)
        object.__setattr__(self, "interface_markers", im)

    # ------------------------------------------------------------------ views
    def __getitem__(self, name: str) -> Part:
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def bounding_box(self) -> FloatArray:
        """(2, 3) float64: min and max corner of the parts (and the air box, if any)."""
        boxes = np.array([p.bounding_box for p in self.parts])
        bb = np.stack([boxes[:, 0].min(0), boxes[:, 1].max(0)])
        if self.air is not None:
            m = np.asarray(self.air.margin)
            bb = bb + np.stack([-m, m])
        return bb

    @property
    def parts_bounding_box(self) -> FloatArray:
        """(2, 3) float64: min and max corner of the parts only."""
        boxes = np.array([p.bounding_box for p in self.parts])
        return np.stack([boxes[:, 0].min(0), boxes[:, 1].max(0)])

    @property
    def volume(self) -> float:
        """Meshed volume: the non-hole parts plus the air (box minus every part)."""
        return float(sum(self.region_volumes().values()))

    def region_volumes(self) -> dict[int, float]:
        """Volume per region attribute (parts sharing an attribute are summed; air included)."""
        out: dict[int, float] = {}
        for p in self.parts:
            if not p.hole:
                out[p.region_attribute] = out.get(p.region_attribute, 0.0) + p.volume
        if self.air is not None:
            lo, hi = self.bounding_box
            box = float(np.prod(hi - lo))
            out[self.air.attribute] = out.get(self.air.attribute, 0.0) + box - sum(p.volume for p in self.parts)
        return out

    @property
    def n_regions(self) -> int:
        """Number of distinct region attributes the mesh will carry."""
        return len(self.region_volumes())

    def interface_marker(self, a: str, b: str) -> int:
        """Facet marker of the common surface of parts `a` and `b`.

        A hole part lends its own marker (its surface bounds the mesh).  Otherwise
        the `interface_markers` entry, else ``base + k`` with `base` one above
        every part and air marker and `k` the index of the pair in
        ``itertools.combinations(parts, 2)`` order.
        """
        names = [p.name for p in self.parts]
        i, j = sorted((names.index(a), names.index(b)))
        pi, pj = self.parts[i], self.parts[j]
        if pi.hole or pj.hole:
            return pi.marker if pi.hole else pj.marker
        if (pi.name, pj.name) in self.interface_markers:
            return self.interface_markers[(pi.name, pj.name)]
        base = max([p.marker for p in self.parts] + ([self.air.marker] if self.air else [])) + 1
        n = len(self.parts)
        k = i * n - i * (i + 1) // 2 + (j - i - 1)
        return base + k

    def markers(self) -> dict[str, int]:
        """Every marker by label: part names, ``"air"``, and ``"a|b"`` for interfaces."""
        out = {p.name: p.marker for p in self.parts}
        if self.air is not None:
            out["air"] = self.air.marker
        for pa, pb in itertools.combinations(self.parts, 2):
            out[f"{pa.name}|{pb.name}"] = self.interface_marker(pa.name, pb.name)
        return out

    def with_air(
        self,
        margin: float | ArrayLike,
        *,
        attribute: int | None = None,
        marker: int | None = None,
        max_volume: float | None = None,
    ) -> Assembly:
        """A copy enclosed in an air box (its own region) grown by `margin` around the parts.

        Parameters
        ----------
        margin : float or (3,) float
            Gap between the parts' bounding box and the box, per axis if a triple.
        attribute : int, optional
            Region attribute of the air; default one above the parts' largest.
        marker : int, optional
            Marker of the box faces; default one above the parts' largest marker.
        max_volume : float, optional
            Volume bound of the air region.
        """
        m = np.broadcast_to(np.asarray(margin, dtype=np.float64), (3,))
        if not np.all(np.isfinite(m)) or np.any(m <= 0):
            raise GeometryError(f"`margin` must be positive and finite, got {margin!r}")
        attr = max(p.region_attribute for p in self.parts) + 1 if attribute is None else int(attribute)
        mk = max(p.marker for p in self.parts) + 1 if marker is None else int(marker)
        air = Air((float(m[0]), float(m[1]), float(m[2])), attr, mk, max_volume)
        return Assembly(self.parts, self.name, None, dict(self.interface_markers), air)

    def to_manifold(self) -> Manifold:
        """Every part (holes included) in one Manifold, for display."""
        return Manifold.compose([p.solid for p in self.parts])

    def __repr__(self) -> str:
        air = "" if self.air is None else f", air={self.air.margin}"
        return f"Assembly({self.name!r}, parts={[p.name for p in self.parts]}{air})"

    # ------------------------------------------------------------------ the PLC
    def to_plc(self, check: bool = True) -> PLC:
        """One conforming multi-region PLC of all parts (and the air box).

        With `check` (default) the PLC goes through
        :func:`tetpipe.recommendations.ensure_valid`: validity errors raise a
        :class:`GeometryError`, recommendation findings are emitted as warnings.
        """
        plc = self._build_plc()
        if check:
            from . import recommendations

            recommendations.ensure_valid(plc, stacklevel=3)
        return plc

    def _build_plc(self) -> PLC:
        """One conforming multi-region PLC of all parts (and the air box).

        Returns
        -------
        PLC
            Polygon facets (coplanar triangles merged; facet holes where a facet
            has holes), facet markers per part and per interface (see
            :meth:`markers`), one region seed per non-hole part (``x, y, z,
            attribute, max_volume``), one hole point per hole part, and the air
            region last.

        Raises
        ------
        GeometryError
            If two parts overlap on a face, a surface is open, or no point
            strictly inside a part can be found.
        """
        lo, hi = self.bounding_box
        diag = float(np.linalg.norm(hi - lo))
        tol = REL_TOL * diag
        surfs = [p.surface() for p in self.parts]
        offs = np.cumsum([0] + [len(s[0]) for s in surfs])
        pts = np.concatenate([s[0] for s in surfs])
        tris = np.concatenate([s[1] + o for s, o in zip(surfs, offs[:-1])])
        tri_part = np.concatenate([np.full(len(s[1]), i, np.int64) for i, s in enumerate(surfs)])
        upts, vmap = _pb.merge_vertices(pts, tol)
        tris = vmap[tris]
        nondeg = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 2] != tris[:, 0])
        tris, tri_part = tris[nondeg], tri_part[nondeg]

        group, normals, origins = _pb.coplanar_groups(upts, tris, tri_part, 1e-3 * tol)
        ng = len(normals)
        group_part = np.zeros(ng, np.int64)
        group_part[group] = tri_part
        loops = _pb.group_loops(upts, tris, group, normals)

        names = [p.name for p in self.parts]
        newv = _pb._NewVertices(len(upts), tol)
        facets: list[_pb.Facet] = []
        facet_normal: list[FloatArray] = []
        in_bucket = np.zeros(ng, bool)
        for members in _pb.plane_buckets(upts, loops, normals, origins, group_part, diag, 10 * tol):
            in_bucket[members] = True
            got = _pb.overlay_bucket(upts, members, loops, normals, origins, group_part, names, tol, diag, newv)
            facets.extend(got)
            facet_normal.extend([normals[members[0]]] * len(got))
        for g in np.flatnonzero(~in_bucket):
            facets.append(_pb.Facet(loops[g], [], (int(group_part[g]),)))
            facet_normal.append(normals[g])
        allpts = np.concatenate([upts, np.array(newv.pts).reshape(-1, 3)])
        for f, nrm in zip(facets, facet_normal):
            if not f.hole_points and len(f.loops) > 1:
                f.hole_points = _pb.loops_to_facet_holes(allpts, f.loops, nrm)

        # air box: six quads, corner ids after every other point
        air_loops: list[IntArray] = []
        if self.air is not None:
            n0 = len(allpts)
            corners = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])])
            allpts = np.concatenate([allpts, corners])
            quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
            air_loops = list(quads + n0)

        # no T-junctions: vertices on polygon edges go into those edges
        flat_loops = [lp for f in facets for lp in f.loops] + air_loops
        flat_loops = _pb.drop_collinear(allpts, flat_loops, 1e-3 * tol)
        flat_loops = _pb.split_edges(allpts, flat_loops, tol)

        part_marker = np.array([p.marker for p in self.parts], np.int32)
        markers = np.array(
            [
                part_marker[f.owners[0]]
                if len(f.owners) == 1
                else self.interface_marker(names[f.owners[0]], names[f.owners[1]])
                for f in facets
            ]
            + [self.air.marker if self.air is not None else 0] * len(air_loops),
            np.int32,
        )
        loops_per_facet = np.array([len(f.loops) for f in facets] + [1] * len(air_loops), np.int64)
        fh_facet = np.repeat(np.arange(len(facets)), [len(f.hole_points) for f in facets])
        fh_pts = np.array([h for f in facets for h in f.hole_points], np.float64).reshape(-1, 3)

        # flat storage; keep used points only
        sizes = np.fromiter(map(len, flat_loops), np.int64, len(flat_loops))
        pv = np.concatenate(flat_loops).astype(np.int64)
        used = np.zeros(len(allpts), bool)
        used[pv] = True
        remap = np.cumsum(used) - 1

        regions, holes = [], []
        for p, (sp, st) in zip(self.parts, surfs):
            seed = _pb.seed_inside(sp, st)
            if p.hole:
                holes.append(seed)
            else:
                mv = -1.0 if p.max_volume is None else float(p.max_volume)
                regions.append([*seed, p.region_attribute, mv])
        if self.air is not None:
            m = np.asarray(self.air.margin)
            seed = lo + 0.5 * m
            mv = -1.0 if self.air.max_volume is None else float(self.air.max_volume)
            regions.append([*seed, self.air.attribute, mv])
        return PLC(
            points=allpts[used],
            polygon_vertices=remap[pv],
            polygon_offsets=np.concatenate([[0], np.cumsum(sizes)]),
            facet_offsets=np.concatenate([[0], np.cumsum(loops_per_facet)]),
            facet_markers=markers,
            facet_holes=fh_pts,
            facet_hole_facets=fh_facet,
            holes=np.asarray(holes, np.float64).reshape(-1, 3),
            regions=np.asarray(regions, np.float64).reshape(-1, 5),
            name=self.name,
        )


def _overlap_volume(a: Manifold, b: Manifold) -> float:
    ba, bb = a.bounding_box(), b.bounding_box()
    if any(ba[k] > bb[k + 3] or bb[k] > ba[k + 3] for k in range(3)):
        return 0.0
    return float((a ^ b).volume())


def _check_overlaps(parts: Sequence[Part]) -> None:
    for pa, pb in itertools.combinations(parts, 2):
        v = _overlap_volume(pa.solid, pb.solid)
        if v > REL_TOL * min(pa.volume, pb.volume) * 1e3:
            raise GeometryError(
                f"parts {pa.name!r} and {pb.name!r} overlap (common volume {v:.6g}); "
                "move them apart or pass resolve='csg' (later part minus earlier ones)"
            )


def _resolve_csg(parts: Sequence[Part]) -> tuple[Part, ...]:
    out: list[Part] = []
    for p in parts:
        solid = p.solid
        for q in out:
            if _overlap_volume(solid, q.solid) > 0:
                solid = solid - q.solid
        if solid.is_empty() or solid.volume() <= REL_TOL * p.volume:
            raise GeometryError(f"part {p.name!r} vanishes when cut by the parts before it (resolve='csg')")
        out.append(p.replace(solid=solid) if solid is not p.solid else p)
    return tuple(out)


# ---------------------------------------------------------------------------- surface import
def from_surface(
    source: str | Path | tuple[ArrayLike, ArrayLike],
    name: str | None = None,
    *,
    marker: int = 1,
    region_attribute: int = 1,
    max_volume: float | None = None,
    hole: bool = False,
) -> Part:
    """A Part from a closed triangle surface: a file (STL, OBJ, PLY, OFF) or ``(points, faces)``.

    Parameters
    ----------
    source : path or (points (n, 3) float, faces (t, 3) int)
        Files are read by :func:`tetpipe._readers.read_surface` (OBJ, STL ascii and
        binary, PLY, OFF/COFF/NOFF): vertices merged by exact position whatever
        the file's indexing (texture seams), polygons triangulated; an open,
        non-manifold or self-intersecting surface raises naming the defect.  A
        file of several closed bodies gives an :class:`Assembly` (a body inside
        another is a hole when oriented inwards, a region of its own otherwise).
    name : str, optional
        Default: the file stem, or ``"surface"``.

    Raises
    ------
    GeometryError
        Naming the defect and where: an edge used by one face only (open
        surface), by more than two faces (non-manifold), twice in the same
        direction (inconsistent orientation), an inward orientation, or a
        degenerate face.
    """
    if isinstance(source, (str, Path)):
        from . import _readers  # files as they are (issue 19): merged by position, n-gons, groups

        path = Path(source)
        surf = _readers.read_surface(path)
        label = name or path.stem
        _readers.check_closed(surf, label)
        _readers.check_intersections(surf, label)
        bodies = _readers.split_bodies(surf)
        if len(bodies) > 1:  # several closed bodies: an Assembly (nested ones: holes or regions)
            return _readers.assembly_of_bodies(bodies, label, marker, region_attribute, max_volume)  # type: ignore[return-value]
        points, faces = surf.points, surf.faces
    else:
        try:
            points_in, faces_in = source
        except (TypeError, ValueError):
            raise GeometryError("`source` must be a file path or a (points, faces) pair") from None
        points = np.asarray(points_in, np.float64)
        faces = np.asarray(faces_in, np.int64)
        label = name or "surface"
    check_surface(points, faces, label)
    # fresh, writable, contiguous copies: manifold3d refuses read-only buffers
    mesh = Mesh64(
        vert_properties=np.array(points, np.float64, order="C"), tri_verts=np.array(faces, np.uint64, order="C")
    )
    solid = Manifold(mesh)
    st = solid.status()
    if st != Error.NoError:
        raise GeometryError(f"{label}: manifold3d rejects the surface ({st.name})")
    return Part(label, solid, marker, region_attribute, max_volume, hole)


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
            f"(first: edge ({e[0, 0]}, {e[0, 1]}) of face {f})"
        )
    if np.any(cnt > 2):
        e = uk[np.flatnonzero(cnt > 2)]
        raise GeometryError(
            f"{label}: the surface is not manifold: {len(e)} edges shared by more than two faces "
            f"(first: edge ({e[0, 0]}, {e[0, 1]}))"
        )
    dk = np.stack([u, v], 1)
    ud, dinv, dcnt = np.unique(dk, axis=0, return_inverse=True, return_counts=True)
    if np.any(dcnt > 1):
        bad = np.flatnonzero(dcnt[dinv.reshape(-1)] > 1)
        fa, fb = fid[bad[0]], fid[bad[1]] if len(bad) > 1 else fid[bad[0]]
        e = ud[dinv.reshape(-1)[bad[0]]]
        raise GeometryError(
            f"{label}: inconsistent orientation: faces {fa} and {fb} traverse edge ({e[0]}, {e[1]}) "
            "in the same direction"
        )
    p = points[faces]
    vol = float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)
    if vol <= 0:
        raise GeometryError(f"{label}: the surface is oriented inwards (signed volume {vol:.6g}); flip the faces")


# ---------------------------------------------------------------------------- models
ModelFactory = Callable[..., Assembly]
MODELS: dict[str, ModelFactory] = {}


def register_model(name: str) -> Callable[[ModelFactory], ModelFactory]:
    """Decorator adding a factory to :data:`MODELS` under `name`."""

    def deco(fn: ModelFactory) -> ModelFactory:
        MODELS[name] = fn
        return fn

    return deco


def _circle(r: float, n: int, phase: float = 0.0, center: tuple[float, float] = (0.0, 0.0)) -> FloatArray:
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.c_[center[0] + r * np.cos(t), center[1] + r * np.sin(t)]


def _rounded_rect(x0: float, y0: float, x1: float, y1: float, r: float, n_arc: int) -> FloatArray:
    """(k, 2) counter-clockwise outline of a rectangle with corner radius `r` (n_arc segments per corner)."""
    if r <= 0:
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)
    cs = [(x1 - r, y0 + r, -np.pi / 2), (x1 - r, y1 - r, 0.0), (x0 + r, y1 - r, np.pi / 2), (x0 + r, y0 + r, np.pi)]
    pts = []
    for cx, cy, a0 in cs:
        t = a0 + np.linspace(0, np.pi / 2, n_arc + 1)
        pts.append(np.c_[cx + r * np.cos(t), cy + r * np.sin(t)])
    return np.concatenate(pts)


def _band(c0: int, c1: int, n: int, flip: bool) -> IntArray:
    """Triangles of the quad band from circle block `c0` to `c1` (vertex offsets), one diagonal per quad.

    `flip` picks the other diagonal; the two solids sharing a band pass opposite
    `flip` so both use the same diagonal (coincident faces, identical triangles).
    """
    j = np.arange(n)
    a0, a1 = c0 + j, c0 + (j + 1) % n
    b0, b1 = c1 + j, c1 + (j + 1) % n
    if not flip:
        return np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1)])
    return np.concatenate([np.stack([a0, a1, b0], 1), np.stack([a1, b1, b0], 1)])


def _ring_mesh(circles: Sequence[FloatArray], ids: Sequence[int]) -> tuple[FloatArray, IntArray]:
    """Closed ring solid from 4 circles (each (n, 3), same angular order): 4 quad bands.

    Band ``j`` joins circle ``j`` to circle ``j + 1`` (cyclically).  `ids` are
    global circle numbers: a band's diagonals depend on them only, so two
    segments sharing a band triangulate it identically and their union is exact.
    Used for the thick-walled sweep and revolve segments of the Klein bottle.
    """
    n = len(circles[0])
    pts = np.concatenate(circles)
    t = np.concatenate([_band(b * n, ((b + 1) % 4) * n, n, ids[b] > ids[(b + 1) % 4]) for b in range(4)])
    t = t.astype(np.int64)
    p = pts[t]
    if np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() < 0:
        t = t[:, ::-1]
    return pts, t


def _tube_mesh(c0: FloatArray, c1: FloatArray, ids: Sequence[int]) -> tuple[FloatArray, IntArray]:
    """Closed solid between two circles (each (n, 3)): one band (see :func:`_ring_mesh`) and two fan caps."""
    n = len(c0)
    pts = np.concatenate([c0, c1, c0.mean(0, keepdims=True), c1.mean(0, keepdims=True)])
    j = np.arange(n)
    a0, a1, b0, b1 = j, (j + 1) % n, n + j, n + (j + 1) % n
    t = np.concatenate(
        [
            _band(0, n, n, ids[0] > ids[1]),
            np.stack([np.full(n, 2 * n), a1, a0], 1),
            np.stack([np.full(n, 2 * n + 1), b0, b1], 1),
        ]
    ).astype(np.int64)
    p = pts[t]
    if np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() < 0:
        t = t[:, ::-1]
    return pts, t


def _manifold(pts: FloatArray, tris: IntArray) -> Manifold:
    m = Manifold(Mesh64(vert_properties=np.ascontiguousarray(pts), tri_verts=np.ascontiguousarray(tris, np.uint64)))
    if m.status() != Error.NoError:  # pragma: no cover - construction bug
        raise GeometryError(f"internal: a model piece is not a manifold ({m.status().name})")
    return m


def _extrude(cs: CrossSection, height: float, z0: float = 0.0) -> Manifold:
    return Manifold.extrude(cs, height).translate([0.0, 0.0, z0])


# ------------------------------------------------------------------ cube
@register_model("cube")
def cube(side: float = 2.0, *, marker: int = 1) -> Assembly:
    """The paper's Fig. 8 cube: ``[0, side]^3`` (side 2), one part."""
    return Assembly([Part("cube", Manifold.cube([side, side, side]), marker, 1)], name="cube")


# ------------------------------------------------------------------ C magnet
@register_model("c-magnet")
def c_magnet(
    width: float = 10.0,
    height: float = 8.0,
    leg: float = 2.0,
    depth: float = 2.0,
    gap: float = 1.0,
    outer_radius: float = 1.5,
    inner_radius: float = 0.6,
    coil_height: float = 2.4,
    coil_thickness: float = 0.8,
    n_arc: int = 6,
) -> Assembly:
    """A C-type magnet core with rounded transitions and a coil around its back leg.

    The core is the C profile (outer and inner outlines with rounded corners,
    an air gap of `gap` cut through the front leg) extruded by `depth`; the coil
    is a rounded rectangular ring whose inner faces lie on the back leg, so the
    two parts share an interface.  Rounded corners follow the paper's second
    recommendation (denser vertices at transitions, Fig. 10); `n_arc` segments
    per corner.

    Parts: ``core`` (marker 1, region 1), ``coil`` (marker 2, region 2).
    """
    W, H, t, D = width, height, leg, depth
    if not (0 < 2 * t < min(W, H) and gap < H - 2 * t and coil_height < H - 2 * t - 2 * inner_radius):
        raise GeometryError("c-magnet: inconsistent dimensions (leg, gap and coil must fit the core)")
    outer = _rounded_rect(0, 0, W, H, outer_radius, n_arc)
    inner = _rounded_rect(t, t, W - t, H - t, inner_radius, n_arc)
    prof = CrossSection([outer]) - CrossSection([inner])
    cut = CrossSection(
        [
            np.array(
                [
                    [W - t, (H - gap) / 2],
                    [W + t, (H - gap) / 2],
                    [W + t, (H + gap) / 2],
                    [W - t, (H + gap) / 2],
                ]
            )
        ]
    )
    core = _extrude(prof - cut, D)
    c = coil_thickness
    ring = CrossSection([_rounded_rect(-c, -c, t + c, D + c, c, n_arc)]) - CrossSection(
        [_rounded_rect(0, 0, t, D, 0, 1)]
    )
    # profile in (x, z), extruded along y: rotate the z-extrusion by +90 deg about x
    coil = Manifold.extrude(ring, coil_height).rotate([90.0, 0.0, 0.0]).translate([0.0, (H + coil_height) / 2, 0.0])
    return Assembly([Part("core", core, 1, 1), Part("coil", coil, 2, 2)], name="c-magnet")


# ------------------------------------------------------------------ capacitor
@register_model("capacitor")
def capacitor(
    length: float = 0.020,
    width: float = 0.020,
    thickness: float = 0.001,
    separation: float = 0.004,
    margin: tuple[float, float, float] = (0.010, 0.010, 0.008),
) -> Assembly:
    """The paper's parallel-plate capacitor in cm: two plates (volume holes) in an air box.

    The plates span ``x, y`` in ``[-length/2, length/2] x [-width/2, width/2]``, so
    by default they end at x = 0.010 cm and the paper's section plane x = 0.011 cm
    lies 0.001 cm beyond them; `separation` is the gap between their inner faces.
    Plate surfaces carry marker 1 (upper, z > 0) and 2 (lower) for Dirichlet data;
    the air is region 1, its box faces marker 3.
    """
    L, Wd, T, S = length, width, thickness, separation
    plate = Manifold.cube([L, Wd, T])
    upper = plate.translate([-L / 2, -Wd / 2, S / 2])
    lower = plate.translate([-L / 2, -Wd / 2, -S / 2 - T])
    asm = Assembly(
        [Part("upper plate", upper, 1, 0, hole=True), Part("lower plate", lower, 2, 0, hole=True)], name="capacitor"
    )
    return asm.with_air(margin, attribute=1, marker=3)


# ------------------------------------------------------------------ PM motor
def _arc_pts(r: float, k0: int, k1: int, n: int) -> FloatArray:
    """Points of the circle of radius `r` at grid angles ``2 pi k / n`` for k = k0..k1."""
    k = np.arange(k0, k1 + 1)
    t = 2 * np.pi * k / n
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _sector(r0: float, r1: float, k0: int, k1: int, n: int) -> CrossSection:
    """Annular sector between radii r0 < r1 over grid angles k0..k1 (counter-clockwise)."""
    return CrossSection([np.concatenate([_arc_pts(r1, k0, k1, n), _arc_pts(r0, k0, k1, n)[::-1]])])


@register_model("pm-motor")
def pm_motor(
    stator_outer: float = 10.0,
    stator_inner: float = 6.0,
    rotor_outer: float = 5.7,
    rotor_yoke: float = 4.2,
    shaft_radius: float = 1.5,
    magnet_outer: float = 5.5,
    length: float = 2.0,
    n_slots: int = 24,
    slot_depth: float = 2.4,
    slot_width: float = 1.0,
    n_poles: int = 4,
    pole_arc: float = 0.5,
    magnet_arc: float = 0.34,
    n_grid: int = 96,
) -> Assembly:
    """An electrical machine with permanent-magnet supplementary poles (after Zhao et al. 2012).

    A slotted stator; a rotor whose yoke carries `n_poles` salient main poles;
    between neighbouring main poles a permanent magnet sits on the yoke (each
    magnet its own part); a shaft in the rotor bore; and the air gap (with the
    inter-polar spaces) as its own region.  All profiles are built in 2D on one
    angular grid of `n_grid` steps, so touching arcs share vertices exactly, and
    extruded by `length`.  `pole_arc` and `magnet_arc` are fractions of the pole
    pitch.

    Parts (marker = region): ``stator`` 1, ``rotor`` 2, ``shaft`` 3, ``air gap`` 4,
    ``magnet 1..n_poles`` 5, 6, ...
    """
    n = n_grid
    if n % n_poles or n % n_slots:
        raise GeometryError("pm-motor: `n_grid` must be a multiple of `n_poles` and `n_slots`")
    if not (shaft_radius < rotor_yoke < magnet_outer < rotor_outer < stator_inner < stator_outer):
        raise GeometryError("pm-motor: radii must increase: shaft < yoke < magnet < rotor < stator inner < outer")
    pitch = n // n_poles
    kp = max(1, round(pole_arc * pitch / 2))
    km = max(1, round(magnet_arc * pitch / 2))
    if kp + km >= pitch // 2:
        raise GeometryError("pm-motor: `pole_arc` + `magnet_arc` must leave a gap between pole and magnet")
    disc = lambda r: CrossSection([_arc_pts(r, 0, n - 1, n)])  # noqa: E731
    yoke = disc(rotor_yoke) - disc(shaft_radius)
    poles = [_sector(rotor_yoke, rotor_outer, p * pitch - kp, p * pitch + kp, n) for p in range(n_poles)]
    rotor = CrossSection.batch_boolean([yoke, *poles], _union_op())
    mags = [
        _sector(rotor_yoke, magnet_outer, p * pitch + pitch // 2 - km, p * pitch + pitch // 2 + km, n)
        for p in range(n_poles)
    ]
    shaft = disc(shaft_radius)
    # stator: outer circle and a bore outline of tooth arcs and slot outlines, built
    # vertex by vertex so the tooth arcs are exactly the air gap's outline
    sp = n // n_slots
    if sp < 3:
        raise GeometryError("pm-motor: `n_grid` must give at least 3 grid steps per slot pitch")
    w0 = stator_inner * np.sin(2 * np.pi / n)
    w1 = max(slot_width / 2, w0)
    d = slot_depth
    local = np.array([[0.25 * d, w0], [0.4 * d, w1], [d - w1, w1], [d, 0.4 * w1]])
    bore = []
    for s in range(n_slots):
        kc = s * sp + sp // 2  # slot centre on the grid
        a = 2 * np.pi * kc / n
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        half = local.copy()
        half[:, 0] += stator_inner * np.cos(2 * np.pi / n)
        walls = np.concatenate([half * [1, -1], (half * [1, 1])[::-1]]) @ rot.T
        bore.append(_arc_pts(stator_inner, kc - 1, kc - 1, n))
        bore.append(walls)
        k_next = (s + 1) * sp + sp // 2
        bore.append(_arc_pts(stator_inner, kc + 1, k_next - 2, n))
    bore_pts = np.concatenate(bore)
    stator = even_odd([_arc_pts(stator_outer, 0, n - 1, n), bore_pts[::-1]])
    solid_rotor = CrossSection.batch_boolean([rotor, shaft, *mags], _union_op())
    air = disc(stator_inner) - solid_rotor
    L = length
    parts = [
        Part("stator", _extrude(stator, L), 1, 1),
        Part("rotor", _extrude(rotor, L), 2, 2),
        Part("shaft", _extrude(shaft, L), 3, 3),
        Part("air gap", _extrude(air, L), 4, 4),
    ]
    parts += [Part(f"magnet {i + 1}", _extrude(m, L), 5 + i, 5 + i) for i, m in enumerate(mags)]
    return Assembly(parts, name="pm-motor")


def _union_all(solids: Sequence[Manifold]) -> Manifold:
    """Union by pairwise ``+`` in a balanced tree.

    Unlike ``batch_boolean``, which may just compose solids whose bounding boxes
    merely touch, ``+`` merges faces shared exactly (ring segments of a sweep).
    """
    items = list(solids)
    while len(items) > 1:
        nxt = [items[i] + items[i + 1] for i in range(0, len(items) - 1, 2)]
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _union_op() -> Any:
    from manifold3d import OpType

    return OpType.Add


# ------------------------------------------------------------------ Klein bottle
def _line(
    p0: Sequence[float], p1: Sequence[float]
) -> tuple[Callable[[FloatArray], FloatArray], Callable[[FloatArray], FloatArray], float]:
    """Straight piece from `p0` to `p1` as (point(s), tangent(s), length), s in [0, 1]."""
    a, b = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
    L = float(np.linalg.norm(b - a))
    d = (b - a) / L
    return (lambda s: a + s[:, None] * (b - a)), (lambda s: np.tile(d, (len(s), 1))), L


def _arc(
    c: Sequence[float], r: float, a0: float, a1: float
) -> tuple[Callable[[FloatArray], FloatArray], Callable[[FloatArray], FloatArray], float]:
    """Circular piece about `c` of radius `r` from angle `a0` to `a1` (radians)."""
    cx, cy = c
    sg = np.sign(a1 - a0)

    def f(s: FloatArray) -> FloatArray:
        t = a0 + (a1 - a0) * s
        return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]

    def df(s: FloatArray) -> FloatArray:
        t = a0 + (a1 - a0) * s
        return sg * np.c_[-np.sin(t), np.cos(t)]

    return f, df, abs(a1 - a0) * r


def _samples(pieces: Sequence[tuple[Any, Any, float]], ds: float) -> tuple[FloatArray, FloatArray, IntArray]:
    """Sample tangent-continuous pieces about every `ds`: points (k, 2), unit tangents (k, 2), piece of each."""
    pts, tans, which = [], [], []
    for i, (f, df, L) in enumerate(pieces):
        k = max(2, int(np.ceil(L / ds)))
        s = np.linspace(0.0, 1.0, k + 1)
        if i > 0:
            s = s[1:]
        pts.append(f(s))
        d = df(s)
        tans.append(d / np.linalg.norm(d, axis=1, keepdims=True))
        which.append(np.full(len(s), i))
    return np.concatenate(pts), np.concatenate(tans), np.concatenate(which)


@register_model("klein-bottle")
def klein_bottle(
    body_radius: float = 1.0,
    neck_radius: float = 0.25,
    wall: float = 0.08,
    height: float = 3.0,
    shoulder: float = 0.5,
    reach: float = 2.2,
    pierce_height: float = 1.0,
    n_around: int = 20,
    ds: float = 0.08,
) -> Assembly:
    """A thick-walled Klein-bottle-shaped solid: the neck passes back through the body wall.

    The body is a wall of thickness `wall` around a meridian curve revolved about
    the z axis: the inner neck rising inside the body, the bottom fold (half a
    torus) and the bulb narrowing to the neck at `height`.  The neck is a swept
    tube of the same wall leaving the top, arching over to x = `reach`, coming down,
    turning inward at `pierce_height`, passing through the body wall and turning
    down into the inner neck.  Where it passes the wall, the neck's channel is cut
    through it.  Ring solids of consecutive samples share their end faces vertex
    for vertex, so the union is exact; the result is one valid closed 2-manifold.
    `n_around` vertices per ring, samples about every `ds` along the curves.

    Parts: ``klein bottle`` (marker 1, region 1).
    """
    rn, rb, t, n = neck_radius, body_radius, wall, n_around
    if n % 2:
        raise GeometryError("klein-bottle: `n_around` must be even")
    if not (0 < t < rn < rb and reach > rb + 2 * rn + t):
        raise GeometryError("klein-bottle: need 0 < wall < neck_radius < body_radius and the neck clear of the body")
    rho = (rb - rn) / 2  # bottom fold radius
    r2 = 0.4 * pierce_height  # bend into the inner neck
    zf = 0.5 * (pierce_height - r2)  # fold centre height
    za = pierce_height - r2  # top of the inner neck
    ztop = height

    # the bulb: straight body, shoulder arc, straight slope, neck arc, straight neck.
    # Lines and arcs only: consecutive facets either lie in one plane exactly or
    # turn by a clear angle (TetGen treats nearly coplanar facets as coplanar).
    phi, Rs, Rn = np.pi / 3, shoulder, 0.3 * shoulder / 0.5
    lam = (rb - rn - (Rs + Rn) * (1 - np.cos(phi))) / np.sin(phi)
    z2 = ztop - 0.5
    z1 = z2 - (Rs + Rn) * np.sin(phi) - lam * np.cos(phi)
    if not (lam > 0 and z1 > pierce_height + rn + t):
        raise GeometryError("klein-bottle: the shoulder does not fit between the pierce height and the top")
    b_end = (rb - Rs * (1 - np.cos(phi)), z1 + Rs * np.sin(phi))
    d_start = (rn + Rn * (1 - np.cos(phi)), z2 - Rn * np.sin(phi))
    P, T, _ = _samples(
        [
            _line((rn, za), (rn, zf)),
            _arc((rn + rho, zf), rho, np.pi, 2 * np.pi),
            _line((rb, zf), (rb, z1)),
            _arc((rb - Rs, z1), Rs, 0.0, phi),
            _line(b_end, d_start),
            _arc((rn + Rn, z2), Rn, np.pi + phi, np.pi),
            _line((rn, z2), (rn, ztop)),
        ],
        ds,
    )
    N = np.c_[T[:, 1], -T[:, 0]]  # meridian normal (outward on the bulb)
    ang = 2 * np.pi * np.arange(n) / n
    cos, sin = np.cos(ang), np.sin(ang)

    def hring(r: float, z: float) -> FloatArray:
        return np.c_[r * cos, r * sin, np.full(n, z)]

    A = [hring(*(p - 0.5 * t * q)) for p, q in zip(P, N)]
    B = [hring(*(p + 0.5 * t * q)) for p, q in zip(P, N)]
    # circle ids: A[k] = 2k, B[k] = 2k + 1; the neck's rings follow
    m = len(P)
    pieces = [
        _manifold(*_ring_mesh([A[k], B[k], B[k + 1], A[k + 1]], [2 * k, 2 * k + 1, 2 * k + 3, 2 * k + 2]))
        for k in range(m - 1)
    ]

    # the neck, in the xz plane
    X, h1, r3, zp = reach, 0.3, 0.4, pierce_height
    Q, TQ, piece_of = _samples(
        [
            _line((0.0, ztop), (0.0, ztop + h1)),
            _arc((X / 2, ztop + h1), X / 2, np.pi, 0.0),
            _line((X, ztop + h1), (X, zp + r3)),
            _arc((X - r3, zp + r3), r3, 0.0, -np.pi / 2),
            _line((X - r3, zp), (r2, zp)),
            _arc((r2, zp - r2), r2, np.pi / 2, np.pi),
        ],
        ds,
    )
    e2 = np.array([0.0, 1.0, 0.0])
    C3 = np.c_[Q[:, 0], np.zeros(len(Q)), Q[:, 1]]
    T3 = np.c_[TQ[:, 0], np.zeros(len(Q)), TQ[:, 1]]
    E1 = np.cross(e2, T3)

    def sring(i: int, r: float) -> FloatArray:
        return C3[i] + r * (cos[:, None] * E1[i] + sin[:, None] * e2)

    Ri = [sring(i, rn - t / 2) for i in range(len(Q))]
    Ro = [sring(i, rn + t / 2) for i in range(len(Q))]
    # the end rings are the body's rings, vertex for vertex (the last one seen from below)
    Ri[0], Ro[0] = A[-1], B[-1]
    perm = (n // 2 - np.arange(n)) % n
    Ri[-1], Ro[-1] = B[0][perm], A[0][perm]
    nq = len(Q)
    iid = [2 * m + 2 * i for i in range(nq)]
    oid = [2 * m + 2 * i + 1 for i in range(nq)]
    iid[0], oid[0] = 2 * (m - 1), 2 * (m - 1) + 1
    iid[-1], oid[-1] = 1, 0
    pieces += [
        _manifold(*_ring_mesh([Ri[i], Ro[i], Ro[i + 1], Ri[i + 1]], [iid[i], oid[i], oid[i + 1], iid[i + 1]]))
        for i in range(nq - 1)
    ]
    # the body is cut by a cylinder of the neck's mid-wall radius where the neck
    # passes: its surface lies inside the neck wall, so nothing coincides
    body = _union_all(pieces[: m - 1])
    x0, x1 = rb - 3 * t - rn, rb + 3 * t + rn
    cut = Manifold.cylinder(x1 - x0, rn, rn, 4 * n).rotate([0.0, 90.0, 0.0]).translate([x0, 0.0, zp])
    solid = _union_all([body - cut, _union_all(pieces[m - 1 :])])
    return Assembly([Part("klein bottle", solid, 1, 1)], name="klein-bottle")


# ------------------------------------------------------------------ turbocompressor
def _sweep_rod(pieces: Sequence[tuple[Any, Any, float]], radius: float, n: int, ds: float) -> Manifold:
    """A solid round rod of `radius` along a tangent-continuous path in the xz plane, as one mesh.

    The path must not come back on itself (no self-intersection is resolved).
    """
    Q, TQ, _ = _samples(pieces, ds)
    ang = 2 * np.pi * np.arange(n) / n
    e2 = np.array([0.0, 1.0, 0.0])
    C3 = np.c_[Q[:, 0], np.zeros(len(Q)), Q[:, 1]]
    T3 = np.c_[TQ[:, 0], np.zeros(len(Q)), TQ[:, 1]]
    E1 = np.cross(e2, T3)
    k = len(Q)
    rings = C3[:, None, :] + radius * (np.cos(ang)[None, :, None] * E1[:, None, :] + np.sin(ang)[None, :, None] * e2)
    pts = np.concatenate([rings.reshape(-1, 3), C3[[0, -1]]])
    bands = np.concatenate([_band(i * n, (i + 1) * n, n, False) for i in range(k - 1)])
    j = np.arange(n)
    caps = np.concatenate(
        [
            np.stack([np.full(n, k * n), (j + 1) % n, j], 1),
            np.stack([np.full(n, k * n + 1), (k - 1) * n + j, (k - 1) * n + (j + 1) % n], 1),
        ]
    )
    tris = np.concatenate([bands, caps]).astype(np.int64)
    p = pts[tris]
    if np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() < 0:
        tris = tris[:, ::-1]
    return _manifold(pts, tris)


def _bladed_wheel(
    hub: FloatArray,
    n_blades: int,
    r0: float,
    r1: float,
    z0: float,
    z1: float,
    thickness: float,
    tip: FloatArray,
    n_seg: int,
    twist: float,
) -> Manifold:
    """A hub (revolved `hub` profile, (k, 2) in r, z) with `n_blades` thin radial blades.

    Each blade is a plate ``[r0, r1] x thickness x [z0, z1]`` trimmed by the revolved
    `tip` envelope and turned by `twist` degrees about its radial axis.
    """
    hub_solid = Manifold.revolve(CrossSection([hub]), n_seg)
    env = Manifold.revolve(CrossSection([tip]), n_seg)
    plate = Manifold.cube([r1 - r0, thickness, z1 - z0]).translate([r0, -thickness / 2, 0.0])
    plate = plate.translate([0.0, 0.0, -(z1 - z0) / 2]).rotate([twist, 0.0, 0.0]).translate([0.0, 0.0, (z0 + z1) / 2])
    blade = plate ^ env
    blades = [blade.rotate([0.0, 0.0, 360.0 * k / n_blades]) for k in range(n_blades)]
    return Manifold.batch_boolean([hub_solid, *blades], _union_op())


@register_model("turbocompressor")
def turbocompressor(
    n_compressor_blades: int = 12,
    n_turbine_blades: int = 16,
    blade_thickness: float = 0.08,
    shaft_radius: float = 0.3,
    chamber_radii: tuple[float, float] = (0.8, 2.2),
    pipe_radius: float = 0.28,
    n_seg: int = 48,
) -> Assembly:
    """A small gas-turbine-like device: compressor, combustion chamber, turbine, manifolds.

    Along the z axis: a compressor wheel (hub and twisted blades) in a casing
    ring, a shaft whose end faces sit on both wheel hubs, an annular combustion
    chamber around the shaft, and a turbine wheel; an inlet manifold pipe runs
    from the casing to the chamber and an outlet manifold from the chamber to
    the turbine.  The pipes are cut by the parts they enter (``resolve="csg"``),
    so they share an interface with them.  7 parts, as the paper's 7 colour
    markers; marker = region attribute = position in the list.
    """
    n = n_seg
    ri, ro = chamber_radii
    # compressor wheel: hub from z = -1 (nose) to 0 (back face on the shaft)
    hub_c = np.array(
        [[0.0, -1.0], [0.45, -1.0], [0.6, -0.7], [0.85, -0.45], [1.2, -0.25], [1.6, -0.12], [1.6, 0.0], [0.0, 0.0]]
    )
    tip_c = np.array([[0.0, -1.2], [0.9, -1.2], [1.5, -0.7], [1.8, -0.3], [1.8, 0.05], [0.0, 0.05]])
    wheel_c = _bladed_wheel(hub_c, n_compressor_blades, 0.2, 1.78, -1.0, -0.05, blade_thickness, tip_c, n, 25.0)
    casing_prof = _rounded_rect(2.0, -1.3, 2.6, 0.3, 0.15, 3)
    casing = Manifold.revolve(CrossSection([casing_prof]), n)
    shaft = Manifold.cylinder(4.0, shaft_radius, shaft_radius, n // 2)
    chamber_prof = _rounded_rect(ri, 1.0, ro, 3.0, 0.3, 4)
    chamber = Manifold.revolve(CrossSection([chamber_prof]), n)
    # the rim is 0.25 high: the twisted blades' lower edges (z 4.05-4.09) cross its side
    # well inside, and their faces meet the cone away from the rim's edge.  With a 0.15
    # rim, TetGen's finest mesh had zero-volume tets and 0.7-degree boundary triangles
    # where the blade faces met the cone just above the edge
    hub_t = np.array([[0.0, 4.0], [1.3, 4.0], [1.3, 4.25], [0.9, 4.45], [0.5, 4.8], [0.0, 4.8]])
    tip_t = np.array([[0.0, 3.95], [1.55, 3.95], [1.55, 4.5], [1.0, 4.85], [0.0, 4.85]])
    wheel_t = _bladed_wheel(hub_t, n_turbine_blades, 0.2, 1.55, 4.02, 4.8, blade_thickness, tip_t, n, -30.0)
    ds = 0.15
    inlet = _sweep_rod(
        [
            _line((2.3, -0.5), (3.0, -0.5)),
            _arc((3.0, 0.1), 0.6, -np.pi / 2, 0.0),
            _line((3.6, 0.1), (3.6, 1.4)),
            _arc((3.0, 1.4), 0.6, 0.0, np.pi / 2),
            _line((3.0, 2.0), (1.9, 2.0)),
        ],
        pipe_radius,
        16,
        ds,
    ).rotate([0.0, 0.0, 90.0])
    outlet = _sweep_rod(
        [
            _line((1.5, 2.7), (1.5, 3.3)),
            _arc((2.1, 3.3), 0.6, np.pi, np.pi / 2),
            _line((2.1, 3.9), (2.3, 3.9)),
            _arc((2.3, 4.5), 0.6, -np.pi / 2, 0.0),
            _line((2.9, 4.5), (2.9, 5.0)),
        ],
        pipe_radius,
        16,
        ds,
    ).rotate([0.0, 0.0, -90.0])
    parts = [
        Part("casing", casing, 1, 1),
        Part("compressor wheel", wheel_c, 2, 2),
        Part("shaft", shaft, 3, 3),
        Part("combustion chamber", chamber, 4, 4),
        Part("turbine wheel", wheel_t, 5, 5),
        Part("inlet manifold", inlet, 6, 6),
        Part("outlet manifold", outlet, 7, 7),
    ]
    return Assembly(parts, name="turbocompressor", resolve="csg")


from .blender import from_blend  # noqa: E402,F401  (Blender scenes: bpy is imported only when called)
