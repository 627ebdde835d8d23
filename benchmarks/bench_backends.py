"""Cost of crash isolation for the in-process backends, at about a million tets.

Run (not part of the default test run)::

    python -m pytest benchmarks/bench_backends.py -p no:cacheprovider --benchmark-columns=min,median,max,rounds

* ``echo``: the isolation machinery alone -- a child process that receives a
  1M-tet mesh's arrays (points (170k, 3) float64, tets (1M, 4) int64) and sends
  them back, against the same kernel called in process;
* ``tetgen-lib``: TetGen 1.6 meshing a unit cube into ~1M tets, isolated (the
  default) and with ``isolate=False``; the difference is the overhead, which
  ``info["seconds_isolation"]`` also reports per call.

``python benchmarks/bench_backends.py [model ...]`` runs :func:`crosscheck_models`
(the crosscheck table of every geometry model, for the issue 5 note).
"""

from __future__ import annotations

import numpy as np
import pytest

import tetpipe as tp
from tetpipe.backends import _isolate

N_TETS = 1_000_000
N_POINTS = 170_000


def _echo(arrays, options):
    """Kernel that returns its input (the worker imports it by name)."""
    return dict(arrays), {"seconds_backend": 0.0}


def _arrays():
    rng = np.random.default_rng(0)
    return {
        "points": rng.random((N_POINTS, 3)),
        "tets": rng.integers(0, N_POINTS, (N_TETS, 4), dtype=np.int64),
    }


@pytest.mark.parametrize("isolate", [True, False], ids=["isolated", "in-process"])
def test_echo_1m_tet_arrays(benchmark, isolate):
    arrays = _arrays()
    out, info = benchmark.pedantic(
        _isolate.call,
        args=(f"{__name__}:_echo", arrays, {}),
        kwargs={"backend": "echo", "isolate": isolate},
        rounds=5,
        iterations=1,
    )
    np.testing.assert_array_equal(out["tets"], arrays["tets"])
    benchmark.extra_info["MB_each_way"] = sum(a.nbytes for a in arrays.values()) / 1e6


def _cube():
    pts = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    return tp.PLC.from_triangles(pts, quads, np.ones(6, int))


@pytest.mark.skipif("tetgen-lib" not in tp.backends.available(), reason="pip tetgen not installed")
@pytest.mark.parametrize("isolate", [True, False], ids=["isolated", "in-process"])
def test_tetgen_lib_1m_tets(benchmark, isolate):
    plc = _cube()
    mesh = benchmark.pedantic(
        tp.tetrahedralize,
        args=(plc,),
        kwargs={"backend": "tetgen-lib", "max_volume": 1.8e-6, "isolate": isolate},
        rounds=3,
        iterations=1,
    )
    benchmark.extra_info["n_tets"] = mesh.n_tets
    benchmark.extra_info["seconds_backend"] = mesh.info["seconds_backend"]
    benchmark.extra_info["seconds_isolation"] = mesh.info.get("seconds_isolation", 0.0)
    assert mesh.n_tets > 800_000


def crosscheck_models(names=None, out_dir=None):
    """crosscheck every model of ``tp.geometry.MODELS`` with every available backend (issue 5 note).

    ``max_volume`` is the regular tet of edge diagonal / 20 (fTetWild's default edge).
    Prints each table; writes ``<name>.json`` (``CrossCheck.to_dict()``) to `out_dir`.
    """
    import json
    import time
    from pathlib import Path

    from tetpipe.compare import crosscheck

    for name in names or list(tp.geometry.MODELS):
        plc = tp.geometry.MODELS[name]().to_plc()
        lo, hi = plc.bounding_box
        diag = float(np.linalg.norm(hi - lo))
        mv = (diag / 20) ** 3 / (6 * np.sqrt(2))
        t0 = time.time()
        cc = crosscheck(plc, backends=tp.backends.available(), max_volume=mv, timeout=1800)
        print(f"== {name}: max_volume = {mv:.4g} (edge diag/20 = {diag / 20:.4g}); crosscheck {time.time() - t0:.1f} s")
        print(cc, flush=True)
        print("region agreement:", {k: f"{v:.2e}" for k, v in cc.region_agreement().items()}, flush=True)
        if out_dir is not None:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            (Path(out_dir) / f"{name}.json").write_text(json.dumps(cc.to_dict(), default=str, indent=1))


if __name__ == "__main__":  # python benchmarks/bench_backends.py [model ...]
    import sys

    crosscheck_models(sys.argv[1:] or None, out_dir="crosscheck-models")
