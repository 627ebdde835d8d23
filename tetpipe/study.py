"""Studies: successive refinement (the paper's Figs. 23-28) and the capacitor (Figs. 29-31).

`refine_study` starts from the raw mesh (quality bound, no volume bound) and
lowers the maximum tetrahedron volume step by step, re-meshing the PLC each time,
up to a target number of tets (the paper's finest levels are 1.8-2.75 million).
Each level records counts, TetGen's own seconds, tetpipe's end-to-end seconds,
the backend's peak memory and the quality summary.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ._progress import progress_bar
from .errors import OptionError
from .poly import PLC

__all__ = ["PAPER", "StudyLevel", "RefineStudy", "refine_study", "resolve_model"]

#: The paper's own figures (Neves et al. 2018, one 1.87 GHz core, TetGen 1.4).
PAPER: dict[str, dict[str, Any]] = {
    "c-magnet": {"raw_points": 951, "raw_tets": 2_698, "fine_points": 307_327, "fine_tets": 1_788_145, "fine_seconds": 39.60},
    "turbocompressor": {
        "raw_points": 13_830,
        "raw_tets": 42_821,
        "raw_seconds": 1.60,
        "fine_points": 349_421,
        "fine_tets": 1_838_948,
        "fine_seconds": 44.60,
    },
    "klein-bottle": {
        "raw_points": 8_420,
        "raw_tets": 25_676,
        "raw_seconds": 1.01,
        "fine_points": 344_534,
        "fine_tets": 1_774_489,
        "fine_seconds": 45.30,
    },
    "pm-motor": {
        "raw_points": 5_584,
        "raw_tets": 16_176,
        "raw_seconds": 0.75,
        "fine_points": 453_806,
        "fine_tets": 2_753_985,
        "fine_seconds": 60.60,
    },
}
PAPER_DIHEDRAL = (5.9, 166.7)
PAPER_FRAC_ASPECT_LE_5 = 0.90


def resolve_model(model_or_plc: Any, **params: Any) -> tuple[str, PLC]:
    """(name, PLC) from a model name in ``tp.geometry.MODELS``, an Assembly or a PLC."""
    if isinstance(model_or_plc, PLC):
        return model_or_plc.name, model_or_plc
    if isinstance(model_or_plc, str):
        from .geometry import MODELS

        if model_or_plc not in MODELS:
            raise OptionError(f"unknown model {model_or_plc!r}; known models: {', '.join(sorted(MODELS))}")
        asm = MODELS[model_or_plc](**params)
        return model_or_plc, asm.to_plc()
    to_plc = getattr(model_or_plc, "to_plc", None)
    if to_plc is None:
        raise OptionError(f"expected a model name, an Assembly or a PLC, got {type(model_or_plc).__name__}")
    return getattr(model_or_plc, "name", "model"), to_plc()


@dataclass
class StudyLevel:
    """One refinement level of a :class:`RefineStudy`."""

    level: int
    max_volume: float | None  #: the bound asked of the backend (None: raw mesh)
    n_points: int
    n_tets: int
    seconds_backend: float  #: the backend's own time (TetGen program wall time)
    seconds_total: float  #: tetpipe end to end: write PLC, mesh, read back, build TetMesh
    seconds_quality: float  #: quality.measure()
    peak_memory_mb: float | None  #: backend's peak resident memory
    summary: dict[str, Any]
    switches: str = ""

    def row(self) -> dict[str, Any]:
        """This level as a flat dict (one table row)."""
        d = {k: getattr(self, k) for k in ("level", "max_volume", "n_points", "n_tets", "seconds_backend",
                                           "seconds_total", "seconds_quality", "peak_memory_mb", "switches")}
        d.update({f"q_{k}": v for k, v in self.summary.items() if k not in ("n_points", "n_tets")})
        return d


@dataclass
class RefineStudy:
    """The result of :func:`refine_study`: levels plus the raw and finest qualities."""

    name: str
    backend: str
    options: dict[str, Any]
    levels: list[StudyLevel] = field(default_factory=list)
    raw_quality: Any = None  #: tetpipe.quality.Quality of the raw mesh
    fine_quality: Any = None  #: ... of the finest mesh
    meshes: list[Any] = field(default_factory=list)  #: kept only with ``keep_meshes=True``

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per level (for tables and CSV)."""
        return [lv.row() for lv in self.levels]

    @property
    def finest(self) -> StudyLevel:
        """The last (finest) level."""
        return self.levels[-1]

    def power_law(self) -> tuple[float, float]:
        """Fit ``seconds_total = a * n_tets ** b`` over the levels; returns (a, b)."""
        import numpy as np

        n = np.array([lv.n_tets for lv in self.levels], float)
        t = np.array([lv.seconds_total for lv in self.levels], float)
        ok = (n > 0) & (t > 0)
        if ok.sum() < 2:
            return float("nan"), float("nan")
        b, log_a = np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)
        return float(math.exp(log_a)), float(b)

    def to_markdown(self) -> str:
        """The levels as a Markdown table."""
        head = "| level | max volume | points | tets | TetGen s | end-to-end s | measure s | peak MB | min dih. | max dih. | AR<=5 |"
        lines = [head, "|" + "---:|" * 11]
        for lv in self.levels:
            s = lv.summary
            mv = "raw" if lv.max_volume is None else f"{lv.max_volume:.3g}"
            mem = "" if lv.peak_memory_mb is None else f"{lv.peak_memory_mb:.0f}"
            lines.append(
                f"| {lv.level} | {mv} | {lv.n_points:,} | {lv.n_tets:,} | {lv.seconds_backend:.2f} | "
                f"{lv.seconds_total:.2f} | {lv.seconds_quality:.2f} | {mem} | {s['min_dihedral']:.1f} | "
                f"{s['max_dihedral']:.1f} | {100 * s['frac_aspect_le_5']:.2f}% |"
            )
        return "\n".join(lines)

    def paper_table(self) -> str:
        """Our raw and finest levels beside the paper's figures (Markdown)."""
        p = PAPER.get(self.name, {})
        raw, fine = self.levels[0], self.levels[-1]

        def f(x: Any, fmt: str = ",") -> str:
            return "–" if x is None else format(x, fmt)

        rows = [
            "| | paper | tetpipe (this machine) |",
            "|---|---:|---:|",
            f"| raw mesh: points / tets | {f(p.get('raw_points'))} / {f(p.get('raw_tets'))} | {raw.n_points:,} / {raw.n_tets:,} |",
            f"| raw mesh: seconds | {f(p.get('raw_seconds'), '.2f')} | {raw.seconds_total:.2f} |",
            f"| finest: points / tets | {f(p.get('fine_points'))} / {f(p.get('fine_tets'))} | {fine.n_points:,} / {fine.n_tets:,} |",
            f"| finest: seconds | {f(p.get('fine_seconds'), '.2f')} | {fine.seconds_total:.2f} (TetGen alone {fine.seconds_backend:.2f}) |",
            f"| finest: dihedral range, degrees | {PAPER_DIHEDRAL[0]} – {PAPER_DIHEDRAL[1]} | "
            f"{fine.summary['min_dihedral']:.1f} – {fine.summary['max_dihedral']:.1f} |",
            f"| finest: tets with aspect ratio <= 5 | > {100 * PAPER_FRAC_ASPECT_LE_5:.0f}% | "
            f"{100 * fine.summary['frac_aspect_le_5']:.2f}% |",
        ]
        return "\n".join(rows)


