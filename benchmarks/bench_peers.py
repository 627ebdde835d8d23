"""pytest-benchmark rows of the peers comparison (small sizes; the full table is ``benchmarks/peers.py``).

Run: ``python -m pytest benchmarks/bench_peers.py --benchmark-only -s``.
The tetgen backend end to end and the TetGen program alone run on the same
``.poly`` with the same switches; their ratio (median over the rounds, same
run) goes into ``extra_info["ratio_to_program"]``.  The gmsh backend rows mesh
the same cube to about the same count.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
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
            tp.tetrahedralize(
                cube, backend="gmsh", mesh_size=GMSH_SIZE, algorithm=algorithm, num_threads=2, check=False
            )
        )

    benchmark.pedantic(run, rounds=3, iterations=1)
    m = meshes[-1]
    q = tp.quality.measure(m).summary()
    benchmark.extra_info.update(n_tets=m.n_tets, min_dihedral=q["min_dihedral"], max_dihedral=q["max_dihedral"])
    assert m.n_tets > 50_000


@pytest.mark.skipif(not gb.available(), reason="gmsh is not installed")
def test_gmsh_triangle_surface_vs_gmsh_hxt_alone(benchmark):
    """The fastest path (HXT with tetpipe's Triangle surface, isolated and in process) against
    Gmsh HXT alone on the c-magnet, ~230k tets each, alternated in one run; the ratios of medians
    in extra_info (the 2.75M motor figure is ``benchmarks/gmsh_overhead.py``)."""
    pytest.importorskip("triangle")
    sys.path.insert(0, str(Path(__file__).resolve().parent))  # peers.py, gmsh_overhead.py (--import-mode=importlib)
    from gmsh_overhead import triangle_size_for
    from peers import _gmsh_arrays

    from tetpipe.backends import _isolate

    plc = tp.geometry.MODELS["c-magnet"]().to_plc()
    arrays, options = _gmsh_arrays(plc, 0.15, "hxt", 2)
    kw = dict(backend="gmsh", algorithm="hxt", num_threads=2, surface="triangle", check=False)
    n_ref = len(_isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)[0]["tets"])
    fit_kw = {k: v for k, v in kw.items() if k != "surface"}
    size = triangle_size_for(plc, n_ref, 0.15 * 0.88, fit_kw)
    mine: list[tuple[float, int]] = []
    in_process: list[float] = []
    gmsh_alone: list[tuple[float, int]] = []

    def run() -> None:
        t0 = time.perf_counter()
        n = tp.tetrahedralize(plc, mesh_size=size, **kw).n_tets
        mine.append((time.perf_counter() - t0, n))
        t0 = time.perf_counter()
        tp.tetrahedralize(plc, mesh_size=size, isolate=False, **kw)
        in_process.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        n = len(_isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)[0]["tets"])
        gmsh_alone.append((time.perf_counter() - t0, n))

    benchmark.pedantic(run, rounds=3, iterations=1)
    med_mine = statistics.median(t for t, _ in mine)
    med_ref = statistics.median(t for t, _ in gmsh_alone)
    benchmark.extra_info.update(
        n_tets=mine[-1][1],
        n_tets_gmsh=gmsh_alone[-1][1],
        ratio_to_gmsh_hxt=med_mine / med_ref,
        ratio_per_tet=(med_mine / mine[-1][1]) / (med_ref / gmsh_alone[-1][1]),
        ratio_in_process_to_gmsh_hxt=statistics.median(in_process) / med_ref,
    )
    assert abs(mine[-1][1] / gmsh_alone[-1][1] - 1) < 0.1  # comparable counts, or the ratio means nothing
