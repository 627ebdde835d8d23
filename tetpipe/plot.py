"""Figures of mesh quality and meshing time, after the paper's Figs. 23-28.

Every function takes :class:`~tetpipe.quality.Quality` objects (or plain arrays),
writes one PNG atomically (a temporary file renamed into place) and returns its
path. matplotlib is imported inside the functions and driven through its
object-oriented Agg canvas, so ``import tetpipe`` stays light and no global
pyplot state or backend is touched.

- :func:`aspect_histograms`: aspect ratio histograms, raw vs refined (Figs. 24-27).
- :func:`dihedral_histograms`: dihedral angles in TetGen's bins with the
  smallest and largest angle marked (Fig. 28).
- :func:`meshing_time`: meshing time against number of tets on log-log axes,
  with a fitted power law t = a n^b (Fig. 23).
- :func:`section_contours`: a Laplace solution's potential on a plane cut.
- :func:`capacitor_sections`: the capacitor study's sections side by side (Fig. 31).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._io import atomic_path
from ._typing import ArrayLike, FloatArray
from .errors import OptionError, SolverError
from .quality import ASPECT_BINS, DIHEDRAL_BINS, Quality

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .convergence import CapacitorConvergence
    from .fem import LaplaceSolution
    from .study import CapacitorStudy

__all__ = [
    "potential_panels", "mesh_section", "capacitance_convergence",
    "aspect_histograms", "dihedral_histograms", "meshing_time", "fit_power_law", "section_contours", "capacitor_sections",
]

QualityLike = Quality | ArrayLike

_DPI = 120
_BAR = "#4C72B0"
_BAR2 = "#DD8452"


def fit_power_law(n_tets: ArrayLike, seconds: ArrayLike) -> tuple[float, float]:
    """Least-squares fit of ``seconds = a * n_tets**b`` on log-log axes.

    Parameters
    ----------
    n_tets : (k,) float
        Numbers of tets, > 0.
    seconds : (k,) float
        Times, > 0.

    Returns
    -------
    a, b : float
        Prefactor (seconds) and exponent.
    """
    n = np.asarray(n_tets, dtype=np.float64).reshape(-1)
    t = np.asarray(seconds, dtype=np.float64).reshape(-1)
    if n.shape != t.shape:
        raise OptionError(f"`n_tets` and `seconds` must have the same length, got {len(n)} and {len(t)}")
    ok = (n > 0) & (t > 0) & np.isfinite(n) & np.isfinite(t)
    if np.count_nonzero(ok) < 2 or len(np.unique(n[ok])) < 2:
        raise OptionError("a power-law fit needs at least two points with distinct positive tet counts and times")
    b, log_a = np.polyfit(np.log(n[ok]), np.log(t[ok]), 1)
    return float(np.exp(log_a)), float(b)


# ------------------------------------------------------------------ helpers
def _values(q: QualityLike, metric: str) -> FloatArray:
    if isinstance(q, Quality):
        return np.asarray(q.metric(metric))
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.size == 0:
        raise OptionError(f"no {metric} values to plot")
    return a


def _new_figure(ncols: int, width: float = 5.2, height: float = 4.0) -> tuple[Figure, list[Axes]]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), dpi=_DPI, layout="constrained")
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, list(axes)


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)
    return path


def _interval_labels(edges: FloatArray) -> list[str]:
    return [f"\u2265{lo:g}" if np.isinf(hi) else f"{lo:g}-{hi:g}" for lo, hi in zip(edges[:-1], edges[1:])]


def _bin_counts(values: FloatArray, edges: FloatArray) -> np.ndarray:
    from ._kernels.arrays import bin_counts

    return bin_counts(values, edges)


def _category_x(value: float, edges: FloatArray) -> float:
    """Position of `value` on a categorical axis whose bar i spans [i - 0.5, i + 0.5] = [edges[i], edges[i+1]]."""
    i = int(np.clip(np.searchsorted(edges, value, side="right") - 1, 0, len(edges) - 2))
    lo, hi = edges[i], edges[i + 1]
    frac = 0.5 if not np.isfinite(hi) else (value - lo) / (hi - lo)
    return i - 0.5 + float(np.clip(frac, 0.0, 1.0))


def _bars(ax: Axes, counts: np.ndarray, labels: list[str], color: str, total: int, log: bool = False) -> None:
    x = np.arange(len(counts))
    ax.bar(x, counts, width=0.8, color=color, edgecolor="black", linewidth=0.5)
    ax.set_xticks(x, labels, rotation=45, ha="right", rotation_mode="anchor")
    ax.set_xlim(-0.6, len(counts) - 0.4)
    top = max(int(counts.max()), 1)
    if log:  # the tail (the few bad tets) readable next to millions of good ones
        ax.set_yscale("log")
        ax.set_ylim(0.7, top * 4)
    else:
        ax.set_ylim(0, top * 1.15)
    for xi, c in zip(x, counts):
        if c:
            pct = 100 * c / total
            ax.annotate(
                f"{pct:.1f}%" if pct >= 0.05 else "<0.1%",
                (xi, c),
                xytext=(0, 2),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=6.5,
            )
    if not log:
        _count_axis(ax)
    ax.grid(axis="y", alpha=0.3)


def _count_axis(ax: Axes) -> None:
    """Integer ticks with thousands separators (no '1e6' offset text to decode)."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))