def _next_bound(levels: list[StudyLevel], total_volume: float | None, target: int, remaining: int) -> float:
    """The next volume bound of a refinement schedule.

    Aims at geometric growth from the last level's count to `target` over the
    `remaining` levels, with the count modelled as ``N(b) = N_q + V / (f b)``:
    ``N_q`` tets from TetGen's quality bound alone (the raw level) plus those the
    volume bound `b` forces, ``f`` being the fraction of the bound a tet fills on
    average, measured on the last bounded level (0.2 assumed before there is one).
    """
    assert total_volume is not None
    prev = levels[-1]
    want = prev.n_tets * (target / prev.n_tets) ** (1.0 / remaining)
    n_q = levels[0].n_tets if levels[0].max_volume is None else 0
    bounded = [lv for lv in levels if lv.max_volume is not None]
    fill = 0.2
    if bounded and bounded[-1].n_tets > n_q:
        fill = total_volume / ((bounded[-1].n_tets - n_q) * bounded[-1].max_volume)
    bound = total_volume / (fill * max(want - n_q, 0.1 * want))
    if bounded:
        bound = min(bound, 0.9 * bounded[-1].max_volume)  # always progress
    return float(bound)


def refine_study(
    model_or_plc: Any,
    levels: int = 6,
    backend: str = "tetgen",
    max_volumes: Sequence[float] | None = None,
    *,
    target_tets: int = 2_000_000,
    radius_edge: float | None = 1.414,
    min_dihedral: float | None = 10.0,
    keep_meshes: bool = False,
    progress: bool | None = None,
    callback: Callable[[StudyLevel], None] | None = None,
    params: dict[str, Any] | None = None,
    executor: Any = None,
    client: Any = None,
    **options: Any,
) -> RefineStudy:
    """Successive refinement: raw mesh, then smaller and smaller volume bounds.

    Parameters
    ----------
    model_or_plc : str, Assembly or PLC
        A name in ``tp.geometry.MODELS`` (built with `params`), an Assembly or a PLC.
    levels : int
        Number of levels including the raw one (ignored when `max_volumes` is given).
    max_volumes : sequence of float, optional
        Explicit bounds for the levels after the raw one.  By default they are
        chosen so the tet counts grow geometrically from the raw mesh to
        `target_tets`, each bound calibrated on the previous level's measured
        mean tet volume (so the finest level lands near `target_tets`).
    radius_edge, min_dihedral
        Quality bounds applied at every level (TetGen ``-q1.414/10`` by default:
        the dihedral bound is what keeps the refined meshes' angles inside the
        paper's 5.9-166.7 degrees; ``-q1.414`` alone reaches about 6 degrees).
    keep_meshes : bool
        Keep every level's TetMesh in ``RefineStudy.meshes`` (memory!).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).
    executor : object with ``run(tasks, progress=, desc=, what=)``, optional
        Run the levels as tasks there (e.g. :class:`tetpipe._dask.DaskExecutor`).
        With explicit `max_volumes` every level runs at once.  Otherwise the raw
        mesh and the first bounded level run first (that bound is exactly the
        serial path's), and the remaining bounds are planned at once from the
        same count model with the fill measured on level 1: the serial path
        re-aims at each level from the counts reached, so the later counts land
        a little differently.  Most of a study's time is its finest level, so a
        study gains little from a cluster by itself; many studies (or a
        :func:`tetpipe.sweep` over models) do.
    client : distributed.Client, str, optional
        Shorthand for ``executor=DaskExecutor(client)`` (a Client, a scheduler
        address, or ``"local"`` for a LocalCluster here).  None: this process,
        serially.
    **options
        Passed to :func:`tetpipe.tetrahedralize`.
    """
    if client is not None or executor is not None:
        return _refine_on(
            executor, client, model_or_plc, levels, backend, max_volumes,
            target_tets=target_tets, radius_edge=radius_edge, min_dihedral=min_dihedral, keep_meshes=keep_meshes,
            progress=progress, callback=callback, params=params, options=options,
        )
    from . import quality
    from .backends import tetrahedralize

    name, plc = resolve_model(model_or_plc, **(params or {}))
    if max_volumes is not None:
        bounds: list[float | None] = [None, *[float(v) for v in max_volumes]]
    else:
        if levels < 1:
            raise OptionError(f"`levels` must be at least 1, got {levels}")
        bounds = [None] * levels
    opts = dict(radius_edge=radius_edge, min_dihedral=min_dihedral, **options)
    study = RefineStudy(name=name, backend=backend, options={k: v for k, v in opts.items() if v is not None})
    bar = progress_bar(len(bounds), progress, f"refine {name}", "level")
    total_volume = None
    for i, bound in enumerate(bounds):
        if i > 0 and bound is None:
            bound = _next_bound(study.levels, total_volume, target_tets, len(bounds) - i)
        t0 = time.perf_counter()
        mesh = tetrahedralize(plc, backend=backend, max_volume=bound, **opts)
        t_mesh = time.perf_counter() - t0
        t1 = time.perf_counter()
        q = quality.measure(mesh)
        t_q = time.perf_counter() - t1
        if total_volume is None:
            total_volume = mesh.volume()
        lv = StudyLevel(
            level=i,
            max_volume=bound,
            n_points=mesh.n_points,
            n_tets=mesh.n_tets,
            seconds_backend=float(mesh.info.get("seconds_backend", t_mesh)),
            seconds_total=t_mesh,
            seconds_quality=t_q,
            peak_memory_mb=mesh.info.get("peak_memory_mb"),
            summary=q.summary(),
            switches=str(mesh.info.get("switches", "")),
        )
        study.levels.append(lv)
        if i == 0 or i == len(bounds) - 1:
            # the raw and finest qualities keep all six dihedral angles (Fig. 28's histograms)
            qd = quality.measure(mesh, dihedrals=True)
            if i == 0:
                study.raw_quality = qd
            study.fine_quality = qd
        if keep_meshes:
            study.meshes.append(mesh)
        if callback is not None:
            callback(lv)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(tets=f"{mesh.n_tets:,}")
        del mesh
    if bar is not None:
        bar.close()
    return study


