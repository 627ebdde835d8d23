"""The whole pipeline on every model, written up as a report (what ``tetpipe demo`` runs).

For each model in ``tp.geometry.MODELS``: build the assembly, write its PLC
(``.poly``), check it against the paper's recommendations, run the successive
refinement study (raw mesh, then smaller volume bounds up to a target number of
tets), measure quality, render a cut through the raw and a refined mesh, and
draw the aspect-ratio and dihedral histograms.  Then the meshing time against
the number of tets for all models, the backends cross-checked (when
more than one backend is available) and the
capacitor study (equipotential panels, capacitance).  Everything lands in one
folder: ``report.html`` (self-contained), ``report.md``, ``figures/``,
``poly/``, ``meshes/`` (VTU) and ``summary.json``.

Three sizes: ``"full"`` reaches the paper's ~2 million tets per paper model,
``"quick"`` stops at a few hundred thousand tets in all (about a minute),
``"tiny"`` is for tests (seconds).

>>> from tetpipe.demo import run_demo
>>> result = run_demo("out", size="quick")  # doctest: +SKIP
>>> result.html  # doctest: +SKIP
PosixPath('out/report.html')
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._io import atomic_write
from .errors import OptionError, TetpipeError

__all__ = ["SIZES", "DemoSize", "DemoResult", "run_demo"]

log_ = logging.getLogger(__name__)

#: the paper's order of its models first; the rest after
PAPER_ORDER = ("c-magnet", "turbocompressor", "klein-bottle", "pm-motor", "cube", "capacitor")

#: cut-plane normals that show the most (default: the thinnest bounding-box axis)
CUT_NORMALS: dict[str, tuple[float, float, float]] = {"capacitor": (0.0, 1.0, 0.0), "cube": (1.0, 1.0, 1.0)}


@dataclass(frozen=True)
class DemoSize:
    """How far a demo run goes.

    Parameters
    ----------
    levels : int
        Refinement levels per model, the raw mesh included.
    target_tets : int
        Tets at the finest level of a paper model (its own count when the paper gives one, if `paper_targets`).
    other_target : int
        Finest level of the other models (cube, capacitor).
    paper_targets : bool
        Aim at the paper's own finest count per model (1.77-2.75 M tets).
    capacitor_targets : tuple of int
        Tet counts of the capacitor study's levels.
    picture_tets : int
        The refined picture shows the level closest to this many tets.
    fine_vtu_max_tets : int
        Finest meshes up to this size are written as VTU too.
    window : (2,) int
        Pixels of the cut pictures.
    timeout : float
        Seconds before one TetGen run is killed (that model is then reported as failed).
    """

    levels: int
    target_tets: int
    other_target: int
    paper_targets: bool
    capacitor_targets: tuple[int, ...]
    picture_tets: int
    fine_vtu_max_tets: int
    window: tuple[int, int] = (900, 680)
    timeout: float = 900.0
    hausdorff_samples: int = 200_000
    crosscheck_max_tets: int = 10**9
    crosscheck_backends: tuple[str, ...] | None = None  #: None: every available backend
    optimize_max_tets: int = 10**9  #: ``tp.optimize`` the finest mesh of a model up to this size
    adapt_tets: int = 20_000  #: tet budget of the demo's adaptive capacitor runs (0: none)


SIZES: dict[str, DemoSize] = {
    "full": DemoSize(6, 2_000_000, 200_000, True, (148, 3_251, 122_842, 400_000), 60_000, 300_000, adapt_tets=100_000),
    "quick": DemoSize(3, 60_000, 20_000, False, (148, 3_251, 122_842), 250_000, 10**9, timeout=60.0,
                      hausdorff_samples=5_000, crosscheck_max_tets=7_000, optimize_max_tets=100_000),
    "tiny": DemoSize(2, 12_000, 4_000, False, (148, 3_251), 100_000, 10**9, (520, 400), timeout=20.0, hausdorff_samples=2_000,
                    crosscheck_max_tets=7_000, crosscheck_backends=("tetgen", "tetgen-lib"), optimize_max_tets=50_000,
                    adapt_tets=12_000),
}


@dataclass
class ModelResult:
    """What the demo found for one model."""

    name: str
    parts: list[str] = field(default_factory=list)
    plc: dict[str, int] = field(default_factory=dict)
    check: dict[str, Any] = field(default_factory=dict)
    levels: list[dict[str, Any]] = field(default_factory=list)
    paper_table: str = ""
    study_table: str = ""
    files: list[str] = field(default_factory=list)
    out: Path = Path(".")
    seconds: float = 0.0
    error: str | None = None


@dataclass
class DemoResult:
    """The outcome of :func:`run_demo`: paths and the numbers in ``summary.json``."""

    out: Path
    html: Path
    markdown: Path
    summary: Path
    models: list[ModelResult]
    seconds: float
    sections: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every model went through without error."""
        return all(m.error is None for m in self.models)


