"""Blender as a source of solids, and tetpipe models back into Blender.

The paper's integration (section "Application of the Integration Strategy") is a
Python script inside Blender that walks the object, mesh and material datablocks
of every solid in a scene and writes ONE ``.poly`` for the group, with a facet
marker per material.  This module does both directions through Blender as a
Python module (``bpy``, the optional extra ``tetpipe[blender]``; imported only
when a function here is called):

* :func:`from_blend` opens a ``.blend`` headless and returns an
  :class:`~tetpipe.geometry.Assembly`, one :class:`~tetpipe.geometry.Part` per
  mesh object (cameras, lights and other object types are ignored).  Each
  object's *evaluated* mesh is taken (modifiers applied, e.g. a Subdivision
  Surface, the paper's third recommendation done in Blender) with its
  ``matrix_world`` applied in float64.  Open or non-manifold objects raise
  :class:`~tetpipe.errors.GeometryError` naming the object and a Blender vertex.
* :func:`read_blend` / :func:`from_scene` return the :class:`BlendScene` behind
  it: per object the world points, Blender's own faces (quads and n-gons kept
  as polygons) and their triangulation, markers and region attributes.
  :meth:`BlendScene.to_plc` is the paper's ``.poly`` layout (one facet per
  Blender face, a marker per material, a hole point per hole object, a region
  seed per solid); :meth:`BlendScene.to_assembly` builds the Parts.
* :func:`export_scene` runs INSIDE Blender (Text Editor, or
  ``blender --background --python script.py``) and writes that ``.poly`` for
  the open scene in one call.
* :func:`to_blend` writes an Assembly into a ``.blend`` (one object per part,
  a material per marker) so tetpipe models can be edited in Blender.  Blender
  stores coordinates as float32; the float64 coordinates ride along in integer
  point attributes and are used again for every vertex Blender did not move, so
  a round trip keeps part volumes to round-off.

Markers and region attributes
-----------------------------
``marker_by`` picks the default numbering, custom properties override it:

* ``"material"`` (the paper): materials numbered 1, 2, ... in order of first
  use (objects in name order, then their slots); every face gets its
  material's number as facet marker, every object its main material's number
  (the one most of its faces use) as marker and region attribute.  Objects
  without a material share one number.
* ``"object"``: objects numbered 1, 2, ... in name order.
* ``"property"``: every object (or its main material) must carry the custom
  property ``tetpipe_marker``.

Custom properties (Object Properties > Custom Properties in Blender):
``tetpipe_marker`` and ``tetpipe_region`` (int) on an object win over
everything; on a material they win over the ``"material"`` numbering
(``tetpipe_marker = -417148`` reproduces the paper's colour codes).
``tetpipe_max_volume`` (float) on an object sets its region volume bound,
``tetpipe_hole`` (bool) makes it a volume hole (the paper's Part 3).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ._blender_bpy import (
    CO64,
    PLANAR_TOL,
    PROP_ASSEMBLY,
    PROP_HOLE,
    PROP_MARKER,
    PROP_MAX_VOLUME,
    PROP_REGION,
    _as_int,
    _blender_says,
    _bpy,
    _captured,
    _planar,
    _prop,
    _read_object,
    to_blend,
)
from ._kernels import locate
from ._kernels.arrays import ranges
from ._kernels.shells import enclosed_volume
from ._typing import FloatArray, Int32Array, IntArray
from .errors import GeometryError, OptionError
from .poly import PLC, write_poly

if TYPE_CHECKING:
    from .geometry import Assembly

__all__ = [
    "BlendObject",
    "BlendScene",
    "from_blend",
    "read_blend",
    "from_scene",
    "export_scene",
    "to_blend",
    "MarkerBy",
    "PROP_MARKER",
    "PROP_REGION",
    "PROP_MAX_VOLUME",
    "PROP_HOLE",
    "PROP_ASSEMBLY",
    "CO64",
    "PLANAR_TOL",
]

MarkerBy = Literal["material", "object", "property"]


# ---------------------------------------------------------------------------- data
def _ro(a: Any, dtype: Any) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BlendObject:
    """One Blender mesh object as tetpipe reads it (world coordinates, evaluated mesh).

    Parameters
    ----------
    name : str
        The object's name (unique in a .blend).
    points : (n, 3) float64
        World coordinates of the vertices used by faces.
    polygon_vertices : (s,) int64
        Blender's faces (triangles, quads, n-gons), concatenated, ids into `points`,
        counter-clockwise seen from outside.
    polygon_offsets : (p + 1,) int64
        Start of each face in `polygon_vertices`.
    triangles : (t, 3) int64
        Blender's triangulation of the faces (``Mesh.loop_triangles``).
    triangle_polygons : (t,) int64
        Face of each triangle.
    polygon_markers : (p,) int32
        Facet marker of each face (its material's, see the module notes).
    marker : int
        Marker of the object (its main material's, or its own).
    region_attribute : int
    max_volume : float or None
    hole : bool
    material : str or None
        Name of the main material.
    vertex_ids : (n,) int64
        Index of each point in Blender's evaluated mesh (for messages).
    """

    name: str
    points: FloatArray
    polygon_vertices: IntArray
    polygon_offsets: IntArray
    triangles: IntArray
    triangle_polygons: IntArray
    polygon_markers: Int32Array
    marker: int
    region_attribute: int
    max_volume: float | None = None
    hole: bool = False
    material: str | None = None
    vertex_ids: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "points", _ro(self.points, np.float64).reshape(-1, 3))
        for k in ("polygon_vertices", "polygon_offsets", "triangle_polygons", "vertex_ids"):
            s(self, k, _ro(getattr(self, k), np.int64).reshape(-1))
        s(self, "triangles", _ro(self.triangles, np.int64).reshape(-1, 3))
        s(self, "polygon_markers", _ro(self.polygon_markers, np.int32).reshape(-1))

    @property
    def n_polygons(self) -> int:
        """Number of polygons of the object's mesh."""
        return len(self.polygon_offsets) - 1

    @property
    def polygon_sizes(self) -> IntArray:
        """(p,) int64: vertices per face."""
        return np.diff(self.polygon_offsets)

    @property
    def volume(self) -> float:
        """Enclosed volume (Eq. 1 summed over the triangles)."""
        return enclosed_volume(self.points, self.triangles)

    def planar(self) -> np.ndarray:
        """(p,) bool: faces whose vertices lie in one plane (within :data:`PLANAR_TOL` x diagonal)."""
        return _planar(self.points, self.polygon_vertices, self.polygon_offsets)

    def __repr__(self) -> str:
        kind = "hole" if self.hole else f"region={self.region_attribute}"
        return (
            f"BlendObject({self.name!r}, points={len(self.points)}, faces={self.n_polygons}, "
            f"marker={self.marker}, {kind})"
        )


@dataclass(frozen=True, eq=False)
class BlendScene:
    """The mesh objects of a Blender scene, read by :func:`read_blend` or :func:`from_scene`.

    Parameters
    ----------
    objects : tuple of BlendObject
    name : str
        The Assembly's name (stored by :func:`to_blend`, else the file stem or scene name).
    interface_markers : dict
        ``{(name_a, name_b): marker}`` stored by :func:`to_blend`.
    air : dict or None
        The air box stored by :func:`to_blend` (``margin``, ``attribute``, ``marker``, ``max_volume``).
    """

    objects: tuple[BlendObject, ...]
    name: str = "blend"
    interface_markers: dict[tuple[str, str], int] = field(default_factory=dict)
    air: dict[str, Any] | None = None

    def __getitem__(self, name: str) -> BlendObject:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)

    def markers(self) -> dict[str, int]:
        """Marker of every object, by name."""
        return {o.name: o.marker for o in self.objects}

    def to_assembly(self) -> Assembly:
        """One :class:`~tetpipe.geometry.Part` per object, from Blender's triangulation of its faces.

        The Part's solid is a ``manifold3d.Manifold`` of the triangles;
        :meth:`~tetpipe.geometry.Assembly.to_plc` merges coplanar triangles back
        into polygon facets (a Blender quad that is planar comes back as one
        facet) and makes touching objects conform.  An object whose faces use
        several materials becomes one Part with its main material's marker (a
        :class:`UserWarning` says so); :meth:`to_plc` keeps the marker per face.

        Raises
        ------
        GeometryError
            Naming the object: inward or inconsistent orientation (from
            :func:`~tetpipe.geometry.from_surface`), or two objects overlapping.
        """
        from .geometry import Air, Assembly, from_surface

        parts = []
        for o in self.objects:
            used = np.unique(o.polygon_markers)
            if len(used) > 1:
                warnings.warn(
                    f"object {o.name!r}: its faces use {len(used)} markers ({', '.join(map(str, used.tolist()))}); "
                    f"the Part keeps one, {o.marker} (main material {o.material!r}); BlendScene.to_plc() keeps all",
                    UserWarning,
                    stacklevel=2,
                )
            try:
                parts.append(
                    from_surface(
                        (np.array(o.points), np.array(o.triangles)),  # writable copies for manifold3d
                        o.name,
                        marker=o.marker,
                        region_attribute=o.region_attribute,
                        max_volume=o.max_volume,
                        hole=o.hole,
                    )
                )
            except GeometryError as exc:
                raise GeometryError(f"Blender object {exc}") from None
        names = {p.name for p in parts}
        im = {k: v for k, v in self.interface_markers.items() if k[0] in names and k[1] in names}
        air = None
        if self.air is not None:
            a = self.air
            air = Air(tuple(float(x) for x in a["margin"]), int(a["attribute"]), int(a["marker"]), a.get("max_volume"))
        return Assembly(parts, self.name, None, im, air)

    def to_plc(self, nonplanar: Literal["triangulate", "keep"] = "triangulate") -> PLC:
        """The paper's ``.poly`` content: one facet per Blender face, a marker per material.

        Points are listed object after object (as the paper's script did; no
        vertices are merged, so objects should not touch: for touching objects
        use ``to_assembly().to_plc()``, which conforms them).

        Parameters
        ----------
        nonplanar : {"triangulate", "keep"}
            A non-planar face (e.g. after a Subdivision Surface) is not a valid
            TetGen facet: ``"triangulate"`` replaces it by Blender's triangles of
            it (same markers), ``"keep"`` writes it as it is, like the paper.

        Returns
        -------
        PLC
            Facets, facet markers, a hole point per hole object (Part 3), and a
            region seed ``x, y, z, attribute, max_volume`` per solid (Part 4).
        """
        if nonplanar not in ("triangulate", "keep"):
            raise OptionError(f"`nonplanar` must be 'triangulate' or 'keep', got {nonplanar!r}")
        pts, pvs, sizes, marks = [], [], [], []
        off = 0
        for o in self.objects:
            pv, po, tris, tp = o.polygon_vertices, o.polygon_offsets, o.triangles, o.triangle_polygons
            sz = np.diff(po)
            keep = np.ones(o.n_polygons, bool) if nonplanar == "keep" else (o.planar() | (sz == 3))
            # pieces: the kept faces whole, the others as their triangles, in face order
            kp = np.flatnonzero(keep)
            tt = np.flatnonzero(~keep[tp])
            key = np.concatenate([kp, tp[tt]])
            sub = np.concatenate([np.full(len(kp), -1), tt])
            order = np.lexsort((sub, key))
            piece_sizes = np.concatenate([sz[kp], np.full(len(tt), 3)])[order]
            kept_rows = pv[ranges(po[kp], sz[kp])]
            starts = np.concatenate([[0], np.cumsum(sz[kp])])
            piece_start = np.concatenate([starts[:-1], starts[-1] + 3 * np.arange(len(tt))])[order]
            flat = np.concatenate([kept_rows, tris[tt].reshape(-1)])
            pvs.append(flat[ranges(piece_start, piece_sizes)] + off)
            sizes.append(piece_sizes)
            marks.append(o.polygon_markers[key[order]])
            pts.append(o.points)
            off += len(o.points)
        allpts = np.concatenate(pts)
        size = np.concatenate(sizes)
        seeds = _seeds(self.objects)
        holes = [s for o, s in zip(self.objects, seeds) if o.hole]
        regions = [
            [*s, o.region_attribute, -1.0 if o.max_volume is None else float(o.max_volume)]
            for o, s in zip(self.objects, seeds)
            if not o.hole
        ]
        return PLC(
            points=allpts,
            polygon_vertices=np.concatenate(pvs),
            polygon_offsets=np.concatenate([[0], np.cumsum(size)]),
            facet_offsets=np.arange(len(size) + 1),
            facet_markers=np.concatenate(marks),
            holes=np.asarray(holes, np.float64).reshape(-1, 3),
            regions=np.asarray(regions, np.float64).reshape(-1, 5),
            name=self.name,
        )

    def __repr__(self) -> str:
        return f"BlendScene({self.name!r}, objects={[o.name for o in self.objects]})"


# ---------------------------------------------------------------------------- kernels
def _seeds(objects: Sequence[BlendObject], n_try: int = 16) -> list[FloatArray]:
    """A point strictly inside each object and outside every other one.

    The inward ray from an object's largest triangles stops at the first hit
    with ANY object's surface, so a seed never lands in a nested object
    (:func:`tetpipe._kernels.locate.seed_inside` with the others as obstacles).
    """
    tri_all = [o.points[o.triangles] for o in objects]
    out = []
    for k, (o, t) in enumerate(zip(objects, tri_all)):
        others = [x for j, x in enumerate(tri_all) if j != k]
        best = locate.seed_inside(t, np.concatenate(others) if others else None, n_try=n_try)
        if best is None:
            raise GeometryError(f"Blender object {o.name!r}: no point inside it found (is it closed and outward oriented?)")
        out.append(best)
    return out


def _walk(bpy: Any, objects: str | Sequence[str] | None, marker_by: str, where: str) -> list[BlendObject]:
    """The paper's four loops over datablocks: objects -> mesh (evaluated) -> materials -> markers."""
    if marker_by not in ("material", "object", "property"):
        raise OptionError(f"`marker_by` must be 'material', 'object' or 'property', got {marker_by!r}")
    scene = bpy.context.scene
    if scene is None:
        raise GeometryError(f"{where}: no scene")
    in_scene = {o.name for o in scene.objects}
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.name in in_scene]
    if objects is None:
        obs = meshes
    else:
        names = [objects] if isinstance(objects, str) else list(objects)
        obs = []
        for nm in names:
            ob = bpy.data.objects.get(nm)
            if ob is None or ob.name not in in_scene:
                have = ", ".join(repr(o.name) for o in meshes) or "none"
                raise GeometryError(f"{where}: no object {nm!r} in scene {scene.name!r} (mesh objects: {have})")
            if ob.type != "MESH":
                raise GeometryError(f"{where}: object {nm!r} is a {ob.type}, not a MESH")
            obs.append(ob)
    if not obs:
        raise GeometryError(f"{where}: scene {scene.name!r} has no mesh objects (cameras, lights and other types are ignored)")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    data = [_read_object(ob, depsgraph) for ob in obs]

    # materials in order of first use: objects in order, then their used slots
    slots = [[s.material for s in ob.material_slots] for ob in obs]
    face_mat: list[list[Any]] = []
    mat_index: dict[Any, int] = {}
    for sl, d in zip(slots, data):
        mi = np.clip(d["material_index"], 0, max(len(sl) - 1, 0))
        mats = [sl[i] if sl else None for i in range(max(len(sl), 1))]
        face_mat.append(mats)
        for i in np.unique(mi):
            key = None if mats[i] is None else mats[i].name
            mat_index.setdefault(key, len(mat_index) + 1)
        d["material_index"] = mi

    def mat_marker(mat: Any) -> int | None:
        v = _prop(mat, PROP_MARKER)
        if v is not None:
            return _as_int(v, f"material {mat.name!r}: custom property {PROP_MARKER!r}")
        if marker_by == "material":
            return mat_index[None if mat is None else mat.name]
        return None

    out = []
    for k, (ob, d, mats) in enumerate(zip(obs, data, face_mat)):
        mi = d["material_index"]
        main = mats[int(np.bincount(mi, minlength=len(mats)).argmax())] if len(mi) else mats[0]
        om = _prop(ob, PROP_MARKER)
        if om is not None:
            marker = _as_int(om, f"object {ob.name!r}: custom property {PROP_MARKER!r}")
        elif marker_by == "object":
            marker = k + 1
        else:
            mm = mat_marker(main)
            if mm is None:
                raise GeometryError(
                    f"{where}: object {ob.name!r} has no custom property {PROP_MARKER!r} (nor has its material "
                    f"{None if main is None else main.name!r}), which marker_by='property' needs"
                )
            marker = mm
        if om is not None or marker_by == "object":
            face_markers = np.full(len(mi), marker, np.int32)
        else:
            per_slot = [mat_marker(m) for m in mats]
            face_markers = np.array([marker if v is None else v for v in per_slot], np.int64)[mi].astype(np.int32)
        orr = _prop(ob, PROP_REGION)
        mr = _prop(main, PROP_REGION) if marker_by != "object" else None
        if orr is not None:
            region = _as_int(orr, f"object {ob.name!r}: custom property {PROP_REGION!r}")
        elif mr is not None:
            region = _as_int(mr, f"material {main.name!r}: custom property {PROP_REGION!r}")
        elif marker_by == "object":
            region = k + 1
        elif marker_by == "material":
            region = mat_index[None if main is None else main.name]
        else:
            region = marker
        mv = _prop(ob, PROP_MAX_VOLUME)
        if mv is not None:
            try:
                mv = float(mv)
            except (TypeError, ValueError):
                raise GeometryError(f"object {ob.name!r}: custom property {PROP_MAX_VOLUME!r} must be a number, got {mv!r}") from None
            if not (mv > 0 and math.isfinite(mv)):
                mv = None
        out.append(
            BlendObject(
                name=ob.name,
                points=d["points"],
                polygon_vertices=d["polygon_vertices"],
                polygon_offsets=d["polygon_offsets"],
                triangles=d["triangles"],
                triangle_polygons=d["triangle_polygons"],
                polygon_markers=face_markers,
                marker=marker,
                region_attribute=region,
                max_volume=mv,
                hole=bool(_prop(ob, PROP_HOLE) or False),
                material=None if main is None else main.name,
                vertex_ids=d["vertex_ids"],
            )
        )
    return out


