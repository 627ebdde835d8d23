"""tetpipe.blender against real Blender (the bpy module): scenes built here with bpy,
saved, read back, meshed with TetGen, volumes and markers checked against the scene;
and tetpipe models written to .blend and read back unchanged."""

from __future__ import annotations

import math
import sys
import warnings

import numpy as np
import pytest
from conftest import requires_tetgen

bpy = pytest.importorskip(
    "bpy", reason="Blender as a Python module (bpy) is not installed: pip install 'tetpipe[blender]' (Python 3.11)"
)
import bmesh  # noqa: E402  (ships with bpy)

import tetpipe as tp  # noqa: E402
from tetpipe import blender as tb  # noqa: E402
from tetpipe._blender_bpy import _coplanar_quads  # noqa: E402
from tetpipe.errors import GeometryError, OpenSurfaceError  # noqa: E402

REL = 1e-9


# ---------------------------------------------------------------------------- scene helpers
@pytest.fixture(autouse=True)
def empty_scene():
    """Every test starts from an empty Blender file (the bpy module is one global state)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield


def material(name, **props):
    m = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    for k, v in props.items():
        m[k] = v
    return m


def box(name, size=2.0, location=(0, 0, 0), mat=None, rotation=(0, 0, 0), scale=(1, 1, 1), **props):
    """A cube of edge `size` centred at the object's origin, as Blender's Add > Cube makes it (6 quads)."""
    me = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=size)
    bm.to_mesh(me)
    bm.free()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = location, rotation, scale
    if mat is not None:
        me.materials.append(material(mat) if isinstance(mat, str) else mat)
    for k, v in props.items():
        ob[k] = v
    return ob


def mesh_object(name, verts, faces):
    me = bpy.data.meshes.new(name)
    me.from_pydata([list(map(float, v)) for v in verts], [], [list(map(int, f)) for f in faces])
    me.update()
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def save(tmp_path, name="scene.blend"):
    path = tmp_path / name
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def world_det(ob):
    """det of the 3x3 part of the object's matrix_world, as Blender holds it."""
    bpy.context.view_layer.update()
    return float(np.linalg.det(np.array([list(r) for r in ob.matrix_world])[:3, :3]))


CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
CUBE_F = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


# ---------------------------------------------------------------------------- Blender -> tetpipe
@requires_tetgen
def test_two_objects_two_materials(tmp_path):
    box("Core", 2.0, (0, 0, 0), "steel")
    box("Coil", 1.0, (3, 0, 0), "copper")
    bpy.data.objects.new("Empty", None)  # an object without data, not linked: ignored
    path = save(tmp_path)

    asm = tb.from_blend(path)
    assert [p.name for p in asm.parts] == ["Coil", "Core"]  # bpy.data.objects order (by name)
    # materials numbered in order of first use: Coil's copper first
    assert {p.name: (p.marker, p.region_attribute) for p in asm.parts} == {"Coil": (1, 1), "Core": (2, 2)}
    assert asm["Core"].volume == pytest.approx(8.0, rel=1e-12)
    assert asm["Coil"].volume == pytest.approx(1.0, rel=1e-12)

    plc = asm.to_plc()  # Blender's quads come back as quad facets
    assert plc.n_facets == 12 and np.all(plc.polygon_sizes == 4)
    mesh = tp.tetrahedralize(asm, backend="tetgen", max_volume=0.1)
    mesh.validate()
    rv = mesh.region_volumes()
    assert rv[2] == pytest.approx(8.0, rel=REL) and rv[1] == pytest.approx(1.0, rel=REL)
    areas = mesh.marker_areas()
    assert set(areas) == {1, 2}
    assert areas[2] == pytest.approx(24.0, rel=REL) and areas[1] == pytest.approx(6.0, rel=REL)

    # the paper's layout: one facet per Blender face, its material's marker, a seed per solid
    scene = tb.read_blend(path)
    plc2 = scene.to_plc()
    assert plc2.n_facets == 12 and np.all(plc2.polygon_sizes == 4)
    assert sorted(plc2.facet_markers.tolist()) == [1] * 6 + [2] * 6
    assert sorted(plc2.regions[:, 3].tolist()) == [1.0, 2.0]
    mesh2 = tp.tetrahedralize(plc2, backend="tetgen")
    assert mesh2.region_volumes() == pytest.approx({1: 1.0, 2: 8.0}, rel=REL)


