"""Measure the paper's claim: do the solid-construction recommendations help TetGen?

Each input is meshed by TetGen (``tp.tetrahedralize(plc, backend="tetgen",
radius_edge=1.4, check=False)``, and once without quality refinement) before
and after :func:`tetpipe.recommendations.apply`, and compared on min/max
dihedral, the fraction of tets with aspect ratio <= 5, and the Steiner points
TetGen added.  Run::

    python benchmarks/recommendations_tetgen.py

Inputs: two deliberately poor solids (a long prism with a 10-degree fold and
long thin side facets; a 10 x 1 x 1 bar whose faces are triangulated into
slivers) and the paper's models from ``tp.geometry.MODELS``.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import tetpipe as tp
from tetpipe import recommendations as R
from tetpipe.poly import PLC


def poor_fold(apex_deg: float = 10.0, length: float = 10.0) -> PLC:
    """A prism of length `length` whose kite cross-section has a sharp fold (apex `apex_deg`);
    every side is two long thin triangles, the caps are thin triangles too."""
    h = 1.0
    half = np.tan(np.radians(apex_deg / 2)) * h
    sec = np.array([[0.0, 0.0], [half, h], [0.0, 1.3 * h], [-half, h]])
    k = len(sec)
    pts = np.array([[x, y, z] for x in (0.0, length) for y, z in sec])
    tris = []
    for j in range(k):
        a, b = j, (j + 1) % k
        tris += [[a, b, b + k], [a, b + k, a + k]]
    tris += [[0, 3, 2], [0, 2, 1], [k, k + 1, k + 2], [k, k + 2, k + 3]]
    return PLC.from_triangles(pts, np.array(tris), name="poor-fold")


def poor_slivers(n: int = 12, length: float = 10.0, seed: int = 1) -> PLC:
    """A 10 x 1 x 1 bar; each long face has uneven points along its two long edges, joined
    zig-zag into long thin triangles (what a careless CAD export produces)."""
    rng = np.random.default_rng(seed)
    xs = [np.sort(np.concatenate([[0.0, length], rng.uniform(0, length, n)])) for _ in range(4)]
    corners = [(0, 0), (1, 0), (1, 1), (0, 1)]  # (y, z) of the four long edges
    pts, ids = [], []
    for (y, z), x in zip(corners, xs):
        ids.append(np.arange(len(pts), len(pts) + len(x)))
        pts += [[xi, y, z] for xi in x]
    pts = np.array(pts)
    tris = []
    for e in range(4):
        a, b = ids[e], ids[(e + 1) % 4]
        # zig-zag between edge a and edge b by x order (outward winding fixed below)
        xa, xb = pts[a, 0], pts[b, 0]
        i = j = 0
        while i < len(a) - 1 or j < len(b) - 1:
            if j == len(b) - 1 or (i < len(a) - 1 and xa[i + 1] <= xb[j + 1]):
                tris.append([a[i], a[i + 1], b[j]])
                i += 1
            else:
                tris.append([a[i], b[j + 1], b[j]])
                j += 1
    first = [ids[e][0] for e in range(4)]
    last = [ids[e][-1] for e in range(4)]
    tris += [[first[0], first[2], first[1]], [first[0], first[3], first[2]]]
    tris += [[last[0], last[1], last[2]], [last[0], last[2], last[3]]]
    tris = np.array(tris)
    plc = PLC.from_triangles(pts, tris, name="poor-slivers")
    # orient outward, consistently (the zig-zag order above mixes windings)
    import trimesh

    m = trimesh.Trimesh(pts, tris, process=False)
    trimesh.repair.fix_normals(m)
    return PLC.from_triangles(pts, m.faces, name="poor-slivers") if m.is_watertight else plc


def mesh_stats(plc: PLC, quality: bool) -> dict:
    kw = {"radius_edge": 1.4} if quality else {"quality": False}
    t0 = time.perf_counter()
    mesh = tp.tetrahedralize(plc, backend="tetgen", check=False, **kw)
    secs = time.perf_counter() - t0
    s = tp.quality.measure(mesh).summary()
    return {
        "tets": s["n_tets"],
        "min_dih": s["min_dihedral"],
        "max_dih": s["max_dihedral"],
        "ar_le_5": s["frac_aspect_le_5"],
        "steiner": mesh.info.get("n_steiner", mesh.n_points - plc.n_points),
        "secs": secs,
    }


def main(argv: list[str]) -> None:
    inputs = {"poor-fold": poor_fold(), "poor-slivers": poor_slivers()}
    for name in ("c-magnet", "capacitor", "pm-motor"):
        if name in tp.geometry.MODELS:
            inputs[name] = tp.geometry.MODELS[name]().to_plc()
    head = "| input | variant | PLC points / facets | warnings | mode | tets | min dih | max dih | AR<=5 | Steiner |"
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    variants = {
        "rec. 1 only": dict(subdivide=False, transitions=False),
        "rec. 2 only": dict(merge=False, subdivide=False),
        "rec. 3 only": dict(merge=False, transitions=False),
        "apply() (all)": {},
    }
    for name, plc in inputs.items():
        before = R.check(plc)
        runs = [("as given", plc, before)]
        notes = []
        for vname, kw in variants.items():
            fixed, log = R.apply(plc, return_log=True, **kw)
            if vname != "apply() (all)" and fixed.equals(plc):
                continue  # this recommendation had nothing to do
            runs.append((vname, fixed, log.after))
            notes.append(f"{vname}: " + " ; ".join(w for _, w in log.steps))
        for variant, p, rep in runs:
            warns = ", ".join(f"{f.kind} {len(f.ids)}" for f in rep.warnings) or "none"
            for quality in (False, True):
                try:
                    s = mesh_stats(p, quality)
                    row = f"{s['tets']} | {s['min_dih']:.2f} | {s['max_dih']:.2f} | {s['ar_le_5']:.3f} | {s['steiner']}"
                except tp.TetpipeError as exc:
                    row = f"failed: {str(exc).splitlines()[0][:60]} | | | |"
                mode = "-q1.4" if quality else "-p only"
                print(f"| {name} | {variant} | {p.n_points} / {p.n_facets} | {warns} | {mode} | {row} |")
        for n in notes:
            print(f"<!-- {name}, {n} -->")
        sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:])