def _png(path: Path) -> bytes:
    return Path(path).read_bytes()


def _plain(x: Any) -> Any:
    """JSON-friendly copy (numpy scalars to Python, inf/nan to strings)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):
        try:
            x = x.item()
        except (ValueError, TypeError):
            return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def _model_order(names: Sequence[str]) -> list[str]:
    first = [n for n in PAPER_ORDER if n in names]
    return first + sorted(n for n in names if n not in first)


def run_demo(
    out: str | os.PathLike[str] = "out",
    *,
    size: str = "full",
    models: Sequence[str] | None = None,
    backend: str = "tetgen",
    progress: bool | None = None,
    log: Callable[[str], None] | None = None,
    crosscheck: bool = True,
    capacitor: bool = True,
) -> DemoResult:
    """Run the whole pipeline on the models and write the report into `out`.

    Parameters
    ----------
    out : path-like
        Output folder (created).
    size : {"full", "quick", "tiny"}
        See :data:`SIZES`.
    models : sequence of str, optional
        Names in ``tp.geometry.MODELS``; default all of them.
    backend : str
        The meshing backend of the studies.
    progress : bool, optional
        Progress bars (default: when stderr is a terminal).
    log : callable, optional
        Called with one line of text per step (the CLI prints them); the
        library itself never prints.
    crosscheck, capacitor : bool
        Include those sections (when their functions exist).

    Returns
    -------
    DemoResult

    Raises
    ------
    OptionError
        Unknown size or model name.
    """
    from . import geometry

    if size not in SIZES:
        raise OptionError(f"unknown demo size {size!r}; choose one of {', '.join(SIZES)}")
    cfg = SIZES[size]
    names = _model_order(list(geometry.MODELS)) if models is None else list(models)
    unknown = [n for n in names if n not in geometry.MODELS]
    if unknown:
        raise OptionError(f"unknown model {unknown[0]!r}; known models: {', '.join(sorted(geometry.MODELS))}")
    say = log or (lambda s: log_.info(s))
    out = Path(out)
    for sub in ("figures", "poly", "meshes"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    from .report import Document

    doc = Document("tetpipe demo: the paper's pipeline, reproduced")
    results: list[ModelResult] = []
    studies: dict[str, Any] = {}
    for name in names:
        say(f"model {name}")
        res = ModelResult(name, out=out)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                # to_plc and tetrahedralize warn about what check() finds: the report shows it once
                warnings.simplefilter("always")
                study = _run_model(name, cfg, out, res, backend, progress, say)
            res.check["python_warnings"] = sorted({str(w.message).splitlines()[0] for w in caught})
            studies[name] = study
        except (TetpipeError, MemoryError, OSError, ValueError, RuntimeError) as exc:
            res.error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            res.check.setdefault("traceback", traceback.format_exc(limit=4))
            say(f"  {name} failed: {res.error}")
        res.seconds = time.perf_counter() - t0
        results.append(res)

    sections: dict[str, Any] = {}
    _intro(doc, cfg, size, names, backend, results)
    _models_section(doc, results, out)
    if studies:
        _time_section(doc, studies, out, say)
    _optimize_section(doc, results)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # the models' findings again: already in the report
        if crosscheck:
            sections["crosscheck"] = _crosscheck_section(doc, [r for r in results if r.error is None], cfg, say)
        if capacitor and "capacitor" in geometry.MODELS:
            sections["capacitor"] = _capacitor_section(doc, cfg, out, progress, say)
            if cfg.adapt_tets:
                sections["capacitor_adapt"] = _adapt_section(doc, cfg, out, say)
    sections["python_warnings"] = sorted({str(w.message).splitlines()[0] for w in caught})
    seconds = time.perf_counter() - t_start
    doc.heading("This run")
    doc.paragraph(
        f"Size `{size}`, backend `{backend}`, {seconds:.1f} s in all on {platform.machine()} "
        f"({os.cpu_count()} CPUs), Python {platform.python_version()}. Files beside this report: "
        "`report.md`, `figures/*.png`, `poly/*.poly` (the PLCs), `meshes/*.vtu` (open them in ParaView), "
        "`summary.json` (every number above)."
    )
    html_path, md_path = doc.write(out)
    summary = {
        "size": size,
        "backend": backend,
        "seconds": seconds,
        "models": [_plain(r.__dict__) for r in results],
        "sections": _plain(sections),
        "figures": [f.name for f in doc.figures],
    }
    summary_path = out / "summary.json"
    with atomic_write(summary_path, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1)
    say(f"wrote {html_path} ({len(doc.figures)} figures) in {seconds:.1f} s")
    return DemoResult(out, html_path, md_path, summary_path, results, seconds, sections)


# ---------------------------------------------------------------------------- one model
def _run_model(
    name: str, cfg: DemoSize, out: Path, res: ModelResult, backend: str, progress: bool | None, say: Callable[[str], None]
) -> Any:
    from . import geometry, plot, poly, quality, recommendations, render
    from .backends import tetrahedralize
    from .study import PAPER, PAPER_DIHEDRAL, refine_study

    t0 = time.perf_counter()
    asm = geometry.MODELS[name]()
    plc = asm.to_plc()
    res.parts = [p.name for p in asm.parts] + (["air"] if getattr(asm, "air", None) is not None else [])
    res.plc = {"points": plc.n_points, "facets": plc.n_facets, "polygons": plc.n_polygons, "regions": len(plc.regions)}
    res.check["seconds_build"] = time.perf_counter() - t0
    poly_path = out / "poly" / f"{name}.poly"
    poly.write_poly(plc, poly_path)
    res.files.append(str(poly_path.relative_to(out)))

    t0 = time.perf_counter()
    rep = recommendations.check(plc)
    res.check.update(
        seconds=time.perf_counter() - t0,
        errors=len(rep.errors),
        warnings=len(rep.warnings),
        findings=[str(f) for f in rep.findings],
    )
    say(f"  check: {len(rep.errors)} errors, {len(rep.warnings)} warnings")
    if rep.errors:
        rep.raise_for_errors()

    if name in PAPER and cfg.paper_targets:
        target = int(PAPER[name]["fine_tets"])
    elif name in PAPER or name not in ("cube", "capacitor"):
        target = cfg.target_tets
    else:
        target = cfg.other_target
    say(f"  refinement study: {cfg.levels} levels up to ~{target:,} tets")
    bounds = _calibrated_bounds(plc, cfg.levels, target, backend, cfg.timeout)
    study = refine_study(plc, backend=backend, max_volumes=bounds, progress=progress, timeout=cfg.timeout)
    study.name = name
    res.levels = study.rows()
    res.study_table = study.to_markdown()
    res.paper_table = study.paper_table() if name in PAPER else ""
    raw_mesh = study.raw_quality.mesh
    fine_mesh = study.fine_quality.mesh
    say(f"  raw {raw_mesh.n_tets:,} tets, finest {fine_mesh.n_tets:,} tets")

    raw_vtu = out / "meshes" / f"{name}-raw.vtu"
    raw_mesh.save(raw_vtu)
    res.files.append(str(raw_vtu.relative_to(out)))
    if fine_mesh.n_tets <= cfg.fine_vtu_max_tets and len(study.levels) > 1:
        fine_vtu = out / "meshes" / f"{name}-fine.vtu"
        fine_mesh.save(fine_vtu)
        res.files.append(str(fine_vtu.relative_to(out)))

    # figures
    fig = out / "figures"
    labels = {p.region_attribute: p.name for p in asm.parts if not p.hole}
    if getattr(asm, "air", None) is not None:
        labels[asm.air.attribute] = "air"
    normal = CUT_NORMALS.get(name)
    say("  pictures")
    render.render_cut(raw_mesh, fig / f"{name}-raw-cut.png", normal=normal, labels=labels,
                      title=f"{name}: raw mesh, {raw_mesh.n_tets:,} tets", window_size=cfg.window)
    # the refined picture: the finest mesh, or (above `picture_tets`: a grey blur) the level nearest that size
    if len(study.levels) > 1:
        if fine_mesh.n_tets <= cfg.picture_tets:
            pic = fine_mesh
        else:
            lv = min(study.levels[1:], key=lambda lv: abs(math.log(lv.n_tets / cfg.picture_tets)))
            pic = tetrahedralize(plc, backend=backend, **{**study.options, "max_volume": lv.max_volume})
        render.render_cut(pic, fig / f"{name}-refined-cut.png", normal=normal, labels=labels,
                          title=f"{name}: refined, {pic.n_tets:,} tets", window_size=cfg.window,
                          show_edges=pic.n_tets <= 400_000)
        del pic
    raw_q = quality.measure(raw_mesh, dihedrals=True)
    fine_q = quality.measure(fine_mesh, dihedrals=True)
    plot.aspect_histograms(raw_q, fine_q, fig / f"{name}-aspect.png",
                           title=f"{name}: aspect ratio, raw ({raw_mesh.n_tets:,} tets) vs finest ({fine_mesh.n_tets:,})")
    plot.dihedral_histograms({f"raw, {raw_mesh.n_tets:,} tets": raw_q, f"finest, {fine_mesh.n_tets:,} tets": fine_q},
                             fig / f"{name}-dihedral.png", title=f"{name}: dihedral angles", reference=PAPER_DIHEDRAL)
    res.check["quality_raw"] = raw_q.summary()
    res.check["quality_fine"] = fine_q.summary()
    res.check["optimize"] = _optimize_finest(fine_mesh, cfg, say)
    study.fine_quality = study.raw_quality = None  # the meshes go; the numbers stay
    return study


def _optimize_finest(mesh: Any, cfg: DemoSize, say: Callable[[str], None]) -> dict[str, Any]:
    """``tp.optimize`` (the default, 15 / 150 degrees) on a model's finest mesh: quality before and after."""
    from .optimization import optimize
    from .quality import measure

    row: dict[str, Any] = {"tets_before": mesh.n_tets}
    if mesh.n_tets > cfg.optimize_max_tets:
        row["skipped"] = f"above {cfg.optimize_max_tets:,} tets"
        return row
    before = measure(mesh).summary()
    t0 = time.perf_counter()
    opt = optimize(mesh)
    row["seconds"] = time.perf_counter() - t0
    after = measure(opt).summary()
    step = opt.info["optimize"][-1]
    row.update(
        tets_after=opt.n_tets,
        dihedral_before=[before["min_dihedral"], before["max_dihedral"]],
        dihedral_after=[after["min_dihedral"], after["max_dihedral"]],
        outside_before=step.get("outside_before"),
        outside_after=step.get("left"),
        forced=step.get("forced"),
        all_corners_on_boundary=step.get("left_all_corners_on_boundary"),
        same_triangles=opt.info["boundary"]["same_triangles"],
    )
    say(f"  optimize: {row['dihedral_before'][0]:.2f}/{row['dihedral_before'][1]:.2f} -> "
        f"{row['dihedral_after'][0]:.2f}/{row['dihedral_after'][1]:.2f} degrees in {row['seconds']:.2f} s")
    return row