def test_marker_sources(tmp_path):
    steel = material("steel", tetpipe_marker=-417148)  # the paper's colour code for the combustion chamber
    box("A", 2.0, (0, 0, 0), steel)
    box("B", 1.0, (3, 0, 0), "copper", tetpipe_marker=7, tetpipe_region=3, tetpipe_max_volume=0.01)
    box("C", 1.0, (0, 3, 0), None)
    path = save(tmp_path)

    by_mat = {p.name: (p.marker, p.region_attribute, p.max_volume) for p in tb.from_blend(path).parts}
    # A: material property; B: object properties win; C: no material, its own number
    assert by_mat == {"A": (-417148, 1, None), "B": (7, 3, 0.01), "C": (3, 3, None)}
    by_obj = {p.name: (p.marker, p.region_attribute) for p in tb.from_blend(path, marker_by="object").parts}
    assert by_obj == {"A": (1, 1), "B": (7, 3), "C": (3, 3)}
    only = tb.from_blend(path, objects=["A", "B"], marker_by="property")
    assert [p.marker for p in only.parts] == [-417148, 7]
    with pytest.raises(GeometryError, match=r"object 'C' has no custom property 'tetpipe_marker'"):
        tb.from_blend(path, marker_by="property")
    with pytest.raises(tp.OptionError, match="marker_by"):
        tb.from_blend(path, marker_by="colour")


@requires_tetgen
def test_subdivision_surface_modifier_is_applied(tmp_path):
    ob = box("Smooth", 2.0, (0, 0, 0), "steel")
    mod = ob.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    path = save(tmp_path)
    # Blender's own volume of the evaluated mesh
    dg = bpy.context.evaluated_depsgraph_get()
    bm = bmesh.new()
    bm.from_object(ob, dg)
    blender_volume = bm.calc_volume(signed=True)
    n_faces = len(bm.faces)
    bm.free()
    assert n_faces == 96 and len(ob.data.polygons) == 6  # the modifier is not applied in the file

    scene = tb.read_blend(path)
    obj = scene["Smooth"]
    assert len(obj.points) == 98 and obj.n_polygons == 96 and np.all(obj.polygon_sizes == 4)
    assert not obj.planar().any()  # Catmull-Clark quads are bent
    assert obj.volume == pytest.approx(blender_volume, rel=2e-3)  # other diagonals, same surface
    assert 0.25 * 8 < obj.volume < 0.35 * 8  # Catmull-Clark shrinks a cube to about 0.3 of it

    asm = scene.to_assembly()
    assert asm["Smooth"].volume == pytest.approx(obj.volume, rel=1e-12)
    # the PLC is the triangles (planar facets): TetGen keeping the boundary (-Y) meshes exactly that
    mesh = tp.tetrahedralize(asm, backend="tetgen", switches="Y")
    assert mesh.volume() == pytest.approx(asm.volume, rel=REL)
    # without -Y TetGen merges facets meeting at nearly 180 degrees (its -p/179.9 default) and
    # re-triangulates them: the bent surface moves a little
    loose = tp.tetrahedralize(asm, backend="tetgen")
    assert loose.volume() == pytest.approx(asm.volume, rel=1e-5)
    # non-planar faces: triangulated by default (TetGen needs planar facets), kept on request (the paper)
    assert np.all(scene.to_plc().polygon_sizes == 3)
    kept = scene.to_plc(nonplanar="keep")
    assert kept.n_facets == 96 and np.all(kept.polygon_sizes == 4)
    assert "non-planar-facet" in tp.recommendations.check(kept).kinds


