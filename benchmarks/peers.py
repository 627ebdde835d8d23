"""Peers side by side: tetpipe's backends against the meshers they wrap, in one run.

Run::

    python benchmarks/peers.py                      # cube + paper models at ~100k, 1M, 2.75M tets
    python benchmarks/peers.py --quick              # ~100k only
    python benchmarks/peers.py --sizes 100k,1M --models cube,pm-motor

For every model and size, each mesher is aimed at the same tet count (within 10 %):
its size parameter (TetGen's volume bound, fTetWild's edge length, Gmsh's mesh
size) is calibrated on two small runs (a power law n = a p^b fitted through
them) and scaled; a row whose first timed run misses the target by more than
10 % is re-aimed once with that run included in the fit.  Every row runs in a
fresh Python process, which reports wall seconds (median of the repetitions),
its peak resident memory (its own or its children's, whichever is larger: the
TetGen program, the isolated workers), and the quality summary of the mesh.

Rows
----
``tetpipe <backend>``
    ``tp.tetrahedralize(plc, backend=..., check=False)`` end to end (write, run,
    read, orient, TetMesh; or triangulate, isolate, classify); PLC validation is not
    timed (``check=False``).  ``(in process)``: the same with ``isolate=False``
    (no child process: faster, but a crash of Gmsh takes the caller with it).
    ``(triangle surface)``: ``surface="triangle"``, tetpipe remeshes the planar
    surfaces with Triangle and Gmsh meshes the volumes only (its own family: its
    tet count at one size differs from Gmsh's surface).
``TetGen program``
    ``tetgen -<same switches> plc.poly`` on the same ``.poly`` the tetgen backend
    writes: the subprocess alone.
``pip tetgen``, ``pytetwild``, ``Gmsh HXT/Delaunay (surface)``
    The libraries called directly in this process from the same triangulated
    surface (pip tetgen's ``PyTetgen`` with regions and holes; pytetwild's
    ``tetrahedralize`` with its default filtering; Gmsh's Python API on the same
    discrete model the gmsh backend builds, without the child process).
``Gmsh HXT/Delaunay (OCC)``
    The cube only: ``occ.addBox`` and Gmsh's own surface mesh.
``tetpipe tetgen + optimize``
    At each model's largest size: ``tp.optimize(mesh, CHAIN)``
    on the tetgen backend's mesh (seconds of the optimization alone).

Writes ``BENCHMARKS.md`` at the repository root and the raw rows to
``benchmarks/results/peers.json``; ``--merge`` keeps the rows of that file that
this run does not redo (each (model, size, mesher) row keeps the date of its run,
and every ratio is taken between rows of one block, a model and size run in one go).
Calibrations are cached in ``benchmarks/results/peers-calibration.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SIZES = {"100k": 100_000, "1M": 1_000_000, "2.75M": 2_750_000}
MODELS = ["cube", "c-magnet", "turbocompressor", "klein-bottle", "pm-motor"]

#: mesher -> (size parameter kind, exponent guess n ~ p^b)
MESHERS: dict[str, tuple[str, float]] = {
    "tetpipe tetgen": ("volume", -1.0),
    "TetGen program": ("volume", -1.0),
    "tetpipe tetgen-lib": ("volume", -1.0),
    "pip tetgen": ("volume", -1.0),
    "tetpipe pytetwild": ("edge", -3.0),
    "pytetwild": ("edge", -3.0),
    "tetpipe gmsh hxt": ("edge", -3.0),
    "tetpipe gmsh hxt (in process)": ("edge", -3.0),
    "tetpipe gmsh hxt (triangle surface)": ("edge", -3.0),
    "Gmsh HXT (surface)": ("edge", -3.0),
    "tetpipe gmsh delaunay": ("edge", -3.0),
    "Gmsh Delaunay (surface)": ("edge", -3.0),
    "Gmsh HXT (OCC)": ("edge", -3.0),
    "Gmsh Delaunay (OCC)": ("edge", -3.0),
}
#: meshers sharing one calibration (the same mesh for the same parameter)
FAMILY = {
    "tetpipe tetgen": "tetgen",
    "TetGen program": "tetgen",
    "tetpipe tetgen-lib": "tetgen-lib",
    "pip tetgen": "tetgen-lib",
    "tetpipe pytetwild": "pytetwild",
    "pytetwild": "pytetwild-raw",
    "tetpipe gmsh hxt": "gmsh-hxt",
    "tetpipe gmsh hxt (in process)": "gmsh-hxt",
    "tetpipe gmsh hxt (triangle surface)": "gmsh-hxt-triangle",
    "Gmsh HXT (surface)": "gmsh-hxt",
    "tetpipe gmsh delaunay": "gmsh-delaunay",
    "Gmsh Delaunay (surface)": "gmsh-delaunay",
    "Gmsh HXT (OCC)": "occ-hxt",
    "Gmsh Delaunay (OCC)": "occ-delaunay",
}
#: the optimization chain of the ``+ optimize`` rows
CHAIN = ("improve",)
#: the chain of rows recorded before the chain was kept in each row
OLD_CHAIN = ("tetgen", "smooth", "gmsh", "tetgen", "smooth")
#: HXT gets both cores (the issue's anchor: "HXT on 2 threads"); fTetWild its default
HXT_THREADS = 2


# ============================================================================ worker side
def _plc(model: str) -> Any:
    import warnings

    import tetpipe as tp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tp.geometry.MODELS[model]().to_plc()


def _quality(points: np.ndarray, tets: np.ndarray) -> dict[str, Any]:
    import tetpipe as tp

    m = tp.TetMesh(points=points, tets=tets).oriented()
    s = tp.quality.measure(m).summary()
    return {k: float(s[k]) for k in ("min_dihedral", "max_dihedral", "frac_aspect_le_5")} | {
        "n_tets": int(m.n_tets),
        "n_points": int(m.n_points),
    }


def _gmsh_arrays(plc: Any, size: float, algorithm: str, threads: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The discrete model's arrays, exactly as the gmsh backend hands them to its kernel."""
    from tetpipe.backends import _isolate
    from tetpipe.backends import gmsh as gb

    captured: dict[str, Any] = {}

    def fake_call(target, arrays, options, **kw):
        captured["arrays"], captured["options"] = arrays, options
        raise _Captured

    real = _isolate.call
    _isolate.call = fake_call
    try:
        gb.tetrahedralize(plc, mesh_size=size, algorithm=algorithm, num_threads=threads)
    except _Captured:
        pass
    finally:
        _isolate.call = real
    return captured["arrays"], captured["options"]