# ====================================================================== capacitor
EPS0_F_PER_CM = 8.8541878128e-14  #: vacuum permittivity in F/cm (the capacitor is in cm)

#: The paper's three capacitor meshes and the tets crossing/touching x = 0.011 cm.
PAPER_CAPACITOR = [
    {"n_points": 41, "n_tets": 148, "n_section_tets": 48},
    {"n_points": 614, "n_tets": 3_251, "n_section_tets": 275},
    {"n_points": 21_486, "n_tets": 122_842, "n_section_tets": 4_891},
]


def palmer_capacitance(a: float, b: float, d: float, eps: float = EPS0_F_PER_CM) -> float:
    """Palmer (1937) fringing formula for two a x b plates at distance d.

    C = eps a b / d * [1 + d/(pi a) (1 + ln(2 pi a / d))] [1 + d/(pi b) (1 + ln(2 pi b / d))]
    (thin plates in free space).
    """
    fa = 1 + d / (math.pi * a) * (1 + math.log(2 * math.pi * a / d))
    fb = 1 + d / (math.pi * b) * (1 + math.log(2 * math.pi * b / d))
    return eps * a * b / d * fa * fb


def mesh_near(
    plc: PLC, target_tets: int, *, backend: str = "tetgen", tol: float = 0.15, max_tries: int = 8, **options: Any
) -> Any:
    """Mesh `plc` with a volume bound tuned (secant steps on log n vs log bound) to about `target_tets`.

    Returns the mesh closest to the target among those tried.
    """
    from .backends import tetrahedralize

    lo, hi = plc.bounding_box
    box = float((hi - lo).prod())
    bound = box / target_tets
    best = None
    for _ in range(max_tries):
        mesh = tetrahedralize(plc, backend=backend, max_volume=bound, **options)
        err = abs(mesh.n_tets / target_tets - 1)
        if best is None or err < best[0]:
            best = (err, mesh)
        if err <= tol:
            break
        # n ~ bound^-1 away from the boundary-dominated regime
        bound *= (mesh.n_tets / target_tets) ** 1.0
    assert best is not None
    return best[1]


