"""tetpipe.fem: exactness, convergence against closed forms, a scikit-fem cross-check, API.

Sphere meshes: two concentric "cube spheres" (a cube's N x N face grids pushed
onto the sphere, equiangular, so N can be any integer and the refinement levels
need not double), all vertices exactly on the spheres, meshed by TetGen with
``-Y`` (no Steiner points on the boundary, so the surface is refined together
with the volume) and a volume bound ~ regular tet of the surface edge.
"""

from __future__ import annotations

import doctest
import functools
import warnings

import numpy as np
import pytest
from _shapes import cube_sphere
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe import fem
from tetpipe.errors import OptionError, SolverError

# ----------------------------------------------------------------------------- meshes


def box_mesh(n: int, lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0), marker_offset: int = 0) -> tp.TetMesh:
    """Structured Kuhn mesh of a box, 6 tets per cell; faces marked 1..6 (-x, +x, -y, +y, -z, +z)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    g = [np.linspace(lo[k], hi[k], n + 1) for k in range(3)]
    pts = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    corner = np.stack(
        [idx[i : n + i, j : n + j, k : n + k].reshape(-1) for i in (0, 1) for j in (0, 1) for k in (0, 1)], 1
    )  # corner c has bits x=4, y=2, z=1
    paths = [(4, 2, 1), (4, 1, 2), (2, 4, 1), (2, 1, 4), (1, 4, 2), (1, 2, 4)]
    tets = np.concatenate([corner[:, [0, p[0], p[0] + p[1], 7]] for p in paths])
    mesh = tp.TetMesh(pts, tets).oriented()
    faces, _ = mesh.boundary_faces()
    cen = pts[faces].mean(1)
    mk = np.zeros(len(faces), np.int32)
    for ax in range(3):
        mk[np.isclose(cen[:, ax], lo[ax])] = 2 * ax + 1 + marker_offset
        mk[np.isclose(cen[:, ax], hi[ax])] = 2 * ax + 2 + marker_offset
    return mesh.replace(faces=faces, face_markers=mk)




@functools.cache
def shell_mesh(n: int, radii: tuple[float, ...] = (1.0, 1.5)) -> tp.TetMesh:
    """Concentric spheres meshed by TetGen; sphere k has marker k + 1; layer k region k + 1.

    The inner sphere has `n` cells per cube edge, the others proportionally more
    (same surface edge length h = pi a / (2 n)); the volume bound is that of a
    regular tet of edge h.
    """
    pts, tris, mks = [], [], []
    off = 0
    for k, r in enumerate(radii):
        p, t = cube_sphere(int(round(n * r / radii[0])))
        pts.append(r * p)
        tris.append(t + off)
        mks.append(np.full(len(t), k + 1))
        off += len(p)
    mid = 0.5 * (np.asarray(radii[:-1]) + np.asarray(radii[1:]))
    regions = [(rm, 0.0, 0.0, k + 1, -1.0) for k, rm in enumerate(mid)] if len(radii) > 2 else ()
    plc = tp.PLC.from_triangles(
        np.concatenate(pts), np.concatenate(tris), np.concatenate(mks), holes=[(0.0, 0.0, 0.0)], regions=regions
    )
    h = np.pi / 2 * radii[0] / n
    return tp.tetrahedralize(plc, backend="tetgen", max_volume=h**3 / (6 * np.sqrt(2)), radius_edge=1.4, switches="Y")


@functools.cache
def tetgen_box(max_volume: float) -> tp.TetMesh:
    """The unit cube meshed by TetGen (Steiner points inside and on the faces), faces marked 1..6."""
    p, t = cube_sphere(1)  # 8 points on the sphere: the cube's corners, scaled below
    pts = np.round(0.5 * (p * np.sqrt(3) + 1))  # the unit cube [0, 1]^3
    cen = pts[t].mean(1)
    mk = np.zeros(len(t), np.int32)
    for ax in range(3):
        mk[np.isclose(cen[:, ax], 0)] = 2 * ax + 1
        mk[np.isclose(cen[:, ax], 1)] = 2 * ax + 2
    plc = tp.PLC.from_triangles(pts, t, mk)
    return tp.tetrahedralize(plc, backend="tetgen", max_volume=max_volume, radius_edge=1.4)


# A degree-6 tet rule (barycentric points, weights summing to 1), taken from scikit-fem
# so the error integrals are independent of our own element code.
def _quadrature() -> tuple[np.ndarray, np.ndarray]:
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTet

    x, w = get_quadrature(RefTet, 6)
    return np.column_stack([1 - x.sum(0), x.T]), 6.0 * w


def error_norms(sol, exact, exact_grad) -> tuple[float, float]:
    """L2 and energy (H1-seminorm) errors of `sol` against the exact potential on the mesh."""
    bary, w = _quadrature()
    m = sol.mesh
    xq = np.einsum("qi,mix->mqx", bary, m.points[m.tets])
    vol = m.signed_volumes()
    e0 = ((sol.evaluate(bary) - exact(xq)) ** 2 * w).sum(1) @ vol
    e1 = (((sol.gradient(bary) - exact_grad(xq)) ** 2).sum(-1) * w).sum(1) @ vol
    return float(np.sqrt(e0)), float(np.sqrt(e1))


def mesh_size(mesh: tp.TetMesh) -> float:
    """h = (volume / n_tets)^(1/3)."""
    return (mesh.volume() / mesh.n_tets) ** (1 / 3)


A_IN, B_OUT, V0 = 1.0, 1.5, 1.0
_K = V0 / (1 / A_IN - 1 / B_OUT)


def v_sphere(p):
    return _K * (1 / np.linalg.norm(p, axis=-1) - 1 / B_OUT)


def grad_v_sphere(p):
    r = np.linalg.norm(p, axis=-1)
    return -_K * p / r[..., None] ** 3


C_SPHERE = 4 * np.pi * A_IN * B_OUT / (B_OUT - A_IN)

# ----------------------------------------------------------------------------- exactness


@requires_tetgen
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("solver", ["direct", "cg"])
def test_patch_linear_on_tetgen_box(order, solver):
    mesh = tetgen_box(2e-3)
    assert mesh.n_points - len(np.unique(mesh.faces)) > 50  # there are interior nodes to get right

    def lin(p):
        return 1.0 + 2.0 * p[:, 0] - 3.0 * p[:, 1] + 0.5 * p[:, 2]

    sol = fem.solve_laplace(mesh, {k: lin for k in range(1, 7)}, order=order, solver=solver, rtol=1e-13)
    assert sol.info["solver"] == solver
    n = mesh.n_points
    dof_pts = mesh.points
    if order == 2:
        dof_pts = np.concatenate([dof_pts, mesh.points[sol.edges].mean(1)])
    assert len(sol.values) == len(dof_pts)
    np.testing.assert_allclose(sol.values, lin(dof_pts), rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol.potential, lin(mesh.points[:n]), rtol=0, atol=1e-10)
    np.testing.assert_allclose(sol.field(), np.tile([-2.0, 3.0, -0.5], (mesh.n_tets, 1)), atol=1e-9)


@requires_tetgen
def test_p2_reproduces_a_harmonic_quadratic_p1_does_not():
    mesh = tetgen_box(5e-3)

    def quad(p):
        return p[:, 0] ** 2 - p[:, 1] ** 2 + 2 * p[:, 1] * p[:, 2]

    d = {k: quad for k in range(1, 7)}
    s2 = fem.solve_laplace(mesh, d, order=2)
    np.testing.assert_allclose(s2.potential, quad(mesh.points), atol=1e-10)
    s1 = fem.solve_laplace(mesh, d, order=1)
    assert np.abs(s1.potential - quad(mesh.points)).max() > 1e-4


def test_layered_slab_per_region_permittivity():
    """Two dielectrics in series between plates: V piecewise linear, D continuous, C = 1 / (d1/e1 + d2/e2)."""
    mesh = box_mesh(6)
    zc = mesh.points[mesh.tets].mean(1)[:, 2]
    mesh = mesh.replace(tet_regions=np.where(zc < 0.5, 1, 2).astype(np.int32))
    e1, e2 = 1.0, 4.0
    sol = fem.solve_laplace(mesh, {5: 0.0, 6: 1.0}, permittivity={1: e1, 2: e2})
    # V(0.5) = (0.5 / e1) / (0.5 / e1 + 0.5 / e2)
    vm = (0.5 / e1) / (0.5 / e1 + 0.5 / e2)
    z = mesh.points[:, 2]
    exact = np.where(z <= 0.5, vm * z / 0.5, vm + (1 - vm) * (z - 0.5) / 0.5)
    np.testing.assert_allclose(sol.potential, exact, atol=1e-10)
    ez = sol.field()[:, 2]
    np.testing.assert_allclose(ez * sol.permittivity, -e1 * vm / 0.5, rtol=1e-9)  # D_z the same in both layers
    assert sol.capacitance() == pytest.approx(1 / (0.5 / e1 + 0.5 / e2), rel=1e-10)
    assert sol.energy() == pytest.approx(0.5 * sol.capacitance(), rel=1e-12)


# ----------------------------------------------------------------------------- convergence


def _study(order: int, levels: list[int]):
    hs, e0, e1 = [], [], []
    for n in levels:
        mesh = shell_mesh(n)
        sol = fem.solve_laplace(mesh, {1: v_sphere, 2: v_sphere}, order=order)
        a, b = error_norms(sol, v_sphere, grad_v_sphere)
        hs.append(mesh_size(mesh))
        e0.append(a)
        e1.append(b)
    r0 = np.polyfit(np.log(hs), np.log(e0), 1)[0]
    r1 = np.polyfit(np.log(hs), np.log(e1), 1)[0]
    return r0, r1, hs, e0, e1


@requires_tetgen
def test_concentric_spheres_p1_rates_and_capacitance():
    # Dirichlet data: the exact V (harmonic on all of R^3 minus 0) on the polyhedral
    # boundaries, so the error measured is the discretization error of the domain meshed.
    r0, r1, hs, e0, e1 = _study(1, [4, 6, 8, 11, 16])
    assert 1.8 < r0 < 2.6, (r0, hs, e0)
    assert 0.9 < r1 < 1.4, (r1, hs, e1)
    # the capacitance with the physical data (V0 on the inner sphere, 0 on the outer)
    mesh = shell_mesh(16)
    sol = fem.solve_laplace(mesh, {1: V0, 2: 0.0})
    assert sol.info["solver"] == "cg" and sol.info["residual"] <= 1e-10
    assert abs(sol.capacitance() / C_SPHERE - 1) < 5e-3
    # the discrete potential is bounded by its boundary values (maximum principle, up to rounding)
    assert sol.potential.min() > -1e-9 and sol.potential.max() < V0 + 1e-9


@requires_tetgen
def test_concentric_spheres_p2_rates():
    r0, r1, hs, e0, e1 = _study(2, [4, 6, 8, 11])
    assert 2.7 < r0 < 3.6, (r0, hs, e0)
    assert 1.8 < r1 < 2.5, (r1, hs, e1)


@requires_tetgen
def test_two_dielectric_layers_capacitance():
    a, c, b = 1.0, 1.25, 1.5
    mesh = shell_mesh(12, (a, c, b))
    assert set(mesh.regions.tolist()) == {1, 2} and 3 in mesh.markers
    e1, e2 = 2.0, 5.0
    sol = fem.solve_laplace(mesh, {1: 1.0, 3: 0.0}, permittivity={1: e1, 2: e2})
    exact = 4 * np.pi / ((1 / a - 1 / c) / e1 + (1 / c - 1 / b) / e2)
    assert abs(sol.capacitance() / exact - 1) < 5e-3
    swapped = fem.solve_laplace(mesh, {1: 1.0, 3: 0.0}, permittivity={1: e2, 2: e1}).capacitance()
    assert abs(swapped / sol.capacitance() - 1) > 0.05  # the regions really get different values


# ----------------------------------------------------------------------------- scikit-fem


def _skfem_solve(mesh: tp.TetMesh, order: int, dirichlet: dict[int, float], eps_tet: np.ndarray):
    import skfem
    from scipy.spatial import cKDTree
    from skfem.helpers import dot, grad

    m = skfem.MeshTet(np.ascontiguousarray(mesh.points.T), np.ascontiguousarray(mesh.tets.T))
    elem = skfem.ElementTetP1() if order == 1 else skfem.ElementTetP2()
    basis = skfem.Basis(m, elem)
    eps = basis.with_element(skfem.ElementTetP0()).interpolate(eps_tet)

    @skfem.BilinearForm
    def lap(u, v, w):
        return w.eps * dot(grad(u), grad(v))

    a = skfem.asm(lap, basis, eps=eps)
    # skfem's facets (sorted vertex triples) -> our face markers
    n = mesh.n_points
    fk = np.sort(m.facets.T, axis=1)
    key_sk = (fk[:, 0] * n + fk[:, 1]) * n + fk[:, 2]
    ours = np.sort(mesh.faces, axis=1)
    key_ours = (ours[:, 0] * n + ours[:, 1]) * n + ours[:, 2]
    x = np.zeros(basis.N)
    dofs = []
    for mk, val in dirichlet.items():
        facets = np.flatnonzero(np.isin(key_sk, key_ours[mesh.face_markers == mk]))
        d = basis.get_dofs(facets=facets).all()
        x[d] = val
        dofs.append(d)
    x = skfem.solve(*skfem.condense(a, x=x, D=np.unique(np.concatenate(dofs))))
    # map skfem's dofs to ours by location (vertices, then edge midpoints)
    return x, cKDTree(basis.doflocs.T)


@requires_tetgen
@pytest.mark.parametrize("order", [1, 2])
def test_against_scikit_fem_same_mesh(order):
    pytest.importorskip("skfem")
    mesh = shell_mesh(5, (1.0, 1.25, 1.5))
    eps = {1: 2.0, 2: 5.0}
    d = {1: 3500.0, 3: 0.0}
    ours = fem.solve_laplace(mesh, d, permittivity=eps, order=order, solver="cg", rtol=1e-13)
    x_sk, tree = _skfem_solve(mesh, order, d, ours.permittivity)
    pts = mesh.points if order == 1 else np.concatenate([mesh.points, mesh.points[ours.edges].mean(1)])
    dist, idx = tree.query(pts)
    assert dist.max() < 1e-12 and len(np.unique(idx)) == len(pts) == len(x_sk)
    rel = np.abs(ours.values - x_sk[idx]).max() / np.abs(x_sk).max()
    assert rel < 1e-8, rel


# ----------------------------------------------------------------------------- API


def test_parallel_plates_field_energy_capacitance():
    mesh = box_mesh(4, hi=(2.0, 3.0, 0.5))
    sol = fem.solve_laplace(mesh, {5: 0.0, 6: 10.0}, permittivity=3.0)
    np.testing.assert_allclose(sol.field(), np.tile([0.0, 0.0, -20.0], (mesh.n_tets, 1)), atol=1e-9)
    np.testing.assert_allclose(sol.field("vertices"), np.tile([0.0, 0.0, -20.0], (mesh.n_tets, 4, 1)), atol=1e-9)
    assert sol.capacitance() == pytest.approx(3.0 * 6.0 / 0.5, rel=1e-10)
    assert sol.energy() == pytest.approx(0.5 * 3.0 * 20.0**2 * 3.0, rel=1e-10)
    assert set(sol.info["seconds"]) >= {"assemble", "setup", "solve", "total"}
    assert sol.info["residual"] < 1e-10
    with pytest.raises(ValueError):
        sol.potential[0] = 1.0  # read-only


def test_section_of_a_box():
    mesh = box_mesh(5)
    sol = fem.solve_laplace(mesh, {k: (lambda p: 3 * p[:, 0] + p[:, 2]) for k in range(1, 7)})
    # a plane between grid planes
    sec = sol.section((0.37, 0.0, 0.0), (2.0, 0.0, 0.0))
    assert sec.area() == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(sec.points[:, 0], 0.37, atol=1e-14)
    np.testing.assert_allclose(sec.values, 3 * 0.37 + sec.points[:, 2], atol=1e-10)
    lo, hi = mesh.points[mesh.tets][..., 0].min(1), mesh.points[mesh.tets][..., 0].max(1)
    expected = np.flatnonzero((lo <= 0.37) & (hi >= 0.37))
    np.testing.assert_array_equal(sec.tets, expected)
    assert len(expected) == 6 * 25  # one layer of cells
    # a plane through grid nodes: the tets of both neighbouring layers touch it
    sec2 = sol.section((0.4, 0.0, 0.0), (1.0, 0.0, 0.0))
    touch = np.flatnonzero(np.isclose(lo, 0.4) | np.isclose(hi, 0.4) | ((lo < 0.4) & (hi > 0.4)))
    np.testing.assert_array_equal(sec2.tets, touch)
    assert sec2.area() == pytest.approx(1.0, rel=1e-12)  # the in-plane faces counted once
    # an oblique plane: area of the cut of the unit cube by x + y + z = 1.5 (regular hexagon)
    sec3 = sol.section((0.5, 0.5, 0.5), (1.0, 1.0, 1.0))
    assert sec3.area() == pytest.approx(3 * np.sqrt(3) / 4, rel=1e-12)
    assert set(np.unique(sec3.polygon_tets)) <= set(sec3.tets.tolist())
    # missing the mesh
    assert sol.section((5.0, 0, 0), (1.0, 0, 0)).n_tets == 0


@requires_tetgen
def test_p2_section_values_follow_the_quadratic():
    mesh = tetgen_box(5e-3)

    def quad(p):
        return p[:, 0] ** 2 - p[:, 1] ** 2

    sol = fem.solve_laplace(mesh, {k: quad for k in range(1, 7)}, order=2)
    sec = sol.section((0.5, 0.5, 0.5), (0.3, 1.0, -0.2))
    np.testing.assert_allclose(sec.values, quad(sec.points), atol=1e-10)


def test_plot_section(tmp_path):
    mpl = pytest.importorskip("matplotlib")
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    mesh = box_mesh(4)
    sol = fem.solve_laplace(mesh, {5: 0.0, 6: 100.0})
    ax = sol.plot_section((0.5, 0.5, 0.5), (1.0, 0.0, 0.0), lines=5)
    assert len(ax.collections) >= 2
    ax.figure.savefig(tmp_path / "s.png")
    plt.close(ax.figure)
    assert (tmp_path / "s.png").stat().st_size > 1000


@pytest.mark.parametrize("order", [1, 2])
def test_save_vtu_round_trip(tmp_path, order):
    meshio = pytest.importorskip("meshio")
    mesh = box_mesh(3)
    sol = fem.solve_laplace(mesh, {5: 0.0, 6: 1.0}, order=order)
    path = sol.save(tmp_path / "sol.vtu")
    back = meshio.read(path)
    np.testing.assert_allclose(back.point_data["potential"], sol.values)
    np.testing.assert_allclose(back.cell_data["field"][0], sol.field())
    assert back.cells[0].type == ("tetra" if order == 1 else "tetra10")
    assert [p.name for p in tmp_path.iterdir()] == ["sol.vtu"]  # no temporary left behind
    with pytest.raises(OptionError, match="vtu"):
        sol.save(tmp_path / "sol.vtk")


def test_errors():
    mesh = box_mesh(2)
    with pytest.raises(SolverError, match="no Dirichlet data"):
        fem.solve_laplace(mesh, {})
    with pytest.raises(SolverError, match=r"marker 9 is not a face marker.*\[1, 2, 3, 4, 5, 6\]"):
        fem.solve_laplace(mesh, {1: 0.0, 9: 1.0})
    with pytest.raises(OptionError, match="order"):
        fem.solve_laplace(mesh, {1: 0.0}, order=3)
    with pytest.raises(OptionError, match="solver"):
        fem.solve_laplace(mesh, {1: 0.0}, solver="lu")
    with pytest.raises(OptionError, match="rtol"):
        fem.solve_laplace(mesh, {1: 0.0}, rtol=0.0)
    with pytest.raises(OptionError, match=r"no value for region attribute\(s\) \[0\]"):
        fem.solve_laplace(mesh, {1: 0.0}, permittivity={1: 2.0})
    with pytest.raises(OptionError, match="> 0"):
        fem.solve_laplace(mesh, {1: 0.0}, permittivity=-1.0)
    with pytest.raises(OptionError, match=r"must map points \(k, 3\) to \(k,\)"):
        fem.solve_laplace(mesh, {1: lambda p: p})
    with pytest.raises(OptionError, match="number or a function"):
        fem.solve_laplace(mesh, {1: "high"})
    with pytest.raises(SolverError, match="orient"):
        fem.solve_laplace(mesh.replace(tets=mesh.tets[:, [1, 0, 2, 3]]), {1: 0.0})
    with pytest.warns(UserWarning, match="different value"):
        fem.solve_laplace(mesh, {1: 0.0, 3: 1.0})  # the two faces share an edge
    with pytest.raises(SolverError, match="zero"):
        fem.solve_laplace(mesh, {1: 2.0}).capacitance()


def test_p1_blocked_assembly_equals_one_block(monkeypatch):
    """Blocks of tets (here 11, tets shuffled so blocks share few edges) sum to the one-block matrix."""
    from tetpipe import _assembly

    rng = np.random.default_rng(7)
    mesh = box_mesh(12)  # 10368 tets
    mesh = mesh.replace(tets=mesh.tets[rng.permutation(mesh.n_tets)])
    eps = rng.uniform(1.0, 4.0, mesh.n_tets)
    dirichlet = {1: 0.0, 2: lambda p: 1.0 + p[:, 1] ** 2}

    def run():
        sol = fem.solve_laplace(mesh, dirichlet, permittivity=eps, solver="direct")
        return sol, sol.capacitance(), sol.tet_energy()

    one, c_one, e_one = run()
    monkeypatch.setattr(_assembly, "P1_BLOCK", 1000)
    assert len(_assembly._blocks(mesh.n_tets)) == 11
    blk, c_blk, e_blk = run()
    assert blk.info["nnz"] == one.info["nnz"]
    np.testing.assert_allclose(blk.potential, one.potential, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(e_blk, e_one, rtol=1e-12, atol=1e-12 * e_one.max())
    assert c_blk == pytest.approx(c_one, rel=1e-12)
    # the same matrix and right-hand side, entry by entry
    fmap = np.full(mesh.n_points, -1, np.int32)
    free = ~one.dirichlet_mask
    fmap[free] = np.arange(int(free.sum()))
    args = (mesh.points, mesh.tets, eps, fmap, one.dirichlet_mask, one.values)
    a_blk, b_blk = _assembly._assemble_p1(*args)
    monkeypatch.setattr(_assembly, "P1_BLOCK", 2**30)
    a_one, b_one = _assembly._assemble_p1(*args)
    assert a_blk.indices.dtype == np.int32
    assert abs(a_blk - a_one).max() <= 1e-13 * abs(a_one).max()
    np.testing.assert_allclose(b_blk, b_one, rtol=1e-12, atol=1e-13 * np.abs(b_one).max())
    # a flipped tet in a later block is reported with its index in the mesh
    monkeypatch.setattr(_assembly, "P1_BLOCK", 1000)
    tets = mesh.tets.copy()
    tets[[5000, 9000]] = tets[[5000, 9000]][:, [1, 0, 2, 3]]
    with pytest.raises(SolverError, match=r"^2 tets are not positively oriented \(first: tet 5000,"):
        fem.solve_laplace(mesh.replace(tets=tets), dirichlet)


def test_p2_blocked_assembly_equals_full_element_matrices(monkeypatch):
    """P2 in blocks of tets (upper triplets, diagonal and Dirichlet columns per block) gives the
    matrix and right-hand side of all (m, 10, 10) element matrices at once, and the same solution."""
    import scipy.sparse as sp

    from tetpipe import _assembly

    rng = np.random.default_rng(11)
    mesh = box_mesh(6)  # 1296 tets
    mesh = mesh.replace(tets=mesh.tets[rng.permutation(mesh.n_tets)])
    eps = rng.uniform(1.0, 4.0, mesh.n_tets)
    dirichlet = {1: 0.0, 2: lambda p: 1.0 + p[:, 1] ** 2}
    one = fem.solve_laplace(mesh, dirichlet, permittivity=eps, order=2, solver="direct")
    monkeypatch.setattr(_assembly, "P2_BLOCK", 100)
    assert len(_assembly._blocks(mesh.n_tets, order=2)) == 13
    blk = fem.solve_laplace(mesh, dirichlet, permittivity=eps, order=2, solver="direct")
    assert blk.info["nnz"] == one.info["nnz"]
    np.testing.assert_allclose(blk.potential, one.potential, rtol=1e-12, atol=1e-12)
    assert blk.capacitance() == pytest.approx(one.capacitance(), rel=1e-12)
    # entry by entry against the full element matrices, summed here without blocks
    is_d, g, tet_dofs = one.dirichlet_mask, one.values, one.tet_dofs
    fmap = np.full(len(is_d), -1, np.int32)
    fmap[~is_d] = np.arange(int((~is_d).sum()))
    n_free = int((~is_d).sum())
    grads, vol = _assembly._barycentric_gradients(mesh.points, mesh.tets)
    ke = _assembly._element_matrices(grads, eps * vol, _assembly._stiffness_table(2))
    fl = fmap[tet_dofs]
    r, c = np.repeat(fl, 10, axis=1).reshape(-1), np.tile(fl, (1, 10)).reshape(-1)
    keep = (r >= 0) & (c >= 0)
    a_ref = sp.coo_matrix((ke.reshape(-1)[keep], (r[keep], c[keep])), shape=(n_free, n_free)).tocsr()
    contrib = -np.einsum("mij,mj->mi", ke, np.where(is_d, g, 0.0)[tet_dofs])
    b_ref = np.bincount(fl[fl >= 0], weights=contrib[fl >= 0], minlength=n_free)
    a_blk, b_blk = _assembly._assemble_general(mesh.points, mesh.tets, tet_dofs, 2, eps, fmap, is_d, g)
    assert a_blk.indices.dtype == np.int32
    assert abs(a_blk - a_blk.T).max() == 0.0  # the upper triangle mirrored: exactly symmetric
    assert abs(a_blk - a_ref).max() <= 1e-13 * abs(a_ref).max()
    np.testing.assert_allclose(b_blk, b_ref, rtol=1e-12, atol=1e-13 * np.abs(b_ref).max())
    # a flipped tet in a later block is reported with its index in the mesh
    tets = mesh.tets.copy()
    tets[[700, 1200]] = tets[[700, 1200]][:, [1, 0, 2, 3]]
    with pytest.raises(SolverError, match=r"^2 tets are not positively oriented \(first: tet 700,"):
        fem.solve_laplace(mesh.replace(tets=tets), dirichlet, order=2)


def test_floating_region_is_an_error():
    a = box_mesh(2)
    b = box_mesh(2, lo=(2.0, 0, 0), hi=(3.0, 1, 1), marker_offset=10)
    both = tp.TetMesh(
        np.concatenate([a.points, b.points]),
        np.concatenate([a.tets, b.tets + a.n_points]),
        tet_regions=np.r_[np.full(a.n_tets, 1), np.full(b.n_tets, 7)].astype(np.int32),
        faces=np.concatenate([a.faces, b.faces + a.n_points]),
        face_markers=np.concatenate([a.face_markers, b.face_markers]),
    )
    with pytest.raises(SolverError, match=r"1 of 2 connected parts.*region attribute\(s\) \[7\]"):
        fem.solve_laplace(both, {1: 0.0, 2: 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = fem.solve_laplace(both, {1: 0.0, 2: 1.0, 11: 5.0})
    assert np.allclose(sol.potential[a.n_points :], 5.0)


def test_doctests():
    res = doctest.testmod(fem, optionflags=doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0
