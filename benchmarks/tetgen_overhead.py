"""tetpipe's tetgen path end to end vs the TetGen program alone, on the same .poly and switches.

Run: ``python benchmarks/tetgen_overhead.py [--model pm-motor] [--tets 2750000]``

Meshes the model once through ``tp.tetrahedralize`` (write .poly, run TetGen,
read back, orient, build TetMesh; the recommendations check is done before the
clock starts), keeps TetGen's files, then runs the TetGen program alone on the
same .poly with the same switches and prints both times and their ratio.
"""

from __future__ import annotations

import argparse
import os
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
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plc = tp.MODELS[args.model]().to_plc()  # checked here, outside the timing
    opts = dict(radius_edge=1.414, min_dihedral=10.0)
    lo, hi = plc.bounding_box
    probe_bound = float((hi - lo).prod()) / 2e5
    probe = tp.tetrahedralize(plc, max_volume=probe_bound, **opts)
    fill = probe.volume() / probe.n_tets / probe_bound  # mean tet volume / bound, calibrated on a small run
    bound = probe.volume() / (args.tets * fill)
    with tempfile.TemporaryDirectory() as keep:
        t0 = time.perf_counter()
        mesh = tp.tetrahedralize(plc, max_volume=bound, keep_files=keep, **opts)
        total = time.perf_counter() - t0
        for f in os.listdir(keep):
            if f.startswith("plc.1."):
                os.remove(os.path.join(keep, f))
        t1 = time.perf_counter()
        subprocess.run([tetgen.executable(), mesh.info["switches"], "plc.poly"], cwd=keep, check=True, capture_output=True)
        alone = time.perf_counter() - t1
    print(
        f"{args.model}: {mesh.n_tets:,} tets; tetpipe end to end {total:.2f} s (TetGen inside {mesh.info['seconds_backend']:.2f} s, "
        f"read {mesh.info['seconds_read']:.2f} s); TetGen program alone {alone:.2f} s; ratio {total / alone:.3f}; "
        f"load average {os.getloadavg()[0]:.2f}"
    )


if __name__ == "__main__":
    main()
