"""Effectivity of fem.adapt's ZZ estimate against the concentric-sphere potential (issue 21).

The exact V = K (1/r - 1/1.5) as Dirichlet data on the cubes |x|_inf = 0.5 and 1.5
(``tests/test_adapt.py``: ``shells``, ``true_error``); prints per level: tets, dofs,
estimate, true energy-norm error, effectivity::

    python benchmarks/adapt_effectivity.py [max_levels=5] [volume_factor=8] [theta=0.3]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_adapt import shells, true_error, v_exact  # noqa: E402

from tetpipe import fem  # noqa: E402


def main(levels: int = 5, volume_factor: float = 8.0, theta: float = 0.3) -> None:
    print("| order | tets | dofs | estimate | true | effectivity |\n|---:|---:|---:|---:|---:|---:|")
    for order in (1, 2):
        res = fem.adapt(shells(), {1: v_exact, 2: v_exact}, order=order, tol=1e-9, max_levels=levels,
                        volume_factor=volume_factor, theta=theta, max_tets=400_000, keep_solutions=True)
        for lv in res.levels:
            t = true_error(lv.solution)
            print(f"| {order} | {lv.n_tets:,} | {lv.n_dofs:,} | {lv.estimate:.4g} | {t:.4g} | {lv.estimate / t:.3f} |",
                  flush=True)


if __name__ == "__main__":
    main(*(float(a) if i else int(a) for i, a in enumerate(sys.argv[1:])))
