"""Issue 22: ``tp.optimize`` beside the peers' optimizers on the very same meshes, with the same quality code.

Run: ``python benchmarks/optimize_peers.py [--models pm-motor] [--tets 2.3e5 1e6] [--backend gmsh] [--write]``

Per model and size, one mesh (``optimize_speed.mesh_model``: the gmsh backend, HXT and
the default surface, unless ``--backend tetgen``) is handed in turn to:

``tp.optimize``
    The default (``"improve"``, 15 / 150 degrees), the compiled kernels loaded first.
``TetGen -O``
    ``tp.optimize(mesh, "tetgen")``: the TetGen program in refine mode on the mesh
    (``backends/tetgen.run_on_mesh``: ``-rYYAq100O9/7o/140``), boundary faces kept.
``MMG optim nosurf``
    MMG 3D through ``mmgpy`` (extra ``mmg``): ``remesh(optim=1, nosurf=1)``, its
    optimization mode (keeps the mesh size) without surface changes.
``MMG remesh hausd``
    MMG 3D's default remeshing (its own sizes from the input) with
    ``hausd`` = 1e-3 of the bounding-box diagonal: the surface may change.

Every row's mesh is measured by the same code: min / max dihedral
(``tp.quality.measure``), tets outside 15 / 150 degrees (``_flips.quality_of``),
whether the boundary triangles are the very same ones and the boundary vertices
the same (``boundary_changes``), wall seconds of the optimizer alone, and the ratio
of those seconds to ``tp.optimize``'s in the same run.  ``--write`` puts the table
into ``benchmarks/results/optimize-peers.md``, which ``benchmarks/peers.py`` copies
into ``BENCHMARKS.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from optimize_speed import mesh_model

import tetpipe as tp
from tetpipe import _flips, _optkernels
from tetpipe.optimization import boundary_changes, optimize

RESULTS = Path(__file__).resolve().parent / "results" / "optimize-peers.md"


def _mmg(mesh: tp.TetMesh, **opts: float) -> tp.TetMesh:
    import mmgpy

    mm = mmgpy.MmgMesh3D()
    mm.set_mesh_size(vertices=mesh.n_points, tetrahedra=mesh.n_tets, triangles=len(mesh.faces))
    mm.set_vertices(np.ascontiguousarray(mesh.points))
    mm.set_tetrahedra(mesh.tets.astype(np.int32), mesh.tet_regions.astype(np.int64))
    mm.set_triangles(mesh.faces.astype(np.int32), mesh.face_markers.astype(np.int64))
    mm.remesh(verbose=-1, **opts)
    tets, treg = mm.get_tetrahedra_with_refs()
    faces, fref = mm.get_triangles_with_refs()
    return tp.TetMesh(
        points=mm.get_vertices(), tets=tets, tet_regions=treg.astype(np.int32), faces=faces,
        face_markers=fref.astype(np.int32),
    ).oriented()  # fmt: skip


def _row(name: str, before: tp.TetMesh, after: tp.TetMesh, secs: float) -> dict:
    s = tp.quality.measure(after).summary()
    q = _flips.quality_of(after.points, after.tets, (15.0, 150.0))
    ch = boundary_changes(before, after)
    return {
        "optimizer": name,
        "tets": after.n_tets,
        "min": s["min_dihedral"],
        "max": s["max_dihedral"],
        "outside": int((q < 1.0).sum()),
        "same_triangles": ch["same_triangles"],
        "same_vertices": ch["same_vertices"],
        "seconds": secs,
    }


def run(model: str, tets: float, backend: str) -> tuple[tp.TetMesh, list[dict]]:
    """The mesh and one row per optimizer."""
    mesh = mesh_model(model, backend, tets)
    diag = float(np.linalg.norm(mesh.points.max(axis=0) - mesh.points.min(axis=0)))
    rows = [_row("input mesh", mesh, mesh, 0.0)]
    peers = [
        ("tp.optimize", lambda m: optimize(m)),
        ("TetGen -O (-rYYAq100O9/7o/140)", lambda m: optimize(m, "tetgen")),
        ("MMG optim nosurf", lambda m: _mmg(m, optim=1, nosurf=1)),
        (f"MMG remesh hausd={1e-3 * diag:.3g}", lambda m: _mmg(m, hausd=1e-3 * diag)),
    ]
    for name, fn in peers:
        t0 = time.perf_counter()
        try:
            out = fn(mesh)
        except Exception as exc:  # a peer failing is a row too
            rows.append({"optimizer": name, "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"})
            continue
        rows.append(_row(name, mesh, out, time.perf_counter() - t0))
        print(rows[-1], flush=True)
    return mesh, rows


def table(model: str, backend: str, mesh: tp.TetMesh, rows: list[dict]) -> str:
    """Markdown rows for one mesh."""
    ref = next((r["seconds"] for r in rows if r["optimizer"] == "tp.optimize" and "seconds" in r), None)
    out = []
    for r in rows:
        head = f"| {model} ({backend}, {mesh.n_tets:,} tets) | {r['optimizer']} |"
        if "error" in r:
            out.append(f"{head} failed: {r['error']} | | | | | | |")
            continue
        ratio = f"{r['seconds'] / ref:.2f}" if ref and r["seconds"] else "–"
        kept = "same triangles" if r["same_triangles"] else ("same vertices" if r["same_vertices"] else "changed")
        out.append(
            f"{head} {r['tets']:,} | {r['min']:.2f} | {r['max']:.2f} | {r['outside']:,} | {kept} | "
            f"{r['seconds']:.2f} | {ratio} |"
        )
    return "\n".join(out)


def main() -> None:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["pm-motor"])
    ap.add_argument("--tets", nargs="+", type=float, default=[2.3e5, 1e6])
    ap.add_argument("--backend", default="gmsh", choices=["gmsh", "tetgen"])
    ap.add_argument("--write", action="store_true", help="write benchmarks/results/optimize-peers.md")
    a = ap.parse_args()
    if _optkernels.ENABLED:  # load (or compile) the kernels before the first timing
        _flips.quality_of(np.eye(4, 3), np.array([[0, 1, 2, 3]]), (15.0, 150.0))
    lines = []
    for model in a.models:
        for n in a.tets:
            mesh, rows = run(model, n, a.backend)
            lines.append(table(model, a.backend, mesh, rows))
            print(lines[-1], flush=True)
    text = (
        "| mesh | optimizer | tets | min dihedral | max dihedral | tets outside 15°–150° | boundary | seconds | "
        "seconds / tp.optimize |\n|---|---|---:|---:|---:|---:|---|---:|---:|\n" + "\n".join(lines) + "\n"
    )
    print(text)
    if a.write:
        cmd = "python benchmarks/optimize_peers.py " + " ".join(
            [f"--models {' '.join(a.models)}", f"--tets {' '.join(f'{n:g}' for n in a.tets)}", f"--backend {a.backend}"]
        )
        head = f"Generated by `{cmd} --write` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}).\n\n"
        RESULTS.write_text(head + text)


if __name__ == "__main__":
    main()
