"""tetpipe's gmsh backend end to end vs Gmsh HXT through its own API, on the same discrete model.

Run: ``python benchmarks/gmsh_overhead.py [--model pm-motor] [--size 0.131] [--reps 3]``

Alternates, `--reps` times: ``tp.tetrahedralize(plc, backend="gmsh")`` (PLC to
discrete entities, child process, HXT on 2 threads, extraction, TetMesh), the
same with ``isolate=False``, the same two with ``surface="triangle"`` (tetpipe
remeshes the planar surfaces with Triangle, Gmsh meshes the volumes only) and with
``surface="mmg"`` (the same with MMG2D through ``mmgpy``: commercially usable), and
Gmsh alone: the discrete model built and meshed through Gmsh's Python API in this
process and the nodes and tets taken out (what a Gmsh user's script does; the
arrays are prepared before the clock starts).  The default size gives about 2.6
million tets on the motor (the issue's 2.75M).  Triangle's and MMG's surfaces are
coarser than Gmsh's at one size, so before the clock starts their sizes are fitted
(untimed runs) to give Gmsh alone's tet count: the rows compare equal counts (within
3 %).  Quality, of each row's first run: the smallest angle of the boundary
triangles, the min / max dihedral and the tets under 15 deg / over 150 deg.  Beside
the wall seconds, each row's CPU seconds (this process and its workers, every thread).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time
import warnings

import numpy as np
from peers import _gmsh_arrays  # benchmarks/ is on sys.path when run as a script

import tetpipe as tp
from tetpipe.backends import _isolate


def surface_size_for(
    plc: tp.PLC, n_ref: int, size: float, kw: dict, surface: str = "triangle", tries: int = 3, tol: float = 0.03
) -> float:
    """The mesh size at which `surface` (``"triangle"``, ``"mmg"``) gives `n_ref` tets (within `tol`), from the
    guess `size` (untimed runs, in process; these surfaces are coarser than Gmsh's at one size)."""
    for _ in range(tries):
        n = tp.tetrahedralize(plc, isolate=False, surface=surface, mesh_size=size, **kw).n_tets
        print(f"  fit: surface={surface!r} at {size:.5f}: {n:,} tets (Gmsh alone {n_ref:,})", flush=True)
        if abs(n / n_ref - 1) < tol:
            break
        size *= (n / n_ref) ** (1 / 3)
    return size


triangle_size_for = surface_size_for  # its first name (bench_peers.py)


def cpu_seconds() -> float:
    """CPU seconds of this process and its finished children (the isolated workers), all threads: the
    work a run costs, which a loaded machine inflates far less than its wall seconds."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def quality_of(mesh: tp.TetMesh) -> str:
    """Smallest boundary-triangle angle; min / max dihedral; tets < 15 deg and > 150 deg."""
    q = tp.quality.tet_metrics(mesh.points, mesh.tets)
    faces = mesh.faces if mesh.faces is not None and len(mesh.faces) else mesh.boundary_faces()[0]
    f = mesh.points[faces]
    ang = []
    for i in range(3):
        u, v = f[:, (i + 1) % 3] - f[:, i], f[:, (i + 2) % 3] - f[:, i]
        c = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        ang.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    lo, hi = q["min_dihedral"], q["max_dihedral"]
    return (
        f"surface min angle {np.min(ang):.2f}; dihedral {lo.min():.2f} / {hi.max():.2f}, "
        f"{int((lo < 15).sum()):,} < 15, {int((hi > 150).sum()):,} > 150"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="pm-motor")
    ap.add_argument("--size", type=float, default=0.131)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--surfaces", default="triangle,mmg", help="own surfaces to time beside Gmsh's (comma list)")
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plc = tp.MODELS[args.model]().to_plc()
    arrays, options = _gmsh_arrays(plc, args.size, "hxt", args.threads)
    kw = dict(backend="gmsh", algorithm="hxt", num_threads=args.threads, check=False)
    # untimed: Gmsh alone's count, and the Triangle surface's size that gives it
    out, _ = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)
    n_ref = len(out["tets"])
    calls = {
        "tetpipe gmsh": dict(isolate=True, mesh_size=args.size),
        "tetpipe gmsh (in process)": dict(isolate=False, mesh_size=args.size),
    }
    for surface, guess in (("triangle", 0.73), ("mmg", 0.73)):
        if surface not in args.surfaces or importlib.util.find_spec("mmgpy" if surface == "mmg" else surface) is None:
            continue
        size = surface_size_for(plc, n_ref, args.size * guess, kw, surface)
        calls[f"tetpipe gmsh, {surface} surface"] = dict(isolate=True, surface=surface, mesh_size=size)
        calls[f"tetpipe gmsh, {surface} surface (in process)"] = dict(isolate=False, surface=surface, mesh_size=size)
    rows: dict[str, list[tuple[float, int]]] = {name: [] for name in [*calls, "Gmsh HXT alone"]}
    cpu: dict[str, list[float]] = {name: [] for name in rows}
    quality: dict[str, str] = {}
    for _ in range(args.reps):
        for name in rows:
            c0 = cpu_seconds()
            t0 = time.perf_counter()
            if name == "Gmsh HXT alone":
                out, _ = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", arrays, options)
                dt = time.perf_counter() - t0
                mesh = tp.TetMesh(points=out["points"], tets=out["tets"]).oriented()
            else:
                mesh = tp.tetrahedralize(plc, **calls[name], **kw)
                dt = time.perf_counter() - t0
            n = mesh.n_tets
            cpu[name].append(cpu_seconds() - c0)
            if name not in quality:  # the first run's
                quality[name] = quality_of(mesh)
            rows[name].append((dt, n))
            print(f"  {name:<44} {rows[name][-1][0]:7.2f} s  {cpu[name][-1]:7.2f} CPU s  {n:,} tets", flush=True)
            out = mesh = None  # type: ignore[assignment]
    med = {k: statistics.median(t for t, _ in v) for k, v in rows.items()}
    per = {k: statistics.median(t / n for t, n in v) for k, v in rows.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    ref = "Gmsh HXT alone"
    for k in rows:
        print(
            f"{args.model} {k:<44} median {med[k]:.2f} s, {statistics.median(n for _, n in rows[k]):,.0f} tets; "
            f"/ Gmsh HXT alone {med[k] / med[ref]:.3f} in time, {per[k] / per[ref]:.3f} per tet, "
            f"{med_cpu[k] / med_cpu[ref]:.3f} in CPU seconds; "
            f"{quality[k]}"
        )
    print(f"{args.reps} alternating runs each, {args.threads} threads; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