def _optimize_section(doc: Any, results: list[ModelResult]) -> None:
    rows = []
    total = 0.0
    for r in results:
        o = r.check.get("optimize") if r.error is None else None
        if not o:
            continue
        if "skipped" in o:
            rows.append([r.name, f"{o['tets_before']:,}", "–", "–", "–", "–", f"not run ({o['skipped']})"])
            continue
        total += o["seconds"]
        b, a = o["dihedral_before"], o["dihedral_after"]
        note = "same boundary triangles" if o["same_triangles"] else "same boundary surface"
        if o["outside_after"]:
            note += (f"; of those left, {o['all_corners_on_boundary']:,} have all four corners on the boundary, "
                     f"{o['forced']:,} lie in a boundary wedge below 15°")
        rows.append([r.name, f"{o['tets_before']:,} → {o['tets_after']:,}", f"{b[0]:.2f} / {b[1]:.2f}",
                     f"{a[0]:.2f} / {a[1]:.2f}", f"{o['outside_before']:,} → {o['outside_after']:,}",
                     f"{o['seconds']:.2f}", note])
    if not rows:
        return
    doc.heading("Optimization of the finest meshes")
    doc.paragraph(
        "`tp.optimize(mesh)` (flips, edge removal, vertex insertion and smoothing toward 15° / 150°, the "
        "boundary and interface triangles kept as they are) on each model's finest mesh; "
        f"{total:.1f} s in all on this machine."
    )
    doc.table(["model", "tets", "min / max dihedral before", "after", "tets outside 15°–150°", "seconds", "note"], rows)


