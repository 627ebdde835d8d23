"""tetpipe.plot writes valid PNGs atomically, and fits power laws correctly."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from tetpipe import plot, quality  # noqa: E402
from tetpipe.errors import OptionError  # noqa: E402
from tetpipe.mesh import TetMesh  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def jittered_grid(n: int, jitter: float, seed: int = 0) -> TetMesh:
    """n^3 cubes split into 6 Kuhn tets each, points jittered."""
    rng = np.random.default_rng(seed)
    g = np.arange(n + 1, dtype=float)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    pts += rng.uniform(-jitter, jitter, pts.shape)
    i, j, k = (a.reshape(-1) for a in np.meshgrid(*(np.arange(n),) * 3, indexing="ij"))
    c = [((i + a) * (n + 1) + (j + b)) * (n + 1) + (k + d) for a in (0, 1) for b in (0, 1) for d in (0, 1)]
    paths = [(4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3)]
    tets = np.concatenate([np.c_[c[0], c[a], c[b], c[7]] for a, b in paths])
    return TetMesh(points=pts, tets=tets).oriented()


@pytest.fixture(scope="module")
def raw_and_refined():
    raw = quality.measure(jittered_grid(3, 0.3, seed=1), dihedrals=True)
    refined = quality.measure(jittered_grid(8, 0.1, seed=2), dihedrals=True)
    return raw, refined


def assert_png(path, min_size=(200, 200)):
    from matplotlib.image import imread

    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    img = imread(path)
    assert img.shape[0] >= min_size[1] and img.shape[1] >= min_size[0]
    assert img[..., :3].std() > 0.01  # not a blank canvas
    # written atomically: no temporary file left beside it
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]


@pytest.mark.parametrize("log", [False, True])
def test_aspect_histograms_png(tmp_path, raw_and_refined, log):
    raw, refined = raw_and_refined
    out = plot.aspect_histograms(raw, refined, tmp_path / "aspect.png", title="Kuhn grid", log=log)
    assert out == tmp_path / "aspect.png"
    assert_png(out)


def test_aspect_histograms_accepts_arrays_and_replaces_file(tmp_path, raw_and_refined):
    raw, refined = raw_and_refined
    path = tmp_path / "aspect.png"
    path.write_bytes(b"old")
    plot.aspect_histograms(np.asarray(raw.aspect_ratio), list(refined.aspect_ratio), path)
    assert_png(path)


def test_dihedral_histograms_png(tmp_path, raw_and_refined):
    raw, refined = raw_and_refined
    out = plot.dihedral_histograms(
        {"raw": raw, "refined": refined}, tmp_path / "d.png", reference=(5.9, 166.7), log=True
    )
    assert_png(out)
    single = tmp_path / "single"
    single.mkdir()
    assert_png(plot.dihedral_histograms(refined.dihedral_angles.ravel(), single / "one.png"))


def test_dihedral_histograms_needs_all_six_angles(tmp_path):
    q = quality.measure(jittered_grid(2, 0.1))
    with pytest.raises(OptionError, match="dihedrals=True"):
        plot.dihedral_histograms(q, tmp_path / "d.png")
    assert not (tmp_path / "d.png").exists()


def test_meshing_time_png(tmp_path):
    n = np.array([1e3, 1e4, 1e5, 1e6])
    out = plot.meshing_time(
        {"model A": (n, 2e-5 * n**1.1), "model B": (n, 1e-5 * n**1.05), "one point": ([5e4], [1.0])},
        tmp_path / "t.png",
        reference={"paper: motor": (2_753_985, 60.6)},
    )
    assert_png(out)


def test_fit_power_law_recovers_exponent():
    rng = np.random.default_rng(0)
    n = np.geomspace(1e3, 3e6, 12)
    a, b = plot.fit_power_law(n, 3e-6 * n**1.17)
    assert a == pytest.approx(3e-6, rel=1e-9) and b == pytest.approx(1.17, rel=1e-12)
    a, b = plot.fit_power_law(n, 3e-6 * n**1.17 * np.exp(rng.normal(0, 0.01, n.size)))
    assert b == pytest.approx(1.17, abs=0.02)
    with pytest.raises(OptionError, match="same length"):
        plot.fit_power_law([1, 2, 3], [1, 2])
    with pytest.raises(OptionError, match="at least two"):
        plot.fit_power_law([10, 10], [1, 2])


def test_matplotlib_is_lazy_and_pyplot_untouched(tmp_path):
    code = (
        "import sys, numpy as np\n"
        "import tetpipe.plot as p\n"
        "assert 'matplotlib' not in sys.modules, 'imported at module load'\n"
        f"p.meshing_time(([1e3, 1e4], [0.1, 0.9]), {str(tmp_path / 'x.png')!r})\n"
        "assert 'matplotlib' in sys.modules\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot (global state) was imported'\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
