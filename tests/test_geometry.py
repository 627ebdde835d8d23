"""Tests for tetpipe.geometry: parts, assemblies, conforming PLCs and the paper's models."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import requires_tetgen
from manifold3d import Error, Manifold

import tetpipe as tp
from tetpipe.geometry import MODELS, Assembly, Part, from_surface
from tetpipe.mesh import TET_FACES

#: the paper's raw meshes (TetGen -pq, no volume bound): vertices, tetrahedra
PAPER_RAW = {
    "c-magnet": (951, 2698),
    "turbocompressor": (13830, 42821),
    "klein-bottle": (8420, 25676),
    "pm-motor": (5584, 16176),
}

_CACHE: dict[str, tuple[Assembly, tp.PLC, tp.TetMesh | None]] = {}


def _mesh(plc: tp.PLC) -> tp.TetMesh:
    return tp.tetrahedralize(plc, backend="tetgen")  # validates the PLC first


def built(name: str, meshed: bool = True) -> tuple[Assembly, tp.PLC, tp.TetMesh | None]:
    """Each model built, converted and meshed once per test session."""
    if name not in _CACHE or (meshed and _CACHE[name][2] is None):
        asm = MODELS[name]()
        plc = asm.to_plc()
        _CACHE[name] = (asm, plc, _mesh(plc) if meshed else None)
    return _CACHE[name]


def tet_face_pairs(mesh: tp.TetMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sorted tet faces used by exactly two tets: faces (k, 3), region of either tet (k,), (k,)."""
    f = np.sort(mesh.tets[:, TET_FACES].reshape(-1, 3), axis=1)
    owner = np.repeat(np.arange(mesh.n_tets), 4)
    uniq, inv, cnt = np.unique(f, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    assert cnt.max() <= 2, "a triangle is shared by more than two tets"
    two = np.flatnonzero(cnt[inv] == 2)
    order = two[np.argsort(inv[two], kind="stable")]
    a, b = order[0::2], order[1::2]
    return f[a], mesh.tet_regions[owner[a]], mesh.tet_regions[owner[b]]


def tri_area(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    p = points[tris]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def inside(solid: Manifold, point: np.ndarray, eps: float = 1e-4) -> float:
    """Fraction of a tiny cube at `point` that lies in `solid` (1 inside, 0 outside)."""
    box = Manifold.cube([eps, eps, eps], center=True).translate(list(map(float, point)))
    return (box ^ solid).volume() / eps**3


# ---------------------------------------------------------------------------- models
@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_parts_are_valid_manifolds(name):
    asm = MODELS[name]()
    assert isinstance(asm, Assembly)
    for p in asm.parts:
        assert p.solid.status() == Error.NoError, p.name
        assert not p.solid.is_empty()
        assert p.volume > 0 or p.hole
    for pa, pb in itertools.combinations(asm.parts, 2):
        assert (pa.solid ^ pb.solid).volume() <= 1e-9 * min(pa.volume, pb.volume), (pa.name, pb.name)


def test_model_part_counts():
    assert len(MODELS["c-magnet"]().parts) == 2
    assert len(MODELS["turbocompressor"]().parts) == 7
    assert len(MODELS["klein-bottle"]().parts) == 1
    motor = MODELS["pm-motor"]()
    names = [p.name for p in motor.parts]
    assert {"stator", "rotor", "shaft", "air gap"} <= set(names)
    assert sum(n.startswith("magnet") for n in names) == 4
    assert MODELS["cube"]().volume == pytest.approx(8.0, rel=1e-15)


@requires_tetgen
@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_meshes_keep_volume_and_regions(name):
    asm, plc, mesh = built(name)
    mesh.validate()
    want = asm.region_volumes()
    got = mesh.region_volumes()
    assert sorted(got) == sorted(want)
    n_parts = sum(not p.hole for p in asm.parts) + (asm.air is not None)
    assert len(mesh.regions) == n_parts == len(plc.regions)
    total_w, total_g = sum(want.values()), sum(got.values())
    assert abs(total_g - total_w) <= 1e-9 * total_w
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-9), k


@requires_tetgen
@pytest.mark.parametrize("name", ["c-magnet", "pm-motor", "turbocompressor"])
def test_model_interfaces_conform(name):
    asm, plc, mesh = built(name)
    faces, ra, rb = tet_face_pairs(mesh)
    between = ra != rb
    by_attr = {p.region_attribute: p for p in asm.parts}
    marked = {tuple(r): m for r, m in zip(np.sort(mesh.faces, axis=1).tolist(), mesh.face_markers.tolist())}
    iface_faces = faces[between]
    # every triangle between two parts is a marked face carrying that pair's interface marker
    got_marker = np.array([marked.get(tuple(f), -1) for f in iface_faces.tolist()])
    want_marker = np.array(
        [asm.interface_marker(by_attr[a].name, by_attr[b].name) for a, b in zip(ra[between], rb[between])]
    )
    assert np.array_equal(got_marker, want_marker)
    # the imprinted interface is the whole common surface: (area A + area B - area of A u B) / 2
    area = tri_area(mesh.points, iface_faces)
    n_touching = 0
    for pa, pb in itertools.combinations(asm.parts, 2):
        common = 0.5 * (pa.solid.surface_area() + pb.solid.surface_area() - (pa.solid + pb.solid).surface_area())
        sel = ((ra[between] == pa.region_attribute) & (rb[between] == pb.region_attribute)) | (
            (rb[between] == pa.region_attribute) & (ra[between] == pb.region_attribute)
        )
        assert area[sel].sum() == pytest.approx(common, rel=1e-7, abs=1e-9), (pa.name, pb.name)
        n_touching += common > 0
    assert n_touching >= 1
    # outer-boundary triangles carry their part's own marker
    bf, owner = mesh.boundary_faces(interfaces=False)
    m_b = np.array([marked[tuple(f)] for f in np.sort(bf, axis=1).tolist()])
    m_own = np.array([by_attr[a].marker for a in mesh.tet_regions[owner]])
    assert np.array_equal(m_b, m_own)


@requires_tetgen
@pytest.mark.parametrize("name", sorted(PAPER_RAW))
def test_raw_sizes_near_the_paper(name):
    _, _, mesh = built(name)
    n_v, n_t = PAPER_RAW[name]
    assert n_v / 3 <= mesh.n_points <= 3 * n_v, (mesh.n_points, n_v)
    assert n_t / 3 <= mesh.n_tets <= 3 * n_t, (mesh.n_tets, n_t)
    assert "q" in mesh.info["switches"] and "a" not in mesh.info["switches"].replace("A", "")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_plc_passes_validation(name):
    from tetpipe import validate

    validate.validate_plc(built(name, meshed=False)[1], backend="tetgen")


def test_region_seeds_are_inside_nonconvex_parts():
    asm, plc, _ = built("c-magnet", meshed=False)
    core = asm["core"].solid
    lo, hi = asm["core"].bounding_box
    assert inside(core, (lo + hi) / 2) == 0.0  # the centroid of a C is outside it
    for p, seed in zip(asm.parts, plc.regions):
        assert int(seed[3]) == p.region_attribute
        assert inside(p.solid, seed[:3]) == pytest.approx(1.0)


def test_coplanar_triangles_merge_into_polygons():
    asm, plc, _ = built("c-magnet", meshed=False)
    n_tri = sum(len(p.surface()[1]) for p in asm.parts)
    assert plc.n_facets < n_tri / 2
    assert plc.polygon_sizes.max() > 8  # the C profile faces are single polygons
    cube = MODELS["cube"]().to_plc()
    assert cube.n_facets == 6 and np.all(cube.polygon_sizes == 4)


def test_klein_bottle_neck_passes_through_the_body_wall():
    asm = MODELS["klein-bottle"]()
    s = asm.parts[0].solid
    assert len(s.decompose()) == 1 and s.status() == Error.NoError
    rb, rn, zp = 1.0, 0.25, 1.0  # the defaults
    assert inside(s, (rb, 0.0, zp)) == 0.0  # the neck's channel is open through the wall
    assert inside(s, (rb, 0.0, zp + rn)) == pytest.approx(1.0)  # neck wall and body wall are one solid there
    assert inside(s, (-rb, 0.0, zp)) == pytest.approx(1.0)  # the body wall elsewhere
    assert inside(s, (0.6, 0.0, zp)) == 0.0  # inside the bottle, outside the neck wall


@requires_tetgen
def test_capacitor_plates_are_marked_holes():
    asm, plc, mesh = built("capacitor")
    assert len(plc.holes) == 2 and len(mesh.regions) == 1
    areas = mesh.marker_areas()
    for name, marker in (("upper plate", 1), ("lower plate", 2)):
        assert areas[marker] == pytest.approx(asm[name].solid.surface_area(), rel=1e-12)
        pts = mesh.points[mesh.faces[mesh.face_markers == marker]].reshape(-1, 3)
        assert pts[:, 0].max() == pytest.approx(0.010, abs=1e-15)
    up = mesh.points[mesh.faces[mesh.face_markers == 1]].reshape(-1, 3)
    lo = mesh.points[mesh.faces[mesh.face_markers == 2]].reshape(-1, 3)
    assert up[:, 2].min() > 0 > lo[:, 2].max()
    assert np.all(mesh.points[:, 0].max() > 0.011)  # the section plane x = 0.011 cm lies in the air


# ---------------------------------------------------------------------------- assemblies
def test_overlapping_parts_name_both():
    a = Part("left", Manifold.cube([2, 2, 2]), 1, 1)
    b = Part("right", Manifold.cube([2, 2, 2]).translate([1, 0, 0]), 2, 2)
    with pytest.raises(tp.GeometryError, match=r"parts 'left' and 'right' overlap"):
        Assembly([a, b])
    asm = Assembly([a, b], resolve="csg")
    assert asm["right"].volume == pytest.approx(4.0)
    assert asm.volume == pytest.approx(12.0)


def test_bad_assemblies_raise():
    a = Part("a", Manifold.cube([1, 1, 1]))
    with pytest.raises(tp.GeometryError, match="distinct"):
        Assembly([a, a])
    with pytest.raises(tp.GeometryError, match="vanishes"):
        Assembly([a, Part("b", Manifold.cube([0.5, 0.5, 0.5]))], resolve="csg")
    with pytest.raises(tp.GeometryError, match="not a valid manifold|empty"):
        Part("e", Manifold())
    with pytest.raises(tp.GeometryError, match="margin"):
        Assembly([a]).with_air(0.0)


@requires_tetgen
def test_partly_touching_rotated_boxes_conform_with_air():
    # b sits on a's top face, turned by 30 degrees: outlines cross, new vertices needed
    a = Part("a", Manifold.cube([2, 2, 2]), 1, 1)
    b = Part("b", Manifold.cube([2, 2, 1]).rotate([0, 0, 30]).translate([1, 1, 2]), 2, 2)
    asm = Assembly([a, b]).with_air(0.5)
    plc = asm.to_plc()
    mesh = _mesh(plc)
    assert len(mesh.regions) == 3
    want, got = asm.region_volumes(), mesh.region_volumes()
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-9)
    faces, ra, rb = tet_face_pairs(mesh)
    ab = ((ra == 1) & (rb == 2)) | ((ra == 2) & (rb == 1))
    common = 0.5 * (a.solid.surface_area() + b.solid.surface_area() - (a.solid + b.solid).surface_area())
    assert common > 0
    assert tri_area(mesh.points, faces[ab]).sum() == pytest.approx(common, rel=1e-9)
    assert set(mesh.markers.tolist()) == {1, 2, asm.air.marker, asm.interface_marker("a", "b")}


