"""The ``tetpipe`` command run as a user runs it: ``python -m tetpipe ...`` in a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

import tetpipe as tp

SUBCOMMANDS = ("models", "mesh", "check", "study", "capacitor", "crosscheck", "convert", "demo")


def run(*args: str, cwd: Path, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tetpipe", *args], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def one_line_error(r: subprocess.CompletedProcess[str]) -> str:
    """The single stderr line of a user error (and nothing else)."""
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("tetpipe: error: "), lines[0]
    assert "Traceback" not in r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the cube's PLC, a meshed cube (VTU) and a closed STL surface."""
    d = tmp_path_factory.mktemp("cli")
    tp.poly.write_poly(tp.geometry.MODELS["cube"]().to_plc(), d / "cube.poly")
    # a closed, outward box surface as STL (8 points, 12 triangles)
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    tris = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])  # fmt: skip
    meshio.write(d / "box.stl", meshio.Mesh(pts, [("triangle", tris)]), binary=False)
    return d


def test_help_on_each_subcommand(work: Path, capsys: pytest.CaptureFixture[str]) -> None:
    r = run("--help", cwd=work)
    assert r.returncode == 0
    for cmd in SUBCOMMANDS:
        assert cmd in r.stdout
    from tetpipe.cli import main  # the subcommands' help in process: the same parser, less start-up time

    for cmd in SUBCOMMANDS:
        assert main([cmd, "--help"]) == 0
        text = capsys.readouterr().out
        assert text.startswith(f"usage: tetpipe {cmd}"), text[:200]
        assert "--quiet" in text and "--debug" in text
        if cmd == "demo":
            assert "--tiny" not in text  # hidden, for the tests


def test_models_lists_parts_and_defaults(work: Path) -> None:
    r = run("models", cwd=work)
    assert r.returncode == 0, r.stderr
    for name in tp.geometry.MODELS:
        assert f"\n{name}\n" in "\n" + r.stdout
    assert "core (marker 1, region 1), coil (marker 2, region 2)" in r.stdout
    assert "n_arc=6" in r.stdout