# ------------------------------------------------------------------ figures
def aspect_histograms(
    raw: QualityLike,
    refined: QualityLike,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    labels: tuple[str, str] = ("raw mesh", "refined mesh"),
    bins: ArrayLike | None = None,
    log: bool = False,
) -> Path:
    """Aspect ratio histograms of a raw and a refined mesh side by side (Figs. 24-27).

    Parameters
    ----------
    raw, refined : Quality or (m,) float
        The two meshes' quality, or their aspect ratios (circumradius / 3 inradius).
    path : path-like
        The PNG to write.
    title : str, optional
        Figure title, e.g. the model's name.
    labels : (2,) str
        Panel titles; the number of tets is appended.
    bins : (k+1,) float, optional
        Interval edges; default the paper's 1-2, 2-3, ..., 9-10, >=10.
    log : bool
        Logarithmic count axis, so that the tail stays visible.

    Returns
    -------
    Path
        `path`.
    """
    edges = ASPECT_BINS if bins is None else np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise OptionError("`bins` must be at least two strictly increasing edges")
    fig, axes = _new_figure(2)
    for ax, q, label, color, tag in zip(axes, (raw, refined), labels, (_BAR2, _BAR), "ab"):
        a = _values(q, "aspect_ratio")
        counts = _bin_counts(a, edges)
        _bars(ax, counts, _interval_labels(edges), color, len(a), log)
        le5 = np.count_nonzero(a <= 5) / len(a)
        ax.set_title(f"({tag}) {label}: {len(a):,} tets", fontsize=10)
        ax.set_xlabel("aspect ratio interval (circumradius / (3 \u00d7 inradius); 1 = regular)")
        ax.set_ylabel("number of tetrahedra")
        ax.text(
            0.97,
            0.95,
            f"aspect ratio \u2264 5: {100 * le5:.1f}%\nlargest: {np.max(a):.3g}",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=8,
            bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.8},
        )
    fig.suptitle(title or "Aspect ratio histograms: raw vs refined mesh")
    return _save(fig, path)


