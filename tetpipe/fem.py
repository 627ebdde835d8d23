"""Laplace's equation on a :class:`~tetpipe.mesh.TetMesh`, P1 and P2 Lagrange elements.

Solves ``-div(eps grad V) = 0`` (the paper's Eq. 3, with a piecewise constant
permittivity per region) with Dirichlet values on marked faces and zero flux on
every other boundary face.  Assembly is vectorized over tets (batched gradients of
the barycentric coordinates, one BLAS product for the element matrices, one
``coo -> csr`` conversion that sums duplicates); Dirichlet dofs are eliminated
while the COO triplets are built, so the reduced matrix stays symmetric positive
definite.  Small systems are solved directly (SuperLU), large ones with conjugate
gradients preconditioned by pyamg's smoothed aggregation.

>>> import numpy as np, tetpipe as tp
>>> pts = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
>>> tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
>>> faces, _ = tp.mesh.boundary_faces(tets)
>>> mesh = tp.TetMesh(pts, tets, faces=faces, face_markers=np.ones(len(faces), np.int32))
>>> sol = tp.fem.solve_laplace(mesh, dirichlet={1: lambda p: 2 * p[:, 0] - p[:, 2]})
>>> bool(np.allclose(sol.field(), [-2.0, 0.0, 1.0]))  # E = -grad V
True
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pyamg
import scipy.sparse.linalg as spla

from ._assembly import (
    _assemble_general,
    _assemble_p1,
    _barycentric_gradients,
    _basis_values,
    _blocks,
    _dirichlet_values,
    _edges,
    _element_matrices,
    _floating_message,
    _grad_coeffs,
    _lookup_edges,
    _permittivity,
    _stiffness_table,
)
from ._estimate import AdaptLevel, AdaptResult, budget_mark, dorfler_mark, zz_estimate
from ._kernels.polygons import plane_basis
from ._kernels.tets import TET_EDGES
from ._typing import ArrayLike, FloatArray, IntArray
from .errors import BackendError, OptionError, SolverError
from .mesh import TetMesh

if TYPE_CHECKING:  # pragma: no cover
    import matplotlib.axes

__all__ = ["solve_laplace", "LaplaceSolution", "Section", "DIRECT_MAX_DOFS", "adapt", "AdaptResult", "AdaptLevel"]

log = logging.getLogger(__name__)

DirichletValue = float | Callable[[FloatArray], ArrayLike]
SolverName = Literal["auto", "direct", "cg"]

#: "auto" uses the sparse direct solver up to this many unknowns, AMG-CG above.
DIRECT_MAX_DOFS = 2_000

# P2 dof 4 + e sits at the midpoint of local edge e (order of _kernels.tets.TET_EDGES).
#: our local P2 dof order -> VTK_QUADRATIC_TETRA order (edges 01, 12, 02, 03, 13, 23)
_VTK_TETRA10 = np.array([0, 1, 2, 3, 4, 7, 5, 6, 8, 9], dtype=np.int64)


# ---------------------------------------------------------------------------------------
# solve
# ---------------------------------------------------------------------------------------
def solve_laplace(
    mesh: TetMesh,
    dirichlet: Mapping[int, DirichletValue],
    permittivity: float | Mapping[int, float] | ArrayLike | None = None,
    order: int = 1,
    rtol: float = 1e-10,
    solver: SolverName = "auto",
    maxiter: int = 1000,
) -> LaplaceSolution:
    """Solve ``-div(eps grad V) = 0`` with Dirichlet data on marked faces.

    Parameters
    ----------
    mesh : TetMesh
        Positively oriented tets; ``faces``/``face_markers`` carry the markers.
    dirichlet : dict {int: float or callable}
        Face marker -> value on the dofs of those faces: a number, or a function
        ``points (k, 3) -> (k,)`` evaluated at the dof positions (vertices; for
        ``order=2`` also edge midpoints).  Later entries win on shared dofs (with
        a warning if the values differ).  Faces not listed are zero-flux.
    permittivity : float, dict {int: float}, (m,) float64 or None
        Constant, per region attribute (``tet_regions``; every region needs a
        value), or per tet.  None means 1: results are in the caller's units.
    order : {1, 2}
        Lagrange degree; P2 has one dof per vertex and one per edge midpoint.
    rtol : float
        Relative residual ``||b - A x|| / ||b||`` required of the iterative solver.
    solver : {"auto", "direct", "cg"}
        "direct": SuperLU; "cg": CG preconditioned with pyamg smoothed
        aggregation; "auto": direct up to :data:`DIRECT_MAX_DOFS` unknowns (SuperLU fill grows fast in 3D).
    maxiter : int
        Iteration cap for "cg".

    Returns
    -------
    LaplaceSolution

    Raises
    ------
    SolverError
        Empty Dirichlet data, an unknown marker, a part of the mesh without
        Dirichlet data (floating), or CG not reaching `rtol`.
    OptionError
        Bad `order`, `solver`, `rtol`, permittivity or Dirichlet values.
    """
    t_start = time.perf_counter()
    if order not in (1, 2):
        raise OptionError(f"`order` must be 1 or 2, got {order!r}")
    if solver not in ("auto", "direct", "cg"):
        raise OptionError(f"`solver` must be 'auto', 'direct' or 'cg', got {solver!r}")
    if not (np.isfinite(rtol) and 0 < rtol < 1):
        raise OptionError(f"`rtol` must be in (0, 1), got {rtol!r}")
    if not isinstance(mesh, TetMesh):
        raise OptionError(f"`mesh` must be a TetMesh, got {type(mesh).__name__}")
    if mesh.n_tets == 0:
        raise SolverError("the mesh has no tetrahedra")
    seconds: dict[str, float] = {}
    points, tets = mesh.points, mesh.tets
    n = mesh.n_points

    # ---- dofs
    t0 = time.perf_counter()
    if order == 2:
        edges, tet_edges = _edges(tets, n)
        tet_dofs = np.concatenate([tets, n + tet_edges], axis=1)
        n_dofs = n + len(edges)
    else:
        edges = None
        tet_dofs = tets
        n_dofs = n

    def dof_points(d: IntArray) -> FloatArray:
        d = np.asarray(d)
        out = np.empty((len(d), 3))
        v = d < n
        out[v] = points[d[v]]
        if edges is not None and np.any(~v):
            e = edges[d[~v] - n]
            out[~v] = 0.5 * (points[e[:, 0]] + points[e[:, 1]])
        return out

    eps = _permittivity(mesh, permittivity)
    is_d, g = _dirichlet_values(mesh, dirichlet, order, edges, dof_points, n_dofs)
    used = np.zeros(n, bool)
    used[tets.reshape(-1)] = True
    used_dof = np.zeros(n_dofs, bool)
    used_dof[:n] = used
    used_dof[n:] = True
    free = used_dof & ~is_d
    fmap = np.full(n_dofs, -1, dtype=np.int64)
    n_free = int(free.sum())
    fmap[free] = np.arange(n_free)
    seconds["dofs"] = time.perf_counter() - t0

    # ---- assembly with elimination of the Dirichlet dofs (symmetric: K_II u_I = -K_ID g_D)
    t0 = time.perf_counter()
    idx_t = np.int32 if n_dofs < 2**31 - 1 else np.int64
    fmap_t = fmap.astype(idx_t)
    if order == 1:
        a, b = _assemble_p1(points, tets, eps, fmap_t, is_d, g)
    else:
        a, b = _assemble_general(points, tets, tet_dofs, order, eps, fmap_t, is_d, g)
    # a part of the mesh whose tets touch no Dirichlet dof makes the system singular
    touched_tets = is_d[tet_dofs].any(axis=1)
    tf = fmap_t[tet_dofs[touched_tets]].reshape(-1)
    why = _floating_message(mesh, tet_dofs, fmap_t, a, tf[tf >= 0])
    if why is not None:
        raise SolverError(why)
    seconds["assemble"] = time.perf_counter() - t0

    # ---- solve
    x = np.zeros(n_free)
    iterations = 0
    nb_norm = float(np.linalg.norm(b))
    method = solver if solver != "auto" else ("direct" if n_free <= DIRECT_MAX_DOFS else "cg")
    seconds["setup"] = 0.0
    t0 = time.perf_counter()
    if n_free == 0 or nb_norm == 0.0:
        method = "none"
    elif method == "direct":
        x = spla.spsolve(a.tocsc(), b, permc_spec="MMD_AT_PLUS_A")
    else:
        ml = pyamg.smoothed_aggregation_solver(a, symmetry="hermitian")
        prec = ml.aspreconditioner(cycle="V")
        seconds["setup"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        count = [0]

        def _cb(_xk: FloatArray) -> None:
            count[0] += 1

        x, info_cg = spla.cg(a, b, rtol=rtol, atol=0.0, maxiter=maxiter, M=prec, callback=_cb)
        iterations = count[0]
        if info_cg != 0:
            res = float(np.linalg.norm(b - a @ x)) / nb_norm
            raise SolverError(
                f"CG with AMG did not reach rtol={rtol:g} in {maxiter} iterations (relative residual {res:.3g}); "
                "check the mesh quality or raise `maxiter`"
            )
    seconds["solve"] = time.perf_counter() - t0
    residual = float(np.linalg.norm(b - a @ x)) / nb_norm if nb_norm > 0 else 0.0
    values = np.where(is_d, g, 0.0)
    values[free] = x
    values[~used_dof] = np.nan
    seconds["total"] = time.perf_counter() - t_start
    info = {
        "order": order,
        "solver": method,
        "n_dofs": n_dofs,
        "n_free": n_free,
        "n_dirichlet": int(is_d.sum()),
        "nnz": int(a.nnz),
        "iterations": iterations,
        "residual": residual,
        "rtol": rtol,
        "seconds": seconds,
    }
    if not np.all(used):
        info["unused_points"] = int((~used).sum())
        warnings.warn(f"{info['unused_points']} points are used by no tet; their potential is NaN", stacklevel=2)
    log.debug("solve_laplace: %s", info)
    return LaplaceSolution(
        mesh=mesh,
        order=order,
        values=values,
        tet_dofs=tet_dofs,
        edges=edges,
        permittivity=eps,
        dirichlet_mask=is_d,
        info=info,
    )


# ---------------------------------------------------------------------------------------
# adaptive solve
# ---------------------------------------------------------------------------------------
def adapt(
    plc_or_mesh: Any,
    dirichlet: Mapping[int, DirichletValue],
    permittivity: float | Mapping[int, float] | None = None,
    *,
    tol: float = 1e-3,
    order: int = 1,
    max_tets: int | None = 1_000_000,
    max_levels: int = 30,
    theta: float = 0.4,
    volume_factor: float | None = None,
    backend: str = "tetgen",
    radius_edge: float | None = 1.4,
    min_dihedral: float | None = None,
    mesh_options: Mapping[str, Any] | None = None,
    rtol: float = 1e-10,
    solver: SolverName = "auto",
    maxiter: int = 1000,
    keep_solutions: bool = False,
    callback: Callable[[AdaptLevel], None] | None = None,
) -> AdaptResult:
    """Solve, estimate, mark, refine: Laplace's equation on a mesh adapted to the solution.

    Each step solves as :func:`solve_laplace`, estimates the error per tet by
    Zienkiewicz-Zhu gradient recovery (:mod:`tetpipe._estimate`), marks the
    fewest tets holding a fraction `theta` of the estimated squared error
    (Dörfler), and refines those to ``volume / volume_factor`` through
    :func:`tetpipe.refine` (TetGen ``-r``: points, regions and face markers are
    kept; TetGen's quality bounds grade the mesh around the marked tets).

    Parameters
    ----------
    plc_or_mesh : PLC or TetMesh
        A PLC is meshed first by `backend` with `mesh_options`; a mesh is used as is.
    dirichlet, permittivity, order, rtol, solver, maxiter
        As :func:`solve_laplace`; the permittivity is a number or one per region
        (a per-tet array would not follow the refinement).
    tol : float
        Stop when the estimated relative error of the energy, ``eta^2 / int eps
        |grad u_h|^2`` (= that of a capacitance ``2 W / V^2``), is at most `tol`.
    max_tets : int or None
        Tet budget.  When the marked set would pass it (tets added per marked tet as
        measured in the previous step) only the worst tets it has room for are
        marked; a refinement that would still pass it (by
        :func:`tetpipe.sizing.estimate_tets`, or TetGen's own count, capped inside
        TetGen) is not made, and the levels so far are returned.
    max_levels : int
        At most this many solves.
    theta : float in (0, 1)
        Dörfler's bulk fraction.
    volume_factor : float > 1, optional
        Marked tets get the volume bound ``volume / volume_factor``; default 8 (half
        the edge) for P1, 4 for P2 (measured on the capacitor: P2 with 8 stops at
        178k tets, +0.107 %, for a 200k budget; with 4 at 186k, +0.087 %; P1 with 4
        needs more tets than with 8 for the same error).
    backend : str
        The mesher for a PLC (refinement is always TetGen's).
    radius_edge, min_dihedral : float, optional
        Quality bounds for the refinement (as :func:`tetpipe.refine`).  The default
        1.4 (TetGen's own is 2.0) matters: measured on the capacitor, 2.0 gives 10x
        the CG iterations at the same size and needs more tets for the same estimate.
    mesh_options : dict, optional
        Passed to :func:`tetpipe.tetrahedralize` for a PLC.
    keep_solutions : bool
        Keep every step's solution (and mesh) in ``levels[i].solution`` (memory!).
    callback : callable, optional
        Called with each :class:`AdaptLevel` as soon as it is done.

    Returns
    -------
    AdaptResult
        ``levels``, ``mesh`` and ``solution`` of the last step, ``stopped``.

    Raises
    ------
    OptionError
        Bad `tol`, `theta`, `volume_factor`, `max_tets`, `max_levels` or a per-tet permittivity.
    """
    from .backends import tetrahedralize
    from .sizing import refine

    if not (np.isfinite(tol) and tol > 0):
        raise OptionError(f"`tol` must be a positive number, got {tol!r}")
    if not 0 < theta < 1:
        raise OptionError(f"`theta` must be in (0, 1), got {theta!r}")
    if volume_factor is None:
        volume_factor = 8.0 if order == 1 else 4.0
    if not volume_factor > 1:
        raise OptionError(f"`volume_factor` must be > 1, got {volume_factor!r}")
    if max_tets is not None and int(max_tets) < 1:
        raise OptionError(f"`max_tets` must be >= 1 or None, got {max_tets!r}")
    if int(max_levels) < 1:
        raise OptionError(f"`max_levels` must be >= 1, got {max_levels!r}")
    if permittivity is not None and not isinstance(permittivity, (int, float, Mapping)):
        raise OptionError("`permittivity` for adapt must be a number or a dict {region: value}: "
                          "a per-tet array does not follow the refinement")
    if isinstance(plc_or_mesh, TetMesh):
        mesh = plc_or_mesh
    else:
        mesh = tetrahedralize(plc_or_mesh, backend=backend, **dict(mesh_options or {}))
    gd = [float(v) for v in dirichlet.values() if isinstance(v, (int, float))]
    voltage = max(gd) - min(gd) if len(gd) == len(dirichlet) and len(gd) >= 2 else 0.0
    levels: list[AdaptLevel] = []
    stopped, error = "", ""
    # tets added per marked tet, measured after each step (58-65 on the capacitor's first, graded by -q1.4)
    per_marked = max(60.0, 3.0 * (math.ceil(volume_factor) - 1))
    while not stopped:
        t0 = time.perf_counter()
        sol = solve_laplace(mesh, dirichlet, permittivity, order=order, rtol=rtol, solver=solver, maxiter=maxiter)
        t1 = time.perf_counter()
        eta2, est = zz_estimate(sol)
        t2 = time.perf_counter()
        energy = sol.energy()
        lv = AdaptLevel(
            n_points=mesh.n_points, n_tets=mesh.n_tets, n_dofs=int(sol.info["n_dofs"]), estimate=est["estimate"],
            relative=est["relative"], relative_energy=est["relative_energy"], energy=energy,
            capacitance=2 * energy / voltage**2 if voltage > 0 else None, n_marked=0,
            seconds={"solve": t1 - t0, "estimate": t2 - t1, "refine": 0.0}, solution=sol if keep_solutions else None,
        )
        levels.append(lv)
        if lv.relative_energy <= tol:
            stopped = "tol"
        elif len(levels) >= int(max_levels):
            stopped = "max_levels"
        else:
            marked = dorfler_mark(eta2, theta)
            if max_tets is not None:
                # near the budget: refine only the worst tets the budget has room for
                marked = budget_mark(eta2, marked, mesh.n_tets, int(max_tets), per_marked)
            bounds = np.full(mesh.n_tets, np.inf)
            bounds[marked] = mesh.signed_volumes()[marked] / volume_factor
            lv.n_marked = len(marked)
            if len(marked) == 0:
                stopped = "max_tets"
            else:
                try:  # tp.refine keeps the markers and retries TetGen's rare flat tets itself
                    new = refine(mesh, bounds, radius_edge=radius_edge, min_dihedral=min_dihedral, max_tets=max_tets)
                except OptionError:  # the bounds are valid: only the budget (estimated, or TetGen's count) fails here
                    stopped = "max_tets"
                except BackendError as exc:  # keep the levels so far, say why
                    stopped, error = "backend_error", str(exc)
                    log.warning("adapt: stopped at level %d: %s", len(levels) - 1, exc)
                else:
                    if new.info["refine"]["flat_tets"]:
                        stopped = "flat_tets"
                    else:
                        per_marked = max(1.0, (new.n_tets - mesh.n_tets) / len(marked))
                        mesh = new
            lv.seconds["refine"] = time.perf_counter() - t2
        lv.seconds["total"] = time.perf_counter() - t0
        if callback is not None:
            callback(lv)
        log.info("adapt: level %d, %d tets, relative energy error %.3g", len(levels) - 1, lv.n_tets, lv.relative_energy)
    return AdaptResult(levels=levels, mesh=sol.mesh, solution=sol, stopped=stopped, order=order, tol=tol, error=error)


# ---------------------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Section:
    """The cut of a tet mesh by a plane.

    Parameters
    ----------
    origin, normal : (3,) float64
        The plane (normal has unit length).
    axes : (2, 3) float64
        Orthonormal in-plane directions; ``uv = (points - origin) @ axes.T``.
    points : (p, 3) float64
        Cut points: mesh vertices on the plane and edge/plane intersections (each once).
    uv : (p, 2) float64
        In-plane coordinates of `points`.
    values : (p,) float64
        Potential interpolated at `points` (exact for the element: linear on P1
        edges, quadratic on P2 edges).
    polygons : (q, 4) int64
        Convex cut polygons (rows into `points`, counter-clockwise about
        `normal`); triangles have -1 in the last column.  A mesh face lying in the
        plane is listed once.
    polygon_tets : (q,) int64
        The tet each polygon comes from.
    tets : (c,) int64
        Tets crossing or touching the plane (a vertex within `tol`), sorted.
    """

    origin: FloatArray
    normal: FloatArray
    axes: FloatArray
    points: FloatArray
    uv: FloatArray
    values: FloatArray
    polygons: IntArray
    polygon_tets: IntArray
    tets: IntArray

    @property
    def n_tets(self) -> int:
        """Number of tets crossing or touching the plane."""
        return len(self.tets)

    def triangles(self) -> IntArray:
        """(t, 3) int64 fan triangulation of `polygons`."""
        p = self.polygons
        tri = p[:, [0, 1, 2]]
        quad = p[p[:, 3] >= 0]
        return np.concatenate([tri, quad[:, [0, 2, 3]]])

    def area(self) -> float:
        """Total area of the cut polygons."""
        t = self.triangles()
        q = self.uv[t]
        d1, d2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
        return float(0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]).sum())


def _plane_axes(normal: FloatArray) -> FloatArray:
    """(2, 3) orthonormal in-plane axes, right-handed with `normal`."""
    return np.stack(plane_basis(normal))


# ---------------------------------------------------------------------------------------
# solution
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LaplaceSolution:
    """The discrete potential and what is derived from it.

    Parameters
    ----------
    mesh : TetMesh
    order : int
        1 or 2.
    values : (n_dofs,) float64
        All dofs: vertices first, then (P2) edge midpoints in the order of `edges`.
    tet_dofs : (m, 4) or (m, 10) int64
        Dofs of each tet (P2: vertices, then edges 01, 02, 03, 12, 13, 23).
    edges : (e, 2) int64 or None
        P2 edges (sorted vertex pairs).
    permittivity : (m,) float64
    dirichlet_mask : (n_dofs,) bool
    info : dict
        ``order``, ``solver``, ``n_dofs``, ``n_free``, ``n_dirichlet``, ``nnz``,
        ``iterations``, ``residual`` (relative), ``rtol``, ``seconds`` per phase
        (``dofs``, ``assemble``, ``setup``, ``solve``, ``total``).
    """

    mesh: TetMesh
    order: int
    values: FloatArray
    tet_dofs: IntArray
    edges: IntArray | None
    permittivity: FloatArray
    dirichlet_mask: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("values", "tet_dofs", "permittivity", "dirichlet_mask"):
            getattr(self, name).setflags(write=False)

    @property
    def potential(self) -> FloatArray:
        """(n_points,) float64 potential at the mesh vertices."""
        return self.values[: self.mesh.n_points]

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, bary: ArrayLike) -> FloatArray:
        """(m, q) potential at barycentric points `bary` (q, 4) of every tet."""
        lam = np.atleast_2d(np.asarray(bary, dtype=np.float64))
        return self.values[self.tet_dofs] @ _basis_values(self.order, lam).T

    def gradient(self, bary: ArrayLike) -> FloatArray:
        """(m, q, 3) grad V at barycentric points `bary` (q, 4) of every tet."""
        lam = np.atleast_2d(np.asarray(bary, dtype=np.float64))
        grads, _ = _barycentric_gradients(self.mesh.points, self.mesh.tets)
        coef = np.einsum("akl,ql->qak", _grad_coeffs(self.order), lam)  # (q, nb, 4)
        ue = self.values[self.tet_dofs]  # (m, nb)
        w = np.einsum("ma,qak->mqk", ue, coef)  # (m, q, 4)
        return np.einsum("mqk,mkx->mqx", w, grads)

    def field(self, where: Literal["centroid", "vertices"] = "centroid") -> FloatArray:
        """Electric field E = -grad V per tet.

        Parameters
        ----------
        where : {"centroid", "vertices"}
            "centroid": (m, 3), E at each tet's centroid (exact for P1, where E is
            constant).  "vertices": (m, 4, 3), E at the tet's four vertices, which
            define it completely for P2 (E is linear in each tet).
        """
        if where == "centroid":
            return -self.gradient(np.full((1, 4), 0.25))[:, 0]
        if where == "vertices":
            return -self.gradient(np.eye(4))
        raise OptionError(f"`where` must be 'centroid' or 'vertices', got {where!r}")

    def tet_energy(self) -> FloatArray:
        """(m,) float64 energy 1/2 int eps |grad V|^2 over each tet."""
        points, tets = self.mesh.points, self.mesh.tets
        table = _stiffness_table(self.order)
        out = np.zeros(len(tets))
        starts = _blocks(len(tets), self.order)
        # block by block: the (k, nb, nb) element matrices exist for one block at a time
        for s0 in starts:
            sl = slice(s0, s0 + starts.step)
            grads, vol = _barycentric_gradients(points, tets[sl])
            ue = self.values[self.tet_dofs[sl]]
            ke = _element_matrices(grads, self.permittivity[sl] * vol, table)
            out[sl] = 0.5 * np.einsum("mi,mij,mj->m", ue, ke, ue)
        return out

    def energy(self) -> float:
        """Field energy 1/2 int eps |grad V|^2 dx over the mesh (exact for the discrete V)."""
        return float(self.tet_energy().sum())

    def capacitance(self, voltage: float | None = None) -> float:
        """2 x energy / voltage^2, in the units of the permittivity given.

        Parameters
        ----------
        voltage : float, optional
            The voltage difference; default: max - min of the Dirichlet values.
        """
        if voltage is None:
            gd = self.values[self.dirichlet_mask]
            voltage = float(gd.max() - gd.min()) if len(gd) else 0.0
        if voltage == 0:
            raise SolverError("the voltage difference is zero: the capacitance is undefined")
        return 2.0 * self.energy() / float(voltage) ** 2

    # ------------------------------------------------------------------ sections
    def section(self, origin: ArrayLike, normal: ArrayLike, tol: float | None = None) -> Section:
        """The cut of the mesh by the plane through `origin` with normal `normal`.

        Parameters
        ----------
        origin : (3,) float64
        normal : (3,) float64
            Need not be unit length.
        tol : float, optional
            A vertex within `tol` of the plane counts as on it (default: 1e-12 x
            the bounding-box diagonal).

        Returns
        -------
        Section
        """
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        nrm = np.asarray(normal, dtype=np.float64).reshape(3)
        ln = np.linalg.norm(nrm)
        if not np.isfinite(ln) or ln == 0:
            raise OptionError(f"`normal` must be a non-zero vector, got {nrm.tolist()}")
        nrm = nrm / ln
        pts, tets, n = self.mesh.points, self.mesh.tets, self.mesh.n_points
        if tol is None:
            tol = 1e-12 * float(np.linalg.norm(pts.max(0) - pts.min(0)))
        d = (pts - o) @ nrm
        s = np.where(d > tol, 1, np.where(d < -tol, -1, 0)).astype(np.int8)
        st = s[tets]
        hit = np.flatnonzero((st.min(1) <= 0) & (st.max(1) >= 0))
        axes = _plane_axes(nrm)
        if len(hit) == 0:
            e2 = np.zeros((0, 2))
            e3 = np.zeros((0, 3))
            return Section(o, nrm, axes, e3, e2, np.zeros(0), np.zeros((0, 4), np.int64), np.zeros(0, np.int64), hit)
        th = tets[hit]
        sh = st[hit].astype(np.int64)
        # 10 candidates per tet: 4 vertices (on the plane) and 6 edges (strictly crossing)
        vi = np.concatenate([th, th[:, TET_EDGES[:, 0]]], axis=1)  # (c, 10)
        vj = np.concatenate([th, th[:, TET_EDGES[:, 1]]], axis=1)
        valid = np.concatenate([sh == 0, sh[:, TET_EDGES[:, 0]] * sh[:, TET_EDGES[:, 1]] < 0], axis=1)
        lo, hi = np.minimum(vi, vj), np.maximum(vi, vj)
        key = lo * np.int64(n) + hi
        ci, cj = np.nonzero(valid)
        ukey, inv = np.unique(key[ci, cj], return_inverse=True)
        a, b = ukey // n, ukey % n
        da, db = d[a], d[b]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(a == b, 0.0, da / (da - db))
        cut = pts[a] + t[:, None] * (pts[b] - pts[a])
        vals = (1 - t) * self.values[a] + t * self.values[b]
        if self.order == 2:
            # V along an edge is quadratic: nodal values at t = 0, 1 and the midpoint dof
            on_edge = a != b
            eid = _lookup_edges(np.stack([a[on_edge], b[on_edge]], 1), self.edges, n)
            tt = t[on_edge]
            vals[on_edge] = (
                self.values[a[on_edge]] * (1 - tt) * (1 - 2 * tt)
                + self.values[b[on_edge]] * tt * (2 * tt - 1)
                + self.values[n + eid] * 4 * tt * (1 - tt)
            )
        uv = (cut - o) @ axes.T
        # polygons: order each tet's cut points by angle about their centroid
        pid = np.full(valid.shape, -1, np.int64)
        pid[ci, cj] = inv
        cnt = valid.sum(1)
        poly_rows = np.flatnonzero(cnt >= 3)
        pp = pid[poly_rows]
        pv = pp >= 0
        puv = uv[np.where(pv, pp, 0)]
        cen = (puv * pv[..., None]).sum(1) / cnt[poly_rows, None]
        ang = np.arctan2(puv[..., 1] - cen[:, None, 1], puv[..., 0] - cen[:, None, 0])
        ang = np.where(pv, ang, np.inf)
        order = np.argsort(ang, axis=1)[:, :4]
        polys = np.take_along_axis(pp, order, axis=1)
        # a face in the plane is cut from both of its tets: keep it once
        skey = np.sort(np.where(polys >= 0, polys, np.iinfo(np.int64).max), axis=1)
        _, first = np.unique(skey, axis=0, return_index=True)
        first = np.sort(first)
        return Section(
            origin=o,
            normal=nrm,
            axes=axes,
            points=cut,
            uv=uv,
            values=vals,
            polygons=polys[first],
            polygon_tets=hit[poly_rows][first],
            tets=hit,
        )

    def plot_section(
        self,
        origin: ArrayLike,
        normal: ArrayLike,
        ax: matplotlib.axes.Axes | None = None,
        *,
        levels: int | ArrayLike = 20,
        lines: int | ArrayLike | None = 10,
        vmin: float | None = None,
        vmax: float | None = None,
        cmap: str = "viridis",
        colorbar: bool = True,
        edges: bool = False,
    ) -> matplotlib.axes.Axes:
        """Filled contours of the potential on a plane cut, with equipotential lines.

        Parameters
        ----------
        origin, normal : (3,) float64
            The plane, as in :meth:`section`.
        ax : matplotlib Axes, optional
            Drawn into; a new figure otherwise.
        levels : int or (L,) float64
            Filled-contour levels (count between `vmin` and `vmax`, or the values).
        lines : int or (L,) float64 or None
            Equipotential lines (count or values); None draws none.
        vmin, vmax : float, optional
            Colour range (default: the Dirichlet values' range), so several panels
            can share one scale.
        cmap : str
        colorbar : bool
        edges : bool
            Also draw the cut polygons' outlines.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from . import plot

        return plot.section_contours(
            self, origin, normal, ax, levels=levels, lines=lines, vmin=vmin, vmax=vmax, cmap=cmap,
            colorbar=colorbar, edges=edges,
        )

    # ------------------------------------------------------------------ output
    def save(self, path: str | Path) -> Path:
        """Write a VTU file: ``potential`` point data; ``field`` (E at centroids), ``region`` cell data.

        P1 is written as ``tetra`` cells on the mesh vertices; P2 as ``tetra10``
        cells with the edge midpoints appended to the points.  The file is written
        under a temporary name and renamed into place.
        """
        import meshio

        from ._io import atomic_path

        path = Path(path)
        if path.suffix.lower() != ".vtu":
            raise OptionError(f"LaplaceSolution.save writes VTU; the path must end in .vtu, got {path.name!r}")
        pts = self.mesh.points
        if self.order == 2:
            mid = 0.5 * (pts[self.edges[:, 0]] + pts[self.edges[:, 1]])
            pts = np.concatenate([pts, mid])
            cells = [("tetra10", np.asarray(self.tet_dofs)[:, _VTK_TETRA10])]
        else:
            cells = [("tetra", np.asarray(self.mesh.tets))]
        out = meshio.Mesh(
            pts,
            cells,
            point_data={"potential": np.asarray(self.values)},
            cell_data={"field": [self.field()], "region": [np.asarray(self.mesh.tet_regions)]},
        )
        with atomic_path(path) as tmp:
            meshio.write(tmp, out, file_format="vtu")
        return path
