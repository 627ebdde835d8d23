"""Exact predicates and the self-intersection verdict, against TetGen's own exact test (``tetgen -d``)."""

from __future__ import annotations

import re
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from tetpipe._kernels import predicates as P
from tetpipe.io import read_surface

CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
requires_tetgen = pytest.mark.skipif(shutil.which("tetgen") is None, reason="the TetGen program is not installed")


def _exact_orient(a, b, c, d) -> int:
    m = [[Fraction(float(x)) - Fraction(float(y)) for x, y in zip(r, d)] for r in (a, b, c)]
    det = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    return (det > 0) - (det < 0)


def test_orient3d_is_exact_on_nearly_coplanar_points():
    rng = np.random.default_rng(7)
    a, b, c = rng.random((3, 3000, 3))
    s, t = rng.random((2, 3000, 1))
    d = a + s * (b - a) + t * (c - a)  # on the plane up to rounding: the filter cannot decide these
    d[:100] = a[:100]  # exactly degenerate
    got = P.orient3d(a, b, c, d)
    want = [_exact_orient(a[i], b[i], c[i], d[i]) for i in range(len(a))]
    assert got.tolist() == want
    assert set(want) == {-1, 0, 1}


def test_orient2d_is_exact():
    x = np.array([[0.1, 0.1], [0.3, 0.3], [0.5, 0.5 + 2.0**-52], [1e-30, 1e-30]])
    got = P.orient2d(np.zeros((4, 2)), np.tile([[0.7, 0.7]], (4, 1)), x)
    assert got.tolist() == [0, 0, 1, 0]  # 0.1 and 0.3 are collinear with 0 and 0.7 as floats


# ------------------------------------------------------------------ tetgen -d
def _write_smesh(path: Path, pts: np.ndarray, tris: np.ndarray) -> None:
    lines = [f"{len(pts)} 3 0 0"]
    lines += [f"{i} {float(p[0])!r} {float(p[1])!r} {float(p[2])!r}" for i, p in enumerate(pts)]
    lines += [f"{len(tris)} 0"] + [f"3 {t[0]} {t[1]} {t[2]}" for t in tris] + ["0", "0", ""]
    path.write_text("\n".join(lines))


def tetgen_intersections(pts: np.ndarray, tris: np.ndarray, tmp: Path) -> set[tuple[int, int]]:
    """Facet pairs (0-based, sorted) that ``tetgen -d`` reports as intersecting."""
    _write_smesh(tmp / "s.smesh", pts, tris)
    r = subprocess.run(["tetgen", "-dz", "s.smesh"], cwd=tmp, capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-2000:]
    # TetGen numbers facets from 1 in this report, -z or not
    found = re.findall(r"Facet #(\d+) intersects facet #(\d+)", out)
    pairs = {tuple(sorted(int(x) - 1 for x in m)) for m in found}
    if not pairs:
        assert "No faces are intersecting" in out, out[-2000:]
    return pairs  # type: ignore[return-value]


def _mine(pts, tris) -> set[tuple[int, int]]:
    return {tuple(map(int, p)) for p in P.self_intersections(pts, tris)}


TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _pair(second: np.ndarray, shared: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Triangle TRI and `second` (3, 3); the first `shared` corners of `second` are TRI's corners 0, 1, ..."""
    pts = np.concatenate([TRI, second[shared:]])
    t2 = list(range(shared)) + list(range(3, 3 + 3 - shared))
    return pts, np.array([[0, 1, 2], t2])


eps = 2.0**-40
PAIRS = {
    "crossing": (_pair(np.array([[0.2, 0.2, -1], [0.3, 0.2, 1], [0.2, 0.3, 1.0]])), True),
    "vertex-on-face": (_pair(np.array([[0.25, 0.25, 0], [0.3, 0.2, 1], [0.2, 0.3, 1.0]])), True),
    "vertex-above-face": (_pair(np.array([[0.25, 0.25, eps], [0.3, 0.2, 1], [0.2, 0.3, 1.0]])), False),
    "vertex-below-face": (_pair(np.array([[0.25, 0.25, -eps], [0.3, 0.2, 1], [0.2, 0.3, 1.0]])), True),
    "edge-on-edge": (_pair(np.array([[0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 1.0]])), True),
    "edge-near-edge": (_pair(np.array([[0.5, -0.5, eps], [0.5, 0.5, eps], [0.5, 0.0, 1.0]])), False),
    "coplanar-overlap": (_pair(np.array([[0.2, 0.2, 0], [2.0, 0.2, 0], [0.2, 2.0, 0.0]])), True),
    "coplanar-apart": (_pair(np.array([[0.6, 0.6, 0], [2.0, 0.6, 0], [0.6, 2.0, 0.0]])), False),
    "shared-edge-fold": (_pair(np.array([[0, 0, 0], [1, 0, 0], [0.3, 0.2, 0.0]]), shared=2), True),
    "shared-edge-hinge": (_pair(np.array([[0, 0, 0], [1, 0, 0], [0.3, -0.2, 1e-9]]), shared=2), False),
    "shared-vertex-crossing": (_pair(np.array([[0, 0, 0], [0.5, 0.5, -1], [0.5, 0.5, 1.0]]), shared=1), True),
    "shared-vertex-apart": (_pair(np.array([[0, 0, 0], [-1, -0.5, 0.3], [-0.5, -1, 0.3]]), shared=1), False),
    "shared-vertex-coplanar-overlap": (_pair(np.array([[0, 0, 0], [0.5, 0.1, 0], [0.1, 0.5, 0.0]]), shared=1), True),
    "shared-vertex-coplanar-apart": (_pair(np.array([[0, 0, 0], [-0.5, -0.1, 0], [-0.1, -0.5, 0.0]]), shared=1), False),
}


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_generated_pairs(name):
    (pts, tris), expected = PAIRS[name]
    assert bool(_mine(pts, tris)) is expected


@requires_tetgen
@pytest.mark.parametrize("name", sorted(PAIRS))
def test_generated_pairs_agree_with_tetgen(name, tmp_path):
    (pts, tris), _ = PAIRS[name]
    # TetGen's -d needs a volume around the pair: add a far tetrahedron so the input is a PLC
    far = np.array([[10, 10, 10], [11, 10, 10], [10, 11, 10], [10, 10, 11.0]])
    allp = np.concatenate([pts, far])
    n = len(pts)
    allt = np.concatenate([tris, np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]) + n])
    assert tetgen_intersections(allp, allt, tmp_path) == _mine(allp, allt)


CORPUS_FILES = sorted(CORPUS.glob("*.obj")) if CORPUS.is_dir() else []


@requires_tetgen
@pytest.mark.skipif(not CORPUS_FILES, reason=f"the shared corpus is not at {CORPUS} (a user's own clone)")
@pytest.mark.parametrize("path", CORPUS_FILES, ids=lambda p: p.stem)
def test_corpus_agrees_with_tetgen(path, tmp_path):
    s = read_surface(path)  # merged by position
    assert tetgen_intersections(s.points, s.faces, tmp_path) == _mine(s.points, s.faces)