def _scene(bpy: Any, obs: list[BlendObject], default_name: str) -> BlendScene:
    """A BlendScene of `obs` with the name, part order, interface markers and air box :func:`to_blend` stored."""
    raw = _prop(bpy.context.scene, PROP_ASSEMBLY)
    if not raw:
        return BlendScene(tuple(obs), default_name)
    try:
        meta = json.loads(str(raw))
        im = {(str(a), str(b)): int(m) for a, b, m in meta.get("interface_markers", [])}
        order = {str(n): i for i, n in enumerate(meta.get("parts", []))}
        name, air = str(meta.get("name", default_name)), meta.get("air")
    except (ValueError, TypeError, AttributeError) as exc:
        warnings.warn(f"scene property {PROP_ASSEMBLY!r} is unreadable ({exc}); ignored", UserWarning, stacklevel=3)
        return BlendScene(tuple(obs), default_name)
    # the Assembly's part order (default interface markers depend on it); new objects after
    obs = sorted(obs, key=lambda o: (order.get(o.name, len(order)), o.name))
    if air is not None and not set(order) <= {o.name for o in obs}:
        air = None  # the box was sized around every part; a subset gets none
    return BlendScene(tuple(obs), name, im, air)


def from_scene(objects: str | Sequence[str] | None = None, marker_by: MarkerBy = "material") -> BlendScene:
    """The mesh objects of the scene open in this Blender (or bpy module), as a :class:`BlendScene`.

    Parameters
    ----------
    objects : str or sequence of str, optional
        Object names; default every mesh object of the active scene (in name
        order; cameras, lights, curves... are ignored).
    marker_by : {"material", "object", "property"}
        Default numbering of markers and region attributes (see the module notes).

    Raises
    ------
    GeometryError
        An object is open, non-manifold, inconsistently oriented or not a mesh,
        named in the message; or the scene has no mesh object.
    """
    bpy = _bpy()
    scene = bpy.context.scene
    label = getattr(scene, "name", "scene")
    return _scene(bpy, _walk(bpy, objects, marker_by, f"scene {label!r}"), label)