def test_markers_and_bounding_box():
    asm = MODELS["c-magnet"]().with_air(1.0)
    m = asm.markers()
    assert m["core"] == 1 and m["coil"] == 2 and m["air"] == 3
    assert m["core|coil"] == asm.interface_marker("coil", "core") > 3
    lo, hi = asm.bounding_box
    plo, phi = asm.parts_bounding_box
    assert np.allclose(lo, plo - 1.0) and np.allclose(hi, phi + 1.0)
    custom = Assembly(asm.parts, interface_markers={("core", "coil"): 42})
    assert custom.interface_marker("coil", "core") == 42


def test_models_are_parametric():
    coarse = MODELS["c-magnet"]().to_plc()
    fine = MODELS["c-magnet"](n_arc=12).to_plc()
    assert fine.n_points > coarse.n_points
    assert MODELS["cube"](side=3.0).volume == pytest.approx(27.0)
    with pytest.raises(tp.GeometryError, match="c-magnet"):
        MODELS["c-magnet"](leg=6.0)
    wide = MODELS["capacitor"](length=0.03)
    assert wide["upper plate"].bounding_box[1, 0] == pytest.approx(0.015)


# ---------------------------------------------------------------------------- surfaces
def _cube_surface() -> tuple[np.ndarray, np.ndarray]:
    m = Manifold.cube([1, 1, 1]).to_mesh64()
    return np.asarray(m.vert_properties)[:, :3].copy(), np.asarray(m.tri_verts, np.int64).copy()


