"""Issue 22: mesh + ``tp.optimize`` against meshing alone, on the paper's models (side by side, alternating).

Run: ``python benchmarks/optimize_speed.py [--models pm-motor ...] [--backend gmsh] [--tets 2.75e6] [--reps 3]
[--size klein-bottle=0.0168 ...] [--write benchmarks/results/optimize-275M.md]``

Each repetition meshes every model in turn with the backend (gmsh: HXT, the default
surface ``"remesh"``, isolated in a child process as ``tp.tetrahedralize`` does by
default; tetgen: ``-q1.414/10`` and a volume bound) and then runs the default
``tp.optimize(mesh)`` on that very mesh, so meshing and optimizing alternate and
share the machine's state.  Per model it prints the median meshing time, the
median optimization time, the ratio (mesh + optimize) / mesh of the medians and
the median of the paired ratios, the dihedral range before and after, tets
outside 15 / 150 degrees, the boundary check (``same_triangles``) and the largest
region volume change, and the optimizer's peak memory: the growth of the
process's peak resident set (``VmHWM``, reset through ``/proc/self/clear_refs``)
during ``optimize``, against the bytes of the input mesh's arrays plus the output's.

The mesh size per model (gmsh: ``mesh_size``; tetgen: the volume bound) is the table's value
for 2.75M tets, scaled to ``--tets`` (size by the cube root, volume linearly); ``--size
model=value`` replaces it for that model (no scaling).  ``--write`` appends the command, the
per-rep lines (as they come) and the table to a Markdown file.

The compiled kernels (numba) are loaded and compiled (or read from numba's cache)
once before the first timing, as a long-lived process would have them;
``--cold`` leaves that out, so the first optimization pays for it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings

import numpy as np

import tetpipe as tp
from tetpipe import _flips, _optkernels
from tetpipe.optimization import optimize

TARGET = (15.0, 150.0)

#: gmsh mesh size giving about 2.75M tets with HXT and Gmsh's surface, measured here (one mesh
#: each): pm-motor 0.131 -> 2.55M, c-magnet 0.0603 -> 2.51M, klein-bottle 0.025 -> 0.97M and
#: 0.017 -> 2.67M, turbocompressor 0.05 -> 2.35M.  On the Klein bottle and the turbocompressor the
#: count hardly moves above ~0.06 / ~0.3 (0.06 -> 278k, 0.2 -> 233k; 0.3 -> 573k, 0.76 -> 545k): their
#: input facets are slivers that Gmsh's surface remeshing splits finely whatever the size, and the
#: volume grows from those small boundary sizes (``Mesh.MeshSizeExtendFromBoundary``), so the cube-root
#: law holds only near these values.
GMSH_SIZE_275M = {"c-magnet": 0.0603, "turbocompressor": 0.047, "klein-bottle": 0.0168, "pm-motor": 0.1255}
#: TetGen volume bound for -q1.414/10 giving about 2.75M tets: pm-motor 4.5e-4 -> 2.72M (measured);
#: the others are benchmarks/optimize_finest.py's bounds at the paper's finest count (c-magnet
#: 1.54e-4 -> 1.79M, turbocompressor 6.9e-5 -> 1.84M, klein-bottle 5.4e-6 -> 1.77M) scaled by count / 2.75M
TETGEN_VOL_275M = {"c-magnet": 1.0e-4, "turbocompressor": 4.6e-5, "klein-bottle": 3.5e-6, "pm-motor": 4.5e-4}


def _kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _nbytes(m: tp.TetMesh) -> int:
    return sum(a.nbytes for a in (m.points, m.tets, m.tet_regions, m.faces, m.face_markers))


def mesh_param(name: str, backend: str, tets: float, size: float | None = None) -> float:
    """The gmsh mesh size or the TetGen volume bound for about `tets` tets (`size`: that value)."""
    if size is not None:
        return float(size)
    if backend == "gmsh":
        return GMSH_SIZE_275M[name] * (2.75e6 / tets) ** (1 / 3)
    return TETGEN_VOL_275M[name] * 2.75e6 / tets


def mesh_model(name: str, backend: str, tets: float, size: float | None = None) -> tp.TetMesh:
    plc = tp.MODELS[name]().to_plc()
    p = mesh_param(name, backend, tets, size)
    if backend == "gmsh":
        return tp.tetrahedralize(plc, backend="gmsh", mesh_size=p)
    return tp.tetrahedralize(plc, backend="tetgen", radius_edge=1.414, min_dihedral=10.0, max_volume=p)


def _sizes(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        name, sep, value = it.partition("=")
        if not sep or name not in tp.MODELS:
            raise SystemExit(f"--size wants model=value with a known model, got {it!r}")
        out[name] = float(value)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=list(GMSH_SIZE_275M))
    ap.add_argument("--backend", default="gmsh", choices=["gmsh", "tetgen"])
    ap.add_argument("--tets", type=float, default=2.75e6, help="about this many tets")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--cold", action="store_true", help="no warm-up of the compiled kernels")
    ap.add_argument(
        "--peers", default="", help="comma-separated other tp.optimize methods run on the same meshes (e.g. tetgen)"
    )
    ap.add_argument(
        "--size", nargs="*", default=[], metavar="MODEL=VALUE", help="mesh size (gmsh) or volume bound (tetgen)"
    )
    ap.add_argument("--write", default="", help="append the command, the per-rep lines and the table to this file")
    args = ap.parse_args()
    sizes = _sizes(args.size)
    out = open(args.write, "a") if args.write else None  # noqa: SIM115 (line by line: a killed run keeps its reps)
    if out:
        out.write("\n```\n$ python " + " ".join(sys.argv) + "\n")

    def say(line: str = "") -> None:
        print(line, flush=True)
        if out:
            out.write(line + "\n")
            out.flush()

    warnings.simplefilter("ignore")
    say(
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; backend {args.backend}; ~{args.tets:.3g} tets; "
        f"{args.reps} alternating reps; "
        + ", ".join(f"{n} {mesh_param(n, args.backend, args.tets, sizes.get(n)):.4g}" for n in args.models)
        + f"; numba kernels {_optkernels.ENABLED}; load {os.getloadavg()[0]:.1f}"
    )
    if _optkernels.ENABLED and not args.cold:
        t0 = time.perf_counter()
        _flips.quality_of(np.eye(4, 3), np.arange(4)[None], TARGET)
        _flips._star_quality(np.eye(3)[None], np.ones((1, 3)), TARGET)
        _flips.tet_quality(np.eye(4, 3)[None], TARGET)
        say(f"numba kernels loaded in {time.perf_counter() - t0:.2f} s (not in the timings)")
    res: dict[str, list[dict]] = {n: [] for n in args.models}
    peers = [p for p in args.peers.split(",") if p]
    peer_rows: dict[tuple[str, str], list[tuple[float, float, float, int, bool]]] = {}
    for rep in range(args.reps):
        for name in args.models:
            t0 = time.perf_counter()
            m = mesh_model(name, args.backend, args.tets, sizes.get(name))
            tm = time.perf_counter() - t0
            q = _flips.quality_of(m.points, m.tets, TARGET)
            say(
                f"  rep {rep} {name}: meshed in {tm:.2f} s, {m.n_tets:,} tets, {int((q < 1).sum())} outside; optimizing"
            )
            del q
            rss0 = _kb("VmRSS")
            ok = _reset_peak()
            t0 = time.perf_counter()
            o = optimize(m)
            to = time.perf_counter() - t0
            peak = (_kb("VmHWM") - rss0) * 1024 if ok else -1
            q0 = _flips.quality_of(m.points, m.tets, TARGET)
            q1 = _flips.quality_of(o.points, o.tets, TARGET)
            s0, s1 = tp.quality.measure(m).summary(), tp.quality.measure(o).summary()
            v0, v1 = m.region_volumes(), o.region_volumes()
            r = {
                "mesh": tm,
                "opt": to,
                "n0": m.n_tets,
                "n1": o.n_tets,
                "q0": (s0["min_dihedral"], s0["max_dihedral"], int((q0 < 1).sum())),
                "q1": (s1["min_dihedral"], s1["max_dihedral"], int((q1 < 1).sum())),
                "same": o.info["boundary"]["same_triangles"],
                "dv": max(abs(v1[k] - v0[k]) / abs(v0[k]) for k in v0),
                "peak": peak,
                "bytes": _nbytes(m) + _nbytes(o),
                "in": _nbytes(m),
                "step": {k: v for k, v in o.info["optimize"][-1].items() if k not in ("seconds", "method")},
            }
            res[name].append(r)
            say(
                f"  rep {rep} {name}: mesh {tm:.2f} s ({m.n_tets:,} tets), optimize {to:.2f} s -> {o.n_tets:,} tets, "
                f"ratio {(tm + to) / tm:.3f}; {r['q0'][0]:.2f}/{r['q0'][1]:.2f} ({r['q0'][2]} outside) -> "
                f"{r['q1'][0]:.2f}/{r['q1'][1]:.2f} ({r['q1'][2]} outside); same triangles {r['same']}, "
                f"volume change {r['dv']:.1e}; peak +{peak / 2**20:.0f} MB vs in+out arrays "
                f"{r['bytes'] / 2**20:.0f} MB; {r['step']}",
            )
            for peer in peers:  # the same mesh, the same quality code
                t0 = time.perf_counter()
                try:
                    po = optimize(m, peer)
                except tp.TetpipeError as exc:
                    say(f"  rep {rep} {name} {peer}: failed: {exc}")
                    continue
                tp_ = time.perf_counter() - t0
                sp = tp.quality.measure(po).summary()
                nq = int((_flips.quality_of(po.points, po.tets, TARGET) < 1).sum())
                row = (tp_, sp["min_dihedral"], sp["max_dihedral"], nq, po.info["boundary"]["same_triangles"])
                peer_rows.setdefault((name, peer), []).append(row)
                say(
                    f"  rep {rep} {name} optimize({peer!r}): {tp_:.2f} s, {sp['min_dihedral']:.2f}/"
                    f"{sp['max_dihedral']:.2f} ({nq} outside), same triangles {row[4]}",
                )
    say()
    say(
        "| model | tets (mesh) | mesh s (median) | optimize s (median) | (mesh + optimize) / mesh | median of paired "
        "| min / max dihedral before | after | outside 15/150 after | same triangles | region volume change "
        "| optimize peak MB | in + out arrays MB | (in + peak) / (in + out) |"
    )
    say("|---|---:|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|---:|")
    for name, rs in res.items():
        tm = statistics.median(r["mesh"] for r in rs)
        to = statistics.median(r["opt"] for r in rs)
        paired = statistics.median((r["mesh"] + r["opt"]) / r["mesh"] for r in rs)
        lo1 = min(r["q1"][0] for r in rs)
        hi1 = max(r["q1"][1] for r in rs)
        out1 = max(r["q1"][2] for r in rs)
        peak = max(r["peak"] for r in rs)
        nb = rs[0]["bytes"]
        inb = rs[0]["in"]
        say(
            f"| {name} | {rs[0]['n0']:,} | {tm:.2f} | {to:.2f} | {(tm + to) / tm:.3f} | {paired:.3f} "
            f"| {rs[0]['q0'][0]:.2f} / {rs[0]['q0'][1]:.2f} | {lo1:.2f} / {hi1:.2f} | {out1} "
            f"| {all(r['same'] for r in rs)} | {max(r['dv'] for r in rs):.1e} | {peak / 2**20:.0f} "
            f"| {nb / 2**20:.0f} | {(inb + peak) / nb:.2f} |",
        )
    for (name, peer), rows in peer_rows.items():
        t = statistics.median(r[0] for r in rows)
        tm = statistics.median(r["mesh"] for r in res[name])
        say(
            f"| {name} | optimize({peer!r}) | {t:.2f} s | (mesh + it) / mesh {(tm + t) / tm:.3f} "
            f"| {min(r[1] for r in rows):.2f} / {max(r[2] for r in rows):.2f} | {max(r[3] for r in rows)} outside "
            f"| same triangles {all(r[4] for r in rows)} |"
        )

    if out:
        out.write("```\n")
        out.close()


if __name__ == "__main__":
    main()
