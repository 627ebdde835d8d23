"""pytest-benchmark rows of the peers comparison (small sizes; the full table is ``benchmarks/peers.py``).

Run: ``python -m pytest benchmarks/bench_peers.py --benchmark-only -s``.
The tetgen backend end to end and the TetGen program alone run on the same
``.poly`` with the same switches; their ratio (median over the rounds, same
run) goes into ``extra_info["ratio_to_program"]``.  The gmsh backend rows mesh
the same cube to about the same count.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

import pytest

import tetpipe as tp
from tetpipe import poly
from tetpipe.backends import gmsh as gb
from tetpipe.backends import tetgen as tg

#: ~100k tets of the paper's 2 x 2 x 2 cube with TetGen -pqa
MAX_VOLUME = 1.57e-4
#: Gmsh mesh size giving about the same count (calibrated with benchmarks/peers.py)
GMSH_SIZE = 0.072

pytestmark = pytest.mark.skipif(tg.executable() is None, reason="the TetGen program is not installed")


@pytest.fixture(scope="module")
def cube() -> tp.PLC:
    return tp.geometry.MODELS["cube"]().to_plc()


def test_tetgen_program_alone(benchmark, cube):
    tmp = tempfile.mkdtemp(prefix="bench-peers-")
    poly.write_poly(cube, Path(tmp) / "plc.poly", first_index=0, markers=True)
    sw = tg.build_switches(cube, max_volume=MAX_VOLUME)
    secs: list[float] = []

    def run() -> None:
        rc, out, s, _ = tg.run([tg.executable(), "-" + sw, "plc.poly"], tmp, 600)
        assert rc == 0, out
        secs.append(s)

    benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["program_seconds_median"] = statistics.median(secs)


def test_tetpipe_tetgen_end_to_end(benchmark, cube):
    meshes: list[tp.TetMesh] = []

    def run() -> None:
        meshes.append(tp.tetrahedralize(cube, backend="tetgen", max_volume=MAX_VOLUME, check=False))

    benchmark.pedantic(run, rounds=3, iterations=1)
    m = meshes[-1]
    backend = statistics.median(x.info["seconds_backend"] for x in meshes)
    total = statistics.median(x.info["seconds_total"] for x in meshes)
    benchmark.extra_info.update(n_tets=m.n_tets, ratio_to_program=total / backend)
    assert m.n_tets > 50_000


@pytest.mark.skipif(not gb.available(), reason="gmsh is not installed")
@pytest.mark.parametrize("algorithm", ["hxt", "delaunay"])
def test_tetpipe_gmsh(benchmark, cube, algorithm):
    meshes: list[tp.TetMesh] = []

    def run() -> None:
        meshes.append(
            tp.tetrahedralize(cube, backend="gmsh", mesh_size=GMSH_SIZE, algorithm=algorithm, num_threads=2, check=False)
        )

    benchmark.pedantic(run, rounds=3, iterations=1)
    m = meshes[-1]
    q = tp.quality.measure(m).summary()
    benchmark.extra_info.update(n_tets=m.n_tets, min_dihedral=q["min_dihedral"], max_dihedral=q["max_dihedral"])
    assert m.n_tets > 50_000