def test_from_surface_arrays_and_file(tmp_path):
    pts, tri = _cube_surface()
    p = from_surface((pts, tri), "box", marker=7, region_attribute=3)
    assert p.volume == pytest.approx(1.0) and p.marker == 7 and p.region_attribute == 3
    import trimesh

    path = tmp_path / "box.stl"
    trimesh.Trimesh(pts, tri, process=False).export(path)
    q = from_surface(path)
    assert q.name == "box" and q.volume == pytest.approx(1.0)


@pytest.mark.parametrize(
    "defect, message",
    [
        ("open", r"not closed: \d+ boundary edges \(first: edge"),
        ("flip_one", r"inconsistent orientation: faces \d+ and \d+"),
        ("inward", r"oriented inwards"),
        ("nonmanifold", r"not manifold"),
        ("index", r"face \d+ refers to a point outside"),
    ],
)
def test_from_surface_names_the_defect(defect, message):
    pts, tri = _cube_surface()
    if defect == "open":
        tri = tri[1:]
    elif defect == "flip_one":
        tri[0] = tri[0, ::-1]
    elif defect == "inward":
        tri = tri[:, ::-1]
    elif defect == "nonmanifold":
        tri = np.concatenate([tri, tri[:2]])
    elif defect == "index":
        tri[3, 1] = 99
    with pytest.raises(tp.GeometryError, match=message):
        from_surface((pts, tri))


