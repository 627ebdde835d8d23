"""P1 Laplace on ~1M tets: tetpipe.fem side by side with scikit-fem, time and memory.

Problem: concentric spheres (radii 1 and 1.5, "cube sphere" surfaces, TetGen
``-Y`` with a volume bound; a structured box if TetGen is missing), V = 1 on the
inner sphere, 0 on the outer, solved to a relative residual of 1e-8.

* tetpipe: ``tp.fem.solve_laplace(mesh, {1: 1.0, 2: 0.0}, rtol=1e-8)`` from a
  ``TetMesh`` (dof set-up, assembly with elimination, pyamg SA + CG).
* scikit-fem, its documented path (docs/examples/ex09.py): ``MeshTet`` from the
  same arrays, ``with_boundaries``, ``Basis(ElementTetP1)``, ``asm(laplace)``,
  ``condense``, ``smoothed_aggregation_solver(A).aspreconditioner()`` and
  ``solve(..., solver_iter_pcg(M=..., rtol=1e-8, atol=0))``.

Both timed with ``benchmark.pedantic`` (one call per round); peak Python-heap
memory (``tracemalloc``, numpy buffers included) measured in a separate untimed
call.  The ratio is in the skfem test's ``extra_info`` and printed::

    python -m pytest benchmarks/bench_fem.py --benchmark-only -s
    python benchmarks/bench_fem.py            # the same, as a plain script
"""

from __future__ import annotations

import os
import shutil
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import tetpipe as tp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the tests' shapes, also when run as a script
from _shapes import cube_sphere  # noqa: E402

TARGET_TETS = int(os.environ.get("TETPIPE_BENCH_TETS", "1000000"))
ROUNDS = int(os.environ.get("TETPIPE_BENCH_ROUNDS", "2"))
RTOL = 1e-8
_RESULTS: dict[str, dict[str, float]] = {}




def _shell(n: int) -> tp.TetMesh:
    pi, ti = cube_sphere(n)
    po, to = cube_sphere(int(round(1.5 * n)))
    plc = tp.PLC.from_triangles(
        np.concatenate([pi, 1.5 * po]),
        np.concatenate([ti, to + len(pi)]),
        np.r_[np.full(len(ti), 1), np.full(len(to), 2)],
        holes=[(0.0, 0.0, 0.0)],
    )
    h = np.pi / 2 / n
    return tp.tetrahedralize(plc, backend="tetgen", max_volume=h**3 / (6 * np.sqrt(2)), radius_edge=1.4, switches="Y")


