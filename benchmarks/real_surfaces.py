"""Real surfaces as a new user meets them (issue 19): one Markdown row per file.

Usage::

    python benchmarks/real_surfaces.py [DIR] [--backends tetgen,tetgen-lib,gmsh] [--gmsh-max-triangles N]
                                       [--gmsh-surface remesh|keep|triangle] [--inexact] [--no-repair]
                                       [--only STEM,STEM]

DIR defaults to ``../shared/corpus`` (from the project root) when it is there.
For every surface file (OBJ, STL, PLY, OFF) in DIR: read it with
:func:`tetpipe.io.read_surface` (merged by position), whether it is
closed, its bodies (connected components), the errors and warnings of
:func:`tetpipe.recommendations.check`, then for every closed and valid one each
backend's default run: tets, relative volume error against the enclosed volume
of the read surface, min/max dihedral angle, seconds.  The exact
self-intersection count is taken on the surface as read, before ``Part``'s
manifold3d constructor (which flips edges of near-degenerate triangles and can
hide intersections: brucewick).  The last column: ``from_surface(...,
repair=True)`` then tetgen, for every open or self-intersecting file
(``--no-repair`` skips it).  ``--inexact`` adds
tetgen with ``exact_boundary=False`` (TetGen's own facet merging, the default
before issue 19) for comparison.  Gmsh keeps the triangles of a curved
scan (one-triangle planar groups, nothing to remesh at the default size) and
takes seconds on every file; ``--gmsh-max-triangles N`` skips files of more
than N triangles (default: none), ``--gmsh-surface`` passes gmsh's
``surface`` option (default: the backend's).  Each backend run is in its own
call with a timeout of 600 s.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import tetpipe as tp
from tetpipe._kernels.predicates import self_intersections
from tetpipe.geometry.surface import defects
from tetpipe.io import read_surface

ROOT = Path(__file__).resolve().parent.parent
SUFFIXES = (".obj", ".stl", ".ply", ".off")


def _bodies(faces: np.ndarray, n: int) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return int(connected_components(g, directed=False)[0])


def _enclosed(points: np.ndarray, faces: np.ndarray) -> float:
    p = points[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def row(
    path: Path,
    backends: list[str],
    gmsh_max: int | None,
    inexact: bool,
    repair: bool = True,
    gmsh_kw: dict | None = None,
) -> str:
    cells = [path.name]
    t0 = time.perf_counter()
    try:
        s = read_surface(path)
    except tp.TetpipeError as exc:
        return f"| {path.name} | no: {str(exc)[:60]} |" + " |" * (6 + len(backends))
    cells.append(f"ok ({len(s.faces)} tris, {time.perf_counter() - t0:.2f} s)")
    found = defects(s.points, s.faces)
    cells.append("yes" if not found else "no: " + ", ".join(f"{n} {k}" for k, n, _ in found))
    cells.append(str(_bodies(s.faces, len(s.points))))
    # exact self-intersection test on the surface as read: Part's manifold3d constructor flips edges
    # of near-degenerate triangles and can hide intersections (brucewick), so this comes first
    hits = self_intersections(s.points, s.faces) if not any(k == "non-manifold" for k, _, _ in found) else []
    cells.append(str(len(hits)))
    # the user's path: from_surface -> Assembly -> to_plc (coplanar triangles merged into polygons)
    try:
        part = tp.geometry.from_surface((s.points, s.faces), name=path.stem)
        plc = tp.Assembly((part,)).to_plc(check=False)
    except tp.TetpipeError:
        plc = tp.PLC.from_triangles(s.points, s.faces, s.markers)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = tp.recommendations.check(plc)
    errs = ", ".join(f"{f.kind} {len(f.ids)}" for f in rep.errors) or "0"
    cells.append(f"{errs} / {len(rep.warnings)}")
    ok = not found and not rep.errors and len(hits) == 0
    vol = _enclosed(s.points, s.faces)
    runs = [(b, dict(gmsh_kw or {}) if b == "gmsh" else {}) for b in backends]
    if inexact:
        runs.append(("tetgen", {"exact_boundary": False}))
    for b, kw in runs:
        if not ok:
            cells.append("-")
            continue
        if b == "gmsh" and gmsh_max is not None and len(s.faces) > gmsh_max:
            cells.append(f"skipped (> {gmsh_max} tris)")
            continue
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = tp.tetrahedralize(plc, backend=b, timeout=600, check=False, **kw)
            q = tp.quality.measure(m)
            err = abs(float(q.volume.sum()) - vol) / abs(vol)
            cells.append(
                f"{m.n_tets} tets, {err:.1e}, [{q.min_dihedral.min():.1f}, {q.max_dihedral.max():.1f}], "
                f"{time.perf_counter() - t:.1f} s"
            )
        except tp.TetpipeError as exc:
            cells.append(f"{type(exc).__name__}: {str(exc).splitlines()[0][:50]}")
    if not (found or len(hits)):
        cells.append("not needed")
    else:
        cells.append(_repair_cell(s, path.stem) if repair else "not run (--no-repair)")
    return "| " + " | ".join(cells) + " |"


def _repair_cell(s, name: str) -> str:
    """from_surface(repair=True) -> Assembly -> tetgen: closed?, Hausdorff both ways, tets, seconds."""
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = tp.geometry.from_surface((s.points, s.faces), name, repair=True)
            asm = got if isinstance(got, tp.Assembly) else tp.Assembly((got,))
            rep = asm.parts[0].info["repair"]
            t_rep = time.perf_counter() - t
            m = tp.tetrahedralize(asm.to_plc(), backend="tetgen", timeout=600)
    except tp.TetpipeError as exc:
        return f"{type(exc).__name__}: {str(exc).splitlines()[0][:90]}"
    d = rep.diagonal
    sw = f", {rep.n_swallowed} swallowed (others {rep.hausdorff_kept / d:.1e})" if rep.n_swallowed else ""
    holes = f" {len(rep.holes_filled)} holes," if rep.holes_filled else ""
    return (
        f"{rep.method}:{holes} closed, bodies {rep.bodies_before}->{rep.bodies_after}, H in->out "
        f"{rep.hausdorff_in_to_out / d:.1e}{sw}, out->in {rep.hausdorff_out_to_in / d:.1e}; {m.n_tets} tets; "
        f"{t_rep:.1f} s + {time.perf_counter() - t - t_rep:.1f} s"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", nargs="?", default=str(ROOT / ".." / "shared" / "corpus"))
    ap.add_argument("--backends", default=",".join(b for b in ("tetgen", "tetgen-lib", "gmsh")))
    ap.add_argument("--gmsh-max-triangles", type=int, default=None, help="skip gmsh on larger files")
    ap.add_argument("--gmsh-surface", choices=("remesh", "keep", "triangle"), help="gmsh's surface option")
    ap.add_argument("--inexact", action="store_true", help="also tetgen with exact_boundary=False")
    ap.add_argument("--no-repair", action="store_true", help="skip the repair column")
    ap.add_argument("--only", metavar="A,B", help="only these file stems")
    args = ap.parse_args(argv)
    folder = Path(args.dir)
    if not folder.is_dir():
        print(f"no folder {folder}: pass a folder of surface files")
        return 1
    have = tp.backends.available()
    backends = [b for b in args.backends.split(",") if b in have]
    head = ["file", "read", "closed", "bodies", "intersecting pairs (exact, as read)", "check errors / warnings"] + [
        f"{b} (tets, volume error, dihedral range, s)" for b in backends
    ]
    if args.inexact:
        head.append("tetgen exact_boundary=False")
    head.append("repair=True -> tetgen (method, closed, bodies, Hausdorff / diagonal, tets, s repair + s mesh)")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    only = set(args.only.split(",")) if args.only else None
    for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in SUFFIXES):
        if only is not None and path.stem not in only:
            continue
        gmsh_kw = {"surface": args.gmsh_surface} if args.gmsh_surface else {}
        print(row(path, backends, args.gmsh_max_triangles, args.inexact, not args.no_repair, gmsh_kw), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