def test_from_surface_missing_file(tmp_path):
    with pytest.raises(tp.GeometryError, match="no such file"):
        from_surface(tmp_path / "nope.stl")


def _pair_cases():
    box = Manifold.cube([2, 2, 2])
    sph = Manifold.sphere(0.6, 32).translate([1, 1, 1])
    return {
        "stacked": [Manifold.cube([1, 1.5, 1]).translate([0.3, 0.2, 2])],
        "cylinder-on-box": [Manifold.cylinder(1.0, 0.7, 0.7, 32).translate([1, 1, 2])],
        "ball-in-pocket": [sph],  # the box gets the pocket below: a curved interface of many planes
        "edge-only": [box.translate([2, 2, 0])],
        "side-by-side": [Manifold.cube([1, 1, 1]).translate([2, 0.5, 0.5])],
    }


@requires_tetgen
@pytest.mark.parametrize("case", sorted(_pair_cases()))
def test_touching_pairs_conform(case):
    other = _pair_cases()[case][0]
    box = Manifold.cube([2, 2, 2])
    if case == "ball-in-pocket":
        box = box - other
    a, b = Part("a", box, 1, 1), Part("b", other, 2, 2)
    asm = Assembly([a, b])
    mesh = _mesh(asm.to_plc())
    want, got = asm.region_volumes(), mesh.region_volumes()
    assert sorted(got) == [1, 2]
    for k in want:
        assert got[k] == pytest.approx(want[k], rel=1e-9)
    faces, ra, rb = tet_face_pairs(mesh)
    common = 0.5 * (a.solid.surface_area() + b.solid.surface_area() - (a.solid + b.solid).surface_area())
    assert tri_area(mesh.points, faces[ra != rb]).sum() == pytest.approx(common, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("case", ["stacked", "cylinder-on-box", "side-by-side"])
@pytest.mark.parametrize("reverse", [False, True], ids=["box-first", "box-second"])
def test_touching_pairs_keep_every_face_outward(case, reverse):
    # where two parts share part of a plane, the piece of that plane that only one part
    # has must stay wound outward whichever part's face the overlay started from
    from tetpipe import recommendations

    parts = [Part("a", Manifold.cube([2, 2, 2]), 1, 1), Part("b", _pair_cases()[case][0], 2, 2)]
    plc = Assembly(parts[::-1] if reverse else parts).to_plc()
    rep = recommendations.check(plc, self_intersections=False)
    assert "inconsistent-orientation" not in {f.kind for f in rep.findings}
    # the faces of one part (not the interface) bound the union, outward: its volume is positive
    outer = np.isin(plc.facet_markers, [1, 2])
    vol = 0.0
    for p in range(plc.n_polygons):
        if outer[plc.polygon_facets[p]]:
            q = plc.points[plc.polygon(p)]
            vol += np.cross(q, np.roll(q, -1, axis=0)).sum(axis=0) @ q[0] / 6.0
    assert vol == pytest.approx(sum(p.solid.volume() for p in parts), rel=1e-12)
