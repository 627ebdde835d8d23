"""The paper's successive-refinement study (Figs. 23-28) on its four models, to its finest level.

Run: ``python benchmarks/paper_study.py [--models pm-motor ...] [--levels 6] [--out benchmarks/results]``

For each model: the raw mesh (TetGen -pq1.414/10, no volume bound), then volume
bounds lowered step by step up to the paper's finest tet count; per level the
counts, TetGen's own seconds (the program's wall time), tetpipe's end-to-end
seconds (write .poly, run, read back, orient, build TetMesh), TetGen's peak
memory, quality.measure() seconds and the quality summary.  Writes
``paper_study.md`` (tables beside the paper's figures, machine load) and the
figures (aspect-ratio and dihedral histograms raw vs finest, time vs tets).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import tetpipe as tp
from tetpipe import plot
from tetpipe.study import PAPER, refine_study

MODELS = ("c-magnet", "turbocompressor", "klein-bottle", "pm-motor")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=list(MODELS))
    ap.add_argument("--levels", type=int, default=6)
    ap.add_argument("--scale", type=float, default=1.0, help="fraction of the paper's finest tet count to aim at")
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# The paper's refinement study, measured",
        "",
        f"Command: `python benchmarks/paper_study.py {' '.join(os.sys.argv[1:])}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; machine: {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores; TetGen {tp.backends.get('tetgen').version()}; load average at start "
        f"{os.getloadavg()[0]:.1f} (the machine is shared: ratios are what counts).",
        "",
    ]
    series = {}
    for name in args.models:
        t0 = time.perf_counter()
        target = int(PAPER[name]["fine_tets"] * args.scale)
        study = refine_study(name, levels=args.levels, target_tets=target, progress=True)
        fine = study.finest
        series[name] = ([lv.n_tets for lv in study.levels], [lv.seconds_total for lv in study.levels])
        plot.aspect_histograms(study.raw_quality, study.fine_quality, out / f"{name}-aspect.png",
                               title=f"{name}: aspect ratio, raw vs finest")
        plot.dihedral_histograms({"raw": study.raw_quality,
                                  "finest": study.fine_quality},
                                 out / f"{name}-dihedral.png", title=f"{name}: dihedral angles",
                                 reference=(5.9, 166.7))
        a, b = study.power_law()
        lines += [
            f"## {name}",
            "",
            study.paper_table(),
            "",
            study.to_markdown(),
            "",
            f"Finest level: end-to-end / TetGen's own time = {fine.seconds_total / fine.seconds_backend:.3f}; "
            f"measure() {fine.seconds_quality:.2f} s; switches `{fine.switches}`; "
            f"fitted time = {a:.3g} * n^{b:.2f}; study wall time {time.perf_counter() - t0:.0f} s; "
            f"load average now {os.getloadavg()[0]:.1f}.",
            "",
            f"![aspect]({name}-aspect.png) ![dihedral]({name}-dihedral.png)",
            "",
        ]
        (out / "paper_study.md").write_text("\n".join(lines) + "\n")
    plot.meshing_time(series, out / "meshing-time.png", title="Meshing time (tetpipe end to end) vs tets",
                      reference={k: (PAPER[k]["fine_tets"], PAPER[k]["fine_seconds"]) for k in series})
    lines += ["![time](meshing-time.png)", ""]
    (out / "paper_study.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
