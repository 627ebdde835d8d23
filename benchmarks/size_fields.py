"""Issue 21: size fields on the cube, tetgen / gmsh / pytetwild side by side in one run.

Run: ``python benchmarks/size_fields.py [--backends tetgen gmsh pytetwild] [--json out.json]``

The cube model is ``[0, 2]^3`` (``tp.geometry.MODELS["cube"]``), c = (1, 1, 1) its
centre.  The field is ``h(x) = 0.05 + 0.25 |x - c| / |c|`` with ``|c| = sqrt(3)``,
the norm of the centre's position vector, which is also the distance from the
centre to a corner: h = 0.05 at the centre, 0.30 at the eight corners.

Per backend: tets, seconds, the percentiles of achieved / requested edge length
(``tp.quality.size_conformity``: each edge's length over h at its midpoint), and
the mean edge length, achieved and requested, of the edges near the centre
(midpoint within 0.35 |c| of c) and near the corners (beyond 0.8 |c|), and their
ratio corner / centre (the size contrast; "kept" means at least half the
requested one).  As a control, each backend also
meshes the cube with the constant size ``h = 0.30`` (the field's largest value):
a backend that ignored the field's grading would give the control's contrast ~1.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import tetpipe as tp
from tetpipe.quality import size_conformity

C = np.array([1.0, 1.0, 1.0])
R = float(np.sqrt(3.0))


def field(x: np.ndarray) -> np.ndarray:
    """The issue's size field on the cube."""
    return 0.05 + 0.25 * np.linalg.norm(x - C, axis=1) / R


def row(backend: str, size) -> dict:
    plc = tp.geometry.MODELS["cube"]().to_plc()
    t0 = time.perf_counter()
    mesh = tp.tetrahedralize(plc, backend=backend, size=size)
    secs = time.perf_counter() - t0
    sc = size_conformity(mesh, field)  # always against the graded field
    d = np.linalg.norm(sc.midpoints - C, axis=1)
    centre, corner = d < 0.35 * R, d > 0.8 * R
    out = {
        "backend": backend,
        "size": "graded" if callable(size) else f"constant {size}",
        "tets": mesh.n_tets,
        "seconds": secs,
        **{k: round(v, 3) for k, v in sc.percentiles().items()},
        "centre_achieved": float(sc.lengths[centre].mean()),
        "centre_requested": float(sc.requested[centre].mean()),
        "corner_achieved": float(sc.lengths[corner].mean()),
        "corner_requested": float(sc.requested[corner].mean()),
    }
    out["contrast_achieved"] = out["corner_achieved"] / out["centre_achieved"]
    out["contrast_requested"] = out["corner_requested"] / out["centre_requested"]
    q = tp.quality.measure(mesh)
    out["min_dihedral"] = float(q.min_dihedral.min())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", nargs="+", default=["tetgen", "gmsh", "pytetwild"])
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    for b in args.backends:
        if b not in tp.backends.available():
            print(f"{b}: not available, skipped")
            continue
        for size in (field, 0.30):
            rows.append(row(b, size))
    head = (
        "| backend | size | tets | s | min | p5 | p50 | p95 | max | centre ach/req | corner ach/req "
        "| contrast ach/req | min dihedral |"
    )
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for r in rows:
        print(
            f"| {r['backend']} | {r['size']} | {r['tets']:,} | {r['seconds']:.1f} | {r['min']} | {r['p5']} | {r['p50']} "
            f"| {r['p95']} | {r['max']} | {r['centre_achieved']:.3f} / {r['centre_requested']:.3f} "
            f"| {r['corner_achieved']:.3f} / {r['corner_requested']:.3f} "
            f"| {r['contrast_achieved']:.2f} / {r['contrast_requested']:.2f} | {r['min_dihedral']:.1f} |"
        )
    for r in rows:
        if r["size"] == "graded" and r["backend"] in ("tetgen", "gmsh"):
            # "contrast kept": at least half the requested corner / centre ratio
            ok = 0.6 <= r["p50"] <= 1.6 and r["contrast_achieved"] >= 0.5 * r["contrast_requested"]
            print(
                f"goal {r['backend']}: median {r['p50']} in [0.6, 1.6], contrast {r['contrast_achieved']:.2f} "
                f">= 0.5 x {r['contrast_requested']:.2f}: {'met' if ok else 'NOT met'}"
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
