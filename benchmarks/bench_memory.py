"""Seconds and peak memory per tet of each stage on one capacitor mesh, each stage in a fresh process.

Stages: ``mesh`` (TetGen near the target, the program's own peak counted apart),
``measure`` (quality.measure), ``solve`` (P1, rtol 1e-8), ``write-xdmf`` /
``read-xdmf`` (tetpipe's .xdmf + .h5), ``write-vtu`` / ``read-vtu`` (meshio).
Each stage runs in its own Python process that first loads its input (the mesh,
cached as .xdmf), resets the resident high-water mark (``/proc/self/clear_refs``)
and records its resident size, then runs the stage; ``added_bytes_per_tet`` is
(high-water mark - resident size before) / n_tets, what the stage adds beyond
its input; ``peak_bytes_per_tet`` the whole process's peak (interpreter and
imports included).

    python benchmarks/bench_memory.py --tets 2500000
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


def stage(name: str, target: int, cache: Path) -> dict:
    import tetpipe as tp
    from tetpipe.formats import load_mesh

    sys.path.insert(0, str(HERE))
    from bench_ngsolve import EPS0, capacitor_mesh

    src = cache / f"capacitor-{target}.xdmf"
    out = cache / "out"
    out.mkdir(parents=True, exist_ok=True)
    mesh = None if name in ("mesh", "read-xdmf", "read-vtu") else load_mesh(src)
    if name == "read-vtu" and not (out / "m.vtu").exists():
        raise SystemExit("run write-vtu first")
    import h5py  # noqa: F401  - imports are not the stage's time
    import meshio  # noqa: F401

    reset_peak()
    before = _status_mb("VmRSS")
    t0 = time.perf_counter()
    if name == "mesh":
        mesh = capacitor_mesh(target, cache)
    elif name == "measure":
        tp.quality.measure(mesh).summary()
    elif name == "solve":
        tp.fem.solve_laplace(mesh, {1: 3500.0, 2: 0.0}, permittivity=EPS0, rtol=1e-8)
    elif name == "write-xdmf":
        mesh.save(out / "m.xdmf")
    elif name == "read-xdmf":
        mesh = load_mesh(out / "m.xdmf")
    elif name == "write-vtu":
        mesh.save(out / "m.vtu")
    elif name == "read-vtu":
        mesh = load_mesh(out / "m.vtu")
    dt = time.perf_counter() - t0
    peak = _status_mb("VmHWM")
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    n = mesh.n_tets
    res = {"stage": name, "n_tets": n, "seconds": round(dt, 2), "rss_before_mb": round(before),
           "peak_mb": round(peak), "added_bytes_per_tet": round((peak - before) * 2**20 / n, 1),
           "peak_bytes_per_tet": round(peak * 2**20 / n, 1)}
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
    args = ap.parse_args()
    if args.stage:
        print(json.dumps(stage(args.stage, args.tets, args.cache)))
        return
    for name in args.stages.split(","):
        if name == "mesh" and (args.cache / f"capacitor-{args.tets}.xdmf").exists():
            print(json.dumps({"stage": "mesh", "note": "cached; delete the .xdmf to measure meshing"}), flush=True)
            continue
        r = subprocess.run([sys.executable, __file__, "--tets", str(args.tets), "--cache", str(args.cache),
                            "--stage", name], capture_output=True, text=True)
        print(r.stdout.strip() or r.stderr[-2000:], flush=True)


if __name__ == "__main__":
    main()
