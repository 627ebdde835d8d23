"""Speed of `tetpipe.quality.measure` at the paper's finest level (2.75M tets, the motor).

Run (not part of the default test run)::

    python -m pytest benchmarks/bench_quality.py -p no:cacheprovider --benchmark-columns=min,median,max,rounds

On a shared machine add ``--benchmark-timer time.process_time`` (CPU time of
this process, less sensitive to other load).

Meshes: ``structured`` is a jittered grid of 77^3 cubes, each split into 6 Kuhn
tets: 2,739,198 tets on 474,552 points (the paper's motor has 2,753,985).
``shuffled`` renumbers its points and tets at random, the worst case for the
gathers. ``tetgen`` is the TetGen program's own output for the paper's Fig. 8
cube (``-pqQa5.5e-6``, about 2.75M tets, ~30 s to build), in TetGen's order.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tetpipe import poly, quality
from tetpipe.mesh import TetMesh

N = 77  # 6 * 77**3 = 2,739,198 tets

#: the 6 Kuhn tets of a cube, as paths 0 -> a -> b -> 7 through its corners (bits x, y, z)
KUHN = [(4, 6), (4, 5), (2, 6), (2, 3), (1, 5), (1, 3)]


def grid_mesh(n: int, shuffled: bool = False, seed: int = 0) -> TetMesh:
    """A jittered n^3-cube Kuhn mesh, positively oriented; 6 n^3 tets."""
    rng = np.random.default_rng(seed)
    g = np.arange(n + 1, dtype=float)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    pts += rng.uniform(-0.2, 0.2, pts.shape)  # keeps every tet positive, varies the shapes
    i, j, k = (a.reshape(-1) for a in np.meshgrid(*(np.arange(n),) * 3, indexing="ij"))
    corner = [((i + a) * (n + 1) + (j + b)) * (n + 1) + (k + c) for a in (0, 1) for b in (0, 1) for c in (0, 1)]
    tets = np.concatenate([np.c_[corner[0], corner[a], corner[b], corner[7]] for a, b in KUHN])
    if shuffled:
        perm = rng.permutation(len(pts))
        inverse = np.empty_like(perm)
        inverse[perm] = np.arange(len(perm))
        pts, tets = pts[perm], inverse[tets][rng.permutation(len(tets))]
    return TetMesh(points=pts, tets=tets).oriented()


CUBE_POLY = """8 3 0 0
1 2 2 0
2 2 0 0
3 0 0 0
4 0 2 0
5 2 2 2
6 2 0 2
7 0 0 2
8 0 2 2
6 0
1
4 1 2 3 4
1
4 5 8 7 6
1
4 1 5 6 2
1
4 2 6 7 3
1
4 3 7 8 4
1
4 5 1 4 8
0
0
"""


def tetgen_cube(max_volume: float = 5.5e-6) -> TetMesh:
    """The TetGen program's quality mesh of the side-2 cube, read back in TetGen's tet order."""
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "cube.poly").write_text(CUBE_POLY)
        subprocess.run(["tetgen", f"-pqQa{max_volume:g}", "cube.poly"], cwd=tmp, check=True, timeout=600)
        nodes = poly.read_node(Path(tmp) / "cube.1.node")
        ele = poly.read_ele(Path(tmp) / "cube.1.ele", node_base=nodes.first_index)
    return TetMesh(points=nodes.points, tets=ele.cells)


@pytest.fixture(scope="module", params=["structured", "shuffled", "tetgen"])
def mesh(request):
    if request.param == "tetgen":
        if shutil.which("tetgen") is None:
            pytest.skip("the TetGen program is not installed")
        return tetgen_cube()
    return grid_mesh(N, shuffled=request.param == "shuffled")


def test_measure_2_75M(benchmark, mesh):
    q = benchmark.pedantic(quality.measure, args=(mesh,), rounds=5, warmup_rounds=1)
    assert 2_600_000 < q.n_tets < 2_900_000
    assert q.summary()["n_degenerate"] == 0
    benchmark.extra_info["n_tets"] = q.n_tets


def test_measure_2_75M_with_all_dihedrals(benchmark, mesh):
    q = benchmark.pedantic(quality.measure, args=(mesh,), kwargs={"dihedrals": True}, rounds=3, warmup_rounds=1)
    assert q.dihedral_angles.shape == (mesh.n_tets, 6)


def test_summary_2_75M(benchmark, mesh):
    q = quality.measure(mesh)
    s = benchmark.pedantic(q.summary, rounds=5)
    assert s["n_tets"] == mesh.n_tets


def test_dihedral_histogram_2_75M(benchmark, mesh):
    q = quality.measure(mesh, dihedrals=True)
    counts, _ = benchmark.pedantic(q.histogram, args=("dihedral",), rounds=3)
    assert counts.sum() == 6 * mesh.n_tets
