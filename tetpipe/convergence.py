"""The capacitor's capacitance against tets: uniform and adaptive P1 and P2 (issue 21).

Uniform levels mesh the ``capacitor`` model near each target (as
:func:`tetpipe.study.capacitor_study`); adaptive runs are :func:`tetpipe.fem.adapt`
from TetGen's default mesh of the model, up to a tet budget.  Every capacitance
is compared with :data:`REFERENCE_PF`, an independent NGSolve computation
(adaptive P3 on a Netgen model of the same geometry, refined until a step changed
it by less than 1e-4 relative).

>>> from tetpipe.convergence import REFERENCE_PF
>>> REFERENCE_PF
0.014067
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OptionError

__all__ = ["REFERENCE_PF", "CapacitorConvergence", "capacitor_convergence"]

#: the capacitor's capacitance in pF (NGSolve, adaptive P3; issue 21)
REFERENCE_PF = 0.014067
VOLTAGE = 3500.0
SECTION_X = 0.011


@dataclass
class CapacitorConvergence:
    """Series of (tets, dofs, capacitance, estimate, seconds) rows and the solutions kept for pictures.

    ``series`` maps a label ("uniform P1", "adaptive P2", ...) to its rows;
    ``solutions`` maps a label to a :class:`~tetpipe.fem.LaplaceSolution` (the
    finest uniform P1 level, the last adaptive step of each order).
    """

    series: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    solutions: dict[str, Any] = field(default_factory=dict, repr=False)
    stopped: dict[str, str] = field(default_factory=dict)

    def error(self, label: str) -> tuple[np.ndarray, np.ndarray]:
        """(tets, relative error of C against :data:`REFERENCE_PF`) of one series."""
        rows = self.series[label]
        n = np.array([r["n_tets"] for r in rows], dtype=np.float64)
        return n, np.array([r["capacitance_pF"] / REFERENCE_PF - 1 for r in rows])

    def rate(self, label: str, last: int = 3) -> float:
        """Fitted exponent p of |error| ~ tets^p over the `last` rows of a series (NaN if too few)."""
        n, e = self.error(label)
        n, e = n[-last:], np.abs(e[-last:])
        if len(n) < 2 or np.any(e <= 0):
            return float("nan")
        return float(np.polyfit(np.log(n), np.log(e), 1)[0])

    def tets_for(self, label: str, error: float, last: int = 3) -> float:
        """Tets the series needs for relative error `error`, from its power-law fit (extrapolated)."""
        n, e = self.error(label)
        n, e = n[-last:], np.abs(e[-last:])
        if len(n) < 2 or np.any(e <= 0):
            return float("nan")
        p, c = np.polyfit(np.log(n), np.log(e), 1)
        return float(math.exp((math.log(error) - c) / p)) if p < 0 else float("inf")

    def to_markdown(self) -> str:
        """One table of every series: tets, dofs, estimate, C, error vs the reference, seconds."""
        lines = [
            f"| series | tets | dofs | estimate (rel. energy) | C, pF | vs {REFERENCE_PF} pF | seconds |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        for label, rows in self.series.items():
            for r in rows:
                est = "" if r.get("estimate") is None else f"{r['estimate']:.3g}"
                lines.append(
                    f"| {label} | {r['n_tets']:,} | {r['n_dofs']:,} | {est} | {r['capacitance_pF']:.6f} | "
                    f"{100 * (r['capacitance_pF'] / REFERENCE_PF - 1):+.3f}% | {r['seconds']:.1f} |"
                )
        rates = [f"{lb}: {self.rate(lb):.2f}" for lb in self.series if len(self.series[lb]) >= 2]
        if rates:
            lines.append("\nFitted exponent p of |error| ~ tets^p (last 3 rows): " + ", ".join(rates) + ".")
        return "\n".join(lines)

    def plot(self, path: str | Path) -> Path:
        """Capacitance and its error against tets, log-log, every series and the reference line."""
        from . import plot

        return plot.capacitance_convergence(self, path, REFERENCE_PF)

    def sections(self, path: str | Path) -> Path:
        """The paper's Fig. 31 panels: uniform P1 beside the adapted meshes, one 0-3,500 V scale."""
        from . import plot

        panels = [(f"{lb}: {s.mesh.n_tets:,} tets", s) for lb, s in self.solutions.items()]
        return plot.potential_panels(panels, SECTION_X, VOLTAGE, path,
                                     title=f"Potential on the plane x = {SECTION_X:g} cm, uniform and adapted meshes")

    def mesh_cut(self, path: str | Path, label: str | None = None) -> Path:
        """The adapted mesh cut by the plane y = 0: tets coloured by size, refined at the plate edges."""
        from . import plot

        if label is None:
            adapted = [lb for lb in self.solutions if lb.startswith("adaptive")]
            if not adapted:
                raise OptionError("no adaptive run kept its solution")
            label = max(adapted, key=lambda lb: self.solutions[lb].mesh.n_tets)
        return plot.mesh_section(self.solutions[label], (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), path,
                                 title=f"{label}: {self.solutions[label].mesh.n_tets:,} tets, cut y = 0")


