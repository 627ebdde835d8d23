"""tetpipe's gmsh backend end to end vs Gmsh HXT through its own API, on the same discrete model.

Run: ``python benchmarks/gmsh_overhead.py [--model pm-motor] [--size 0.131] [--reps 3]``

Alternates, `--reps` times: ``tp.tetrahedralize(plc, backend="gmsh")`` (PLC to
discrete entities, child process, HXT on 2 threads, extraction, TetMesh), the
same with ``isolate=False``, the same two with ``surface="triangle"`` (tetpipe
remeshes the planar surfaces with Triangle, Gmsh meshes the volumes only), and
Gmsh alone: the discrete model built and meshed through Gmsh's Python API in this
process and the nodes and tets taken out (what a Gmsh user's script does; the
arrays are prepared before the clock starts).  The default size gives about 2.6
million tets on the motor (the issue's 2.75M).  Triangle's surface is coarser than
Gmsh's at one size, so before the clock starts its size is fitted (two untimed
runs) to give Gmsh alone's tet count: the rows compare equal counts (within 3 %).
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


def triangle_size_for(plc: tp.PLC, n_ref: int, size: float, kw: dict, tries: int = 3, tol: float = 0.03) -> float:
    """The mesh size at which ``surface="triangle"`` gives `n_ref` tets (within `tol`), from the guess `size`
    (untimed runs, in process; Triangle's surface is coarser than Gmsh's at one size)."""
    for _ in range(tries):
        n = tp.tetrahedralize(plc, isolate=False, surface="triangle", mesh_size=size, **kw).n_tets
        print(f"  fit: surface='triangle' at {size:.5f}: {n:,} tets (Gmsh alone {n_ref:,})", flush=True)
        if abs(n / n_ref - 1) < tol:
            break
        size *= (n / n_ref) ** (1 / 3)
    return size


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
    kw = dict(backend="gmsh", algorithm="hxt", num_threads=args.threads, check=False)
    # untimed: Gmsh alone's count, and the Triangle surface's size that gives it
    out, _ = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)
    n_ref = len(out["tets"])
    tri_size = triangle_size_for(plc, n_ref, args.size * 0.73, kw)
    calls = {
        "tetpipe gmsh": dict(isolate=True, mesh_size=args.size),
        "tetpipe gmsh (in process)": dict(isolate=False, mesh_size=args.size),
        "tetpipe gmsh, triangle surface": dict(isolate=True, surface="triangle", mesh_size=tri_size),
        "tetpipe gmsh, triangle surface (in process)": dict(isolate=False, surface="triangle", mesh_size=tri_size),
    }
    rows: dict[str, list[tuple[float, int]]] = {name: [] for name in [*calls, "Gmsh HXT alone"]}
    quality: dict[str, str] = {}
    for _ in range(args.reps):
        for name in rows:
            t0 = time.perf_counter()
            if name == "Gmsh HXT alone":
                out, _ = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)
                dt = time.perf_counter() - t0
                mesh = tp.TetMesh(points=out["points"], tets=out["tets"]).oriented()
            else:
                mesh = tp.tetrahedralize(plc, **calls[name], **kw)
                dt = time.perf_counter() - t0
            n = mesh.n_tets
            if name not in quality:  # the first run's
                q = tp.quality.measure(mesh).summary()
                quality[name] = f"{q['min_dihedral']:.2f} / {q['max_dihedral']:.2f}"
            rows[name].append((dt, n))
            print(f"  {name:<44} {rows[name][-1][0]:7.2f} s  {n:,} tets", flush=True)
            out = mesh = None  # type: ignore[assignment]
    med = {k: statistics.median(t for t, _ in v) for k, v in rows.items()}
    per = {k: statistics.median(t / n for t, n in v) for k, v in rows.items()}
    ref = "Gmsh HXT alone"
    for k in rows:
        print(
            f"{args.model} {k:<44} median {med[k]:.2f} s, {statistics.median(n for _, n in rows[k]):,.0f} tets; "
            f"/ Gmsh HXT alone {med[k] / med[ref]:.3f} in time, {per[k] / per[ref]:.3f} per tet; "
            f"min / max dihedral {quality[k]}"
        )
    print(f"{args.reps} alternating runs each, {args.threads} threads; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