@requires_tetgen
def test_ngons_stay_polygon_facets(tmp_path):
    n, r, h = 16, 1.0, 2.0
    me = bpy.data.meshes.new("Rod")
    bm = bmesh.new()
    bmesh.ops.create_cone(bm, cap_ends=True, cap_tris=False, segments=n, radius1=r, radius2=r, depth=h)
    bm.to_mesh(me)
    bm.free()
    bpy.context.scene.collection.objects.link(bpy.data.objects.new("Rod", me))
    path = save(tmp_path)
    # the prism's volume from the float32 coordinates Blender holds: cap area (shoelace) x height
    co = np.array([v.co[:] for v in me.vertices])
    top = co[co[:, 2] > 0]
    top = top[np.argsort(np.arctan2(top[:, 1], top[:, 0]))]
    x, y = top[:, 0], top[:, 1]
    prism = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) * np.ptp(co[:, 2])
    assert prism == pytest.approx(0.5 * n * r * r * math.sin(2 * math.pi / n) * h, rel=1e-6)

    scene = tb.read_blend(path)
    assert sorted(scene["Rod"].polygon_sizes.tolist()) == [4] * n + [n, n]
    for plc in (scene.to_plc(), scene.to_assembly().to_plc()):  # the paper's layout, and the Assembly's
        assert sorted(plc.polygon_sizes.tolist()) == [4] * n + [n, n]
        mesh = tp.tetrahedralize(plc, backend="tetgen")
        assert mesh.volume() == pytest.approx(prism, rel=REL)


def test_camera_and_light_are_ignored(tmp_path):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    lamp = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
    for ob in (cam, lamp):
        bpy.context.scene.collection.objects.link(ob)
    empty = save(tmp_path, "nothing.blend")
    with pytest.raises(GeometryError, match="no mesh objects"):
        tb.from_blend(empty)
    box("Cube", 2.0, (0, 0, 0), "steel")
    path = save(tmp_path)
    asm = tb.from_blend(path)
    assert [p.name for p in asm.parts] == ["Cube"] and asm.volume == pytest.approx(8.0, rel=1e-12)
    with pytest.raises(GeometryError, match="'Camera' is a CAMERA, not a MESH"):
        tb.from_blend(path, objects=["Cube", "Camera"])
    with pytest.raises(GeometryError, match=r"no object 'Nope'.*mesh objects: 'Cube'"):
        tb.from_blend(path, objects="Nope")


def test_open_and_bad_meshes_are_reported_by_name(tmp_path):
    mesh_object("Lidless box", CUBE_V, CUBE_F[:-1])
    box("Good", 1.0, (5, 0, 0), "steel")
    path = save(tmp_path)
    with pytest.raises(OpenSurfaceError, match=r"'Lidless box' is not closed: 4 edges belong to one face only") as ei:
        tb.from_blend(path)
    assert len(ei.value.points) == 8
    assert len(tb.from_blend(path, objects="Good").parts) == 1

    # two cubes sharing one edge, in one mesh: closed but not manifold
    bpy.ops.wm.read_factory_settings(use_empty=True)
    two = np.concatenate([CUBE_V, CUBE_V + [1, 1, 0]])
    faces = CUBE_F + [[i + 8 for i in f] for f in CUBE_F]
    ob = mesh_object("Bowtie", two, faces)
    bm = bmesh.new()
    bm.from_mesh(ob.data)
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-6)
    bm.to_mesh(ob.data)
    bm.free()
    with pytest.raises(GeometryError, match=r"'Bowtie' is not manifold: 1 edges are shared by more than two faces"):
        tb.from_blend(save(tmp_path, "bowtie.blend"))

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh_object("Inside out", CUBE_V, [f[::-1] for f in CUBE_F])
    with pytest.raises(GeometryError, match=r"Blender object Inside out: the surface is oriented inwards"):
        tb.from_blend(save(tmp_path, "flipped.blend"))
    bpy.data.objects["Inside out"].data.polygons[0].flip()
    with pytest.raises(GeometryError, match=r"'Inside out' has inconsistent face orientation"):
        tb.from_blend(save(tmp_path, "mixed.blend"))


