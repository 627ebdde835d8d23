"""tetpipe.fem.adapt: ZZ estimator, Dörfler marking, the adaptive loop, its budget and effectivity.

Effectivity is measured against the concentric-sphere potential ``V = K (1/r - 1/b)``
(a = 1, b = 1.5), harmonic away from the origin, given as Dirichlet data on the
boundaries of a domain around the origin (between two cubes, see `shells`), so the
true error is the discretization error of the domain meshed: ``||grad(V - V_h)||`` by a degree-6 rule (scikit-fem's, independent
of tetpipe's element code).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from _shapes import cube_sphere
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe import fem
from tetpipe._estimate import budget_mark, dorfler_mark, mass_table, zz_estimate
from tetpipe.errors import OptionError

A, B = 1.0, 1.5
K = 1.0 / (1 / A - 1 / B)


def v_exact(p):
    return K * (1 / np.linalg.norm(p, axis=-1) - 1 / B)


def grad_exact(p):
    r = np.linalg.norm(p, axis=-1)
    return -K * p / r[..., None] ** 3


@functools.cache
def shells(max_volume: float = 0.02) -> tp.TetMesh:
    """The domain between the cubes |x|_inf = 0.5 (marker 1) and 1.5 (marker 2), meshed by TetGen.

    Planar faces: TetGen 1.5's refinement (-r) fails on the cube-sphere shells of
    test_fem (SIGABRT in insphere_s on cospherical points, SIGSEGV, flat tets, or
    no end, depending on the markers); the exact V is the concentric spheres' on
    any domain around the origin, so the effectivity is measured against it here.
    """
    p, t = cube_sphere(1)
    c = np.round(p * np.sqrt(3))  # the corners (+-1, +-1, +-1)
    pts = np.concatenate([0.5 * c, 1.5 * c])
    tris = np.concatenate([t, t + len(c)])
    mks = np.repeat([1, 2], len(t))
    plc = tp.PLC.from_triangles(pts, tris, mks, holes=[(0.0, 0.0, 0.0)])
    return tp.tetrahedralize(plc, backend="tetgen", max_volume=max_volume, radius_edge=1.4)


def true_error(sol) -> float:
    """sqrt(int |grad(V - V_h)|^2) with a degree-6 rule."""
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTet

    x, w = get_quadrature(RefTet, 6)
    bary, w = np.column_stack([1 - x.sum(0), x.T]), 6.0 * w
    m = sol.mesh
    xq = np.einsum("qi,mix->mqx", bary, m.points[m.tets])
    e = (((sol.gradient(bary) - grad_exact(xq)) ** 2).sum(-1) * w).sum(1) @ m.signed_volumes()
    return float(np.sqrt(e))


def box(n: int = 3) -> tp.TetMesh:
    """A Kuhn box mesh of the unit cube, faces marked 1..6."""
    g = np.linspace(0, 1, n + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    c = np.stack([idx[i : n + i, j : n + j, k : n + k].reshape(-1) for i in (0, 1) for j in (0, 1) for k in (0, 1)], 1)
    paths = [(4, 2, 1), (4, 1, 2), (2, 4, 1), (2, 1, 4), (1, 4, 2), (1, 2, 4)]
    mesh = tp.TetMesh(pts, np.concatenate([c[:, [0, p[0], p[0] + p[1], 7]] for p in paths])).oriented()
    faces, _ = mesh.boundary_faces()
    cen = pts[faces].mean(1)
    mk = np.zeros(len(faces), np.int32)
    for ax in range(3):
        mk[np.isclose(cen[:, ax], 0)] = 2 * ax + 1
        mk[np.isclose(cen[:, ax], 1)] = 2 * ax + 2
    return mesh.replace(faces=faces, face_markers=mk)


def marker_area(mesh: tp.TetMesh, marker: int) -> float:
    t = mesh.points[mesh.faces[mesh.face_markers == marker]]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


# ----------------------------------------------------------------------------- the pieces


def test_mass_tables_are_the_element_mass_matrices():
    m1 = mass_table(1)
    assert np.allclose(m1, (np.eye(4) + 1) / 20)
    m2 = mass_table(2)
    # int phi = |K| (-1/20) at vertices, |K| (1/5) at edge midpoints; the basis sums to 1
    assert np.allclose(m2.sum(1), [-0.05] * 4 + [0.2] * 6)
    assert np.isclose(m2.sum(), 1.0)
    assert np.allclose(m2, m2.T) and np.linalg.eigvalsh(m2).min() > 0


@pytest.mark.parametrize("order", [1, 2])
def test_zz_is_zero_on_a_solution_the_space_holds(order):
    # P1 holds a linear V; P2 a harmonic quadratic: the recovered gradient is the exact one
    mesh = box(3)
    v = (lambda p: 2 * p[:, 0] - p[:, 2]) if order == 1 else (lambda p: p[:, 0] ** 2 - p[:, 1] ** 2 + p[:, 2])
    sol = fem.solve_laplace(mesh, {k: v for k in range(1, 7)}, order=order)
    eta2, info = zz_estimate(sol)
    assert eta2.shape == (mesh.n_tets,)
    assert info["relative"] < 1e-10
    if order == 1:  # and P1 misses the quadratic: the estimate sees it
        q = fem.solve_laplace(mesh, {k: (lambda p: p[:, 0] ** 2 - p[:, 1] ** 2) for k in range(1, 7)})
        assert zz_estimate(q)[1]["relative"] > 1e-2


def test_budget_mark_keeps_the_worst_that_fit():
    eta2 = np.array([1.0, 5.0, 0.5, 3.0, 0.5, 2.0])
    marked = np.array([0, 1, 3, 5])
    assert budget_mark(eta2, marked, 100, 1000, 10.0).tolist() == [0, 1, 3, 5]  # room for 90
    assert budget_mark(eta2, marked, 100, 145, 10.0).tolist() == [1, 3]  # room for 2 (85 %): the worst two
    assert budget_mark(eta2, marked, 100, 105, 10.0).tolist() == []  # no room
    assert budget_mark(eta2, marked, 100, 100, 10.0).tolist() == []


def test_dorfler_marks_the_fewest_tets_holding_theta():
    eta2 = np.array([1.0, 5.0, 0.5, 3.0, 0.5])
    assert dorfler_mark(eta2, 0.5).tolist() == [1]  # 5 of 10
    assert dorfler_mark(eta2, 0.6).tolist() == [1, 3]
    assert dorfler_mark(np.zeros(3), 0.5).tolist() == []


# ----------------------------------------------------------------------------- the loop


@requires_tetgen
@pytest.mark.parametrize("order, band", [(1, (0.85, 1.15)), (2, (0.7, 1.1))])
def test_effectivity_on_concentric_spheres(order, band):
    res = fem.adapt(shells(), {1: v_exact, 2: v_exact}, order=order, tol=1e-9, max_levels=3, max_tets=60_000,
                    keep_solutions=True)
    assert len(res.levels) == 3 and res.stopped == "max_levels"
    true = np.array([true_error(lv.solution) for lv in res.levels])
    est = np.array([lv.estimate for lv in res.levels])
    eff = est / true
    assert np.all((band[0] < eff) & (eff < band[1])), (eff, true)
    assert np.all(np.diff(true) < 0), true  # the error decreases level by level
    assert np.all(np.diff([lv.n_tets for lv in res.levels]) > 0)


@requires_tetgen
def test_budget_stops_with_the_levels_so_far_and_markers_kept():
    mesh = shells()
    area0 = {k: marker_area(mesh, k) for k in (1, 2)}
    res = fem.adapt(mesh, {1: 1.0, 2: 0.0}, tol=1e-9, max_tets=12_000)
    assert res.stopped == "max_tets"
    assert 1 <= len(res.levels) < 30
    assert all(lv.n_tets <= 12_000 for lv in res.levels)
    assert res.mesh.n_tets == res.levels[-1].n_tets and res.solution.mesh is res.mesh
    assert set(np.unique(res.mesh.face_markers)) == {1, 2}
    assert np.isclose(res.mesh.volume(), mesh.volume(), rtol=1e-12)
    for k, a in area0.items():
        assert np.isclose(marker_area(res.mesh, k), a, rtol=1e-10)
    # the capacitance comes from the energy and converges from above (Dirichlet principle)
    caps = [lv.capacitance for lv in res.levels]
    assert np.all(np.diff(caps) < 0)


@requires_tetgen
def test_tol_stops_and_capacitor_from_a_plc():
    plc = tp.geometry.MODELS["capacitor"]().to_plc()
    res = fem.adapt(plc, {1: 1.0, 2: 0.0}, tol=0.08, max_tets=50_000)
    assert res.stopped == "tol", res.rows()
    assert res.levels[-1].relative_energy <= 0.08 < res.levels[0].relative_energy
    assert set(np.unique(res.mesh.face_markers)) == {1, 2, 3}
    assert "adapt" in tp.__dir__() and tp.adapt is fem.adapt
    md = res.to_markdown()
    assert md.count("\n") == len(res.levels) + 1


def test_bad_options():
    mesh = box(2)
    d = {1: 1.0, 2: 0.0}
    for kw, word in [({"tol": 0}, "tol"), ({"tol": float("nan")}, "tol"), ({"theta": 1.0}, "theta"),
                     ({"volume_factor": 1.0}, "volume_factor"), ({"max_tets": 0}, "max_tets"),
                     ({"max_levels": 0}, "max_levels"), ({"permittivity": np.ones(mesh.n_tets)}, "per-tet")]:
        with pytest.raises(OptionError, match=word):
            fem.adapt(mesh, d, **kw)


def test_a_failing_refinement_keeps_the_levels_so_far():
    """TetGen 1.5 -r aborts (insphere_s assertion) on cube-sphere shells after a level or two:
    adapt returns the levels it has, with TetGen's message, instead of losing them."""
    from test_fem import shell_mesh

    r = tp.fem.adapt(shell_mesh(4), dirichlet={1: 1.0, 2: 0.0}, tol=1e-6, max_tets=150_000)
    assert r.levels and r.solution is not None
    if r.stopped == "backend_error":
        assert "TetGen" in r.error
    else:  # a TetGen that does not abort here: the loop ends for one of the other reasons
        assert r.stopped in ("tol", "max_tets", "max_levels", "flat_tets") and r.error == ""