def _box(cells: int) -> tp.TetMesh:
    """Kuhn box [-1, 1]^3, 6 tets per cell; marker 1 on z = -1, 2 on z = +1, 3 elsewhere."""
    g = np.linspace(-1, 1, cells + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((cells + 1) ** 3).reshape((cells + 1,) * 3)
    n = cells
    corner = np.stack(
        [idx[i : n + i, j : n + j, k : n + k].reshape(-1) for i in (0, 1) for j in (0, 1) for k in (0, 1)], 1
    )
    paths = [(4, 2, 1), (4, 1, 2), (2, 4, 1), (2, 1, 4), (1, 4, 2), (1, 2, 4)]
    mesh = tp.TetMesh(pts, np.concatenate([corner[:, [0, p[0], p[0] + p[1], 7]] for p in paths])).oriented()
    faces, _ = mesh.boundary_faces()
    z = pts[faces].mean(1)[:, 2]
    mk = np.where(np.isclose(z, -1), 1, np.where(np.isclose(z, 1), 2, 3)).astype(np.int32)
    return mesh.replace(faces=faces, face_markers=mk)


def make_mesh() -> tuple[tp.TetMesh, str]:
    if shutil.which("tetgen"):
        n = int(round(16 * (TARGET_TETS / 153_000) ** (1 / 3)))  # 16 -> ~153k tets
        return _shell(n), f"TetGen shell, cube-sphere n={n}"
    cells = int(round((TARGET_TETS / 6) ** (1 / 3)))
    return _box(cells), f"Kuhn box {cells}^3"


def _on_marker(mesh: tp.TetMesh, marker: int) -> np.ndarray:
    """(n_points,) bool: vertices of the faces with `marker`."""
    m = np.zeros(mesh.n_points, bool)
    m[mesh.faces[mesh.face_markers == marker].reshape(-1)] = True
    return m


def run_tetpipe(mesh: tp.TetMesh) -> np.ndarray:
    sol = tp.fem.solve_laplace(mesh, {1: 1.0, 2: 0.0}, rtol=RTOL)
    _RESULTS.setdefault("tetpipe_phases", {}).update(sol.info["seconds"])
    _RESULTS["tetpipe_phases"]["iterations"] = sol.info["iterations"]
    return np.asarray(sol.potential)


def run_skfem(mesh: tp.TetMesh) -> np.ndarray:
    import pyamg
    import skfem
    from skfem.models.poisson import laplace

    ph: dict[str, float] = {}
    t = time.perf_counter()
    on1, on2 = _on_marker(mesh, 1), _on_marker(mesh, 2)
    m = skfem.MeshTet(np.ascontiguousarray(mesh.points.T), np.ascontiguousarray(mesh.tets.T))
    # named boundaries: the boundary facets whose three vertices lie on each marked surface
    bf = m.boundary_facets()
    fv = m.facets[:, bf]
    m = m.with_boundaries({"one": bf[on1[fv].all(0)], "two": bf[on2[fv].all(0)]})
    ph["mesh"] = time.perf_counter() - t
    t = time.perf_counter()
    basis = skfem.Basis(m, skfem.ElementTetP1())
    a = skfem.asm(laplace, basis)
    ph["assemble"] = time.perf_counter() - t
    t = time.perf_counter()
    x = basis.zeros()
    d1 = basis.get_dofs("one").all()
    d2 = basis.get_dofs("two").all()
    x[d1] = 1.0
    cond = skfem.condense(a, x=x, D=np.concatenate([d1, d2]))
    ph["condense"] = time.perf_counter() - t
    t = time.perf_counter()
    prec = pyamg.smoothed_aggregation_solver(cond[0]).aspreconditioner()
    ph["setup"] = time.perf_counter() - t
    t = time.perf_counter()
    u = skfem.solve(*cond, solver=skfem.solver_iter_pcg(M=prec, rtol=RTOL, atol=0.0))
    ph["solve"] = time.perf_counter() - t
    _RESULTS.setdefault("skfem_phases", {}).update(ph)
    return u


def _peak_mb(fn, mesh) -> tuple[float, np.ndarray]:
    tracemalloc.start()
    try:
        out = fn(mesh)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20, out


@pytest.fixture(scope="module")
def mesh_1m():
    t = time.perf_counter()
    mesh, what = make_mesh()
    print(f"\nmesh: {what}: {mesh.n_points:,} points, {mesh.n_tets:,} tets ({time.perf_counter() - t:.1f} s)")
    return mesh


def _record(benchmark, name: str, fn, mesh) -> None:
    benchmark.group = "fem P1 ~1M tets"
    out = benchmark.pedantic(fn, args=(mesh,), rounds=ROUNDS, iterations=1, warmup_rounds=0)
    peak, _ = _peak_mb(fn, mesh)
    best = float(benchmark.stats.stats.min)
    _RESULTS[name] = {"seconds": best, "peak_mb": peak}
    _RESULTS[name + "_solution"] = out
    benchmark.extra_info.update({"n_tets": mesh.n_tets, "peak_mb": round(peak, 1), "seconds_min": best})
    benchmark.extra_info["phases"] = {k: round(v, 3) for k, v in _RESULTS.get(name + "_phases", {}).items()}


def test_p1_1m_tetpipe(benchmark, mesh_1m):
    _record(benchmark, "tetpipe", run_tetpipe, mesh_1m)


def test_p1_1m_skfem(benchmark, mesh_1m):
    pytest.importorskip("skfem")
    _record(benchmark, "skfem", run_skfem, mesh_1m)
    if "tetpipe" in _RESULTS:
        ours, theirs = _RESULTS["tetpipe"], _RESULTS["skfem"]
        ratio = theirs["seconds"] / ours["seconds"]
        diff = np.abs(_RESULTS["tetpipe_solution"] - _RESULTS["skfem_solution"]).max()
        benchmark.extra_info.update({"speedup_vs_tetpipe": round(ratio, 2), "max_abs_diff": float(diff)})
        print(
            f"\ntetpipe {ours['seconds']:.2f} s, peak {ours['peak_mb']:.0f} MB | scikit-fem {theirs['seconds']:.2f} s, "
            f"peak {theirs['peak_mb']:.0f} MB | tetpipe is {ratio:.2f}x faster | max |V diff| {diff:.2e}\n"
            f"phases tetpipe {_RESULTS.get('tetpipe_phases')}\nphases skfem {_RESULTS.get('skfem_phases')}"
        )
        # the two must solve the same problem
        assert diff < 1e-5


if __name__ == "__main__":  # pragma: no cover
    mesh, what = make_mesh()
    print(f"mesh: {what}: {mesh.n_points:,} points, {mesh.n_tets:,} tets")
    rows = []
    for name, fn in (("tetpipe", run_tetpipe), ("skfem", run_skfem)):
        times = []
        for _ in range(ROUNDS):
            t = time.perf_counter()
            _RESULTS[name + "_solution"] = fn(mesh)
            times.append(time.perf_counter() - t)
        peak, _ = _peak_mb(fn, mesh)
        rows.append((name, min(times), peak, dict(_RESULTS.get(name + "_phases", {}))))
    for name, sec, peak, ph in rows:
        print(f"{name:8s} best {sec:7.2f} s  peak {peak:7.0f} MB  phases { ({k: round(v, 2) for k, v in ph.items()}) }")
    diff = np.abs(_RESULTS["tetpipe_solution"] - _RESULTS["skfem_solution"]).max()
    print(f"speed-up tetpipe vs scikit-fem: {rows[1][1] / rows[0][1]:.2f}x; max |V diff| = {diff:.2e}")