def _calibrated_bounds(plc: Any, levels: int, target: int, backend: str, timeout: float) -> list[float]:
    """Volume bounds for levels 1..levels-1 whose tet counts grow geometrically from the raw mesh to `target`.

    One probe mesh measures TetGen's fill factor (mean tet volume / bound,
    about 0.15-0.2 once the bound dominates), so the finest level lands near
    `target` instead of several times past it.
    """
    from .backends import tetrahedralize
    from .study import refine_study

    if levels < 2:
        return []
    q = refine_study.__kwdefaults__ or {}
    opts = {"radius_edge": q.get("radius_edge", 1.414), "min_dihedral": q.get("min_dihedral"), "timeout": timeout}
    raw = tetrahedralize(plc, backend=backend, **opts)
    volume, n_raw = raw.volume(), raw.n_tets
    target = max(int(target), int(1.5 * n_raw))
    wants = [n_raw * (target / n_raw) ** (i / (levels - 1)) for i in range(1, levels)]
    probe_bound = volume / wants[0]
    probe = tetrahedralize(plc, backend=backend, max_volume=probe_bound, **opts)
    fill = (volume / probe.n_tets) / probe_bound
    return [volume / (w * fill) for w in wants]


# ---------------------------------------------------------------------------- sections
def _intro(doc: Any, cfg: DemoSize, size: str, names: list[str], backend: str, results: list[ModelResult]) -> None:
    doc.paragraph(
        "tetpipe builds each solid, writes its TetGen PLC, checks it against the paper's construction "
        "recommendations, meshes it with TetGen (raw, then successively refined), measures the quality of "
        "every tet, solves Laplace's equation on the paper's capacitor and compares the figures with "
        "Neves et al. (2018), whose Blender + TetGen pipeline this reproduces. Paper times are from one "
        "1.87 GHz core with TetGen 1.4; ours from this machine."
    )
    rows = []
    for r in results:
        fine = r.levels[-1] if r.levels else {}
        status = "ok" if r.error is None else f"failed: {r.error[:140]}{'…' if len(r.error) > 140 else ''}"
        rows.append([
            r.name, ", ".join(r.parts) or "–",
            f"{r.plc.get('points', 0):,} / {r.plc.get('facets', 0):,}" if r.plc else "–",
            f"{r.check.get('errors', '–')} / {r.check.get('warnings', '–')}",
            f"{r.levels[0]['n_tets']:,}" if r.levels else "–",
            f"{fine.get('n_tets', 0):,}" if fine else "–",
            f"{r.seconds:.1f}", status,
        ])
    doc.heading("Summary")
    doc.table(["model", "parts", "PLC points / facets", "check errors / warnings", "raw tets", "finest tets",
               "seconds", "status"], rows)
    if not cfg.paper_targets:
        doc.paragraph(
            f"This is the `{size}` run: the finest levels stop near {cfg.target_tets:,} tets (or 1.5 x the raw mesh), "
            "far below the paper's 1.8-2.75 million, so the paper's finest-mesh times are not comparable here; "
            "`tetpipe demo` without `--quick` goes to the paper's counts.", kind="note")
    from . import geometry

    absent = [n for n in PAPER_ORDER if n not in geometry.MODELS]
    unchosen = [n for n in geometry.MODELS if n not in names]
    if absent:
        doc.paragraph(f"Not in `tp.geometry.MODELS` yet, so not in this run: {', '.join(absent)}.", kind="note")
    if unchosen:
        doc.paragraph(f"Left out of this run (`--models`): {', '.join(unchosen)}.", kind="note")