@requires_tetgen
def test_object_transform_is_applied(tmp_path):
    ob = box("Moved", 1.0, (1.0, 2.0, 3.0), "steel", rotation=(0.3, 0.2, 0.1), scale=(2.0, 1.0, 0.5))
    mirror = box("Mirrored", 1.0, (-4.0, 0.0, 0.0), "copper", scale=(-1.0, 1.5, 1.0))
    dets = {ob.name: world_det(ob), mirror.name: world_det(mirror)}
    centre = np.array(ob.matrix_world.translation)
    path = save(tmp_path)

    asm = tb.from_blend(path)
    assert asm["Moved"].volume == pytest.approx(dets["Moved"], rel=1e-12)  # 2 x 1 x 0.5 in float32
    assert abs(dets["Moved"] - 1.0) < 1e-6
    assert asm["Mirrored"].volume == pytest.approx(-dets["Mirrored"], rel=1e-12)  # outward again
    assert np.allclose(asm["Moved"].bounding_box.mean(0), centre, atol=1e-12)
    assert np.allclose(asm["Mirrored"].bounding_box, [[-4.5, -0.75, -0.5], [-3.5, 0.75, 0.5]])
    mesh = tp.tetrahedralize(asm, backend="tetgen")
    rv = mesh.region_volumes()
    assert rv[asm["Moved"].region_attribute] == pytest.approx(dets["Moved"], rel=REL)
    assert rv[asm["Mirrored"].region_attribute] == pytest.approx(1.5, rel=REL)


@requires_tetgen
def test_export_scene_writes_the_papers_poly(tmp_path):
    box("Air", 4.0, (0, 0, 0), material("air", tetpipe_marker=-454880))
    box("Plate", 1.0, (0.5, 0, 0), "metal", tetpipe_hole=True)
    two = box("Bar", 1.0, (0, 0, 5), "steel")
    two.data.materials.append(material("copper"))
    two.data.polygons[0].material_index = 1  # one face of the bar in another material
    out = tmp_path / "scene.poly"
    assert tb.export_scene(out) == out  # as inside Blender: the open scene, no .blend needed

    text = out.read_text()
    assert "# Part 3 - hole list\n1\n" in text and "# Part 4 - region list\n2\n" in text
    assert "\n1 0 -454880\n4 " in text  # the paper's facet lines: 1 polygon, no hole, marker
    plc = tp.poly.read_poly(out)
    assert plc.n_points == 24 and plc.n_facets == 18 and np.all(plc.polygon_sizes == 4)
    # materials in order of first use (Air, Bar, Plate): air has its property, steel 2, copper 3, metal 4
    assert sorted(plc.facet_markers.tolist()) == [-454880] * 6 + [2] * 5 + [3] + [4] * 6
    assert np.allclose(plc.holes, [[0.5, 0, 0]], atol=0.5)
    mesh = tp.tetrahedralize(plc, backend="tetgen")
    rv = mesh.region_volumes()
    assert rv == pytest.approx({1: 64.0 - 1.0, 2: 1.0}, rel=REL)  # air (region 1) around the hole, the bar
    assert mesh.marker_areas()[4] == pytest.approx(6.0, rel=REL)  # the hole's surface bounds the mesh

    # the Part of a two-material object keeps its main material, and says so
    with pytest.warns(UserWarning, match=r"'Bar': its faces use 2 markers"):
        asm = tb.from_scene(objects="Bar").to_assembly()
    assert asm["Bar"].marker == 1  # numbered among the objects read: steel comes first


@requires_tetgen
def test_export_scene_conforming_for_touching_objects(tmp_path):
    box("Left", 1.0, (0, 0, 0), "steel")
    box("Right", 1.0, (1, 0, 0), "copper")  # shares the face x = 0.5 with Left
    out = tb.export_scene(tmp_path / "touching.poly", conforming=True)
    plc = tp.poly.read_poly(out)
    assert plc.n_facets == 11  # 5 + 5 outer faces and ONE interface facet
    mesh = tp.tetrahedralize(plc, backend="tetgen")
    assert mesh.region_volumes() == pytest.approx({1: 1.0, 2: 1.0}, rel=REL)
    areas = mesh.marker_areas()
    assert areas[1] == pytest.approx(5.0, rel=REL) and areas[2] == pytest.approx(5.0, rel=REL)
    assert areas[3] == pytest.approx(1.0, rel=REL)  # the Assembly's interface marker


# ---------------------------------------------------------------------------- tetpipe -> Blender
def _round_trip_model() -> str:
    return "turbocompressor" if "turbocompressor" in tp.geometry.MODELS else "c-magnet"


