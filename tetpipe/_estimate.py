"""A posteriori error estimates for :mod:`tetpipe.fem`: gradient recovery and Dörfler marking.

Zienkiewicz-Zhu (ZZ) recovery.  The discrete gradient ``grad u_h`` jumps across
faces; the recovered gradient ``G`` is the continuous field of the same element
space (P1 for P1, P2 for P2) whose nodal values are the volume-weighted means
of ``grad u_h`` at that node over the tets around it.  The means are taken per
region, so ``G`` may jump across an interface between permittivities, as the
exact gradient does.  The estimate on tet K is

    eta_K^2 = eps_K * int_K |G - grad u_h|^2 dx,

integrated exactly: ``G - grad u_h`` lies in the element space on each tet
(grad u_h is constant for P1, linear for P2), so the integral is ``d^T M d``
with the element mass matrix and the nodal differences ``d``.  The sum
``eta^2 = sum eta_K^2`` estimates the squared energy-norm error
``int eps |grad(u - u_h)|^2``; for a Dirichlet problem that is twice the
energy's excess over the exact energy (Galerkin orthogonality), so
``eta^2 / int eps |grad u_h|^2`` estimates the relative error of the energy,
or of a capacitance computed from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from ._assembly import _barycentric_gradients, _blocks, _grad_coeffs
from ._kernels.tets import TET_EDGES
from ._typing import FloatArray, IntArray

__all__ = ["zz_estimate", "dorfler_mark", "budget_mark", "mass_table", "AdaptLevel", "AdaptResult"]


@cache
def mass_table(order: int) -> FloatArray:
    """(nb, nb) element mass matrix of the Lagrange basis divided by the tet volume (exact)."""
    # each basis function as a polynomial in the barycentric coordinates: {exponents: coefficient}
    polys: list[dict[tuple[int, ...], float]] = []
    unit = np.eye(4, dtype=np.int64)
    for i in range(4):
        if order == 1:
            polys.append({tuple(unit[i]): 1.0})
        else:
            polys.append({tuple(2 * unit[i]): 2.0, tuple(unit[i]): -1.0})
    if order == 2:
        for i, j in TET_EDGES:
            polys.append({tuple(unit[i] + unit[j]): 4.0})

    def integral(alpha: tuple[int, ...]) -> float:
        # int_K lam^alpha = |K| 3! prod(alpha_i!) / (|alpha| + 3)!
        return 6.0 * math.prod(math.factorial(a) for a in alpha) / math.factorial(sum(alpha) + 3)

    nb = len(polys)
    out = np.zeros((nb, nb))
    for a in range(nb):
        for b in range(nb):
            out[a, b] = sum(
                ca * cb * integral(tuple(x + y for x, y in zip(ea, eb, strict=True)))
                for ea, ca in polys[a].items()
                for eb, cb in polys[b].items()
            )
    out.setflags(write=False)
    return out


def _node_bary(order: int) -> FloatArray:
    """(nb, 4) barycentric coordinates of the element's nodes (vertices, then edge midpoints)."""
    if order == 1:
        return np.eye(4)
    mid = 0.5 * (np.eye(4)[TET_EDGES[:, 0]] + np.eye(4)[TET_EDGES[:, 1]])
    return np.concatenate([np.eye(4), mid])


def zz_estimate(solution: Any) -> tuple[FloatArray, dict[str, Any]]:
    """Per-tet ZZ error indicators of a :class:`~tetpipe.fem.LaplaceSolution`.

    Returns
    -------
    eta2 : (m,) float64
        ``eps_K int_K |G - grad u_h|^2``; their sum estimates the squared energy-norm error.
    info : dict
        ``estimate`` (sqrt of the sum), ``norm`` (``sqrt(int eps |grad u_h|^2)``),
        ``relative`` (estimate / norm) and ``relative_energy`` (relative^2: the
        estimated relative error of the energy and of a capacitance).
    """
    mesh = solution.mesh
    order = solution.order
    points, tets = mesh.points, mesh.tets
    m = len(tets)
    nodes = np.asarray(solution.tet_dofs)  # (m, nb)
    nb = nodes.shape[1]
    bary = _node_bary(order)
    # per-(node, region) means, so that the recovered gradient may jump at interfaces
    _, reg = np.unique(np.asarray(mesh.tet_regions), return_inverse=True)
    n_reg = int(reg.max()) + 1 if m else 1
    key = nodes * np.int64(n_reg) + reg.reshape(-1, 1)
    ukey, slot = np.unique(key.reshape(-1), return_inverse=True)
    slot = slot.reshape(m, nb)
    n_slots = len(ukey)
    vol = np.empty(m)
    gsum = np.zeros((n_slots, 3))
    wsum = np.zeros(n_slots)
    starts = _blocks(m)
    grads_at_nodes = np.empty((m, nb, 3))
    for s0 in starts:
        sl = slice(s0, s0 + starts.step)
        g, v = _barycentric_gradients(points, tets[sl])
        vol[sl] = v
        grads_at_nodes[sl] = _gradient(solution, tets[sl], nodes[sl], g, bary)
    w = np.repeat(vol, nb)
    flat = slot.reshape(-1)
    wsum = np.bincount(flat, weights=w, minlength=n_slots)
    for x in range(3):
        gsum[:, x] = np.bincount(flat, weights=w * grads_at_nodes[:, :, x].reshape(-1), minlength=n_slots)
    recovered = gsum / wsum[:, None]
    table = mass_table(order)
    eps = np.asarray(solution.permittivity)
    eta2 = np.empty(m)
    norm2 = 0.0
    for s0 in starts:
        sl = slice(s0, s0 + starts.step)
        d = recovered[slot[sl]] - grads_at_nodes[sl]  # (k, nb, 3)
        eta2[sl] = eps[sl] * vol[sl] * np.einsum("kax,ab,kbx->k", d, table, d)
        gn = grads_at_nodes[sl]
        norm2 += float((eps[sl] * vol[sl] * np.einsum("kax,ab,kbx->k", gn, table, gn)).sum())
    est = float(np.sqrt(eta2.sum()))
    norm = float(np.sqrt(norm2))
    rel = est / norm if norm > 0 else float("inf")
    return eta2, {"estimate": est, "norm": norm, "relative": rel, "relative_energy": rel**2}