#: ``--pause-file``: the next row waits while it exists
PAUSE = ""


class _Captured(Exception):
    pass


def run_one(spec: dict[str, Any]) -> dict[str, Any]:
    """One row: `reps` timed runs of `mesher` on `model` with parameter `p` (in this process)."""
    import tetpipe as tp
    from tetpipe.backends import tetgen as tg

    mesher, model, p, reps = spec["mesher"], spec["model"], float(spec["p"]), int(spec["reps"])
    plc = _plc(model) if "OCC" not in mesher else None
    times: list[float] = []
    extra: dict[str, Any] = {}
    pts = tets = None
    prep: Any = None
    for _ in range(reps):
        if mesher.startswith("tetpipe "):
            name = mesher.split()[1]
            kw: dict[str, Any] = {}
            if name == "gmsh":
                kw = {"mesh_size": p, "algorithm": mesher.split()[2]}
                kw["num_threads"] = HXT_THREADS if kw["algorithm"] == "hxt" else 1
                if "(in process)" in mesher:
                    kw["isolate"] = False
                if "(triangle surface)" in mesher:
                    kw["surface"] = "triangle"
            elif name == "pytetwild":
                # no backend timeout of its own (360 s here by default): the row's timeout decides
                kw = {"edge_length_abs": p, "timeout": 86400.0}
            else:
                kw = {"max_volume": p}
            t0 = time.perf_counter()
            mesh = tp.tetrahedralize(plc, backend=name, check=False, **kw)
            times.append(time.perf_counter() - t0)
            pts, tets = mesh.points, mesh.tets
            extra = {
                k: v for k, v in mesh.info.items() if k.startswith("seconds") or k in ("switches", "read_while_running")
            }
            prep = mesh
        elif mesher == "TetGen program":
            from tetpipe import poly

            if prep is None:
                tmp = tempfile.mkdtemp(prefix="peers-tetgen-")
                poly.write_poly(plc, Path(tmp) / "plc.poly", first_index=0, markers=True)
                prep = (tmp, tg.build_switches(plc, max_volume=p))
            tmp, sw = prep
            rc, out, secs, _ = tg.run([tg.executable(), "-" + sw, "plc.poly"], tmp, 7200)
            if rc != 0:
                raise RuntimeError(f"TetGen failed: {out[-500:]}")
            times.append(secs)
            extra = {"switches": "-" + sw}
        elif mesher == "pip tetgen":
            from tetpipe._triangulate import triangulate_plc
            from tetpipe.backends import _isolate

            if prep is None:
                tris, tf = triangulate_plc(plc)
                arrays = {
                    "points": plc.points,
                    "tris": tris.astype(np.int32),
                    "markers": plc.facet_markers[tf],
                    "regions": plc.regions,
                    "holes": plc.holes,
                }
                prep = (arrays, {"switches": tg.build_switches(plc, max_volume=p)})
            t0 = time.perf_counter()
            out, _ = _isolate.run_kernel("tetpipe.backends.tetgen_lib:_kernel", *prep)
            times.append(time.perf_counter() - t0)
            pts, tets = out["points"], out["tets"][:, :4]
        elif mesher == "pytetwild":
            import pytetwild

            from tetpipe._triangulate import triangulate_plc

            if prep is None:
                prep = (np.array(plc.points, dtype=np.float64), np.array(triangulate_plc(plc)[0], dtype=np.int32))
            t0 = time.perf_counter()
            pts, tets = pytetwild.tetrahedralize(*prep, edge_length_abs=p)
            times.append(time.perf_counter() - t0)
        elif "(surface)" in mesher:
            from tetpipe.backends import _isolate

            alg = "hxt" if "HXT" in mesher else "delaunay"
            if prep is None:
                prep = _gmsh_arrays(plc, p, alg, HXT_THREADS if alg == "hxt" else 1)
            t0 = time.perf_counter()
            out, info = _isolate.run_kernel("tetpipe.backends.gmsh:_kernel", *prep)
            times.append(time.perf_counter() - t0)
            pts, tets = out["points"], out["tets"]
            extra = {"seconds_generate": info["seconds_backend"]}
        elif "(OCC)" in mesher:
            import gmsh

            alg = 10 if "HXT" in mesher else 1
            gmsh.initialize(readConfigFiles=False)
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("occ")
            t0 = time.perf_counter()
            gmsh.model.occ.addBox(0, 0, 0, 2, 2, 2)  # the paper's Fig. 8 cube
            gmsh.model.occ.synchronize()
            gmsh.option.setNumber("Mesh.MeshSizeMax", p)
            gmsh.option.setNumber("Mesh.MeshSizeMin", p)
            gmsh.option.setNumber("Mesh.Algorithm3D", alg)
            gmsh.option.setNumber("General.NumThreads", HXT_THREADS if alg == 10 else 1)
            gmsh.model.mesh.generate(3)
            _, en = gmsh.model.mesh.getElementsByType(4)
            ntags, xyz, _ = gmsh.model.mesh.getNodes()
            times.append(time.perf_counter() - t0)
            idx = np.zeros(int(ntags.max()) + 1, np.int64)
            idx[ntags] = np.arange(len(ntags))
            pts, tets = np.asarray(xyz).reshape(-1, 3), idx[np.asarray(en, np.int64)].reshape(-1, 4)
            gmsh.finalize()
        else:
            raise ValueError(mesher)
        if mesher == "TetGen program":
            m = tg.read_output(Path(prep[0]) / "plc.1")
            pts, tets = m.points, m.tets
        if times[-1] > spec.get("single_above", 1e9):
            break  # slow rows: fewer repetitions (reported)
    if spec.get("optimize") and prep is not None:
        from tetpipe.optimization import optimize

        t1 = time.perf_counter()
        opt = optimize(prep, CHAIN)
        extra["seconds_optimize"] = time.perf_counter() - t1
        extra["optimize_chain"] = list(CHAIN)
        extra["optimized"] = _quality(opt.points, opt.tets)
        extra["optimized_boundary"] = opt.info["boundary"]
        del opt
    prep = None
    q = _quality(pts, tets)
    peak = max(
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    )
    return {**spec, "times": times, "seconds": statistics.median(times), **q, "peak_memory_mb": peak / 1024.0, **extra}