def test_mesh_model_writes_mesh_and_poly(work: Path) -> None:
    r = run("mesh", "c-magnet", "--max-volume", "0.05", "-o", "c.vtu", "--poly", "c.poly", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "tets" in r.stdout and "dihedral angles" in r.stdout and "aspect ratio <= 5" in r.stdout
    m = meshio.read(work / "c.vtu")
    n_tets = len(m.cells_dict["tetra"])
    assert f"{n_tets:,} tets" in r.stdout
    assert set(np.unique(m.cell_data_dict["region"]["tetra"])) == {1, 2}
    assert tp.poly.read_poly(work / "c.poly").n_facets > 10


def test_mesh_optimize_writes_the_improved_mesh(work: Path) -> None:
    r = run("mesh", "c-magnet", "-a", "0.05", "--optimize", "-o", "c.vtu", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "optimized in" in r.stdout and "boundary triangles kept: True" in r.stdout
    m = tp.TetMesh.load(work / "c.vtu")
    s = tp.quality.measure(m).summary()
    assert s["min_dihedral"] >= 15.0 - 1e-9 and s["max_dihedral"] <= 150.0 + 1e-9  # c-magnet reaches the targets
    assert f"{s['min_dihedral']:.2f} .. {s['max_dihedral']:.2f} degrees" in r.stdout


def test_mesh_poly_and_stl_files(work: Path) -> None:
    r = run("mesh", "cube.poly", "-a", "0.01", "--min-dihedral", "12", "-o", "cube.msh", cwd=work)
    assert r.returncode == 0, r.stderr
    m = meshio.read(work / "cube.msh")
    vol = tp.TetMesh.from_meshio(m).volume()
    assert vol == pytest.approx(8.0, rel=1e-12)
    r = run("mesh", "box.stl", "-o", "box.vtu", cwd=work)
    assert r.returncode == 0, r.stderr
    assert tp.TetMesh.load(work / "box.vtu").volume() == pytest.approx(1.0, rel=1e-12)


def test_check_model_file_and_mesh(work: Path) -> None:
    r = run("check", "c-magnet", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "0 errors" in r.stdout
    r = run("check", "cube.poly", cwd=work)
    assert r.returncode == 0 and "no findings" in r.stdout
    run("mesh", "cube", "-o", "cube.vtu", cwd=work)
    r = run("check", "cube.vtu", cwd=work)
    assert r.returncode == 0 and "valid" in r.stdout


def test_check_exits_1_on_errors(work: Path) -> None:
    # the cube with its top facet missing: an open surface
    plc = tp.poly.read_poly(work / "cube.poly")
    polys = [plc.polygon(i).tolist() for i in range(plc.n_polygons)]
    top = [i for i, p in enumerate(polys) if np.allclose(plc.points[p][:, 2], 2.0)][0]
    open_plc = tp.PLC.from_polygons(plc.points, [p for i, p in enumerate(polys) if i != top])
    tp.poly.write_poly(open_plc, work / "open.poly")
    r = run("check", "open.poly", cwd=work)
    assert r.returncode == 1
    assert "error" in r.stdout and "open" in r.stdout


def test_bad_file_is_one_line_and_exit_1(work: Path) -> None:
    (work / "bad.poly").write_text("8 3 0 0\n1 0 0 0\nthis is not a node line\n")
    msg = one_line_error(run("mesh", "bad.poly", cwd=work))
    assert "bad.poly" in msg and "line" in msg
    msg = one_line_error(run("check", "bad.poly", cwd=work))
    assert "bad.poly" in msg
    (work / "bad.vtu").write_text("<VTKFile> broken")
    assert "bad.vtu" in one_line_error(run("convert", "bad.vtu", "x.msh", cwd=work))


def test_user_mistakes_are_one_line(work: Path) -> None:
    assert "no such file" in one_line_error(run("mesh", "missing.poly", cwd=work))
    assert "neither a model" in one_line_error(run("mesh", "no-such-model", cwd=work))
    assert "--max-volume" in one_line_error(run("mesh", "cube", "--max-volume", "-1", cwd=work))
    assert "unrecognized" in one_line_error(run("models", "--bogus", cwd=work))
    assert "unknown backend" in one_line_error(run("mesh", "cube", "--backend", "nope", cwd=work))
    run("mesh", "cube", "-o", "cube1.vtu", cwd=work)
    assert "tet mesh" in one_line_error(run("mesh", "cube1.vtu", cwd=work))
    assert "cannot write" in one_line_error(run("convert", "cube.poly", "cube.xyz", cwd=work))


def test_debug_shows_the_traceback(work: Path) -> None:
    (work / "bad2.poly").write_text("garbage\n")
    r = run("--debug", "mesh", "bad2.poly", cwd=work)
    assert r.returncode != 0
    assert "Traceback" in r.stderr and "PolyFormatError" in r.stderr


def test_convert_plc_round_trip(work: Path) -> None:
    r = run("convert", "cube.poly", "cube.smesh", cwd=work)
    assert r.returncode == 0, r.stderr
    r = run("convert", "cube.smesh", "back.poly", cwd=work)
    assert r.returncode == 0, r.stderr
    a, b = tp.poly.read_poly(work / "cube.poly"), tp.poly.read_poly(work / "back.poly")
    assert a.equals(b)
    r = run("convert", "box.stl", "box.poly", cwd=work)
    assert r.returncode == 0, r.stderr
    assert tp.poly.read_poly(work / "box.poly").n_points == 8


def test_convert_mesh_round_trips_read_back_with_meshio(work: Path) -> None:
    r = run("convert", "cube.poly", "m0.vtu", "-a", "0.05", cwd=work)  # .poly -> mesh: meshed
    assert r.returncode == 0, r.stderr
    m0 = meshio.read(work / "m0.vtu")
    chain = ["m0.vtu", "m1.msh", "m2.xdmf", "m3.node", "m4.vtu"]
    for src, dst in zip(chain, chain[1:]):
        r = run("convert", src, dst, cwd=work)
        assert r.returncode == 0, (src, dst, r.stderr)
        if not dst.endswith(".node"):  # meshio reads TetGen sets by their .node name too
            # .xdmf is dolfinx's layout, three Grids, which meshio does not read (one Grid per file)
            m = tp.TetMesh.load(work / dst).to_meshio() if dst.endswith(".xdmf") else meshio.read(work / dst)
            assert len(m.cells_dict["tetra"]) == len(m0.cells_dict["tetra"]), dst
            assert len(m.points) == len(m0.points), dst
    m4 = meshio.read(work / "m4.vtu")
    np.testing.assert_array_equal(m4.points, m0.points)
    np.testing.assert_array_equal(m4.cells_dict["tetra"], m0.cells_dict["tetra"])
    np.testing.assert_array_equal(m4.cell_data_dict["marker"]["triangle"], m0.cell_data_dict["marker"]["triangle"])
    assert "cannot be turned back" in one_line_error(run("convert", "m0.vtu", "m.poly", cwd=work))


def test_study_on_model_and_file(work: Path) -> None:
    r = run("study", "c-magnet", "--levels", "2", "--target-tets", "20000", cwd=work)
    assert r.returncode == 0, r.stderr
    assert "| level |" in r.stdout and "| paper |" in r.stdout  # the paper's figures beside ours
    r = run("study", "cube.poly", "--levels", "2", "--target-tets", "500", cwd=work)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("\n| ") >= 3


def test_capacitor(work: Path, tmp_path: Path) -> None:
    r = run("capacitor", "--targets", "148", "3251", "-o", str(tmp_path / "cap.png"), cwd=work)
    assert r.returncode == 0, r.stderr
    assert "Palmer" in r.stdout and "(148)" in r.stdout
    assert (tmp_path / "cap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_capacitor_adapt(work: Path, tmp_path: Path) -> None:
    r = run("capacitor", "--adapt", "--targets", "3000", "--max-tets", "8000", "-o", str(tmp_path / "conv.png"), cwd=work)
    assert r.returncode == 0, r.stderr
    assert "| adaptive P1 |" in r.stdout and "| adaptive P2 |" in r.stdout and "| uniform P1 | " in r.stdout
    for name in ("conv.png", "conv-sections.png", "conv-cut.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_crosscheck_on_model_and_file(work: Path) -> None:
    have = tp.backends.available()
    if "tetgen-lib" not in have:
        pytest.skip("needs two exact backends (tetgen and tetgen-lib)")
    r = run("crosscheck", "cube", "--backends", "tetgen,tetgen-lib", cwd=work)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "tetgen-lib" in r.stdout and "pass" in r.stdout
    r = run("crosscheck", "cube.poly", "--backends", "tetgen,tetgen-lib", "-a", "0.5", cwd=work)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Hausdorff" in r.stdout


def test_mesh_a_blend_scene(tmp_path):
    pytest.importorskip("bpy", reason="bpy (tetpipe[blender]) is not installed")
    code = "import tetpipe as tp; from tetpipe.blender import to_blend; to_blend(tp.MODELS['c-magnet'](), 'c.blend')"
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True, capture_output=True, timeout=180)
    r = run("mesh", "c.blend", "-o", "c.vtu", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "regions [1, 2]" in r.stdout
    assert (tmp_path / "c.vtu").exists()


def test_output_into_a_closed_pipe_is_quiet(tmp_path):
    p = subprocess.Popen([sys.executable, "-m", "tetpipe", "models"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # like `tetpipe models | head -1`
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0
    assert "Traceback" not in err and "error" not in err


def test_set_passes_backend_options_and_names_bad_ones(tmp_path):
    """--set KEY=VALUE reaches the backend (numbers converted); a typo is the backend's clear error."""
    pytest.importorskip("gmsh")
    pytest.importorskip("triangle")
    r = run("mesh", "cube", "--backend", "gmsh", "--set", "surface=triangle", "--set", "mesh_size=0.4", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "radius_edge" not in r.stderr  # the TetGen default is not forced on gmsh
    err = one_line_error(run("mesh", "cube", "--backend", "gmsh", "--set", "surfac=triangle", cwd=tmp_path))
    assert "unknown option(s) for the gmsh backend: surfac" in err
    assert "KEY=VALUE" in one_line_error(run("mesh", "cube", "--set", "oops", cwd=tmp_path))


def test_invalid_input_shows_its_findings_without_debug(work: Path) -> None:
    # two overlapping cubes: closed, manifold, self-intersecting (issue 19: the reason, not "(1 more lines)")
    c = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    q = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    tp.poly.write_poly(
        tp.PLC.from_triangles(np.concatenate([c, c + 0.5]), np.concatenate([q, q + 8])), work / "two.poly"
    )
    msg = one_line_error(run("mesh", "two.poly", cwd=work))
    assert "not a valid PLC" in msg and "self-intersection: 6 facet pairs intersect" in msg and "--debug" not in msg
    (work / "two.obj").write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in np.concatenate([c, c + 0.5]))
        + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in np.concatenate([q, q + 8]))
    )
    msg = one_line_error(run("check", "two.obj", cwd=work))
    assert "intersects itself: 18 triangle pairs" in msg and "near (" in msg