def read_blend(path: str | os.PathLike[str], objects: str | Sequence[str] | None = None, marker_by: MarkerBy = "material") -> BlendScene:
    """Open a ``.blend`` file headless and read its mesh objects (see :func:`from_scene`).

    The bpy module's current file is replaced by `path` (scripts in the file
    are not run).  Inside an interactive Blender, use :func:`from_scene` on the
    open file instead.

    Raises
    ------
    GeometryError
        No such file, not a .blend file, or any error of :func:`from_scene`.
    """
    bpy = _bpy()
    p = Path(path)
    if not p.is_file():
        raise GeometryError(f"{p}: no such file")
    if not bpy.app.background:
        raise OptionError(
            "read_blend/from_blend would replace the file open in this Blender; "
            "use tetpipe.blender.from_scene() on the open scene instead"
        )
    failure = None
    with _captured() as out:
        try:
            bpy.ops.wm.open_mainfile(filepath=str(p.resolve()), load_ui=False, use_scripts=False)
        except RuntimeError as exc:
            failure = str(exc).strip()
    if failure is not None:
        raise GeometryError(f"{p}: Blender cannot read it as a .blend file ({failure}){_blender_says(out, failure)}")
    return _scene(bpy, _walk(bpy, objects, marker_by, str(p)), p.stem)