# ============================================================================ driver side
def _spawn(spec: dict[str, Any], timeout: float | None = None) -> dict[str, Any]:
    """Run one row in a fresh process (its own session: a timeout kills its children too).

    The row runs in a temporary folder: fTetWild leaves ``__tracked_surface.stl``
    in its working directory.
    """
    import signal

    while PAUSE and Path(PAUSE).exists():  # another measurement wants the machine quiet
        time.sleep(5)
    with tempfile.TemporaryDirectory(prefix="tetpipe-peers-") as cwd:
        proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
            start_new_session=True,
        )
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            sys.path.insert(0, str(ROOT / "tests"))
            from _procs import descendants

            below = descendants(proc.pid)  # before the kill: orphans lose their parent link
            os.killpg(proc.pid, signal.SIGKILL)
            for pid in below:  # tetpipe's isolated workers run in sessions of their own
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            proc.communicate()
            return {**spec, "error": f"did not finish within {timeout:g} s (killed)"}
    line = [ln for ln in out.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not line:
        return {**spec, "error": (err or out)[-600:]}
    return json.loads(line[-1])


def _guess(model: str, mesher: str, target: int) -> float:
    """A first size parameter from the model's volume: regular tets filling it."""
    import tetpipe as tp

    plc = _plc(model) if model != "cube" or "OCC" not in mesher else _plc("cube")
    vol = tp.tetrahedralize(plc, backend="tetgen", quality=False, check=False).volume()
    v = vol / target
    return v if MESHERS[mesher][0] == "volume" else (6 * math.sqrt(2) * v) ** (1 / 3) * 1.2


def _fit(points: list[tuple[float, int]], b0: float, target: int | None = None) -> tuple[float, float]:
    """(log a, b) of n = a p^b through the calibration points.

    Far beyond the largest count (`target` over twice it) the asymptotic exponent `b0`
    is used through the largest point: at small counts TetGen's quality refinement
    flattens the slope, and extrapolating that slope overshoots by orders of magnitude
    (measured: a 0.44 slope on the Klein bottle asked for ~150M tets instead of 2.75M).
    Otherwise the slope through the largest point and the largest one whose parameter
    differs by at least 1.5x, kept within [1.5 b0, b0 / 1.5].
    """
    by_n = sorted({p: n for p, n in points}.items(), key=lambda x: x[1])
    p1, n1 = by_n[-1]
    if target is not None and target > 2 * n1:
        return math.log(n1) - b0 * math.log(p1), b0
    far = [(p, n) for p, n in by_n[:-1] if max(p, p1) / min(p, p1) >= 1.5]
    if not far:
        return math.log(n1) - b0 * math.log(p1), b0
    p0, n0 = far[-1]
    b = (math.log(n1) - math.log(n0)) / (math.log(p1) - math.log(p0))
    lo, hi = sorted((1.5 * b0, b0 / 1.5))
    b = min(max(b, lo), hi)
    return math.log(n1) - b * math.log(p1), b


def _param(fit: tuple[float, float], target: int) -> float:
    la, b = fit
    return math.exp((math.log(target) - la) / b)


def calibrate(model: str, mesher: str, cache: dict[str, Any]) -> list[tuple[float, int]]:
    key = f"{model}|{FAMILY[mesher]}"
    if key in cache:
        return [tuple(x) for x in cache[key]]  # type: ignore[misc]
    b0 = MESHERS[mesher][1]
    p = _guess(model, mesher, 15_000)
    pts: list[tuple[float, int]] = []
    for target in (15_000, 60_000):
        if pts:
            p = _param(_fit(pts, b0, target), target)
        r = _spawn({"mesher": mesher, "model": model, "p": p, "reps": 1})
        if "error" in r:
            raise RuntimeError(f"calibration of {mesher} on {model} failed: {r['error']}")
        pts.append((p, int(r["n_tets"])))
    cache[key] = pts
    return pts


def machine() -> str:
    cpu = "unknown"
    try:
        for ln in Path("/proc/cpuinfo").read_text().splitlines():
            if ln.startswith("model name"):
                cpu = ln.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    free = subprocess.run(["free", "-h"], capture_output=True, text=True).stdout.strip()
    load = os.getloadavg()
    return (
        f"- CPU: {cpu}; `nproc`: {nproc}; load average at start {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        f"(a machine shared with other sessions)\n- Python {platform.python_version()}, {platform.platform()}\n"
        f"- `free -h`:\n\n```\n{free}\n```"
    )


def versions() -> str:
    import tetpipe as tp
    from tetpipe.backends import gmsh as gb
    from tetpipe.backends import pytetwild as ptw
    from tetpipe.backends import tetgen as tg
    from tetpipe.backends import tetgen_lib as tl

    return f"TetGen program {tg.version()}; {tl.version()}; {ptw.version()}; {gb.version()}; tetpipe {tp.__version__}"


def table(rows: list[dict[str, Any]]) -> str:
    out = [
        "| model | size | mesher | tets | off target | seconds (runs) | tets/s | peak MB | min dih. | max dih. | AR <= 5 | run (UTC) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if "error" in r:
            out.append(
                f"| {r['model']} | {r['size']} | {r['mesher']} | failed: {r['error'][-120:].strip()!r} ||||||||| |"
            )
            continue
        off = r["n_tets"] / SIZES[r["size"]] - 1
        out.append(
            f"| {r['model']} | {r['size']} | {r['mesher']} | {r['n_tets']:,} | {100 * off:+.0f}% | "
            f"{r['seconds']:.2f} ({len(r['times'])}) | {r['n_tets'] / r['seconds']:,.0f} | {r['peak_memory_mb']:.0f} | "
            f"{r['min_dihedral']:.1f} | {r['max_dihedral']:.1f} | {100 * r['frac_aspect_le_5']:.1f}% | "
            f"{(r.get('date') or '2026-12-13 before 22:10')[5:]} |"
        )
        if "optimized" in r:
            o = r["optimized"]
            out.append(
                f"| {r['model']} | {r['size']} | tetpipe tetgen + optimize ({', '.join(r.get('optimize_chain', OLD_CHAIN))}) | {o['n_tets']:,} | | "
                f"+{r['seconds_optimize']:.2f} (1) | | | {o['min_dihedral']:.1f} | {o['max_dihedral']:.1f} | "
                f"{100 * o['frac_aspect_le_5']:.1f}% | |"
            )
    return "\n".join(out)


def ratios(rows: list[dict[str, Any]]) -> str:
    """The goal ratios, each from rows of one run (one size is run in one go)."""
    lines = []
    by = {(r["model"], r["size"], r["mesher"]): r for r in rows if "error" not in r}
    for (model, size, mesher), r in sorted(by.items()):
        if mesher != "tetpipe tetgen":
            continue
        prog = by.get((model, size, "TetGen program"))
        hxt = by.get((model, size, "Gmsh HXT (surface)"))
        mine = [x for (mo, si, me), x in by.items() if mo == model and si == size and me.startswith("tetpipe ")]
        fastest = min(mine, key=lambda x: x["seconds"] / x["n_tets"])
        s = f"- **{model} {size}**: tetpipe tetgen end to end"
        if prog:
            per = (r["seconds"] / r["n_tets"]) / (prog["seconds"] / prog["n_tets"])
            s += f" / the TetGen program row = **{r['seconds'] / prog['seconds']:.3f}** ({per:.3f} per tet)"
        s += f" (same call: end to end / its TetGen subprocess = {r['seconds_total'] / r['seconds_backend']:.3f}"
        s += ", the output read while TetGen writes it)" if r.get("read_while_running") else ")"
        if hxt:
            per = (fastest["seconds"] / fastest["n_tets"]) / (hxt["seconds"] / hxt["n_tets"])
            s += (
                f"; tetpipe's fastest per tet ({fastest['mesher']}) / Gmsh HXT (surface) = "
                f"{fastest['seconds'] / hxt['seconds']:.2f} in time, {per:.2f} per tet"
            )
        if "optimized" in r:
            o = r["optimized"]
            b = r["optimized_boundary"]
            s += (
                f"; optimized ({', '.join(r.get('optimize_chain', OLD_CHAIN))}, {r['seconds_optimize']:.0f} s): {o['min_dihedral']:.1f}° / "
                f"{o['max_dihedral']:.1f}° (was {r['min_dihedral']:.1f}° / {r['max_dihedral']:.1f}°; boundary: same "
                f"vertices {b['same_vertices']}, faces off the old ones by {b['max_distance']:.1e} x diagonal, marker "
                f"areas changed by {b['max_area_change']:.1e}, same triangles {b['same_triangles']})"
            )
        lines.append(s)
    return "\n".join(lines)


def _order(r: dict[str, Any]) -> tuple[int, int, int]:
    def at(seq: Any, x: str) -> int:
        seq = list(seq)
        return seq.index(x) if x in seq else len(seq)

    return at(SIZES, r["size"]), at(MODELS, r["model"]), at(MESHERS, r["mesher"])


def _optimizers() -> str:
    """The optimizers side by side (``benchmarks/optimize_peers.py --write``), when that file exists."""
    f = ROOT / "benchmarks" / "results" / "optimize-peers.md"
    text = "\n## Optimizers on the same mesh (issue 22)\n\n" + f.read_text() if f.exists() else ""
    # the 2.75M rows of benchmarks/optimize_speed.py, summarized by hand from optimize-275M.md
    rows = ROOT / "benchmarks" / "results" / "optimize-275M-summary.md"
    if rows.exists():
        text += "\n" + rows.read_text()
    return text


def _legend() -> str:
    """The module docstring's ``Rows`` section as a Markdown list."""
    body = (__doc__ or "").split("Rows\n----\n", 1)[-1].split("\nWrites ", 1)[0]
    items: list[str] = []
    for line in body.strip().splitlines():
        if not line.strip():
            continue
        text = line.strip().replace("``", "`")
        if line.startswith(" "):
            items[-1] += " " + text
        else:
            items.append(f"- **{text}**:")
    return "\n".join(items)


def write_report(rows: list[dict[str, Any]], commands: list[str], started: str, mach: str, vers: str) -> None:
    rows = sorted(rows, key=_order)
    text = f"""# Peers side by side

Generated by `benchmarks/peers.py` (`make bench`).  Command(s):

{chr(10).join(f"- `{c}`" for c in commands)}

Started {started}.  Versions: {vers}.

Machine:

{mach}

Wall seconds are the median of the runs in parentheses (3, or 1 when a single
run took over {SINGLE_ABOVE:g} s: the machine has 2 cores shared with other sessions,
so absolute seconds are noisy; the **ratios** below are what to read).  Every
row runs in a fresh process; peak MB is that process's (or its children's)
maximal resident set.  Quality: min/max dihedral angle (degrees) and the share
of tets with aspect ratio (circumradius / 3 inradius) at most 5.  "off target":
the tet count against the size's nominal count (every mesher is calibrated to it).
HXT runs on {HXT_THREADS} threads; TetGen, Delaunay and the rest on one.

The three goals of issue 10, measured as repeated alternating pairs on a quiet machine, are in
[`benchmarks/results/goals.md`](benchmarks/results/goals.md) (`benchmarks/tetgen_overhead.py`,
`benchmarks/gmsh_overhead.py`, `benchmarks/optimize_finest.py`).

## What each row is

{_legend()}

## Ratios (same run)

{ratios(rows)}

## Table

{table(rows)}

## Rows not measured

{coverage(rows)}
{_optimizers()}"""
    (ROOT / "BENCHMARKS.md").write_text(text)
    RESULTS.write_text(json.dumps(rows, indent=1, default=str))


def _applies(model: str, mesher: str) -> bool:
    """Whether the table has a `mesher` row for `model` (Gmsh's OCC rows: the cube only)."""
    return "(OCC)" not in mesher or model == "cube"


def coverage(rows: list[dict[str, Any]]) -> str:
    """The (model, size, mesher) rows of the full run that have no measurement, and the failed ones."""
    want = [(mo, si, me) for si in SIZES for mo in MODELS for me in MESHERS if _applies(mo, me)]
    have = {(r["model"], r["size"], r["mesher"]): r for r in rows}
    ok = [k for k in want if k in have and "error" not in have[k]]
    failed = [k for k in want if k in have and "error" in have[k]]
    missing = [k for k in want if k not in have]
    lines = [
        f"{len(ok)} of {len(want)} rows measured, {len(failed)} failed (in the table), {len(missing)} not run:",
        "",
    ]
    sizes = list(SIZES)

    def why(mo: str, si: str, me: str) -> str:
        """A smaller size of the same row that did not finish: the reason it was not tried."""
        for smaller in reversed(sizes[: sizes.index(si)]):
            r = have.get((mo, smaller, me))
            if r is not None and "error" in r:
                return f"{mo} (its {smaller} row failed)"
        return mo

    by: dict[tuple[str, str], list[str]] = {}
    for mo, si, me in missing:
        by.setdefault((si, me), []).append(why(mo, si, me))
    lines += [f"- {si}, {me}: {', '.join(mos)}" for (si, me), mos in by.items()]
    if failed:
        lines += ["", "Failed:", ""]
        lines += [
            f"- {si}, {me}, {mo}: {have[(mo, si, me)]['error'].strip().splitlines()[-1][:160]}" for mo, si, me in failed
        ]
    return "\n".join(lines) if missing or failed else f"All {len(want)} rows measured."


SINGLE_ABOVE = 20.0
#: raw rows (JSON), for --merge
RESULTS = ROOT / "benchmarks" / "results" / "peers.json"


def _stamp(r: dict[str, Any], size: str, t0: float, started: str) -> dict[str, Any]:
    """The row `r` with its size, wall time since `t0`, date, load and the run it belongs to."""
    r["size"] = size
    r["wall_row"] = time.perf_counter() - t0
    r["date"] = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    r["load"] = os.getloadavg()[0]
    r["run_started"] = started
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="100k,1M,2.75M", help="comma-separated among " + ", ".join(SIZES))
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--meshers", default=",".join(MESHERS))
    ap.add_argument("--quick", action="store_true", help="~100k tets only")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--no-reaim", action="store_true", help="no second run when the count is off by > 10 %%")
    ap.add_argument("--row-timeout", type=float, default=None, help="seconds before a row is killed (reported)")
    ap.add_argument(
        "--optimize",
        default="c-magnet,turbocompressor,klein-bottle,pm-motor",
        help="models whose tetgen mesh at the largest size is also optimized",
    )
    ap.add_argument("--merge", action="store_true", help="keep the recorded rows this run does not redo")
    ap.add_argument("--calibration", default=str(ROOT / "benchmarks" / "results" / "peers-calibration.json"))
    ap.add_argument("--report-only", action="store_true", help="rewrite BENCHMARKS.md from the last results")
    ap.add_argument(
        "--pause-file", default="", help="while this file exists, wait before starting the next row (quiet timings)"
    )
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    global PAUSE
    PAUSE = a.pause_file
    if a.worker:
        print(json.dumps(run_one(json.loads(a.worker)), default=float))
        return 0
    sizes = ["100k"] if a.quick else a.sizes.split(",")
    models, meshers = a.models.split(","), a.meshers.split(",")
    import tetpipe as tp

    models = [m for m in models if m in tp.geometry.MODELS]
    cal_path = Path(a.calibration)
    cache = json.loads(cal_path.read_text()) if cal_path.exists() else {}
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    mach, vers = machine(), versions()
    command = "python benchmarks/peers.py " + " ".join(
        shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:])
    )
    rows: list[dict[str, Any]] = []
    commands = [command]
    res_path = RESULTS
    if (a.merge or a.report_only) and res_path.exists():
        old = json.loads(res_path.read_text())
        redo = {(mo, si, me) for si in sizes for mo in models for me in meshers}
        rows = [r for r in old if (r["model"], r["size"], r["mesher"]) not in redo]
        prev = (ROOT / "BENCHMARKS.md").read_text().split("Command(s):", 1)[-1].split("Started", 1)[0]
        commands = [c.strip("- `") for c in prev.strip().splitlines() if c.strip()] + commands
    if a.report_only:
        rows = json.loads(res_path.read_text())
        commands = commands[:-1]
        sizes = []
    same_p: dict[tuple[str, str, str], float] = {}
    reaimed: dict[tuple[str, str, str], int] = {}
    for size in sizes:
        target = SIZES[size]
        for model in models:
            for mesher in meshers:
                if not _applies(model, mesher):
                    continue
                try:
                    pts = calibrate(model, mesher, cache)
                    cal_path.write_text(json.dumps(cache))
                except RuntimeError as exc:
                    rows.append({"model": model, "size": size, "mesher": mesher, "error": str(exc)})
                    continue
                b0 = MESHERS[mesher][1]
                # earlier rows of the same mesh family extend the calibration (a wider baseline)
                pts = pts + [
                    (float(r["p"]), int(r["n_tets"]))
                    for r in rows
                    if "error" not in r and r["model"] == model and FAMILY.get(r["mesher"]) == FAMILY[mesher]
                ]
                fam = (model, FAMILY[mesher], size)
                if fam not in same_p:  # one parameter per family and size: paired rows run the same switches
                    same_p[fam] = _param(_fit(pts, b0, target), target)
                spec = {
                    "mesher": mesher,
                    "model": model,
                    "size": size,
                    "p": same_p[fam],
                    "reps": a.reps,
                    "single_above": SINGLE_ABOVE,
                    "optimize": mesher == "tetpipe tetgen" and size == sizes[-1] and model in a.optimize.split(","),
                }
                t0 = time.perf_counter()
                r = _spawn(spec, a.row_timeout)
                if (
                    not a.no_reaim
                    and reaimed.get(fam, 0) < 2  # no chasing a count Gmsh cannot reach
                    and "error" not in r
                    and abs(r["n_tets"] / target - 1) > 0.10
                ):
                    reaimed[fam] = reaimed.get(fam, 0) + 1
                    pts2 = [*pts, (spec["p"], r["n_tets"])]
                    spec["p"] = same_p[fam] = _param(_fit(pts2, b0, target), target)
                    r = _spawn(spec, a.row_timeout)
                    # the family's earlier rows of this block ran the old parameter: run them
                    # again with the new one, so that paired rows compare the same switches
                    for i, old_r in enumerate(rows):
                        if (
                            old_r.get("run_started") == started
                            and (old_r["model"], old_r["size"]) == (model, size)
                            and FAMILY.get(old_r["mesher"]) == FAMILY[mesher]
                            and old_r.get("p") != spec["p"]
                        ):
                            redo_spec = dict(spec, mesher=old_r["mesher"], optimize=bool(old_r.get("optimize")))
                            t1 = time.perf_counter()
                            again = _spawn(redo_spec, a.row_timeout)
                            rows[i] = _stamp(again, size, t1, started)
                            print(
                                f"{size:>6} {model:<16} {old_r['mesher']:<26} again with the re-aimed size", flush=True
                            )
                rows.append(_stamp(r, size, t0, started))
                print(
                    f"{size:>6} {model:<16} {mesher:<26} "
                    + (
                        f"{r['n_tets']:>9,} {r['seconds']:8.2f} s"
                        if "error" not in r
                        else "failed " + r["error"][-200:]
                    ),
                    flush=True,
                )
                write_report(rows, commands, started, mach, vers)
    write_report(rows, commands, started, mach, vers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