def _models_section(doc: Any, results: list[ModelResult], out: Path) -> None:
    from .report import Figure

    fig = out / "figures"
    for r in results:
        doc.heading(f"Model: {r.name}")
        if r.parts:
            doc.paragraph(f"Parts: {', '.join(r.parts)}. PLC: {r.plc.get('points', 0):,} points, "
                          f"{r.plc.get('facets', 0):,} facets, {r.plc.get('regions', 0)} regions "
                          f"(`poly/{r.name}.poly`).")
        if r.error:
            doc.paragraph(f"This model failed: {r.error}", kind="err")
            continue
        chk = r.check
        text = f"Recommendations check ({chk.get('seconds', 0):.2f} s): {chk.get('errors', 0)} errors, {chk.get('warnings', 0)} warnings."
        doc.paragraph(text)
        if chk.get("findings"):
            doc.bullets([f[:300] for f in chk["findings"][:8]])
        if r.paper_table:
            doc.markdown_table(r.paper_table, caption=f"{r.name}: the paper's figures beside ours")
        doc.markdown_table(r.study_table, caption=f"{r.name}: successive refinement (TetGen -q1.414, volume bound lowered per level)")
        cuts = [Figure(_png(fig / f"{r.name}-{k}-cut.png"), f"figures/{r.name}-{k}-cut.png",
                       f"{r.name} {k} mesh cut", f"{r.name}, {k} mesh: tets on one side of a plane through the centre, coloured by region")
                for k in ("raw", "refined") if (fig / f"{r.name}-{k}-cut.png").exists()]
        if cuts:
            doc.figure(cuts)
        doc.figure(Figure(_png(fig / f"{r.name}-aspect.png"), f"figures/{r.name}-aspect.png", f"{r.name} aspect ratio histograms",
                          "Aspect ratio (circumradius / 3 inradius; 1 = regular tet), raw vs finest mesh (the paper's Figs. 24-27)."))
        doc.figure(Figure(_png(fig / f"{r.name}-dihedral.png"), f"figures/{r.name}-dihedral.png", f"{r.name} dihedral histograms",
                          "Dihedral angles in TetGen's -V bins; the paper's extremes 5.9° and 166.7° dashed (its Fig. 28)."))


