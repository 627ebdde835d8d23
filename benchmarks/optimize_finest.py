"""tp.optimize on the paper's four models at their finest level (issue 10, part 4).

Run: ``python benchmarks/optimize_finest.py [--models pm-motor ...] [--chain improve] [--cache DIR]``

Each model is meshed by TetGen with ``-q1.414/10`` and a volume bound giving
about the paper's finest tet count (c-magnet 1.79M, turbocompressor 1.84M,
klein-bottle 1.77M, pm-motor 2.75M tets), cached in ``--cache`` (the mesh takes
30-60 s), then optimized with ``--chain``; prints one Markdown table: tets and
dihedral range before and after, seconds, the boundary check
(``info["boundary"]["same_triangles"]``) and the largest relative change of a
region volume.  The goal of the issue: min dihedral >= 15 and max <= 150 degrees,
boundary unchanged.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np

import tetpipe as tp
from tetpipe.optimization import _tet_quality, optimize

TARGET = (15.0, 150.0)

#: volume bound giving about the paper's finest count with -q1.414/10 (measured here)
FINEST = {
    "c-magnet": (1.54e-4, 1_788_145),
    "turbocompressor": (6.9e-5, 1_838_948),
    "klein-bottle": (5.4e-6, 1_774_489),
    "pm-motor": (4.5e-4, 2_753_985),
}


def finest_mesh(name: str, cache: Path | None) -> tp.TetMesh:
    """The model's finest TetGen mesh, from `cache` when it is there."""
    vol = FINEST[name][0]
    path = None if cache is None else cache / f"{name}-fine.npz"
    if path is not None and path.exists():
        d = np.load(path)
        return tp.TetMesh(**{k: d[k] for k in ("points", "tets", "tet_regions", "faces", "face_markers")})
    plc = tp.MODELS[name]().to_plc()
    m = tp.tetrahedralize(plc, backend="tetgen", radius_edge=1.414, min_dihedral=10.0, max_volume=vol)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(
            path, points=m.points, tets=m.tets, tet_regions=m.tet_regions, faces=m.faces, face_markers=m.face_markers
        )
    return m


def face_angles(mesh: tp.TetMesh) -> tuple[np.ndarray, np.ndarray]:
    """(k,) smallest and largest angle (degrees) of each boundary / interface triangle."""
    p = mesh.points[mesh.faces]
    u = p[:, [1, 2, 0]] - p
    v = p[:, [2, 0, 1]] - p
    c = np.einsum("kij,kij->ki", u, v) / (np.linalg.norm(u, axis=2) * np.linalg.norm(v, axis=2))
    a = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    return a.min(axis=1), a.max(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=list(FINEST))
    ap.add_argument("--chain", default="improve", help="comma-separated methods of tp.optimize")
    ap.add_argument("--cache", default="/tmp/opt-finest", help="folder of cached meshes ('' for none)")
    args = ap.parse_args()
    chain = tuple(args.chain.split(","))
    cache = Path(args.cache) if args.cache else None
    rows = []
    print(f"chain {chain}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; load {os.getloadavg()[0]:.1f}")
    for name in args.models:
        m = finest_mesh(name, cache)
        s0 = tp.quality.measure(m).summary()
        t0 = time.perf_counter()
        o = optimize(m, chain)
        secs = time.perf_counter() - t0
        s1 = tp.quality.measure(o).summary()
        o.validate()
        v0, v1 = m.region_volumes(), o.region_volumes()
        dv = max(abs(v1[r] - v0[r]) / abs(v0[r]) for r in v0)
        # against the model itself: a region TetGen lost would show here, not above
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            want = tp.MODELS[name]().region_volumes()
        dm = max(abs(v1.get(r, 0.0) - want[r]) / abs(want[r]) for r in want)
        bnd = o.info["boundary"]
        q0, q1 = _tet_quality(m.points[m.tets], TARGET), _tet_quality(o.points[o.tets], TARGET)
        lo, hi = face_angles(m)
        # the range over the tets sharing no vertex with an input tet flatter than 1 degree
        q0m = tp.quality.measure(m, dihedrals=True)
        flat = {tuple(x) for x in m.points[np.unique(m.tets[q0m.metric("min_dihedral") < 1.0])].tolist()}
        near = np.array([tuple(x) in flat for x in o.points.tolist()]) if flat else np.zeros(o.n_points, bool)
        away = ~near[o.tets].any(axis=1)
        qa = tp.quality.measure(o, dihedrals=True)
        rest = f"{qa.metric('min_dihedral')[away].min():.2f} / {qa.metric('max_dihedral')[away].max():.2f}"
        rest += f" ({int((q1[away] < 1).sum())} outside)"
        row = (
            f"| {name} | {m.n_tets:,} | {o.n_tets:,} | {s0['min_dihedral']:.2f} / {s0['max_dihedral']:.2f} "
            f"| {s1['min_dihedral']:.2f} / {s1['max_dihedral']:.2f} | {int((q0 < 1).sum()):,} | {int((q1 < 1).sum()):,} "
            f"| {rest} | {lo.min():.2f} / {hi.max():.1f} | {secs:.1f} | {bnd['same_triangles']} "
            f"| {dv:.1e} | {dm:.1e} | {s1['min_dihedral'] >= 15 and s1['max_dihedral'] <= 150 and dm < 1e-9} |"
        )
        print(row, flush=True)
        print("    steps:", [{k: v for k, v in st.items() if k != "seconds"} for st in o.info["optimize"]], flush=True)
        rows.append(row)
    print()
    print(
        "| model | tets before | tets after | min / max dihedral before | after | tets outside 15 / 150 before "
        "| after | after, away from input tets flatter than 1 deg | boundary triangle angles min / max | seconds "
        "| same triangles | region volume change | vs the model | 15 / 150 met |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|---:|---:|:---:|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