@pytest.mark.parametrize("model", [_round_trip_model(), "capacitor"])
def test_model_round_trip_through_blend(tmp_path, model):
    asm = tp.geometry.MODELS[model]()
    scenes = [s.name for s in bpy.data.scenes]
    path = tb.to_blend(asm, tmp_path / f"{model}.blend")
    assert [s.name for s in bpy.data.scenes] == scenes and len(bpy.data.objects) == 0  # open file untouched

    back = tb.from_blend(path)
    assert back.name == asm.name
    assert [p.name for p in back.parts] == [p.name for p in asm.parts]  # the Assembly's order, kept
    for p in asm.parts:
        q = back[p.name]
        assert q.volume == pytest.approx(p.volume, rel=1e-9), p.name
        assert (q.marker, q.region_attribute, q.max_volume, q.hole) == (p.marker, p.region_attribute, p.max_volume, p.hole)
    assert back.markers() == asm.markers()
    assert back.region_volumes() == pytest.approx(asm.region_volumes(), rel=1e-9)
    assert (back.air is None) == (asm.air is None)
    if asm.air is not None:
        assert back.air == asm.air
        one = tb.from_blend(path, objects=[asm.parts[0].name])
        assert one.air is None  # the air box was sized around every part

    # in Blender the part surfaces are quads where triangles pairs are coplanar
    bpy.ops.wm.open_mainfile(filepath=str(path))
    sizes = np.concatenate([[len(f.vertices) for f in ob.data.polygons] for ob in bpy.data.objects])
    assert np.count_nonzero(sizes == 4) > len(sizes) / 4
    assert {m.get("tetpipe_marker") for m in bpy.data.materials} == {p.marker for p in asm.parts}


def test_float32_alone_would_not_keep_volumes(tmp_path):
    """The float64 coordinates in the .blend are what keeps volumes to 1e-9 (the test above can fail)."""
    asm = tp.geometry.MODELS["c-magnet"]()
    path = tb.to_blend(asm, tmp_path / "c.blend")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    for ob in bpy.data.objects:
        for key in tb.CO64:
            ob.data.attributes.remove(ob.data.attributes[key])
    stripped = save(tmp_path, "float32.blend")
    back = tb.from_blend(stripped)
    errs = [abs(back[p.name].volume / p.volume - 1) for p in asm.parts]
    assert max(errs) > 1e-9 and max(errs) < 1e-5


def test_vertices_moved_in_blender_are_honoured(tmp_path):
    asm = tp.geometry.MODELS["cube"]()
    path = tb.to_blend(asm, tmp_path / "cube.blend")
    bpy.ops.wm.open_mainfile(filepath=str(path))
    me = bpy.data.objects["cube"].data
    assert sorted(len(f.vertices) for f in me.polygons) == [4] * 6  # 12 triangles joined
    top = [v for v in me.vertices if v.co.z > 1.5]
    for v in top:
        v.co.z = 3.0  # the user stretches the cube to height 3
    back = tb.from_blend(save(tmp_path, "edited.blend"))
    assert back["cube"].volume == pytest.approx(12.0, rel=1e-12)


def test_without_bpy_the_error_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "bpy", None)  # what `import bpy` sees where it is not installed
    with pytest.raises(tp.OptionError, match=r"pip install tetpipe\[blender\]"):
        tb.from_blend(tmp_path / "any.blend")
    with pytest.raises(tp.OptionError, match="bpy"):
        tb.to_blend(tp.geometry.MODELS["cube"](), tmp_path / "cube.blend")


def test_bad_files(tmp_path):
    with pytest.raises(GeometryError, match="no such file"):
        tb.from_blend(tmp_path / "missing.blend")
    junk = tmp_path / "junk.blend"
    junk.write_text("not a blend file\n")
    with pytest.raises(GeometryError, match="junk.blend: Blender cannot read it"):
        tb.from_blend(junk)


def test_quads_from_coplanar_pairs_keep_orientation():
    pts = CUBE_V * 2.0
    tris = np.array([t for f in CUBE_F for t in ([f[0], f[1], f[2]], [f[0], f[2], f[3]])])
    faces = _coplanar_quads(pts, tris)
    assert sorted(map(len, faces)) == [4] * 6
    # the joined quads enclose the same volume with the same (outward) winding
    vol = sum(np.dot(pts[f[0]], np.cross(pts[f[i]], pts[f[i + 1]])) for f in faces for i in range(1, len(f) - 1)) / 6
    assert vol == pytest.approx(8.0, rel=1e-12)
    assert not math.isnan(vol)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _coplanar_quads(pts, tris[:0])