def from_blend(path: str | os.PathLike[str], objects: str | Sequence[str] | None = None, marker_by: MarkerBy = "material") -> Assembly:
    """An :class:`~tetpipe.geometry.Assembly` from the mesh objects of a ``.blend`` file.

    Parameters
    ----------
    path : path
        The ``.blend`` file (read headless through the ``bpy`` module).
    objects : str or sequence of str, optional
        Object names; default every mesh object of the active scene.
    marker_by : {"material", "object", "property"}
        Where markers and region attributes come from (see the module notes;
        the custom properties ``tetpipe_marker``, ``tetpipe_region``,
        ``tetpipe_max_volume`` and ``tetpipe_hole`` override).

    Returns
    -------
    Assembly
        One Part per object, named after it, from its evaluated mesh
        (modifiers applied) in world coordinates.

    Raises
    ------
    GeometryError
        Naming the object: open, non-manifold, inconsistently or inward
        oriented, overlapping another; or a bad file.
    OptionError
        bpy is not installed (install hint).

    Examples
    --------
    >>> import tetpipe as tp
    >>> from tetpipe import blender
    >>> asm = blender.from_blend("scene.blend")  # doctest: +SKIP
    >>> mesh = tp.tetrahedralize(asm, backend="tetgen")  # doctest: +SKIP
    """
    return read_blend(path, objects, marker_by).to_assembly()