def dihedral_histograms(
    qualities: QualityLike | Sequence[QualityLike] | Mapping[str, QualityLike],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    reference: tuple[float, float] | None = None,
    bins: ArrayLike | None = None,
    log: bool = False,
) -> Path:
    """Histograms of all dihedral angles in TetGen's ``-V`` bins, bounds marked (Fig. 28).

    The bins are drawn as equal-width bars, one per interval (the 80-110 bin is
    as wide as the others); the smallest/largest angle lines sit at their
    linearly interpolated place inside their bin.

    Parameters
    ----------
    qualities : Quality or (k,) float, or a sequence or {name: ...} mapping of them
        One panel each (at most 4 per row). A Quality must have been measured
        with ``dihedrals=True``; an array holds angles in degrees.
    path : path-like
        The PNG to write.
    title : str, optional
        Figure title.
    reference : (2,) float, optional
        A reference (smallest, largest) pair drawn dashed, e.g. the paper's
        ``(5.9, 166.7)``.
    bins : (k+1,) float, optional
        Angle bin edges in degrees; default TetGen's 0, 5, 10, 20, ..., 80, 110, ..., 170, 175, 180.
    log : bool
        Logarithmic count axis, so that the tail stays visible.

    Returns
    -------
    Path
        `path`.
    """
    if isinstance(qualities, Mapping):
        items = list(qualities.items())
    elif isinstance(qualities, (Quality, np.ndarray)):
        items = [("", qualities)]
    elif isinstance(qualities, Sequence) and all(np.ndim(x) == 0 for x in qualities):
        items = [("", qualities)]  # one flat list of angles
    else:
        items = [("", q) for q in qualities]  # type: ignore[union-attr]
    if not items:
        raise OptionError("nothing to plot: `qualities` is empty")
    edges = DIHEDRAL_BINS if bins is None else np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise OptionError("`bins` must be at least two strictly increasing edges")
    ncols = min(len(items), 2)
    nrows = -(-len(items) // ncols)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4 * ncols, 4.2 * nrows), dpi=_DPI, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).reshape(-1)
    for ax in axes[len(items) :]:
        ax.set_visible(False)
    for k, (ax, (name, q)) in enumerate(zip(axes, items)):
        angles = _values(q, "dihedral")
        counts = _bin_counts(angles, edges)
        _bars(ax, counts, _interval_labels(edges), _BAR, len(angles), log)
        lo, hi = float(angles.min()), float(angles.max())
        ax.axvline(_category_x(lo, edges), color="crimson", lw=1.5, label=f"smallest: {lo:.2f}\u00b0")
        ax.axvline(_category_x(hi, edges), color="darkgreen", lw=1.5, label=f"largest: {hi:.2f}\u00b0")
        if reference is not None:
            r_lo, r_hi = map(float, reference)
            ax.axvline(_category_x(r_lo, edges), color="crimson", lw=1, ls="--", label=f"reference: {r_lo:g}\u00b0")
            ax.axvline(_category_x(r_hi, edges), color="darkgreen", lw=1, ls="--", label=f"reference: {r_hi:g}\u00b0")
        n_tets = len(angles) // 6 if isinstance(q, Quality) else None
        what = f"{n_tets:,} tets, {len(angles):,} angles" if n_tets else f"{len(angles):,} angles"
        tag = f"({chr(ord('a') + k)}) " if len(items) > 1 else ""
        ax.set_title(f"{tag}{name + ': ' if name else ''}{what}", fontsize=10)
        ax.set_xlabel("dihedral angle interval (degrees; regular tet 70.53\u00b0)")
        ax.set_ylabel("number of dihedral angles")
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(title or "Dihedral angle histogram (TetGen -V bins)")
    return _save(fig, path)


def meshing_time(
    series: Mapping[str, tuple[ArrayLike, ArrayLike]] | tuple[ArrayLike, ArrayLike],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    reference: Mapping[str, tuple[float, float]] | None = None,
    time_label: str = "meshing time",
) -> Path:
    """Meshing time against number of tets, log-log, with a fitted power law per series (Fig. 23).

    Parameters
    ----------
    series : {name: (n_tets (k,), seconds (k,))} or a single (n_tets, seconds) pair
        One line per model (or per backend).
    path : path-like
        The PNG to write.
    title : str, optional
        Figure title.
    reference : {name: (n_tets, seconds)}, optional
        Single reference points drawn as stars, e.g. the paper's finest meshes.
    time_label : str
        What the seconds measure (e.g. ``"TetGen's own time"``), for the axis label.

    Returns
    -------
    Path
        `path`.
    """
    if not isinstance(series, Mapping):
        if len(series) != 2:
            raise OptionError("`series` must be a {name: (n_tets, seconds)} mapping or one (n_tets, seconds) pair")
        series = {"": series}
    if not series:
        raise OptionError("nothing to plot: `series` is empty")
    from matplotlib.lines import Line2D

    fig, (ax,) = _new_figure(1, width=6.8, height=4.8)
    colors = [f"C{i}" for i in range(10)]
    handles = []
    n_far = max([float(n) for n, _ in (reference or {}).values()], default=0.0)
    for i, (name, (n, t)) in enumerate(series.items()):
        n = np.asarray(n, dtype=np.float64).reshape(-1)
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        c = colors[i % len(colors)]
        ax.plot(n, t, "o", color=c, ms=5)
        prefix = f"{name}: " if name else ""
        try:
            a, b = fit_power_law(n, t)
        except OptionError:
            handles.append(
                Line2D([], [], color=c, marker="o", ls="none", label=f"{prefix}measured (too few points to fit)")
            )
            continue
        lo, hi = n[n > 0].min(), n.max()
        grid = np.geomspace(lo, hi, 50)
        ax.plot(grid, a * grid**b, "-", color=c, lw=1.2)
        if n_far > hi:  # extrapolate the fit, dotted, up to the reference points
            far = np.geomspace(hi, n_far, 20)
            ax.plot(far, a * far**b, ":", color=c, lw=1.2)
        mant, exp = f"{a:.2e}".split("e")
        handles.append(
            Line2D([], [], color=c, marker="o", label=f"{prefix}$t = {mant}\\times10^{{{int(exp)}}}\\,n^{{{b:.3f}}}$")
        )
    for j, (name, (n_ref, t_ref)) in enumerate((reference or {}).items()):
        (h,) = ax.plot(
            [n_ref],
            [t_ref],
            marker="*vDsP"[j % 5],
            ms=11,
            color="0.35",
            mec="black",
            ls="none",
            label=f"{name}: {int(n_ref):,} tets, {t_ref:g} s",
        )
        handles.append(h)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of tetrahedra n")
    ax.set_ylabel(f"{time_label} t (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(handles=handles, fontsize=8, loc="upper left")
    ax.set_title(title or "Meshing time vs number of tetrahedra, fitted power law $t = a\\,n^b$")
    return _save(fig, path)


# ------------------------------------------------------------------ potential on a plane
def section_contours(
    solution: LaplaceSolution,
    origin: ArrayLike,
    normal: ArrayLike,
    ax: Axes | None = None,
    *,
    levels: int | ArrayLike = 20,
    lines: int | ArrayLike | None = 10,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: str = "viridis",
    colorbar: bool = True,
    edges: bool = False,
) -> Axes:
    """Filled contours of a Laplace solution's potential on a plane cut (see :meth:`LaplaceSolution.plot_section`).

    Without `ax` a new pyplot figure is made (the user's backend, never switched).
    """
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    sec = solution.section(origin, normal)
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    if len(sec.polygons) == 0:
        raise SolverError("the plane does not cut the mesh")
    gd = solution.values[solution.dirichlet_mask]
    lo = float(gd.min()) if vmin is None else float(vmin)
    hi = float(gd.max()) if vmax is None else float(vmax)
    if hi <= lo:
        hi = lo + 1.0
    tri = Triangulation(sec.uv[:, 0], sec.uv[:, 1], sec.triangles())
    lv = np.linspace(lo, hi, int(levels) + 1) if np.ndim(levels) == 0 else np.asarray(levels)
    cs = ax.tricontourf(tri, sec.values, levels=lv, cmap=cmap, vmin=lo, vmax=hi, extend="both")
    if lines is not None:
        ll = np.linspace(lo, hi, int(lines) + 2)[1:-1] if np.ndim(lines) == 0 else np.asarray(lines)
        ax.tricontour(tri, sec.values, levels=ll, colors="k", linewidths=0.6)
    if edges:
        ax.triplot(tri, color="0.5", linewidth=0.2)
    if colorbar:
        ax.figure.colorbar(cs, ax=ax, label="potential")
    ax.set_aspect("equal")
    ax.set_title(f"{sec.n_tets} tets cross or touch the plane")
    return ax


def capacitor_sections(study: CapacitorStudy, path: str | os.PathLike[str], n_panels: int = 3) -> Path:
    """The paper's Fig. 31: equipotentials on the section plane, one panel per kept level, same 0-V scale.

    `study` is a :class:`~tetpipe.study.CapacitorStudy`; writes one PNG at `path`.
    """
    levels = [lv for lv in study.levels if lv.solution is not None][:n_panels]
    if not levels:
        raise OptionError("no level of this capacitor study kept its solution (keep_solutions=0)")
    return potential_panels(
        [(f"{lv.n_tets:,} tets", lv.solution) for lv in levels], study.section_x, study.voltage, path,
        title=f"Parallel-plate capacitor: potential on the plane x = {study.section_x:g} cm (plates end at x = 0.01 cm)",
    )


def potential_panels(
    panels: Sequence[tuple[str, LaplaceSolution]], section_x: float, voltage: float, path: str | os.PathLike[str],
    title: str | None = None,
) -> Path:
    """Equipotentials on the plane x = `section_x`, one panel per (title, solution), one 0-`voltage` scale.

    The layout of the paper's Fig. 31 (y across, z up: the plates are horizontal
    bands); `title` above all panels; writes one PNG at `path`.
    """
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.ticker import MaxNLocator
    from matplotlib.tri import Triangulation

    if not panels:
        raise OptionError("no solution to draw")
    fig, axes = _new_figure(len(panels), width=5.0, height=3.4)
    fig.set_size_inches(5.0 * len(panels) + 1.0, 3.4)
    for ax, (name, sol) in zip(axes, panels):
        sec = sol.section((section_x, 0.0, 0.0), (1.0, 0.0, 0.0))
        tri = Triangulation(sec.points[:, 1], sec.points[:, 2], sec.triangles())
        ax.tricontourf(tri, sec.values, levels=np.linspace(0, voltage, 36), cmap="jet", extend="both")
        ax.tricontour(tri, sec.values, levels=np.linspace(0, voltage, 15)[1:-1], colors="k", linewidths=0.5)
        ax.set_aspect("equal")
        ax.set_title(f"{name} ({sec.n_tets:,} cross the plane)", fontsize=9)
        ax.set_xlabel("y (cm)")
        ax.set_ylabel("z (cm)")
        ax.xaxis.set_major_locator(MaxNLocator(5))
    sm = ScalarMappable(cmap="jet", norm=Normalize(0, voltage))
    fig.colorbar(sm, ax=axes, label="electric potential (V)", shrink=0.85, pad=0.01)
    fig.suptitle(title or f"Potential on the plane x = {section_x:g} cm")
    return _save(fig, path)


def mesh_section(
    solution: LaplaceSolution, origin: ArrayLike, normal: ArrayLike, path: str | os.PathLike[str], title: str = ""
) -> Path:
    """The cut polygons of a solution's mesh by a plane, coloured by log10 of their tet's edge scale.

    Shows where a mesh is refined (an adapted mesh: at the singular edges); writes one PNG.
    """
    from matplotlib.collections import PolyCollection

    sec = solution.section(origin, normal)
    if len(sec.polygons) == 0:
        raise SolverError("the plane does not cut the mesh")
    m = solution.mesh
    h = np.cbrt(6 * np.sqrt(2) * m.signed_volumes()[sec.polygon_tets])  # edge of the regular tet of that volume
    # drawn in the two coordinates the plane is least normal to (x, z for the plane y = 0)
    ij = np.sort(np.argsort(np.abs(sec.normal))[:2])
    xy = sec.points[:, ij]
    verts = [xy[p[p >= 0]] for p in sec.polygons]
    span = np.ptp(xy, axis=0)
    fig, axes = _new_figure(1, width=min(10.0, 2.0 + 5.0 * span[0] / max(span[1], 1e-300)), height=5.0)
    ax = axes[0]
    ax.set_xlabel("xyz"[ij[0]])
    ax.set_ylabel("xyz"[ij[1]])
    pc = PolyCollection(verts, array=np.log10(h), cmap="viridis_r", edgecolors="k", linewidths=0.2)
    ax.add_collection(pc)
    ax.autoscale_view()
    ax.set_aspect("equal")
    fig.colorbar(pc, ax=ax, label="log10 tet size (cm)", shrink=0.8)
    ax.set_title(title or f"{m.n_tets:,} tets, {len(sec.polygons):,} cut polygons", fontsize=10)
    return _save(fig, path)


def capacitance_convergence(study: CapacitorConvergence, path: str | os.PathLike[str], reference: float) -> Path:
    """Capacitance (left) and |error| against `reference` (pF, right) vs tets, log-log, every series."""
    REFERENCE_PF = reference  # noqa: N806
    fig, (a1, a2) = _new_figure(2, width=5.6, height=4.2)
    styles = {"uniform P1": ("C0", "o--"), "uniform P2": ("C1", "s--"), "adaptive P1": ("C0", "o-"),
              "adaptive P2": ("C1", "s-")}
    nmin, nmax = np.inf, 0.0
    for label in study.series:
        n, e = study.error(label)
        c = (1 + e) * REFERENCE_PF
        color, style = styles.get(label, ("C2", "^-"))
        a1.semilogx(n, c, style, color=color, label=label, ms=4)
        a2.loglog(n, np.abs(e), style, color=color, label=label, ms=4)
        nmin, nmax = min(nmin, n.min()), max(nmax, n.max())
    a1.axhline(REFERENCE_PF, color="k", lw=0.8, label=f"reference {REFERENCE_PF} pF")
    a1.set_xlabel("tets")
    a1.set_ylabel("capacitance (pF)")
    a1.legend(fontsize=8)
    if np.isfinite(nmin):
        nn = np.array([nmin, nmax])
        a2.loglog(nn, 0.3 * (nn / nmin) ** (-2 / 3), "k:", lw=0.8, label="~ tets^(-2/3)")
    a2.axhline(1e-3, color="0.6", lw=0.6)
    a2.axhline(5e-3, color="0.6", lw=0.6, ls="--")
    a2.set_xlabel("tets")
    a2.set_ylabel(f"|C / {REFERENCE_PF} pF - 1|")
    a2.legend(fontsize=8)
    fig.suptitle("Capacitor: uniform and adaptive P1/P2 against the NGSolve reference")
    return _save(fig, path)