def _time_section(doc: Any, studies: dict[str, Any], out: Path, say: Callable[[str], None]) -> None:
    from . import plot
    from .report import Figure
    from .study import PAPER

    series = {n: ([lv.n_tets for lv in s.levels], [lv.seconds_total for lv in s.levels])
              for n, s in studies.items() if len(s.levels) >= 2}
    doc.heading("Meshing time against number of tets")
    if not series:
        doc.paragraph("Too few levels for a time curve.", kind="note")
        return
    ref = {f"paper: {n}": (p["fine_tets"], p["fine_seconds"]) for n, p in PAPER.items() if n in studies}
    path = out / "figures" / "meshing-time.png"
    plot.meshing_time(series, path, title="Meshing time vs number of tets (the paper's Fig. 23)",
                      reference=ref, time_label="tetpipe end-to-end time")
    doc.figure(Figure(_png(path), "figures/meshing-time.png", "meshing time against tets",
                      "End to end (PLC written, TetGen run, mesh read back) on this machine; stars: the paper's finest meshes on one 1.87 GHz core."))
    rows = []
    for n, s in studies.items():
        a, b = s.power_law()
        rows.append([n, f"{s.finest.n_tets:,}", f"{s.finest.seconds_total:.2f}", f"{s.finest.seconds_backend:.2f}",
                     f"{1e6 * s.finest.seconds_total / max(s.finest.n_tets, 1):.1f}", "–" if math.isnan(b) else f"{b:.2f}"])
    doc.table(["model", "finest tets", "end-to-end s", "TetGen s", "µs per tet", "fitted exponent b (t = a n^b)"], rows)


