"""Issue 22: peak memory and time of ``tp.optimize`` on cached meshes, another tree's code against this one's.

Run: ``git archive main tetpipe | tar -x -C /tmp/old``, then
``python benchmarks/optimize_memory.py MESH.npz [MESH.npz ...] [--reps 2] [--old /tmp/old] [--new DIR]``; a mesh is
an ``.npz`` of a TetMesh's five arrays (points, tets, tet_regions, faces, face_markers).

Every run is a fresh process (``PYTHONPATH`` to either tree), the trees alternating per rep.  In the
child the numba kernels (serial and threaded) are loaded first (not measured), then the peak resident set is reset
(``/proc/self/clear_refs``) and ``optimize(mesh)`` runs; the peak is the growth of ``VmHWM`` above the
resident set before the call (which holds the input mesh), as in ``benchmarks/optimize_speed.py``.
Printed per run: seconds, the peak, the input's and the output's array bytes, the ratio
(in + peak) / (in + out) (the issue's goal: at most 1.5), the tets outside 15 / 150 degrees after, and
a digest of the output arrays (equal digests: the very same output).  The summary gives the medians
per tree and the time ratio of this tree to the other one.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

CODE = r"""
import hashlib, sys, time, warnings, numpy as np
warnings.simplefilter("ignore")
import tetpipe as tp
from tetpipe import _flips
from tetpipe.optimization import optimize

def kb(field):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])

def nbytes(m):
    return sum(a.nbytes for a in (m.points, m.tets, m.tet_regions, m.faces, m.face_markers))

d = np.load(sys.argv[1])
m = tp.TetMesh(**{k: d[k] for k in ("points", "tets", "tet_regions", "faces", "face_markers")})
del d
T = (15.0, 150.0)
_flips.quality_of(np.eye(4, 3), np.arange(4)[None], T)
_flips._star_quality(np.eye(3)[None], np.ones((1, 3)), T)
_flips.tet_quality(np.eye(4, 3)[None], T)
_flips.quality_of(m.points, m.tets[:100000], T)  # the threaded kernels too (numba loads them on first use)
_flips.tet_quality(m.points[m.tets[:100000]], T)
try:  # this tree's other kernels (insertion), when it has them
    from tetpipe import _optkernels as K
    if K.ENABLED:
        K.best_point(np.eye(3)[None], np.ones(3), np.ones(3), np.ones((4, 16, 3)), T)
        K.Cavities(np.ones((1, 4), bool), np.zeros((1, 4), np.int32), np.zeros((1, 3)), np.ones(1), np.zeros(1, bool))(0, np.zeros(3), 4)
except (ImportError, AttributeError):
    pass
rss0 = kb("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
t0 = time.perf_counter()
o = optimize(m)
t = time.perf_counter() - t0
peak = (kb("VmHWM") - rss0) * 1024
h = hashlib.sha1()
for a in (o.points, o.tets, o.tet_regions, o.faces):
    h.update(np.ascontiguousarray(a).tobytes())
bad = int((_flips.quality_of(o.points, o.tets, T) < 1).sum())
print(t, peak, nbytes(m), nbytes(o), m.n_tets, o.n_tets, bad, h.hexdigest()[:12])
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--old", default="/tmp/old", help="directory holding the other tree's tetpipe package")
    ap.add_argument("--new", default=None, help="directory holding this tree's package (default: this checkout)")
    args = ap.parse_args()
    here = args.new or str(Path(__file__).resolve().parents[1])
    trees = (("old", args.old), ("new", here))
    rows: dict[tuple[str, str], list[list]] = {}
    for rep in range(args.reps):
        for mesh in args.meshes:
            for label, pp in trees if rep % 2 == 0 else trees[::-1]:
                env = {"PYTHONPATH": pp, "PATH": "/usr/bin:/bin", "HOME": "/tmp"}
                out = subprocess.run(
                    [sys.executable, "-c", CODE, str(Path(mesh).resolve())],
                    capture_output=True,
                    text=True,
                    env=env,
                    cwd="/tmp",
                )
                if out.returncode != 0:
                    print(rep, Path(mesh).name, label, "failed:", out.stderr.strip()[-2000:], flush=True)
                    continue
                f = out.stdout.split()
                t, peak, nin, nout = float(f[0]), int(f[1]), int(f[2]), int(f[3])
                r = [t, peak, nin, nout, int(f[4]), int(f[5]), int(f[6]), f[7]]
                rows.setdefault((Path(mesh).name, label), []).append(r)
                print(
                    f"rep {rep} {Path(mesh).name} {label}: {t:.2f} s, peak +{peak / 2**20:.0f} MB, "
                    f"in {nin / 2**20:.0f} MB, out {nout / 2**20:.0f} MB, (in + peak) / (in + out) "
                    f"{(nin + peak) / (nin + nout):.2f}; tets {r[4]:,} -> {r[5]:,}, {r[6]} outside after; "
                    f"output {r[7]}",
                    flush=True,
                )
    print()
    print("| mesh | tree | tets | optimize s (median) | peak MB (max) | in + out MB | (in + peak) / (in + out) | outside after | output digest |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    for (name, label), rs in rows.items():
        peak = max(r[1] for r in rs)
        print(
            f"| {name} | {label} | {rs[0][4]:,} | {statistics.median(r[0] for r in rs):.2f} | {peak / 2**20:.0f} "
            f"| {(rs[0][2] + rs[0][3]) / 2**20:.0f} | {(rs[0][2] + peak) / (rs[0][2] + rs[0][3]):.2f} "
            f"| {max(r[6] for r in rs)} | {' '.join(sorted({r[7] for r in rs}))} |"
        )
    for mesh in args.meshes:
        name = Path(mesh).name
        if (name, "old") in rows and (name, "new") in rows:
            ratios = [n[0] / o[0] for o, n in zip(rows[(name, "old")], rows[(name, "new")])]
            print(f"{name}: time new / old, median of paired reps: {statistics.median(ratios):.3f}")


if __name__ == "__main__":
    main()
