"""Repair of open, holed, multi-body and self-intersecting surfaces (issue 19): ``from_surface(..., repair=True)``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from manifold3d import Manifold

import tetpipe as tp
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._kernels.predicates import self_intersections
from tetpipe.errors import GeometryError, IntersectionError, OpenSurfaceError
from tetpipe.geometry import repair_surface
from tetpipe.geometry.repair import boundary_loops

CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
needs_corpus = pytest.mark.skipif(not CORPUS.is_dir(), reason=f"the shared corpus is not at {CORPUS} (a user's clone)")


def _mesh(m: Manifold) -> tuple[np.ndarray, np.ndarray]:
    mm = m.to_mesh()
    return np.asarray(mm.vert_properties, np.float64)[:, :3].copy(), np.asarray(mm.tri_verts, np.int64)


def _sphere(n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    return _mesh(Manifold.sphere(1.0, n))


def _drop(points, faces, mask):
    """Remove the triangles in `mask` (leaves holes)."""
    return points, faces[~mask]


def _enclosed(points, faces) -> float:
    p = points[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _assert_valid_and_near(p0, f0, p, f, tol=0.01):
    """Closed, manifold, outward, no self-intersection; every input vertex within tol x diagonal."""
    tp.geometry.check_surface(p, f, "repaired")
    assert len(self_intersections(p, f)) == 0
    diag = float(np.linalg.norm(np.ptp(p0[np.unique(f0)], axis=0)))
    d, _, _ = TriangleLocator(p, f).query(p0[np.unique(f0)])
    assert d.max() <= tol * diag
    return d.max() / diag


def _mesh_exact(surface_or_part, vol):
    """TetGen (exact boundary) meshes it (a Part, Assembly or PLC) to its enclosed volume."""
    if isinstance(surface_or_part, tp.PLC):
        plc = surface_or_part
    else:
        asm = surface_or_part if isinstance(surface_or_part, tp.Assembly) else tp.Assembly((surface_or_part,))
        plc = asm.to_plc()
    m = tp.tetrahedralize(plc, backend="tetgen")
    assert abs(float(tp.quality.measure(m).volume.sum()) - vol) <= 1e-12 * abs(vol)
    return m


# ---------------------------------------------------------------------------- hole filling
def test_boundary_loops_orient_the_patch_against_the_surface():
    p, f = _mesh(Manifold.cube([1, 1, 1]))
    p, f = _drop(p, f, p[f].mean(axis=1)[:, 2] < 1e-9)  # remove the bottom
    loops = boundary_loops(f)
    assert [len(lp) for lp in loops] == [4]
    lp = loops[0]
    # the patch's edges b -> a are the reverse of the surface's a -> b
    edges = {(int(a), int(b)) for a, b in zip(lp, np.roll(lp, -1))}
    surf = {(int(a), int(b)) for t in f for a, b in zip(t, np.roll(t, -1))}
    assert not edges & surf
    assert {(b, a) for a, b in edges} <= surf


def test_open_cube_is_closed_keeping_every_input_triangle():
    p0, f0 = _mesh(Manifold.cube([2, 1, 1]))
    p, f = _drop(p0, f0, p0[f0].mean(axis=1)[:, 0] > 2 - 1e-9)
    q, g, rep = repair_surface(p, f)
    assert rep.method == "fill" and rep.holes_filled == [4]
    assert rep.hausdorff_in_to_out == 0 and rep.hausdorff_out_to_in == 0
    assert {tuple(t) for t in f.tolist()} <= {tuple(t) for t in g.tolist()}  # the input kept verbatim
    _assert_valid_and_near(p, f, q, g)
    assert _enclosed(q, g) == pytest.approx(2.0, rel=1e-12)


def test_sphere_with_several_curved_holes():
    p0, f0 = _sphere(32)
    c = p0[f0].mean(axis=1)
    holes = (c[:, 2] > 0.85) | (c[:, 0] > 0.9) | (c[:, 1] < -0.9)
    p, f = _drop(p0, f0, holes)
    q, g, rep = repair_surface(p, f)
    assert len(rep.holes_filled) == 3
    _assert_valid_and_near(p, f, q, g)
    part = tp.geometry.from_surface((p, f), "holed", repair=True)
    assert part.info["repair"].holes_filled == rep.holes_filled
    _mesh_exact(part, _enclosed(q, g))


def test_open_input_without_repair_names_the_defect_and_the_fix(tmp_path):
    p0, f0 = _mesh(Manifold.cube([1, 1, 1]))
    p, f = _drop(p0, f0, np.arange(len(f0)) == 0)
    path = tmp_path / "open.obj"
    _write_obj(path, p, f)
    with pytest.raises(OpenSurfaceError, match=r"3 boundary edges.*repair=True"):
        tp.geometry.from_surface(path)
    with pytest.raises(GeometryError, match=r"not closed.*repair=True"):
        tp.geometry.from_surface((p, f))
    part = tp.geometry.from_surface(path, repair=True)
    assert part.info["repair"].holes_filled == [3]
    assert part.volume == pytest.approx(1.0, rel=1e-12)


def test_zero_volume_sheet_is_removed_and_reported():
    p0, f0 = _mesh(Manifold.cube([1, 1, 1]))
    sheet = np.array([[3, 0, 0], [4, 0, 0], [4, 1, 0], [3, 1, 0]], float)
    p = np.vstack([p0, sheet])
    n = len(p0)
    f = np.vstack([f0, [[n, n + 1, n + 2], [n, n + 2, n + 3]]])
    # the sheet's vertices are not near the result: the 1 % guarantee fails, and the error says why
    with pytest.raises(GeometryError, match=r"0.707 x diagonal.*zero enclosed volume"):
        repair_surface(p, f)
    # with a looser tolerance the sheet is removed and reported
    q, g, rep = repair_surface(p, f, tolerance=1.0)
    assert rep.bodies_before == 2 and rep.bodies_after == 1
    assert len(rep.bodies_removed) == 1 and "zero enclosed volume" in rep.bodies_removed[0]
    tp.geometry.check_surface(q, g)


def test_multi_body_open_gives_an_assembly(tmp_path):
    a, fa = _mesh(Manifold.cube([1, 1, 1]))
    b, fb = _mesh(Manifold.cube([1, 1, 1]).translate([3, 0, 0]))
    fb = fb[1:]  # the second body is open
    p, f = np.vstack([a, b]), np.vstack([fa, fb + len(a)])
    path = tmp_path / "two.obj"
    _write_obj(path, p, f)
    with pytest.raises(OpenSurfaceError):
        tp.geometry.from_surface(path)
    asm = tp.geometry.from_surface(path, repair=True)
    assert isinstance(asm, tp.Assembly) and len(asm.parts) == 2
    assert asm.parts[0].info["repair"].holes_filled == [3]
    _mesh_exact(asm, 2.0)


# ---------------------------------------------------------------------------- winding-number filtering
needs_pytetwild = pytest.mark.skipif("pytetwild" not in tp.backends.available(), reason="pytetwild is not installed")


@needs_pytetwild
def test_self_intersecting_bodies_merge_into_their_union(tmp_path):
    a, fa = _mesh(Manifold.cube([1, 1, 1]))
    b, fb = _mesh(Manifold.cube([1, 1, 1]).translate([0.5, 0.5, 0.5]))
    p, f = np.vstack([a, b]), np.vstack([fa, fb + len(a)])
    path = tmp_path / "overlap.obj"
    _write_obj(path, p, f)
    with pytest.raises(IntersectionError, match="repair=True"):
        tp.geometry.from_surface(path)
    part = tp.geometry.from_surface(path, repair=True)
    rep = part.info["repair"]
    assert rep.method == "winding" and rep.bodies_before == 2 and rep.bodies_after == 1
    assert ("self-intersection", len(self_intersections(p, f))) in rep.defects_before
    q, g = part.surface()
    tp.geometry.check_surface(q, g)
    assert len(self_intersections(q, g)) == 0
    # the two corners inside the other cube are swallowed by the union; every other vertex is on it
    assert rep.n_swallowed == 2 and rep.hausdorff_kept <= 2e-3 * rep.diagonal
    assert rep.hausdorff_out_to_in <= 2e-3 * rep.diagonal  # fTetWild's envelope (1e-3 x diagonal) and round-off
    # the union's volume: 2 - 1/8
    assert part.volume == pytest.approx(1.875, rel=5e-3)
    m = _mesh_exact(part, part.volume)
    assert m.n_tets > 0


# ---------------------------------------------------------------------------- pytetwild's envelope in mesh.info
@needs_pytetwild
def test_pytetwild_reports_its_hausdorff_distance():
    p, f = _sphere(8)
    plc = tp.Assembly((tp.geometry.from_surface((p, f), "s"),)).to_plc()
    m = tp.tetrahedralize(plc, backend="pytetwild", edge_length_fac=0.3, num_opt_iter=10)
    info = m.info
    for k in ("hausdorff_in_to_out", "hausdorff_out_to_in", "hausdorff", "hausdorff_relative"):
        assert k in info
    # independent recomputation: the largest input-vertex distance to the mesh's faces
    d, _, _ = TriangleLocator(m.points, m.faces).query(plc.points)
    assert info["hausdorff_in_to_out"] == pytest.approx(float(d.max()), rel=1e-9, abs=1e-15)
    assert 0 < info["hausdorff"] <= 1.5 * info["envelope"]


# ---------------------------------------------------------------------------- the corpus
OPEN = ["cube_no_bottom", "hand_lowres", "plane_holes"]


@needs_corpus
@pytest.mark.parametrize("name", OPEN)
def test_open_corpus_files_get_a_named_error_and_repair_to_a_valid_mesh(name):
    path = CORPUS / f"{name}.obj"
    with pytest.raises(OpenSurfaceError, match=r"boundary edges.*repair=True"):
        tp.geometry.from_surface(path)
    part = tp.geometry.from_surface(path, repair=True)
    rep = part.info["repair"]
    assert rep.method == "fill" and rep.holes_filled
    assert rep.hausdorff_in_to_out <= 0.01 * rep.diagonal
    plc = tp.Assembly((part,)).to_plc(check=False)
    q, g = part.surface()
    _mesh_exact(plc, _enclosed(q, g))  # tetrahedralize runs the recommendations' validity checks: no errors


# ---------------------------------------------------------------------------- the CLI
def test_cli_check_and_mesh_repair(tmp_path, capsys):
    from tetpipe.cli import main

    p0, f0 = _mesh(Manifold.cube([1, 1, 1]))
    path = tmp_path / "open.obj"
    _write_obj(path, p0, f0[2:])
    assert main(["check", str(path)]) != 0
    err = capsys.readouterr().err
    assert "boundary edges" in err and "--repair" in err
    assert main(["check", "--repair", str(path)]) == 0
    out = capsys.readouterr().out
    assert "repair: fill" in out and "holes filled" in out
    assert main(["mesh", "--repair", str(path)]) == 0
    assert "tets" in capsys.readouterr().out


def _write_obj(path: Path, points: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w") as fh:
        fh.writelines(f"v {x!r} {y!r} {z!r}\n" for x, y, z in points.tolist())
        fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces.tolist())


# ---------------------------------------------------------------------------- tetgen-lib on cat / skull (issue 19)
def test_a_near_straight_vertex_does_not_give_a_flat_triangle():
    """Two near-coplanar triangles merged into one facet (cat-low-resolution's facet 4175): its vertex 2
    is within round-off of edge 1-3's midpoint; manifold3d's triangulation cut the flat triangle (1, 2, 3)
    (area 1.6e-18), which TetGen 1.6 reports as a self-intersection."""
    from tetpipe._triangulate import triangulate_plc

    pts = np.array(
        [
            [-0.52312, 0.378613, 0.285572],
            [-0.491945, 0.342181, 0.293447],
            [-0.487269, 0.370531, 0.291668],
            [-0.482593, 0.398881, 0.289889],
        ]
    )
    plc = tp.PLC.from_polygons(pts, [[0, 1, 2, 3]])
    tris, _ = triangulate_plc(plc)
    assert len(tris) == 2
    P = pts[tris]
    area2 = np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    longest2 = np.max([np.sum((P[:, i] - P[:, (i + 1) % 3]) ** 2, axis=1) for i in range(3)], axis=0)
    assert np.all(area2 > 1e-6 * longest2)


@needs_corpus
@pytest.mark.skipif("tetgen-lib" not in tp.backends.available(), reason="the tetgen package is not installed")
@pytest.mark.parametrize("name", ["cat-low-resolution", "skull_low_resolution"])
def test_tetgen_lib_meshes_the_corpus_files_it_refused(name):
    path = CORPUS / f"{name}.obj"
    part = tp.geometry.from_surface(path)
    q, g = part.surface()
    m = tp.tetrahedralize(tp.Assembly((part,)).to_plc(), backend="tetgen-lib")
    assert m.volume() == pytest.approx(_enclosed(q, g), rel=1e-12, abs=0)


# ---------------------------------------------------------------------------- OBJ groups as facet markers
def _write_groups(path: Path, p: np.ndarray, f: np.ndarray, groups: dict[str, np.ndarray]) -> None:
    with open(path, "w") as fh:
        if path.suffix == ".obj":
            fh.writelines(f"v {x!r} {y!r} {w!r}\n" for x, y, w in p.tolist())
            for k, (name, sel) in enumerate(groups.items()):
                fh.write(f"{'go'[k % 2]} {name}\n")
                fh.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f[sel].tolist())
            return
        for name, sel in groups.items():  # ascii STL, one solid per group
            fh.write(f"solid {name}\n")
            for t in f[sel]:
                fh.write("facet normal 0 0 0\nouter loop\n")
                fh.writelines(f"vertex {x!r} {y!r} {w!r}\n" for x, y, w in p[t].tolist())
                fh.write("endloop\nendfacet\n")
            fh.write(f"endsolid {name}\n")


@pytest.mark.parametrize("suffix", [".obj", ".stl"])
def test_groups_become_facet_markers(tmp_path, suffix):
    p, f = _mesh(Manifold.cube([1, 1, 1]))
    z = p[f][:, :, 2]
    caps = np.all(z == z[:, :1], axis=1)  # the bottom and top triangles
    path = tmp_path / f"groups{suffix}"
    _write_groups(path, p, f, {"sides": ~caps, "caps": caps})
    part = tp.geometry.from_surface(path, marker=5)
    assert part.info["groups"] == {"sides": 5, "caps": 6}
    plc = tp.Assembly((part,)).to_plc()
    assert sorted(plc.facet_markers.tolist()) == [5, 5, 5, 5, 6, 6]
    m = tp.tetrahedralize(plc, backend="tetgen")
    areas = m.marker_areas()
    assert areas[5] == pytest.approx(4.0, rel=1e-12) and areas[6] == pytest.approx(2.0, rel=1e-12)
    # through a boolean (another part cut out of it) the file's markers stay on its own triangles
    other = tp.Part("box", Manifold.cube([0.5, 0.5, 0.5]).translate([0.25, 0.25, 0.75]), marker=9, region_attribute=2)
    asm = tp.Assembly((other, part), resolve="csg")
    mk = tp.tetrahedralize(asm.to_plc(), backend="tetgen").marker_areas()
    assert mk[6] == pytest.approx(2.0 - 0.25, rel=1e-12) and mk[5] == pytest.approx(4.0, rel=1e-12)


def test_long_loops_are_fanned_around_their_centroid(monkeypatch):
    from tetpipe.geometry import repair

    monkeypatch.setattr(repair, "MAX_DP_LOOP", 6)
    p0, f0 = _sphere(24)
    p, f = _drop(p0, f0, p0[f0].mean(axis=1)[:, 2] > 0.9)
    assert max(len(lp) for lp in boundary_loops(f)) > 6
    q, g, rep = repair_surface(p, f)
    assert rep.method == "fill" and len(np.unique(g)) == len(np.unique(f)) + 1  # one centroid
    _assert_valid_and_near(p, f, q, g)


@needs_pytetwild
def test_a_patch_crossing_the_surface_falls_back_to_the_winding_filter():
    # an open-topped box with a small closed box inside that pokes out through the opening:
    # the input does not intersect itself, the flat lid patch would cut the small box
    a, fa = _mesh(Manifold.cube([2, 2, 2]))
    fa = fa[~np.all(a[fa][:, :, 2] == 2.0, axis=1)]
    b, fb = _mesh(Manifold.cube([0.5, 0.5, 0.6]).translate([0.75, 0.75, 1.7]))
    p, f = np.vstack([a, b]), np.vstack([fa, fb + len(a)])
    assert len(self_intersections(p, f)) == 0
    q, g, rep = repair_surface(p, f)
    assert rep.method == "fill+winding" and any("patch crosses" in n for n in rep.notes)
    tp.geometry.check_surface(q, g)
    assert len(self_intersections(q, g)) == 0
    assert rep.bodies_before == 2 and rep.bodies_after == 1
    assert rep.hausdorff_kept <= 0.01 * rep.diagonal