def _gradient(solution: Any, tets: IntArray, nodes: IntArray, grads: FloatArray, bary: FloatArray) -> FloatArray:
    """(k, nb, 3) grad u_h at the element nodes `bary` of a block of tets."""
    coef = np.einsum("akl,ql->qak", _grad_coeffs(solution.order), bary)  # (q, nb, 4)
    ue = np.asarray(solution.values)[nodes]
    wq = np.einsum("ma,qak->mqk", ue, coef)
    return np.einsum("mqk,mkx->mqx", wq, grads)


def dorfler_mark(eta2: FloatArray, theta: float) -> IntArray:
    """The fewest tets whose indicators sum to at least `theta` of the total (Dörfler's bulk criterion)."""
    order = np.argsort(eta2)[::-1]
    c = np.cumsum(eta2[order])
    if len(c) == 0 or c[-1] <= 0:
        return np.zeros(0, np.int64)
    k = int(np.searchsorted(c, theta * c[-1])) + 1
    return np.sort(order[: min(k, len(order))])



def budget_mark(eta2: FloatArray, marked: IntArray, n_tets: int, budget: int, per_marked: float) -> IntArray:
    """The worst of `marked` that a mesh of `n_tets` can refine within 85 % of `budget` tets.

    `per_marked` is the number of tets a refinement adds per marked tet (measured on
    the previous step); all of `marked` when they fit, none when there is room for
    less than a tenth of them (a step that small costs a whole solve for little).
    """
    room = int((0.85 * budget - n_tets) / per_marked)  # a margin: TetGen's count varies
    if room >= len(marked):
        return marked
    if room < max(1, len(marked) // 10):
        return marked[:0]
    worst = marked[np.argsort(eta2[marked])[::-1][:room]]
    return np.sort(worst)


@dataclass
class AdaptLevel:
    """One step of :func:`tetpipe.fem.adapt`: the mesh solved on, the estimate, the timings."""

    n_points: int
    n_tets: int
    n_dofs: int
    estimate: float  #: ZZ estimate of the energy-norm error ``sqrt(int eps |grad(u - u_h)|^2)``
    relative: float  #: estimate / ``sqrt(int eps |grad u_h|^2)``
    relative_energy: float  #: relative^2: the estimated relative error of the energy (and capacitance)
    energy: float  #: 1/2 int eps |grad u_h|^2
    capacitance: float | None  #: 2 energy / voltage^2 when the Dirichlet values are two or more numbers
    n_marked: int  #: tets marked for refinement after this step (0 on the last)
    seconds: dict[str, float] = field(default_factory=dict)  #: ``solve``, ``estimate``, ``refine``, ``total``
    solution: Any = field(default=None, repr=False)  #: the step's LaplaceSolution (``keep_solutions=True``)

    def row(self) -> dict[str, Any]:
        """The level as a flat dict."""
        out = {k: getattr(self, k) for k in ("n_points", "n_tets", "n_dofs", "estimate", "relative",
                                              "relative_energy", "energy", "capacitance", "n_marked")}
        out.update({f"seconds_{k}": v for k, v in self.seconds.items()})
        return out


@dataclass
class AdaptResult:
    """What :func:`tetpipe.fem.adapt` returns: the levels, the last mesh and its solution.

    ``stopped`` says why the loop ended: ``"tol"`` (the estimate reached `tol`),
    ``"max_tets"`` (the next refinement would pass the tet budget),
    ``"max_levels"``, ``"flat_tets"`` (TetGen's refinement left numerically flat
    tets after every retry of :func:`tetpipe.refine`), ``"backend_error"``
    (TetGen's refinement failed: the levels so far are kept and ``error`` holds
    TetGen's message; seen on boundaries whose points all lie on one sphere).
    """

    levels: list[AdaptLevel]
    mesh: Any
    solution: Any
    stopped: str
    order: int
    tol: float
    error: str = ""

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per level."""
        return [lv.row() for lv in self.levels]

    def to_markdown(self, reference: float | None = None, scale: float = 1.0, unit: str = "") -> str:
        """The levels as a Markdown table; with `reference`, the capacitance's error against it.

        `scale` multiplies the capacitance for display (1e12 for pF from F) and `unit` names it.
        """
        cap = f"C{', ' + unit if unit else ''}"
        head = f"| level | tets | dofs | estimate (rel. energy) | {cap} |" + (" vs reference |" if reference else "")
        head += " seconds |"
        lines = [head, "|" + "---:|" * (head.count("|") - 1)]
        for i, lv in enumerate(self.levels):
            c = "" if lv.capacitance is None else f"{lv.capacitance * scale:.6g}"
            ref = ""
            if reference:
                ref = "" if lv.capacitance is None else f" {100 * (lv.capacitance / reference - 1):+.3f}% |"
            lines.append(f"| {i} | {lv.n_tets:,} | {lv.n_dofs:,} | {lv.relative_energy:.3g} | {c} |{ref} "
                         f"{lv.seconds.get('total', 0.0):.1f} |")
        return "\n".join(lines)
