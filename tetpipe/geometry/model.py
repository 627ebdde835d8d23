"""The solid model: :class:`Part` (a named closed solid), :class:`Air` and :class:`Assembly` (-> one PLC)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from manifold3d import Error, Manifold

from .._typing import ArrayLike, FloatArray, IntArray
from ..errors import GeometryError
from ..poly import PLC
from . import _plcbuild as _pb

__all__ = ["Part", "Air", "Assembly", "REL_TOL"]

#: relative tolerance (of the assembly's bounding-box diagonal) for coincidence
REL_TOL = 1e-9


# ---------------------------------------------------------------------------- parts
def _face_markers(part: Part, n: int) -> IntArray:
    """(n,) int32 marker per triangle of ``part.surface()``: its ``info["face_markers"]`` by manifold3d face id.

    ``info["face_markers"]`` (one per triangle of the mesh the solid was built from, with
    ``face_id = arange``) and ``info["face_marker_mesh"]`` (that mesh's original id) travel
    through manifold3d's booleans as face ids; triangles of another mesh get ``part.marker``.
    """
    fm = part.info.get("face_markers")
    out = np.full(n, part.marker, np.int32)
    if fm is None:
        return out
    m = part.solid.to_mesh64()
    fid = np.asarray(m.face_id, np.int64)
    runs = np.asarray(m.run_index, np.int64) // 3
    orig = np.repeat(np.asarray(m.run_original_id, np.int64), np.diff(runs))
    if len(fid) != n or len(orig) != n:
        return out
    mine = (orig == int(part.info.get("face_marker_mesh", -1))) & (fid >= 0) & (fid < len(fm))
    out[mine] = np.asarray(fm, np.int32)[fid[mine]]
    return out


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
    info : dict
        Where it came from, e.g. ``info["repair"]``, the
        :class:`~tetpipe.geometry.repair.RepairReport` of ``from_surface(..., repair=True)``.
    """

    name: str
    solid: Manifold
    marker: int = 1
    region_attribute: int = 1
    max_volume: float | None = None
    hole: bool = False
    info: dict[str, Any] = field(default_factory=dict, repr=False)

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
        fields = {
            k: getattr(self, k) for k in ("name", "solid", "marker", "region_attribute", "max_volume", "hole", "info")
        }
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
            from .. import recommendations

            recommendations.ensure_valid(plc, stacklevel=3)
        return plc

    def _build_plc(self) -> PLC:
        """One conforming multi-region PLC of all parts (and the air box).

        Returns
        -------
        PLC
            Polygon facets (coplanar triangles merged; facet holes where a facet
            has holes; a facet with two straight runs on one line as its
            triangles), facet markers per part and per interface (see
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
        # per-triangle markers (a surface file's groups) where a part carries them, else the part's
        tri_marker = np.concatenate([_face_markers(p, len(s[1])) for p, s in zip(self.parts, surfs)])
        upts, vmap = _pb.merge_vertices(pts, tol)
        tris = vmap[tris]
        nondeg = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 2] != tris[:, 0])
        tris, tri_part, tri_marker = tris[nondeg], tri_part[nondeg], tri_marker[nondeg]

        # coplanar triangles merge within one part and one marker
        _, tri_key = np.unique(np.c_[tri_part, tri_marker], axis=0, return_inverse=True)
        group, normals, origins = _pb.coplanar_groups(upts, tris, tri_key.reshape(-1), 1e-3 * tol)
        ng = len(normals)
        group_part = np.zeros(ng, np.int64)
        group_part[group] = tri_part
        group_marker = np.zeros(ng, np.int32)
        group_marker[group] = tri_marker
        loops = _pb.group_loops(upts, tris, group, normals)

        names = [p.name for p in self.parts]
        newv = _pb._NewVertices(len(upts), tol)
        facets: list[_pb.Facet] = []
        facet_normal: list[FloatArray] = []
        facet_group: list[int] = []  # the coplanar group of a single-part facet, -1 for overlaid ones
        in_bucket = np.zeros(ng, bool)
        for members in _pb.plane_buckets(upts, loops, normals, origins, group_part, diag, 10 * tol):
            in_bucket[members] = True
            got = _pb.overlay_bucket(upts, members, loops, normals, origins, group_part, names, tol, diag, newv)
            facets.extend(f for f, _ in got)
            facet_group.extend([-1] * len(got))
            facet_normal.extend(n for _, n in got)
        for g in np.flatnonzero(~in_bucket):
            facets.append(_pb.Facet(loops[g], [], (int(group_part[g]),)))
            facet_group.append(int(g))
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
        # a facet with two straight runs on one line (a notch in a straight side) can lose
        # all its triangles in TetGen's facet triangulation: it goes as triangles
        fo = np.cumsum([0] + [len(f.loops) for f in facets])
        inner_pts, tris_of = _pb.split_fragile_facets(
            allpts, [flat_loops[fo[i] : fo[i + 1]] for i in range(len(facets))], facet_normal, 1e-3 * tol
        )
        allpts = np.concatenate([allpts, inner_pts])
        if any(t is not None for t in tris_of):
            new_facets: list[_pb.Facet] = []
            new_group: list[int] = []
            new_loops: list[IntArray] = []
            for i, (f, t) in enumerate(zip(facets, tris_of)):
                if t is None:
                    new_facets.append(f)
                    new_group.append(facet_group[i])
                    new_loops.extend(flat_loops[fo[i] : fo[i + 1]])
                else:  # the triangles cover the facet: its hole points are not needed
                    new_facets.extend(_pb.Facet([lp], [], f.owners) for lp in t)
                    new_group.extend([facet_group[i]] * len(t))
                    new_loops.extend(t)
            facets, flat_loops, facet_group = new_facets, new_loops + flat_loops[fo[-1] :], new_group

        part_marker = np.array([p.marker for p in self.parts], np.int32)
        markers = np.array(
            [
                (group_marker[g] if g >= 0 else part_marker[f.owners[0]])
                if len(f.owners) == 1
                else self.interface_marker(names[f.owners[0]], names[f.owners[1]])
                for f, g in zip(facets, facet_group)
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
