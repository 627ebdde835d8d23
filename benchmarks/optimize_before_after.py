"""Before / after: main's ``tp.optimize`` against this tree's on one cached mesh, alternating, fresh processes.

Run: ``git archive 468ce58 tetpipe | tar -x -C /tmp/old`` (the code before issue 22), then
``python benchmarks/optimize_before_after.py MESH.npz REPS [OLD_DIR=/tmp/old]``; the mesh is an ``.npz``
of a TetMesh's five arrays (points, tets, tet_regions, faces, face_markers).  Prints, per rep and per
tree: seconds of ``optimize(mesh)``, min / max dihedral, tets, whether the triangles are the same.
"""

import subprocess
import sys
from pathlib import Path

CODE = r"""
import sys, time, warnings, numpy as np
warnings.simplefilter("ignore")
import tetpipe as tp
from tetpipe.optimization import optimize
print(tp.__file__, file=sys.stderr)
d = np.load(sys.argv[1])
m = tp.TetMesh(**{k: d[k] for k in ("points", "tets", "tet_regions", "faces", "face_markers")})
try:  # this tree: load the compiled kernels before the timing
    from tetpipe import _flips
    _flips.quality_of(m.points, m.tets[:2], (15., 150.))
except Exception:
    pass
t0 = time.perf_counter(); o = optimize(m); t = time.perf_counter() - t0
s = tp.quality.measure(o).summary()
print(f"{t:.2f} {s['min_dihedral']:.2f} {s['max_dihedral']:.2f} {o.n_tets} {o.info['boundary']['same_triangles']}")
"""


def main() -> None:
    mesh, reps = sys.argv[1], int(sys.argv[2])
    old = sys.argv[3] if len(sys.argv) > 3 else "/tmp/old"
    here = str(Path(__file__).resolve().parents[1])
    for r in range(reps):
        for label, pp in (("old", old), ("new", here)):
            env = {"PYTHONPATH": pp, "PATH": "/usr/bin:/bin"}
            out = subprocess.run(
                [sys.executable, "-c", CODE, mesh], capture_output=True, text=True, env=env, cwd="/tmp"
            )
            print(r, label, out.stdout.strip(), out.stderr.strip().splitlines()[:1], flush=True)


if __name__ == "__main__":
    main()