def _crosscheck_section(doc: Any, results: list[ModelResult], cfg: DemoSize, say: Callable[[str], None]) -> dict[str, Any]:
    from .backends import available

    doc.heading("Backends cross-checked")
    backends = available()
    if cfg.crosscheck_backends is not None:
        backends = [b for b in backends if b in cfg.crosscheck_backends]
    from .compare import crosscheck as fn

    if len(backends) < 2:
        doc.paragraph(f"Only {', '.join(backends) or 'no backend'} is available here: nothing to cross-check.", kind="note")
        return {"skipped": "fewer than two backends", "backends": backends}
    from . import poly

    out: dict[str, Any] = {"backends": backends, "models": {}}
    doc.paragraph(
        f"Each model's raw mesh (TetGen -q1.414, no volume bound) made by every backend available here "
        f"({', '.join(backends)}) and compared with the exact input: volume per region, boundary area per "
        "marker, the Hausdorff distance between the mesh boundary and the input surface, quality."
    )
    big = [r.name for r in results if r.levels and r.levels[0]["n_tets"] > cfg.crosscheck_max_tets]
    if big:
        doc.paragraph(f"Left out at this size (raw mesh above {cfg.crosscheck_max_tets:,} tets; fTetWild takes "
                      f"minutes on them): {', '.join(big)}. The full demo cross-checks every model.", kind="note")
    for r in results:
        if r.name in big:
            out["models"][r.name] = {"skipped": f"raw mesh above {cfg.crosscheck_max_tets:,} tets"}
            continue
        say(f"crosscheck {r.name}")
        t0 = time.perf_counter()
        try:
            plc = poly.read_poly(r.out / "poly" / f"{r.name}.poly")
            q = {"radius_edge": 1.414}  # the tetgen family only: fTetWild has no such bound
            cc = fn(plc, backends=backends, timeout=cfg.timeout, keep_meshes=False,
                    hausdorff_samples=cfg.hausdorff_samples,
                    backend_options={b: q for b in backends if b.startswith("tetgen")})
        except TetpipeError as exc:
            doc.paragraph(f"{r.name}: {str(exc).splitlines()[0]}", kind="err")
            out["models"][r.name] = {"error": str(exc)}
            continue
        verdict = "all backends pass" if getattr(cc, "passed", False) else "not all backends pass"
        doc.heading(f"{r.name}: {verdict}", 3)
        doc.code(str(cc))
        data = cc.to_dict() if hasattr(cc, "to_dict") else {"text": str(cc)}
        data["seconds"] = time.perf_counter() - t0
        out["models"][r.name] = data
    return out


