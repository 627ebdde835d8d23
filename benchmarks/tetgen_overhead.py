"""tetpipe's tetgen path end to end vs the TetGen program alone, on the same .poly and switches.

Run: ``python benchmarks/tetgen_overhead.py [--model pm-motor] [--tets 2750000]``

Meshes the model through ``tp.tetrahedralize`` (write .poly, run TetGen, read
back, orient, build TetMesh; the recommendations check is done before the
clock starts) and runs the TetGen program alone on the same .poly with the same
switches, alternately, `--reps` times each; prints every pair and the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import tempfile
import time
import warnings

import tetpipe as tp
from tetpipe.backends import tetgen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="pm-motor")
    ap.add_argument("--tets", type=int, default=2_750_000)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--bound", type=float, help="TetGen's volume bound (default: calibrated for --tets on a small run)")
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plc = tp.MODELS[args.model]().to_plc()  # checked here, outside the timing
    opts = dict(radius_edge=1.414, min_dihedral=10.0)
    lo, hi = plc.bounding_box
    probe_bound = float((hi - lo).prod()) / 2e5
    probe = tp.tetrahedralize(plc, max_volume=probe_bound, **opts)
    fill = probe.volume() / probe.n_tets / probe_bound  # mean tet volume / bound, calibrated on a small run
    bound = args.bound or probe.volume() / (args.tets * fill)
    with tempfile.TemporaryDirectory() as keep:
        tp.poly.write_poly(plc, os.path.join(keep, "plc.poly"), first_index=0, markers=True)
        ours, alone, tails = [], [], []
        for _ in range(args.reps):  # alternate, so that drifts of the shared machine hit both
            t0 = time.perf_counter()
            mesh = tp.tetrahedralize(plc, max_volume=bound, **opts)
            ours.append(time.perf_counter() - t0)
            tails.append(mesh.info["seconds_read"])
            n_tets, switches = mesh.n_tets, mesh.info["switches"]
            del mesh
            t1 = time.perf_counter()
            subprocess.run([tetgen.executable(), switches, "plc.poly"], cwd=keep, check=True, capture_output=True)
            alone.append(time.perf_counter() - t1)
            print(
                f"  run: tetpipe {ours[-1]:.2f} s (read after TetGen exited {tails[-1]:.3f} s), TetGen alone {alone[-1]:.2f} s, "
                f"ratio {ours[-1] / alone[-1]:.3f}",
                flush=True,
            )
    med = statistics.median
    print(
        f"{args.model}: {n_tets:,} tets ({switches}); {args.reps} alternating runs; tetpipe end to end median {med(ours):.2f} s "
        f"(min {min(ours):.2f}), TetGen program alone median {med(alone):.2f} s (min {min(alone):.2f}); "
        f"ratio of medians {med(ours) / med(alone):.3f}, of minima {min(ours) / min(alone):.3f}, median of paired ratios "
        f"{med(a / b for a, b in zip(ours, alone)):.3f}; load average {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
