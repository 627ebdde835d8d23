"""Speed of :func:`tetpipe.recommendations.check` on closed surfaces of 20k-330k triangles.

Run: ``python -m pytest benchmarks/recommendations_speed.py --benchmark-only -s``
(or ``python benchmarks/recommendations_speed.py`` for a plain table).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tetpipe import recommendations as R
from tetpipe.poly import PLC


def torus(n_major: int, n_minor: int) -> PLC:
    """A triangulated torus (radii 1 and 0.3) of ``2 n_major n_minor`` triangles."""
    u, v = np.meshgrid(
        np.linspace(0, 2 * np.pi, n_major, endpoint=False),
        np.linspace(0, 2 * np.pi, n_minor, endpoint=False),
        indexing="ij",
    )
    pts = np.stack([(1 + 0.3 * np.cos(v)) * np.cos(u), (1 + 0.3 * np.cos(v)) * np.sin(u), 0.3 * np.sin(v)], -1).reshape(
        -1, 3
    )
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    a = i * n_minor + j
    b = ((i + 1) % n_major) * n_minor + j
    c = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor
    d = i * n_minor + (j + 1) % n_minor
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return PLC.from_triangles(pts, tris, name=f"torus-{len(tris)}")


SIZES = {"20k": (100, 100), "50k": (200, 125), "330k": (600, 275)}


@pytest.mark.parametrize("size", list(SIZES))
def test_check_speed(benchmark, size):
    plc = torus(*SIZES[size])
    r = benchmark.pedantic(R.check, args=(plc,), rounds=1, iterations=1)
    assert r.errors == ()


def main() -> None:
    print("| triangles | check() s | of which self-intersection s |")
    print("|---|---|---|")
    for n_major, n_minor in SIZES.values():
        plc = torus(n_major, n_minor)
        t0 = time.perf_counter()
        r = R.check(plc)
        t_all = time.perf_counter() - t0
        t0 = time.perf_counter()
        R.check(plc, self_intersections=False)
        t_no = time.perf_counter() - t0
        assert r.errors == (), str(r)
        print(f"| {plc.n_facets} | {t_all:.2f} | {t_all - t_no:.2f} |")


if __name__ == "__main__":
    main()