def _row(sol: Any, seconds: float, estimate: float | None) -> dict[str, Any]:
    return {"n_tets": sol.mesh.n_tets, "n_dofs": int(sol.info["n_dofs"]), "estimate": estimate,
            "capacitance_pF": sol.capacitance() * 1e12, "seconds": seconds}


def capacitor_convergence(
    uniform_p1: Sequence[int] = (3_000, 12_000, 48_000),
    uniform_p2: Sequence[int] = (3_000, 12_000),
    adaptive_p1: int | None = 60_000,
    adaptive_p2: int | None = 30_000,
    *,
    tol: float = 1e-4,
    rtol: float = 1e-8,
    callback: Callable[[str, dict[str, Any]], None] | None = None,
) -> CapacitorConvergence:
    """Capacitance of the ``capacitor`` model against tets, uniform and adaptive, P1 and P2.

    Parameters
    ----------
    uniform_p1, uniform_p2 : sequence of int
        Target tet counts of the uniform levels (TetGen, volume bound tuned to each).
    adaptive_p1, adaptive_p2 : int or None
        Tet budgets (`max_tets`) of the adaptive runs; None skips one.
    tol : float
        Estimated relative energy error at which an adaptive run stops early.
    rtol : float
        CG tolerance (the energy's error is ~ rtol^2 relative).
    callback : callable, optional
        ``callback(label, row)`` after each level.

    Returns
    -------
    CapacitorConvergence
    """
    from . import fem
    from .geometry import MODELS
    from .study import EPS0_F_PER_CM, mesh_near

    plc = MODELS["capacitor"]().to_plc()
    out = CapacitorConvergence()
    dirichlet = {1: VOLTAGE, 2: 0.0}

    def add(label: str, row: dict[str, Any]) -> None:
        out.series.setdefault(label, []).append(row)
        if callback is not None:
            callback(label, row)

    for order, targets in ((1, uniform_p1), (2, uniform_p2)):
        label = f"uniform P{order}"
        sol = None
        for t in targets:
            t0 = time.perf_counter()
            mesh = mesh_near(plc, int(t))
            sol = fem.solve_laplace(mesh, dirichlet, EPS0_F_PER_CM, order=order, rtol=rtol)
            add(label, _row(sol, time.perf_counter() - t0, None))
        if sol is not None and order == 1:
            out.solutions[label] = sol
    for order, budget in ((1, adaptive_p1), (2, adaptive_p2)):
        if budget is None:
            continue
        label = f"adaptive P{order}"

        def level(lv: Any, label: str = label) -> None:
            add(label, {"n_tets": lv.n_tets, "n_dofs": lv.n_dofs, "estimate": lv.relative_energy, "n_marked": lv.n_marked,
                        "capacitance_pF": lv.capacitance * 1e12, "seconds": lv.seconds["total"]})

        res = fem.adapt(plc, dirichlet, EPS0_F_PER_CM, order=order, tol=tol, max_tets=int(budget), rtol=rtol,
                        callback=level)
        out.solutions[label] = res.solution
        out.stopped[label] = res.stopped
    return out
