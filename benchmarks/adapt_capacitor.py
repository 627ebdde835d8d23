"""Issue 21's goals on the paper's capacitor, side by side in one run.

- adaptive P2 within 0.1 % of 0.014067 pF with at most 200,000 tets;
- adaptive P1 within 0.5 % with at most 1,500,000 tets at error ~ N^(-2/3);
- uniform P1 (and P2): tets needed for the same error, from a power-law fit of a few uniform runs.

Runs adaptive P2 first (the main goal), then the uniform series, then adaptive P1;
after each level the table so far is written to ``benchmarks/results/adapt_capacitor.md``
(and ``.json``), the figure to ``adapt_capacitor.png``::

    python benchmarks/adapt_capacitor.py                      # the goals
    TETPIPE_ADAPT_P1=300000 python benchmarks/adapt_capacitor.py   # a smaller P1 budget
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from tetpipe.convergence import REFERENCE_PF, CapacitorConvergence, capacitor_convergence

OUT = Path(__file__).resolve().parent / "results"
P1_BUDGET = int(os.environ.get("TETPIPE_ADAPT_P1", "1500000"))
P2_BUDGET = int(os.environ.get("TETPIPE_ADAPT_P2", "200000"))
UNIFORM_P1 = (12_000, 50_000, 200_000, 500_000)
UNIFORM_P2 = (3_000, 12_000, 50_000, 150_000)


def main() -> int:
    OUT.mkdir(exist_ok=True)
    total = CapacitorConvergence()
    t0 = time.perf_counter()

    def write() -> None:
        md = [f"# Capacitor convergence (issue 21), reference {REFERENCE_PF} pF", "",
              f"`python benchmarks/adapt_capacitor.py` (P1 budget {P1_BUDGET:,}, P2 budget {P2_BUDGET:,}); "
              f"{time.perf_counter() - t0:.0f} s so far.", "", total.to_markdown(), ""]
        for lb in total.series:
            if lb.startswith("adaptive") and total.series[lb]:
                e = abs(total.error(lb)[1][-1])
                need = total.tets_for("uniform P1", e) if len(total.series.get("uniform P1", [])) >= 2 else float("nan")
                md.append(f"- {lb}: {total.series[lb][-1]['n_tets']:,} tets, error {100 * e:.3f} %; "
                          f"uniform P1 needs ~{need:,.0f} tets for it (power-law fit); stopped: {total.stopped.get(lb, 'running')}")
        (OUT / "adapt_capacitor.md").write_text("\n".join(md) + "\n")
        (OUT / "adapt_capacitor.json").write_text(json.dumps({"series": total.series, "stopped": total.stopped}, indent=1))

    def cb(label: str, row: dict) -> None:
        total.series.setdefault(label, []).append(row)
        print(label, {k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
        write()

    runs = [dict(uniform_p1=(), uniform_p2=(), adaptive_p1=None, adaptive_p2=P2_BUDGET),
            dict(uniform_p1=UNIFORM_P1, uniform_p2=UNIFORM_P2, adaptive_p1=None, adaptive_p2=None),
            dict(uniform_p1=(), uniform_p2=(), adaptive_p1=P1_BUDGET, adaptive_p2=None)]
    for kw in runs:
        part = capacitor_convergence(**kw, tol=1e-5, callback=cb)
        total.stopped.update(part.stopped)
        total.solutions.update(part.solutions)
        write()
        total.plot(OUT / "adapt_capacitor.png")
    write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