# ---------------------------------------------------------------------------- inside Blender
def export_scene(
    path: str | os.PathLike[str],
    objects: str | Sequence[str] | None = None,
    marker_by: MarkerBy = "material",
    *,
    nonplanar: Literal["triangulate", "keep"] = "triangulate",
    conforming: bool = False,
) -> Path:
    """Write the open Blender scene's solids as ONE TetGen ``.poly``, like the paper's script.

    Run it inside Blender (Text Editor: ``import tetpipe.blender as tb;
    tb.export_scene("/tmp/scene.poly")``, or ``blender --background file.blend
    --python script.py``) or after opening a file with the bpy module.

    Parameters
    ----------
    path : path
        The ``.poly`` to write.
    objects, marker_by
        As for :func:`from_scene`.
    nonplanar : {"triangulate", "keep"}
        What to do with non-planar faces (see :meth:`BlendScene.to_plc`);
        ``"keep"`` writes every face as it is, exactly like the paper.
    conforming : bool
        Go through :meth:`~tetpipe.geometry.Assembly.to_plc` instead (touching
        objects share their interface facets; coplanar faces merged).

    Returns
    -------
    Path
        `path`: Part 1 the points, Part 2 one facet per face with its
        material's marker, Part 3 a hole point per ``tetpipe_hole`` object,
        Part 4 a region seed per solid.
    """
    scene = from_scene(objects, marker_by)
    plc = scene.to_assembly().to_plc() if conforming else scene.to_plc(nonplanar)
    return write_poly(plc, path, markers=True)
