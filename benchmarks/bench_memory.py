"""Seconds and peak memory per tet of each stage on one capacitor mesh, each stage in a fresh process.

Stages: ``mesh`` (TetGen near the target, the program's own peak counted apart),
``measure`` (quality.measure), ``solve`` (P1, rtol 1e-8), ``write-xdmf`` /
``read-xdmf`` (tetpipe's .xdmf + .h5), ``write-vtu`` / ``read-vtu`` (meshio).
Each stage runs in its own Python process that first loads its input (the mesh,
cached as .xdmf), resets the resident high-water mark (``/proc/self/clear_refs``)
and records its resident size, then runs the stage; ``added_bytes_per_tet`` is
(high-water mark - resident size before) / n_tets, what the stage adds beyond
its input; ``peak_bytes_per_tet`` the whole process's peak (interpreter and
imports included).  ``cpu_seconds`` (user + system of the stage, this process)
beside the wall seconds: on a shared machine it is the steadier figure.

    python benchmarks/bench_memory.py --tets 2500000

``--model cube --mesh-size H``: the issue's scale case instead, the cube
(side 2, one marker) meshed by Gmsh with element size H (H = 0.01327 gives
~14.5M tets), solved with V = x on its whole boundary (the exact solution is
V = x, which P1 reproduces; the stage reports the largest error).  Stages run
alternating ``--rounds`` times (I/O stages only); cache name
``cube-h<H>.xdmf``.

    python benchmarks/bench_memory.py --model cube --mesh-size 0.01327 --rounds 2
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
STAGES = ("mesh", "measure", "solve", "write-xdmf", "read-xdmf", "write-vtu", "read-vtu")


def _status_mb(field: str) -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def reset_peak() -> None:
    """Reset VmHWM to the current RSS (Linux >= 4.0), so the input's own transient peak is not counted."""
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


def source(target: int, cache: Path, model: str, mesh_size: float) -> Path:
    """The cached input mesh of a run."""
    return cache / (f"capacitor-{target}.xdmf" if model == "capacitor" else f"cube-h{mesh_size:g}.xdmf")


def cube_mesh(mesh_size: float, path: Path):
    """The issue's scale case: Gmsh on the side-2 cube, cached at `path`."""
    import tetpipe as tp

    if path.exists():
        return tp.TetMesh.load(path)
    plc = tp.geometry.MODELS["cube"]().to_plc()
    mesh = tp.tetrahedralize(plc, backend="gmsh", mesh_size=mesh_size)
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.save(path)
    return mesh


def stage(name: str, target: int, cache: Path, model: str = "capacitor", mesh_size: float = 0.0, order: int = 1) -> dict:
    import numpy as np

    import tetpipe as tp
    from tetpipe.formats import load_mesh

    sys.path.insert(0, str(HERE))
    from bench_ngsolve import EPS0, capacitor_mesh

    src = source(target, cache, model, mesh_size)
    out = cache / "out" / src.stem
    out.mkdir(parents=True, exist_ok=True)
    mesh = None if name in ("mesh", "read-xdmf", "read-vtu") else load_mesh(src)
    if name == "read-vtu" and not (out / "m.vtu").exists():
        raise SystemExit("run write-vtu first")
    import h5py  # noqa: F401  - imports are not the stage's time
    import meshio  # noqa: F401

    reset_peak()
    before = _status_mb("VmRSS")
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    extra: dict = {}
    if name == "mesh":
        mesh = capacitor_mesh(target, cache) if model == "capacitor" else cube_mesh(mesh_size, src)
    elif name == "measure":
        tp.quality.measure(mesh).summary()
    elif name == "solve" and model == "cube":
        sol = tp.fem.solve_laplace(mesh, {1: lambda p: p[:, 0]}, order=order, rtol=1e-8)
        extra = {"max_error": float(np.abs(sol.potential - mesh.points[:, 0]).max()),
                 "iterations": sol.info["iterations"], "phases": {k: round(v, 2) for k, v in sol.info["seconds"].items()}}
    elif name == "solve":
        sol = tp.fem.solve_laplace(mesh, {1: 3500.0, 2: 0.0}, permittivity=EPS0, order=order, rtol=1e-8)
        extra = {"order": order, "capacitance": sol.capacitance(), "phases": {k: round(v, 2) for k, v in sol.info["seconds"].items()}}
    elif name == "write-xdmf":
        mesh.save(out / "m.xdmf")
    elif name == "read-xdmf":
        mesh = load_mesh(out / "m.xdmf")
    elif name == "write-vtu":
        mesh.save(out / "m.vtu")
    elif name == "read-vtu":
        mesh = load_mesh(out / "m.vtu")
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    peak = _status_mb("VmHWM")
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    n = mesh.n_tets
    res = {"stage": name, "n_tets": n, "seconds": round(dt, 2), "cpu_seconds": round(cpu, 2), "rss_before_mb": round(before),
           "peak_mb": round(peak), "added_bytes_per_tet": round((peak - before) * 2**20 / n, 1),
           "peak_bytes_per_tet": round(peak * 2**20 / n, 1)}
    res.update(extra)
    if name == "mesh":
        res["child_peak_mb"] = round(child)
        res["child_bytes_per_tet"] = round(child * 2**20 / n, 1)
    if name.startswith("write"):
        files = [out / "m.xdmf", out / "m.h5"] if name == "write-xdmf" else [out / "m.vtu"]
        res["file_bytes_per_tet"] = round(sum(f.stat().st_size for f in files) / n, 1)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tets", type=int, default=600_000)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/tetpipe-bench-meshes"))
    ap.add_argument("--stage", choices=STAGES, help="run one stage in this process (used by the driver)")
    ap.add_argument("--stages", default=",".join(STAGES))
    ap.add_argument("--model", choices=("capacitor", "cube"), default="capacitor")
    ap.add_argument("--mesh-size", type=float, default=0.01327, help="Gmsh element size for --model cube")
    ap.add_argument("--rounds", type=int, default=1, help="runs of the I/O stages, alternating")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2), help="Lagrange degree of the solve stage")
    args = ap.parse_args()
    if args.stage:
        print(json.dumps(stage(args.stage, args.tets, args.cache, args.model, args.mesh_size, args.order)))
        return
    names = args.stages.split(",")
    io = [n for n in names if n.startswith(("write", "read"))]
    order = [n for n in names if n not in io] + io * args.rounds
    for name in order:
        if name == "mesh" and source(args.tets, args.cache, args.model, args.mesh_size).exists():
            print(json.dumps({"stage": "mesh", "note": "cached; delete the .xdmf to measure meshing"}), flush=True)
            continue
        r = subprocess.run([sys.executable, __file__, "--tets", str(args.tets), "--cache", str(args.cache),
                            "--model", args.model, "--mesh-size", str(args.mesh_size), "--order", str(args.order), "--stage", name],
                           capture_output=True, text=True)
        print(r.stdout.strip() or r.stderr[-2000:], flush=True)


if __name__ == "__main__":
    main()
