"""Studies: successive refinement (the paper's Figs. 23-28) and the capacitor (Figs. 29-31).

`refine_study` starts from the raw mesh (quality bound, no volume bound) and
lowers the maximum tetrahedron volume step by step, re-meshing the PLC each time,
up to a target number of tets (the paper's finest levels are 1.8-2.75 million).
Each level records counts, TetGen's own seconds, tetpipe's end-to-end seconds,
the backend's peak memory and the quality summary.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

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
        return [lv.row() for lv in self.levels]

    @property
    def finest(self) -> StudyLevel:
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


def _progress(total: int, enabled: bool | None, desc: str) -> Any:
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the viz extra
        return None
    return tqdm(total=total, desc=desc, unit="level", leave=False)


def refine_study(
    model_or_plc: Any,
    levels: int = 6,
    backend: str = "tetgen",
    max_volumes: Sequence[float] | None = None,
    *,
    target_tets: int = 2_000_000,
    radius_edge: float | None = 1.414,
    min_dihedral: float | None = None,
    keep_meshes: bool = False,
    progress: bool | None = None,
    callback: Callable[[StudyLevel], None] | None = None,
    params: dict[str, Any] | None = None,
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
        Quality bounds applied at every level (TetGen ``-q``).
    keep_meshes : bool
        Keep every level's TetMesh in ``RefineStudy.meshes`` (memory!).
    progress : bool, optional
        Show a progress bar (default: when stderr is a terminal).
    **options
        Passed to :func:`tetpipe.tetrahedralize`.
    """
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
    bar = _progress(len(bounds), progress, f"refine {name}")
    total_volume = None
    n_raw = None
    for i, bound in enumerate(bounds):
        if i > 0 and bound is None:
            # geometric growth of the tet count from the raw mesh to the target
            assert n_raw is not None and total_volume is not None
            want = n_raw * (target_tets / n_raw) ** (i / (len(bounds) - 1))
            prev = study.levels[-1]
            fill = (total_volume / prev.n_tets) / (prev.max_volume if prev.max_volume else total_volume / prev.n_tets)
            bound = total_volume / (want * fill)
        t0 = time.perf_counter()
        mesh = tetrahedralize(plc, backend=backend, max_volume=bound, **opts)
        t_mesh = time.perf_counter() - t0
        t1 = time.perf_counter()
        q = quality.measure(mesh)
        t_q = time.perf_counter() - t1
        if total_volume is None:
            total_volume = mesh.volume()
            n_raw = mesh.n_tets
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
        if i == 0:
            study.raw_quality = q
        study.fine_quality = q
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