def _coarsest_near(plc: PLC, target: int, backend: str) -> Any:
    """The raw mesh closest to `target` tets among TetGen's unbounded meshes.

    A volume bound on a PLC this coarse makes TetGen split every encroached
    segment first (the capacitor jumps from 66 to ~2,000 tets), so the coarsest
    level picks among the raw mesh (``-p``) and loose radius-edge bounds instead.
    """
    from .backends import tetrahedralize

    candidates = [tetrahedralize(plc, backend=backend, quality=False)]
    for q in (100.0, 8.0, 5.0, 3.0, 2.0):
        candidates.append(tetrahedralize(plc, backend=backend, radius_edge=q))
    return min(candidates, key=lambda m: abs(math.log(m.n_tets / target)))


@dataclass
class CapacitorLevel:
    """One level of the capacitor study: counts, capacitance, timings (and the solution if kept)."""
    n_points: int
    n_tets: int
    n_section_tets: int  #: tets crossing or touching the section plane
    capacitance: float  #: F (eps0 in F/cm, lengths in cm)
    energy: float
    seconds_mesh: float
    seconds_solve: float
    iterations: int | None
    paper: dict[str, int] | None = None
    solution: Any = field(default=None, repr=False)


@dataclass
class CapacitorStudy:
    """The capacitor at several refinements: counts, capacitance, and the section panels."""

    section_x: float
    voltage: float
    palmer: float  #: Palmer's fringing formula for the plates
    levels: list[CapacitorLevel] = field(default_factory=list)

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per level, with the paper's counts and the relative differences."""
        out = []
        c_fine = self.levels[-1].capacitance
        for lv in self.levels:
            out.append(
                {
                    "n_points": lv.n_points,
                    "n_tets": lv.n_tets,
                    "paper_n_tets": None if lv.paper is None else lv.paper["n_tets"],
                    "n_section_tets": lv.n_section_tets,
                    "paper_n_section_tets": None if lv.paper is None else lv.paper["n_section_tets"],
                    "capacitance_pF": lv.capacitance * 1e12,
                    "rel_diff_vs_finest": lv.capacitance / c_fine - 1,
                    "rel_diff_vs_palmer": lv.capacitance / self.palmer - 1,
                    "seconds_mesh": lv.seconds_mesh,
                    "seconds_solve": lv.seconds_solve,
                }
            )
        return out

    def to_markdown(self) -> str:
        """The study as a Markdown table (the paper's Table 2 layout)."""
        head = (
            f"| points | tets (paper) | tets crossing x = {self.section_x:.3g} cm (paper) | C, pF | vs finest | vs Palmer | mesh s | solve s |"
        )
        lines = [head, "|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in self.rows():
            pt = "" if r["paper_n_tets"] is None else f" ({r['paper_n_tets']:,})"
            ps = "" if r["paper_n_section_tets"] is None else f" ({r['paper_n_section_tets']:,})"
            lines.append(
                f"| {r['n_points']:,} | {r['n_tets']:,}{pt} | {r['n_section_tets']:,}{ps} | {r['capacitance_pF']:.5f} | "
                f"{100 * r['rel_diff_vs_finest']:+.3f}% | {100 * r['rel_diff_vs_palmer']:+.2f}% | "
                f"{r['seconds_mesh']:.2f} | {r['seconds_solve']:.2f} |"
            )
        lines.append(f"\nPalmer (1937) fringing formula for these plates: {self.palmer * 1e12:.5f} pF.")
        return "\n".join(lines)

    def plot(self, path: Any, n_panels: int = 3) -> Any:
        """The paper's Fig. 31: equipotentials on the section plane, one panel per level, same 0-V scale."""
        from . import plot

        return plot.capacitor_sections(self, path, n_panels)


def capacitor_study(
    targets: Sequence[int] = (148, 3_251, 122_842, 400_000),
    *,
    voltage: float = 3500.0,
    section_x: float = 0.011,
    order: int = 1,
    backend: str = "tetgen",
    keep_solutions: int = 3,
    rtol: float = 1e-10,
    params: dict[str, Any] | None = None,
    progress: bool | None = None,
    executor: Any = None,
    client: Any = None,
) -> CapacitorStudy:
    """The paper's capacitor study, with numbers.

    Meshes the ``capacitor`` model near each target tet count (the first three
    are the paper's 148 / 3,251 / 122,842; the coarsest uses no quality bound, as
    a raw TetGen mesh, the others TetGen's default ``-q``), solves Laplace's
    equation with the upper plate at `voltage` and the lower at 0 V (P1 or P2),
    counts the tets crossing or touching the plane x = `section_x`, and computes
    the capacitance with eps0 in F/cm.

    With `executor` (see :func:`refine_study`) or `client` (a Dask Client, a
    scheduler address or ``"local"``) each level is one task there: each worker
    builds the capacitor, meshes it near its target and solves; the kept
    solutions travel back with their meshes.

    Returns
    -------
    CapacitorStudy
    """
    if client is not None or executor is not None:
        return _capacitor_on(
            executor, client, targets, voltage=voltage, section_x=section_x, order=order,
            backend=backend, keep_solutions=keep_solutions, rtol=rtol, params=params, progress=progress,
        )
    from . import fem
    from .geometry import MODELS

    p = dict(params or {})
    asm = MODELS["capacitor"](**p)
    plc = asm.to_plc()
    defaults = {"length": 0.020, "width": 0.020, "separation": 0.004}
    defaults.update({k: v for k, v in p.items() if k in defaults})
    study = CapacitorStudy(
        section_x=section_x,
        voltage=voltage,
        palmer=palmer_capacitance(defaults["length"], defaults["width"], defaults["separation"]),
    )
    bar = progress_bar(len(targets), progress, "capacitor", "level")
    for i, target in enumerate(targets):
        t0 = time.perf_counter()
        if i == 0:
            mesh = _coarsest_near(plc, int(target), backend)
        else:
            mesh = mesh_near(plc, int(target), backend=backend)
        t_mesh = time.perf_counter() - t0
        t1 = time.perf_counter()
        sol = fem.solve_laplace(mesh, {1: voltage, 2: 0.0}, permittivity=EPS0_F_PER_CM, order=order, rtol=rtol)
        t_solve = time.perf_counter() - t1
        sec = sol.section((section_x, 0.0, 0.0), (1.0, 0.0, 0.0))
        study.levels.append(
            CapacitorLevel(
                n_points=mesh.n_points,
                n_tets=mesh.n_tets,
                n_section_tets=sec.n_tets,
                capacitance=sol.capacitance(),
                energy=sol.energy(),
                seconds_mesh=t_mesh,
                seconds_solve=t_solve,
                iterations=sol.info.get("iterations"),
                paper=PAPER_CAPACITOR[i] if i < len(PAPER_CAPACITOR) else None,
                solution=sol if i < keep_solutions else None,
            )
        )
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return study


# ====================================================================== studies on an executor
def _executor(executor: Any, client: Any, n_tasks: int) -> Any:
    """A context manager yielding something with ``run(tasks, ...)``: `executor`, or a DaskExecutor on `client`."""
    if executor is not None:
        return contextlib.nullcontext(executor)
    from ._dask import DaskExecutor

    return DaskExecutor(None if client == "local" else client, n_tasks=n_tasks)


def _level_row(plc: PLC, backend: str, bound: float | None, opts: dict[str, Any], keep_mesh: bool,
               keep_quality: bool) -> dict[str, Any]:
    """One refinement level as a task (picklable, top level): mesh, measure; counts and timings."""
    from . import quality
    from .backends import tetrahedralize

    t0 = time.perf_counter()
    mesh = tetrahedralize(plc, backend=backend, max_volume=bound, **opts)
    row: dict[str, Any] = {"seconds_mesh": time.perf_counter() - t0, "n_points": mesh.n_points,
                           "n_tets": mesh.n_tets, "volume": float(mesh.volume()),
                           "seconds_backend": mesh.info.get("seconds_backend"),
                           "peak_memory_mb": mesh.info.get("peak_memory_mb"), "switches": mesh.info.get("switches")}
    t0 = time.perf_counter()
    # a kept Quality carries all six dihedral angles, like the serial study's raw/fine ones
    q = quality.measure(mesh, dihedrals=True) if keep_quality else quality.measure(mesh)
    row["quality"] = q.summary()
    row["seconds_quality"] = time.perf_counter() - t0
    if keep_quality:
        row["quality_object"] = q
    if keep_mesh:
        row["mesh"] = mesh
    return row


def _refine_on(
    executor: Any,
    client: Any,
    model_or_plc: Any,
    levels: int,
    backend: str,
    max_volumes: Sequence[float] | None,
    *,
    target_tets: int,
    radius_edge: float | None,
    min_dihedral: float | None,
    keep_meshes: bool,
    progress: bool | None,
    callback: Callable[[Any], None] | None,
    params: dict[str, Any] | None,
    options: dict[str, Any],
) -> Any:
    """:func:`refine_study` with its levels as tasks on `executor` (or a DaskExecutor on `client`).

    With explicit `max_volumes` every level runs at once.  Otherwise the raw mesh
    and the first bounded level run first (that bound is exactly the serial
    path's), and the remaining bounds are planned at once from the same count
    model (:func:`_next_bound`) with the fill measured on level 1:
    the serial path re-aims at each level from the counts reached, so the later
    counts land a little differently.  Most of a study's time is its finest
    level, so a study gains little from a cluster by itself; many studies (or a
    :func:`sweep` over models) do.  The raw and
    finest Quality objects (with their meshes) come back, as in the serial path.
    """
    name, plc = resolve_model(model_or_plc, **(params or {}))
    opts = dict(radius_edge=radius_edge, min_dihedral=min_dihedral, **options)
    study = RefineStudy(name=name, backend=backend, options={k: v for k, v in opts.items() if v is not None})
    if max_volumes is None and levels < 1:
        raise OptionError(f"`levels` must be at least 1, got {levels}")

    def run(items: list[tuple[int, float | None, bool]], cl: Any) -> list[dict[str, Any]]:
        tasks = [(f"{name}-level{i}", _level_row, (plc, backend, bound, opts, keep_meshes, keep_q))
                 for i, bound, keep_q in items]
        return cl.run(tasks, progress=progress, desc=f"refine {name}", what="level")

    rows: list[tuple[float | None, dict[str, Any]]] = []
    with _executor(executor, client, max(levels, 1 + len(max_volumes or ()))) as cl:
        if max_volumes is not None:
            bounds: list[float | None] = [None, *[float(v) for v in max_volumes]]
            got = run([(i, b, i in (0, len(bounds) - 1)) for i, b in enumerate(bounds)], cl)
            rows = list(zip(bounds, got))
        else:
            # the raw level and the first bounded one run first (the first bound is the serial
            # path's own); the rest are planned with the count model of study._next_bound and
            # the fill measured on level 1, then run at once
            from types import SimpleNamespace

            raw = run([(0, None, True)], cl)[0]
            rows.append((None, raw))
            total = float(raw["volume"])
            done: list[Any] = [SimpleNamespace(n_tets=int(raw["n_tets"]), max_volume=None)]
            if levels >= 2:
                b1 = _next_bound(done, total, target_tets, levels - 1)
                r1 = run([(1, b1, levels == 2)], cl)[0]
                rows.append((b1, r1))
                done.append(SimpleNamespace(n_tets=int(r1["n_tets"]), max_volume=b1))
                n_q = done[0].n_tets
                fill = total / ((done[1].n_tets - n_q) * b1) if done[1].n_tets > n_q else 0.2
                later: list[float] = []
                for i in range(2, levels):
                    b = _next_bound(done, total, target_tets, levels - i)
                    done.append(SimpleNamespace(n_tets=n_q + total / (fill * b), max_volume=b))
                    later.append(b)
                if later:
                    got = run([(i, b, i == levels - 1) for i, b in enumerate(later, start=2)], cl)
                    rows += list(zip(later, got))
    for i, (bound, r) in enumerate(rows):
        lv = StudyLevel(level=i, max_volume=bound, n_points=r["n_points"], n_tets=r["n_tets"],
                        seconds_backend=float(r["seconds_backend"] if r["seconds_backend"] is not None else r["seconds_mesh"]),
                        seconds_total=r["seconds_mesh"], seconds_quality=r["seconds_quality"],
                        peak_memory_mb=r["peak_memory_mb"], summary=r["quality"], switches=str(r["switches"] or ""))
        study.levels.append(lv)
        q = r.get("quality_object")
        if i == 0:
            study.raw_quality = q
        if i == len(rows) - 1:
            study.fine_quality = q
        if keep_meshes:
            study.meshes.append(r.get("mesh"))
        if callback is not None:
            callback(lv)
    return study


def _capacitor_level(p: dict[str, Any], i: int, target: int, voltage: float, section_x: float, order: int,
                     backend: str, rtol: float, keep: bool, paper: dict[str, int] | None) -> Any:
    """One level of :func:`capacitor_study` as a task (the serial loop's body)."""
    from . import fem
    from .geometry import MODELS

    plc = MODELS["capacitor"](**p).to_plc()
    t0 = time.perf_counter()
    mesh = _coarsest_near(plc, int(target), backend) if i == 0 else mesh_near(plc, int(target), backend=backend)
    t_mesh = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = fem.solve_laplace(mesh, {1: voltage, 2: 0.0}, permittivity=EPS0_F_PER_CM, order=order, rtol=rtol)
    t_solve = time.perf_counter() - t1
    sec = sol.section((section_x, 0.0, 0.0), (1.0, 0.0, 0.0))
    return CapacitorLevel(n_points=mesh.n_points, n_tets=mesh.n_tets, n_section_tets=sec.n_tets,
                          capacitance=sol.capacitance(), energy=sol.energy(), seconds_mesh=t_mesh,
                          seconds_solve=t_solve, iterations=sol.info.get("iterations"), paper=paper,
                          solution=sol if keep else None)


def _capacitor_on(
    executor: Any,
    client: Any,
    targets: Sequence[int],
    *,
    voltage: float,
    section_x: float,
    order: int,
    backend: str,
    keep_solutions: int,
    rtol: float,
    params: dict[str, Any] | None,
    progress: bool | None,
) -> Any:
    """:func:`capacitor_study` with one task per level on `executor` (or a DaskExecutor on `client`).

    Each worker builds the capacitor, meshes it near its target and solves; the
    kept solutions (the first `keep_solutions` levels, for the section plot)
    travel back with their meshes.
    """
    p = dict(params or {})
    defaults = {"length": 0.020, "width": 0.020, "separation": 0.004}
    defaults.update({k: v for k, v in p.items() if k in defaults})
    study = CapacitorStudy(section_x=section_x, voltage=voltage,
                           palmer=palmer_capacitance(defaults["length"], defaults["width"], defaults["separation"]))
    tasks = [(f"capacitor-{i}-{int(t)}", _capacitor_level,
              (p, i, int(t), voltage, section_x, order, backend, rtol, i < keep_solutions,
               PAPER_CAPACITOR[i] if i < len(PAPER_CAPACITOR) else None)) for i, t in enumerate(targets)]
    with _executor(executor, client, len(tasks)) as cl:
        study.levels = cl.run(tasks, progress=progress, desc="capacitor", what="capacitor level")
    return study
