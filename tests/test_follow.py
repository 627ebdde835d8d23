"""Reading TetGen's outputs while TetGen writes them (`backends._follow`).

The follower is a fast path: on TetGen's own files it must give exactly what the
strict readers give, whatever the pieces the files arrive in; on anything else it
must step aside (return None) so that the strict readers report the problem.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from _shapes import nested_boxes
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.backends import tetgen as tg
from tetpipe.backends._follow import Follower
from tetpipe.errors import PolyFormatError

FIELDS = ("points", "tets", "tet_regions", "faces", "face_markers")


@pytest.fixture(scope="module")
def tetgen_output(tmp_path_factory) -> Path:
    """A two-region TetGen run kept on disk (.node/.ele/.face/.edge)."""
    if not tg.available():
        pytest.skip("the TetGen program is not installed")
    folder = tmp_path_factory.mktemp("tetgen-out")
    tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=0.02, keep_files=folder)
    return folder / "plc.1"


def _same(a: tp.TetMesh, b: tp.TetMesh) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _copy(base: Path, dest: Path) -> Path:
    for ext in ("node", "ele", "face", "edge"):
        shutil.copy(f"{base}.{ext}", dest / f"plc.1.{ext}")
    return dest / "plc.1"


@requires_tetgen
def test_finished_files_equal_the_strict_readers(tetgen_output):
    mesh = Follower(tetgen_output).result()
    assert mesh is not None and mesh.n_tets > 1000 and sorted(mesh.regions) == [1, 2]
    _same(mesh, tg.read_output(tetgen_output))
    mesh.validate()


@requires_tetgen
@pytest.mark.parametrize("piece", [1, 7, 4093, 65536])
def test_files_growing_in_pieces(tetgen_output, tmp_path, piece):
    """Files written the way TetGen writes them (one after the other, cut anywhere) and polled in between."""
    follower = Follower(tmp_path / "plc.1")
    rng = np.random.default_rng(piece)
    follower.poll()  # nothing there yet
    for ext in ("node", "ele", "face", "edge"):
        data = Path(f"{tetgen_output}.{ext}").read_bytes()
        with open(tmp_path / f"plc.1.{ext}", "wb") as fh:
            pos = 0
            while pos < len(data):
                step = int(rng.integers(1, 2 * piece + 1)) if piece > 1 else max(1, len(data) // 50)
                fh.write(data[pos : pos + step])
                fh.flush()
                pos += step
                follower.poll()
    mesh = follower.result()
    assert mesh is not None
    _same(mesh, tg.read_output(tetgen_output))


@requires_tetgen
def test_negative_tets_are_flipped(tetgen_output, tmp_path):
    base = _copy(tetgen_output, tmp_path)
    ele = Path(f"{base}.ele")
    lines = ele.read_bytes().split(b"\n")
    for k in (1, 5, 6):  # swap two vertices of three tets
        t = lines[k].split()
        t[3], t[4] = t[4], t[3]
        lines[k] = b"  ".join(t)
    ele.write_bytes(b"\n".join(lines))
    mesh = Follower(base).result()
    assert mesh is not None
    assert np.all(mesh.signed_volumes() > 0)
    _same(mesh, tg.read_output(base))


@requires_tetgen
@pytest.mark.parametrize(
    "ext, edit, legal",
    [
        ("ele", lambda b: b.replace(b"\n", b"\n# a comment in the middle\n", 3), True),
        ("ele", lambda b: b.replace(b"\n    3 ", b"\n    4 ", 1), False),  # numbering not consecutive
        # extra numbers at the end of a row: TetGen ignores them, and so does the strict reader
        ("ele", lambda b: b.replace(b"    1\n    3 ", b"    1 7\n    3 ", 1), True),
        ("node", lambda b: b.replace(b"\n   1    ", b"\n   1    x", 1), False),  # not a number
        ("face", lambda b: b[: len(b) // 2], False),  # cut short
        ("ele", lambda b: b.split(b"\n", 1)[0].replace(b"4", b"10", 1) + b"\n" + b.split(b"\n", 1)[1], False),
    ],
    ids=["comment", "numbering", "long-row", "not-a-number", "truncated", "header"],
)
def test_anything_unexpected_goes_to_the_strict_readers(tetgen_output, tmp_path, ext, edit, legal):
    base = _copy(tetgen_output, tmp_path)
    path = Path(f"{base}.{ext}")
    changed = edit(path.read_bytes())
    assert changed != path.read_bytes()
    path.write_bytes(changed)
    assert Follower(base).result() is None
    if legal:  # TetGen's syntax allows it: the strict reader takes it, with the same meaning
        _same(tg.read_output(base), tg.read_output(tetgen_output))
    else:
        with pytest.raises(PolyFormatError):
            tg.read_output(base)


@requires_tetgen
def test_missing_face_file_is_fine(tetgen_output, tmp_path):
    base = _copy(tetgen_output, tmp_path)
    Path(f"{base}.face").unlink()
    Path(f"{base}.edge").unlink()
    mesh = Follower(base).result()
    assert mesh is not None and len(mesh.faces) == 0
    _same(mesh, tg.read_output(base))


@requires_tetgen
def test_backend_reads_while_tetgen_runs():
    mesh = tp.tetrahedralize(nested_boxes(hole=False, regions=True), max_volume=0.005)
    assert mesh.info["read_while_running"] is True
    mesh.validate()
    assert mesh.volume() == pytest.approx(64.0, rel=1e-12)
    # the arrays handed over without a copy are read-only like every TetMesh's
    with pytest.raises(ValueError):
        mesh.tets[0, 0] = 1
