"""tetpipe's gmsh backend end to end vs Gmsh HXT through its own API, on the same discrete model.

Run: ``python benchmarks/gmsh_overhead.py [--model pm-motor] [--size 0.131] [--reps 3]``

Alternates, `--reps` times: ``tp.tetrahedralize(plc, backend="gmsh")`` (PLC to
discrete entities, child process, HXT on 2 threads, extraction, TetMesh), the
same with ``isolate=False``, and Gmsh alone: the discrete model built and meshed
through Gmsh's Python API in this process and the nodes and tets taken out
(what a Gmsh user's script does; the arrays are prepared before the clock starts).
The default size gives about 2.6 million tets on the motor (the issue's 2.75M).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings

from peers import _gmsh_arrays  # benchmarks/ is on sys.path when run as a script

import tetpipe as tp
from tetpipe.backends import _isolate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="pm-motor")
    ap.add_argument("--size", type=float, default=0.131)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plc = tp.MODELS[args.model]().to_plc()
    arrays, options = _gmsh_arrays(plc, args.size, "hxt", args.threads)
    kw = dict(backend="gmsh", mesh_size=args.size, algorithm="hxt", num_threads=args.threads, check=False)
    rows: dict[str, list[tuple[float, int]]] = {
        "tetpipe gmsh": [],
        "tetpipe gmsh (in process)": [],
        "Gmsh HXT alone": [],
    }
    for _ in range(args.reps):
        for name in rows:
            t0 = time.perf_counter()
            if name == "Gmsh HXT alone":
                out, _ = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)
                n = len(out["tets"])
            else:
                mesh = tp.tetrahedralize(plc, isolate=name == "tetpipe gmsh", **kw)
                n = mesh.n_tets
            rows[name].append((time.perf_counter() - t0, n))
            print(f"  {name:<26} {rows[name][-1][0]:7.2f} s  {n:,} tets", flush=True)
            out = mesh = None  # type: ignore[assignment]
    med = {k: statistics.median(t for t, _ in v) for k, v in rows.items()}
    per = {k: statistics.median(t / n for t, n in v) for k, v in rows.items()}
    ref = "Gmsh HXT alone"
    for k in rows:
        print(
            f"{args.model} {k:<26} median {med[k]:.2f} s; / Gmsh HXT alone {med[k] / med[ref]:.3f} in time, "
            f"{per[k] / per[ref]:.3f} per tet"
        )
    print(f"{args.reps} alternating runs each, {args.threads} threads; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
