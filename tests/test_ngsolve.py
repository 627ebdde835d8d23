"""TetMesh.to_ngsolve(): materials and boundaries by name, and an NGSolve solve that matches tetpipe's."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_tetgen
from test_xdmf import kuhn_box

import tetpipe as tp

ngs = pytest.importorskip("ngsolve", reason="NGSolve is not installed (the ngsolve extra)")

EPS0 = 8.8541878128e-14  # F/cm


def test_names_volumes_areas_and_normals():
    mesh = kuhn_box(4)
    m = mesh.to_ngsolve()
    assert (m.nv, m.ne) == (mesh.n_points, mesh.n_tets)
    assert sorted(set(m.GetMaterials())) == ["region1", "region2"]
    assert sorted(set(m.GetBoundaries())) == ["marker1", "marker2", "marker3", "marker4"]
    assert ngs.Integrate(1, m) == pytest.approx(mesh.volume(), rel=1e-12)
    for r, v in mesh.region_volumes().items():
        assert ngs.Integrate(1, m, definedon=m.Materials(f"region{r}")) == pytest.approx(v, rel=1e-12)
    for k, a in mesh.marker_areas().items():  # marker 4 is the interface x = 0
        assert ngs.Integrate(1, m, ngs.BND, definedon=m.Boundaries(f"marker{k}")) == pytest.approx(a, rel=1e-12)
    # outer faces point out of the mesh: the divergence theorem for x gives 3 x volume
    n, xyz = ngs.specialcf.normal(3), ngs.CoefficientFunction((ngs.x, ngs.y, ngs.z))
    flux = ngs.Integrate(n * xyz, m, ngs.BND, definedon=m.Boundaries("marker1|marker2|marker3"))
    assert flux == pytest.approx(3 * mesh.volume(), rel=1e-12)


def ngsolve_capacitance(m, order: int, volts: float = 3500.0, tol: float = 1e-12) -> float:
    """NGSolve's documented Poisson path: H1 with Dirichlet boundaries, preconditioned CG (solvers.BVP)."""
    fes = ngs.H1(m, order=order, dirichlet="marker1|marker2")
    u, v = fes.TnT()
    a = ngs.BilinearForm(EPS0 * ngs.grad(u) * ngs.grad(v) * ngs.dx)
    # h1amg for P1; for P2 on a mesh this small Jacobi ("local") is the quickest (bddc: 5-8x slower here)
    pre = ngs.Preconditioner(a, "h1amg" if order == 1 else "local")
    a.Assemble()
    f = ngs.LinearForm(fes).Assemble()
    gfu = ngs.GridFunction(fes)
    gfu.Set(m.BoundaryCF({"marker1": volts, "marker2": 0.0}, default=0), ngs.BND)
    ngs.solvers.BVP(bf=a, lf=f, gf=gfu, pre=pre, tol=tol, maxsteps=2000, print=False)
    energy = 0.5 * ngs.Integrate(EPS0 * ngs.grad(gfu) * ngs.grad(gfu), m, order=2 * order)
    return 2 * energy / volts**2


@pytest.fixture(scope="module")
def capacitor():
    return tp.tetrahedralize(tp.geometry.MODELS["capacitor"]().to_plc(), max_volume=2e-9, radius_edge=1.414)


@requires_tetgen
@pytest.mark.parametrize("order", [1, 2])
def test_ngsolve_solve_matches_tetpipe_capacitance(capacitor, order):
    mesh = capacitor
    c_tp = tp.fem.solve_laplace(mesh, {1: 3500.0, 2: 0.0}, permittivity=EPS0, order=order, rtol=1e-12).capacitance()
    c_ng = ngsolve_capacitance(mesh.to_ngsolve(), order)
    assert abs(c_ng / c_tp - 1) < 1e-6, (c_ng, c_tp)
    assert np.isfinite(c_tp) and c_tp > 0
