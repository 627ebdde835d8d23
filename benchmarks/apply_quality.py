"""Does recommendations.apply() help TetGen?  Minimum dihedral at the same tet count, before and after.

Usage::

    python benchmarks/apply_quality.py [DIR] [--models a,b] [--files x.obj,y.obj] [--angles remesh|paper]
                                       [--hausdorff REL]

For each of the paper's models (``tetpipe.geometry.MODELS``) and each closed, valid surface
of DIR (default ``../shared/corpus``): the PLC as built, and ``apply(plc)``; both meshed by
the TetGen program (default quality switches).  The one with fewer tets is then meshed again
with a global volume bound (``max_volume``, three secant steps on log(bound)) until its tet
count is within 10 % of the other's, so that the minimum dihedrals are compared at the same
tet count.  One Markdown row per input: facets and corner-angle range before/after, apply()'s
seconds, the two meshes (tets, min/max dihedral), the difference of the minimum dihedral
(after - before; negative: apply() made it worse).  ``--hausdorff REL`` passes
``hausdorff = REL x diagonal``: curved patches remeshed by mmgs within that distance (edge
flips where mmgs is not installed or a patch fails); then two more columns: the triangle
corners outside [30, 160] before -> after (of the output's triangulation; forced ones counted
by apply()'s log) and apply()'s stated Hausdorff distance / bound and curved-patch line.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

import tetpipe as tp
from tetpipe import recommendations as R
from tetpipe.geometry import MODELS, Assembly, from_surface

ROOT = Path(__file__).resolve().parent.parent
SUFFIXES = (".obj", ".stl", ".ply", ".off")


def _mesh(plc: tp.PLC, max_volume: float | None = None) -> tuple[int, float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = tp.tetrahedralize(plc, backend="tetgen", max_volume=max_volume, timeout=600, check=False)
    q = tp.quality.measure(m)
    return m.n_tets, float(q.min_dihedral.min()), float(q.max_dihedral.max())


def _match(plc: tp.PLC, volume: float, target: int, first: tuple[int, float, float]) -> tuple[int, float, float]:
    """Mesh `plc` with a volume bound until its tet count is within 10 % of `target`."""
    best = first
    a = volume / target
    tried: list[tuple[float, int]] = []
    for _ in range(4):
        got = _mesh(plc, a)
        tried.append((a, got[0]))
        if abs(got[0] - target) < abs(best[0] - target):
            best = got
        if abs(got[0] - target) <= 0.1 * target:
            break
        if len(tried) >= 2 and tried[-1][1] != tried[-2][1]:  # secant on log(bound) vs log(tets)
            (a0, n0), (a1, n1) = tried[-2], tried[-1]
            slope = (np.log(n1) - np.log(n0)) / (np.log(a1) - np.log(a0))
            a = float(np.exp(np.log(a1) + (np.log(target) - np.log(n1)) / slope)) if slope < 0 else a1 * got[0] / target
        else:
            a *= got[0] / target
    return best


def _angles(plc: tp.PLC) -> str:
    ang, _ = R.corner_angles(plc)
    ok = np.isfinite(ang) & (np.abs(ang - 180) > 1e-3)
    bad = ok & ((ang < 30) | (ang > 160))
    return f"{ang[ok].min():.3g}-{ang[ok].max():.4g} ({int(bad.sum())} out)"


def _tri_out(plc: tp.PLC) -> int:
    from tetpipe._surfremesh import corner_angles_of
    from tetpipe._triangulate import triangulate_plc

    a = corner_angles_of(plc.points, triangulate_plc(plc)[0])
    return int(((a < 30) | (a > 160)).sum())


def _curved_cells(plc: tp.PLC, out: tp.PLC, log: R.ApplyLog, h: float) -> list[str]:
    text = str(log)
    moved = text.split("surface moved by at most ")[1].split(";")[0].split()[0]
    rest = [c.strip() for c in text.split("surface moved by at most ")[1].split("\n")[0].split(";")[1:]]
    return [f"{_tri_out(plc)} -> {_tri_out(out)}", f"{moved} / {h:.3g}: " + "; ".join(rest)]


def row(name: str, plc: tp.PLC, angles: str, hausdorff: float = 0.0) -> str:
    t = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            h = hausdorff * float(np.linalg.norm(np.ptp(plc.points, axis=0)))
            out, log = R.apply(plc, return_log=True, angles=angles, hausdorff=h)
    except tp.TetpipeError as exc:
        return f"| {name} | {plc.n_facets} | apply: {type(exc).__name__}: {str(exc).splitlines()[0][:60]} | | | | |"
    dt = time.perf_counter() - t
    volume = abs(log.before.volume)
    cells = [name, f"{plc.n_facets} -> {out.n_facets}", f"{_angles(plc)} -> {_angles(out)}", f"{dt:.1f}"]
    try:
        b, a = _mesh(plc), _mesh(out)
        if b[0] < 0.9 * a[0]:
            b = _match(plc, volume, a[0], b)
        elif a[0] < 0.9 * b[0]:
            a = _match(out, volume, b[0], a)
    except tp.TetpipeError as exc:
        return "| " + " | ".join(cells) + f" | TetGen: {type(exc).__name__}: {str(exc).splitlines()[0][:60]} | | |"
    cells += [f"{b[0]}, [{b[1]:.2f}, {b[2]:.1f}]", f"{a[0]}, [{a[1]:.2f}, {a[2]:.1f}]", f"{a[1] - b[1]:+.2f}"]
    if hausdorff > 0:
        cells += _curved_cells(plc, out, log, h)
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", nargs="?", default=str(ROOT.parent / "shared" / "corpus"))
    ap.add_argument("--models", default=",".join(sorted(MODELS)))
    ap.add_argument("--files", default="", help="only these file names of DIR")
    ap.add_argument("--angles", default="remesh", choices=["remesh", "paper"])
    ap.add_argument("--hausdorff", type=float, default=0.0, help="relative to the bounding-box diagonal")
    args = ap.parse_args()
    extra = " triangle corners out before -> after | Hausdorff stated / bound: curved patches |" if args.hausdorff else ""
    print(
        "| input | facets before -> after | corner angles before -> after | apply s "
        "| before: tets, [min, max] dihedral | after: tets, [min, max] dihedral | min dihedral after - before |" + extra
    )
    print("|---|---|---|---|---|---|---|" + ("---|---|" if args.hausdorff else ""))
    for name in filter(None, args.models.split(",")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plc = MODELS[name]().to_plc()
        print(row(name, plc, args.angles, args.hausdorff), flush=True)
    d = Path(args.dir)
    files = sorted(p for p in d.glob("*") if p.suffix.lower() in SUFFIXES) if d.is_dir() else []
    only = set(filter(None, args.files.split(",")))
    for path in files:
        if only and path.name not in only:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                part = from_surface(path)
                asm = part if isinstance(part, Assembly) else Assembly((part,), name=path.stem)
                plc = asm.to_plc()
        except tp.TetpipeError as exc:
            print(f"| {path.name} | not meshable as is: {type(exc).__name__} | | | | | |", flush=True)
            continue
        print(row(path.name, plc, args.angles, args.hausdorff), flush=True)


if __name__ == "__main__":
    main()