def _capacitor_section(doc: Any, cfg: DemoSize, out: Path, progress: bool | None, say: Callable[[str], None]) -> dict[str, Any]:
    from . import study as study_mod
    from .report import Figure

    doc.heading("The capacitor: Laplace's equation (the paper's Figs. 29-31)")
    fn = getattr(study_mod, "capacitor_study", None)
    if fn is None:
        doc.paragraph("`tetpipe.study.capacitor_study` is not part of this build yet.", kind="note")
        return {"skipped": "no capacitor_study"}
    say(f"capacitor study: {', '.join(f'{t:,}' for t in cfg.capacitor_targets)} tets")
    t0 = time.perf_counter()
    try:
        cs = fn(targets=cfg.capacitor_targets, progress=progress)
    except TetpipeError as exc:
        doc.paragraph(f"The capacitor study failed: {str(exc).splitlines()[0]}", kind="err")
        return {"error": str(exc)}
    seconds = time.perf_counter() - t0
    doc.paragraph(
        "Upper plate 3,500 V, lower plate 0 V, air around them (eps0 in F/cm, lengths in cm); the potential on "
        "the plane x = 0.011 cm, 0.001 cm beyond the plates' end, at the paper's three refinements. "
        "The paper shows pictures only; the counts of tets crossing or touching the plane are its 48 / 275 / 4,891."
    )
    doc.markdown_table(cs.to_markdown(), caption="Capacitor: our meshes beside the paper's (in brackets)")
    path = out / "figures" / "capacitor-sections.png"
    if hasattr(cs, "plot"):
        cs.plot(path)
        doc.figure(Figure(_png(path), "figures/capacitor-sections.png", "capacitor equipotentials",
                          "Equipotential lines on x = 0.011 cm, one panel per mesh, one colour scale 0-3,500 V (the paper's Fig. 31)."))
    return {"seconds": seconds, "rows": cs.rows() if hasattr(cs, "rows") else []}


def _adapt_section(doc: Any, cfg: DemoSize, out: Path, say: Callable[[str], None]) -> dict[str, Any]:
    from .convergence import REFERENCE_PF, capacitor_convergence
    from .report import Figure

    doc.heading("The capacitor, adaptive: solve, estimate, mark, refine (issue 21)", level=3)
    say(f"adaptive capacitor: P1 up to {cfg.adapt_tets:,} tets, P2 up to {cfg.adapt_tets // 2:,}")
    t0 = time.perf_counter()
    uni = tuple(t for t in (3_000, 12_000, 48_000) if t <= cfg.adapt_tets) or (3_000,)
    try:
        # P2 to half the budget: its solves cost most of the section's time
        cc = capacitor_convergence(uniform_p1=uni, uniform_p2=uni[:1], adaptive_p1=cfg.adapt_tets,
                                   adaptive_p2=cfg.adapt_tets // 2)
    except TetpipeError as exc:
        doc.paragraph(f"The adaptive capacitor failed: {str(exc).splitlines()[0]}", kind="err")
        return {"error": str(exc)}
    seconds = time.perf_counter() - t0
    doc.paragraph(
        f"`tp.fem.adapt`: Zienkiewicz-Zhu gradient recovery per tet, Dörfler marking (theta 0.4), the marked tets "
        f"refined to 1/8 (P1) or 1/4 (P2) of their volume by TetGen (`tp.refine`), here up to {cfg.adapt_tets:,} "
        f"tets (P2: {cfg.adapt_tets // 2:,}); uniform meshes beside them. Error against {REFERENCE_PF} pF (NGSolve, adaptive P3); the goals (0.1 % with P2 at 200,000 "
        "tets, 0.5 % with P1 at 1.5 M) run in `benchmarks/adapt_capacitor.py`."
    )
    doc.markdown_table(cc.to_markdown(), caption="Capacitor: uniform and adaptive P1/P2")
    figs = []
    for stem, draw, alt, caption in (
        ("capacitor-convergence", cc.plot, "capacitance against tets",
         "Capacitance and its error against tets, log-log: uniform P1/P2 (dashed), adaptive P1/P2, the reference."),
        ("capacitor-adapted-sections", cc.sections, "equipotentials, uniform and adapted",
         "The paper's Fig. 31 view (x = 0.011 cm, 0-3,500 V) on the finest uniform P1 mesh and on the adapted meshes."),
        ("capacitor-adapted-cut", cc.mesh_cut, "adapted mesh cut",
         "The adapted mesh cut by y = 0, cells coloured by tet size: refined at the plates' edges."),
    ):
        path = out / "figures" / f"{stem}.png"
        draw(path)
        figs.append(Figure(_png(path), f"figures/{stem}.png", alt, caption))
    doc.figure(figs)
    return {"seconds": seconds, "series": cc.series, "stopped": cc.stopped}
