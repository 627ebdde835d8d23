"""The finite-element machinery behind :func:`tetpipe.fem.solve_laplace`: reference-element
tables (P1, P2), element gradients and matrices, edge numbering, permittivity and Dirichlet
data, and the vectorized assembly (``coo_matrix(...).tocsr()`` sums the duplicates)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ._kernels.tets import TET_EDGES, TRI_EDGES
from ._typing import ArrayLike, FloatArray, IntArray
from .errors import OptionError, SolverError
from .mesh import TetMesh

DirichletValue = float | Callable[[FloatArray], ArrayLike]


# ---------------------------------------------------------------------------------------
# reference-element tables
# ---------------------------------------------------------------------------------------
def _grad_coeffs(order: int) -> np.ndarray:
    """(nb, 4, 4) table A with grad(phi_a) = sum_{k,l} A[a, k, l] * lam_l * grad(lam_k).

    P1: phi_i = lam_i, so grad phi_i = grad lam_i = sum_l lam_l grad lam_i.
    P2: phi_i = lam_i (2 lam_i - 1) -> (4 lam_i - sum_l lam_l) grad lam_i;
        phi_ij = 4 lam_i lam_j -> 4 lam_i grad lam_j + 4 lam_j grad lam_i.
    """
    if order == 1:
        a = np.zeros((4, 4, 4))
        for i in range(4):
            a[i, i, :] = 1.0
        return a
    a = np.zeros((10, 4, 4))
    for i in range(4):
        a[i, i, :] = -1.0
        a[i, i, i] += 4.0
    for e, (i, j) in enumerate(TET_EDGES):
        a[4 + e, j, i] += 4.0
        a[4 + e, i, j] += 4.0
    return a


def _stiffness_table(order: int) -> np.ndarray:
    """(nb*nb, 16) table T with K_e[a, b] = vol * sum_{kq} T[ab, kq] (grad lam_k . grad lam_q).

    Uses the exact integral of lam_l lam_n over a tet: vol (1 + delta_ln) / 20.
    """
    a = _grad_coeffs(order)
    mass = (np.ones((4, 4)) + np.eye(4)) / 20.0
    t = np.einsum("akl,bqn,ln->abkq", a, a, mass)
    nb = a.shape[0]
    return t.reshape(nb * nb, 16)


def _basis_values(order: int, bary: FloatArray) -> FloatArray:
    """(q, nb) basis functions at barycentric points `bary` (q, 4)."""
    if order == 1:
        return bary.copy()
    v = np.empty((len(bary), 10))
    v[:, :4] = bary * (2.0 * bary - 1.0)
    v[:, 4:] = 4.0 * bary[:, TET_EDGES[:, 0]] * bary[:, TET_EDGES[:, 1]]
    return v


def _gradients_cm(points: FloatArray, tets: IntArray) -> tuple[FloatArray, FloatArray]:
    """Gradients of the barycentric coordinates, component-major, and volumes.

    Returns
    -------
    grads : (3, 4, m) float64
        ``grads[x, k, t]`` is component x of grad(lam_k) on tet t (constant).
    vol : (m,) float64
        Signed volume (positive for a positively oriented tet).
    """
    tt = np.ascontiguousarray(tets.T)
    # one contiguous (4, m) array per coordinate: 1-D kernels, no (m, 3) temporaries
    x = [np.ascontiguousarray(points[:, k])[tt] for k in range(3)]
    e = [[x[k][i] - x[k][0] for k in range(3)] for i in (1, 2, 3)]

    def cross(a: list, b: list) -> list:
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    # grad lam_1 = (e2 x e3) / det etc., det = e1 . (e2 x e3) = 6 vol
    c = [cross(e[1], e[2]), cross(e[2], e[0]), cross(e[0], e[1])]
    det = e[0][0] * c[0][0] + e[0][1] * c[0][1] + e[0][2] * c[0][2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
    g = np.empty((3, 4, len(tets)))
    for k in range(3):
        for i in range(3):
            np.multiply(c[i][k], inv, out=g[k, i + 1])
        np.add(g[k, 1], g[k, 2], out=g[k, 0])
        g[k, 0] += g[k, 3]
        np.negative(g[k, 0], out=g[k, 0])
    return g, det / 6.0


def _barycentric_gradients(points: FloatArray, tets: IntArray) -> tuple[FloatArray, FloatArray]:
    """(m, 4, 3) gradients of the barycentric coordinates (a view) and (m,) volumes."""
    g, vol = _gradients_cm(points, tets)
    return g.transpose(2, 1, 0), vol


def _check_orientation(vol: FloatArray) -> None:
    if np.any(vol <= 0):
        bad = np.flatnonzero(vol <= 0)
        raise SolverError(
            f"{len(bad)} tets are not positively oriented (first: tet {bad[0]}, volume {vol[bad[0]]:.3g}); "
            "use TetMesh.oriented()"
        )


def _element_matrices(grads: FloatArray, weight: FloatArray, table: FloatArray) -> FloatArray:
    """(m, nb, nb) element stiffness matrices; `weight` (m,) is eps * vol."""
    gg = np.einsum("mkx,mqx->mkq", grads, grads).reshape(len(grads), 16)
    nb = int(round(np.sqrt(table.shape[0])))
    k = gg @ table.T
    k *= weight[:, None]
    return k.reshape(len(grads), nb, nb)


# ---------------------------------------------------------------------------------------
# dofs
# ---------------------------------------------------------------------------------------
def _edges(tets: IntArray, n_points: int) -> tuple[IntArray, IntArray]:
    """Unique edges of the tets.

    Returns
    -------
    edges : (e, 2) int64
        Sorted vertex pairs, lexicographically sorted.
    tet_edges : (m, 6) int64
        Edge id of each local edge (order of ``TET_EDGES``).
    """
    e = np.sort(tets[:, TET_EDGES], axis=2).reshape(-1, 2)
    key = e[:, 0] * np.int64(n_points) + e[:, 1]
    uniq, inv = np.unique(key, return_inverse=True)
    edges = np.stack([uniq // n_points, uniq % n_points], axis=1)
    return edges, inv.reshape(len(tets), 6)


def _lookup_edges(pairs: IntArray, edges: IntArray, n_points: int) -> IntArray:
    """(k,) edge ids of the vertex pairs (k, 2) in the sorted `edges`; -1 if absent."""
    s = np.sort(pairs, axis=1)
    key = s[:, 0] * np.int64(n_points) + s[:, 1]
    ekey = edges[:, 0] * np.int64(n_points) + edges[:, 1]
    pos = np.searchsorted(ekey, key)
    pos = np.minimum(pos, len(ekey) - 1)
    return np.where(ekey[pos] == key, pos, -1)


def _permittivity(mesh: TetMesh, permittivity: Any) -> FloatArray:
    """(m,) permittivity of each tet."""
    m = mesh.n_tets
    if permittivity is None:
        return np.ones(m)
    if isinstance(permittivity, Mapping):
        regions = mesh.regions
        missing = [int(r) for r in regions if int(r) not in permittivity]
        if missing:
            raise OptionError(
                f"`permittivity` has no value for region attribute(s) {missing}; "
                f"the mesh has regions {regions.tolist()}, the mapping gives {sorted(permittivity)}"
            )
        lut_keys = np.array(sorted(int(k) for k in permittivity), dtype=np.int64)
        lut_vals = np.array([float(permittivity[k]) for k in lut_keys], dtype=np.float64)
        eps = lut_vals[np.searchsorted(lut_keys, mesh.tet_regions)]
    elif np.ndim(permittivity) == 0:
        eps = np.full(m, float(permittivity))
    else:
        eps = np.asarray(permittivity, dtype=np.float64)
        if eps.shape != (m,):
            raise OptionError(
                f"`permittivity` must be a number, a {{region: value}} mapping or shape ({m},), got {eps.shape}"
            )
    if not np.all(np.isfinite(eps)) or np.any(eps <= 0):
        bad = np.flatnonzero(~(np.isfinite(eps) & (eps > 0)))
        raise OptionError(
            f"`permittivity` must be finite and > 0; tet {bad[0]} (region {int(mesh.tet_regions[bad[0]])}) "
            f"gets {eps[bad[0]]!r}"
        )
    return eps


def _dirichlet_values(
    mesh: TetMesh,
    dirichlet: Mapping[int, DirichletValue],
    order: int,
    edges: IntArray | None,
    dof_points: Callable[[IntArray], FloatArray],
    n_dofs: int,
) -> tuple[np.ndarray, FloatArray]:
    """Dirichlet mask (n_dofs,) bool and values (n_dofs,) float64 (0 where free)."""
    if not isinstance(dirichlet, Mapping) or len(dirichlet) == 0:
        raise SolverError(
            "no Dirichlet data: `dirichlet` must map at least one face marker to a value, "
            "e.g. {1: 3500.0, 2: 0.0}; with zero flux everywhere the potential is defined only up to a constant"
        )
    present = mesh.markers
    is_d = np.zeros(n_dofs, bool)
    vals = np.zeros(n_dofs)
    n = mesh.n_points
    for marker, value in dirichlet.items():
        try:
            mk = int(marker)
        except (TypeError, ValueError):
            raise OptionError(f"Dirichlet keys must be integer face markers, got {marker!r}") from None
        sel = mesh.faces[mesh.face_markers == mk]
        if len(sel) == 0:
            raise SolverError(
                f"Dirichlet marker {mk} is not a face marker of the mesh; "
                f"markers present: {present.tolist()} ({len(mesh.faces)} faces)"
            )
        dofs = np.unique(sel)
        if order == 2:
            eid = _lookup_edges(sel[:, TRI_EDGES].reshape(-1, 2), edges, n)
            if np.any(eid < 0):
                raise SolverError(f"faces with marker {mk} have edges that are not edges of any tet")
            dofs = np.concatenate([dofs, n + np.unique(eid)])
        if callable(value):
            xyz = dof_points(dofs)
            try:
                g = np.asarray(value(xyz), dtype=np.float64)
            except Exception as exc:
                raise OptionError(f"the Dirichlet function for marker {mk} failed on points (k, 3): {exc}") from exc
            if g.ndim == 0:
                g = np.full(len(dofs), float(g))
            if g.shape != (len(dofs),):
                raise OptionError(
                    f"the Dirichlet function for marker {mk} must map points (k, 3) to (k,), "
                    f"got shape {g.shape} for k = {len(dofs)}"
                )
        else:
            try:
                g = np.full(len(dofs), float(value))
            except (TypeError, ValueError):
                raise OptionError(
                    f"the Dirichlet value for marker {mk} must be a number or a function of points, got {value!r}"
                ) from None
        if not np.all(np.isfinite(g)):
            raise OptionError(f"the Dirichlet values for marker {mk} are not all finite")
        clash = is_d[dofs] & (np.abs(vals[dofs] - g) > 1e-12 * np.maximum(1.0, np.abs(g)))
        if np.any(clash):
            warnings.warn(
                f"{int(clash.sum())} dofs lie on faces of marker {mk} and of an earlier marker with a "
                f"different value; the value of marker {mk} (later in `dirichlet`) is used",
                stacklevel=3,
            )
        is_d[dofs] = True
        vals[dofs] = g
    return is_d, vals


def _floating_message(
    mesh: TetMesh, tet_dofs: IntArray, fmap: IntArray, a: sp.csr_matrix, touched: IntArray
) -> str | None:
    """Why the reduced system is singular, or None.

    A connected component of the free dofs' graph (the sparsity pattern of `a`,
    explicit zeros included) none of whose dofs shares a tet with a Dirichlet
    dof (`touched`: free indices that do) has no Dirichlet data.
    """
    n_free = a.shape[0]
    if n_free == 0:
        return None
    pattern = sp.csr_matrix((np.ones(a.nnz, np.int8), a.indices, a.indptr), shape=a.shape)
    ncomp, label = csgraph.connected_components(pattern, directed=False)
    has_d = np.zeros(ncomp, bool)
    has_d[label[touched]] = True
    if np.all(has_d):
        return None
    fl = fmap[tet_dofs]
    ok = fl >= 0
    bad = np.zeros(fl.shape, bool)
    bad[ok] = ~has_d[label[fl[ok]]]
    bad = bad.any(axis=1)
    regs = np.unique(mesh.tet_regions[bad]).tolist()
    first = int(np.flatnonzero(bad)[0])
    return (
        f"{int((~has_d).sum())} of {ncomp} connected parts of the mesh's free dofs have no Dirichlet face "
        f"(floating: {int(bad.sum())} tets, region attribute(s) {regs}, e.g. tet {first}); "
        "their potential is undetermined - add a Dirichlet marker on each part"
    )


#: tets per block of the P1 assembly and of the per-tet energy: the per-tet temporaries
#: (gradients, masks, triplets: about 0.5 kB a tet) live for one block only, not for the mesh
P1_BLOCK = 2**18
#: tets per block for P2 (and higher): a tet's (10, 10) element matrix, its 45 upper
#: triplets and their masks are about 3 kB, so blocks are 8x smaller than P1's
P2_BLOCK = 2**15


def _blocks(m: int, order: int = 1) -> range:
    """Start indices of the blocks of `P1_BLOCK` (or `P2_BLOCK`) tets (read at call time, so tests can lower them)."""
    return range(0, m, max(1, int(P1_BLOCK if order == 1 else P2_BLOCK)))


def _p1_block(
    points: FloatArray,
    tets: IntArray,
    eps: FloatArray,
    fmap: IntArray,
    is_d: np.ndarray,
    gd: FloatArray,
    diag: FloatArray,
    b: FloatArray,
) -> tuple[IntArray, IntArray, FloatArray] | None:
    """Upper-triangle triplets of one block of tets, or None if a tet is not positively oriented.

    Adds the block's diagonal to `diag` and its Dirichlet columns to `b`.
    """
    gr, vol = _gradients_cm(points, tets)
    if np.any(vol <= 0):
        return None
    wt = eps * vol
    del vol
    n_free = len(diag)
    tt = tets.T
    fl = fmap[tt]  # (4, k) free index or -1
    dl = is_d[tt]
    gl = gd[tt]
    for i in range(4):
        dii = (gr[0, i] * gr[0, i] + gr[1, i] * gr[1, i] + gr[2, i] * gr[2, i]) * wt
        f = fl[i] >= 0
        diag += np.bincount(fl[i][f], weights=dii[f], minlength=n_free)
    rows, cols, vals = [], [], []
    for i, j in TET_EDGES:
        kij = (gr[0, i] * gr[0, j] + gr[1, i] * gr[1, j] + gr[2, i] * gr[2, j]) * wt
        fi, fj = fl[i], fl[j]
        both = (fi >= 0) & (fj >= 0)
        rows.append(np.minimum(fi[both], fj[both]))
        cols.append(np.maximum(fi[both], fj[both]))
        vals.append(kij[both])
        s = (fi >= 0) & dl[j]
        b -= np.bincount(fi[s], weights=kij[s] * gl[j][s], minlength=n_free)
        s = (fj >= 0) & dl[i]
        b -= np.bincount(fj[s], weights=kij[s] * gl[i][s], minlength=n_free)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _general_block(
    points: FloatArray,
    tets: IntArray,
    tet_dofs: IntArray,
    table: FloatArray,
    eps: FloatArray,
    fmap: IntArray,
    gd: FloatArray,
    diag: FloatArray,
    b: FloatArray,
) -> tuple[IntArray, IntArray, FloatArray] | None:
    """Upper-triangle triplets of one block of tets (any order), or None if a tet is not positively oriented.

    Adds the block's diagonal to `diag` and its Dirichlet columns (``-K_ij g_j``) to `b`.
    """
    grads, vol = _barycentric_gradients(points, tets)
    if np.any(vol <= 0):
        return None
    ke = _element_matrices(grads, eps * vol, table)  # (k, nb, nb)
    del grads, vol
    n_free = len(diag)
    nb = tet_dofs.shape[1]
    fl = fmap[tet_dofs]  # (k, nb) free index or -1
    f = fl >= 0
    contrib = np.einsum("mij,mj->mi", ke, gd[tet_dofs])
    b -= np.bincount(fl[f], weights=contrib[f], minlength=n_free)
    del contrib
    ii = np.arange(nb)
    diag += np.bincount(fl[f], weights=ke[:, ii, ii][f], minlength=n_free)
    iu, ju = np.triu_indices(nb, 1)
    fi, fj = fl[:, iu], fl[:, ju]
    both = (fi >= 0) & (fj >= 0)
    fi, fj = fi[both], fj[both]
    return np.minimum(fi, fj), np.maximum(fi, fj), ke[:, iu, ju][both]


def _summed(
    rows: list[IntArray], cols: list[IntArray], vals: list[FloatArray], n: int
) -> tuple[IntArray, IntArray, FloatArray]:
    """The triplets of the lists (emptied) with duplicates summed (``coo -> csr``), row-major.

    Each list is concatenated and emptied in turn, so the pieces and their
    concatenation coexist for one array at a time.
    """
    r = np.concatenate(rows)
    rows.clear()
    c = np.concatenate(cols)
    cols.clear()
    v = np.concatenate(vals)
    vals.clear()
    m = sp.coo_matrix((v, (r, c)), shape=(n, n))
    del r, c, v
    m = m.tocsr()
    # the summed triplets own their memory (tocsr's arrays may be views of the unsummed length)
    c = m.indices.copy() if m.indices.base is not None else m.indices
    v = m.data.copy() if m.data.base is not None else m.data
    r = np.repeat(np.arange(n, dtype=c.dtype), np.diff(m.indptr))
    return r, c, v


def _assemble_p1(
    points: FloatArray, tets: IntArray, eps: FloatArray, fmap: IntArray, is_d: np.ndarray, g: FloatArray
) -> tuple[sp.csr_matrix, FloatArray]:
    """Reduced P1 stiffness matrix (n_free, n_free) and right-hand side (n_free,), edge by edge.

    Each tet adds ``w (grad lam_i . grad lam_j)`` (``w = eps vol``) to each of its
    6 edges and ``w |grad lam_i|^2`` to the diagonal.  Only the upper triangle (6
    triplets per tet, not 16) goes through ``coo -> csr``; the summed triangle is
    then mirrored, much cheaper than converting all 16 triplets per tet.
    Dirichlet columns go to the right-hand side, ``b_i = -sum_j K_ij g_j``.
    The tets go in blocks of `P1_BLOCK` (see :func:`_assemble_blocks`).
    """
    n_free = int(fmap.max()) + 1 if len(fmap) else 0
    gd = np.where(is_d, g, 0.0)

    def block(sl: slice, diag: FloatArray, b: FloatArray) -> tuple[IntArray, IntArray, FloatArray] | None:
        return _p1_block(points, tets[sl], eps[sl], fmap, is_d, gd, diag, b)

    return _assemble_blocks(block, _blocks(len(tets)), n_free, points, tets)


_Triplets = tuple[IntArray, IntArray, FloatArray]


def _assemble_blocks(
    block: Callable[[slice, FloatArray, FloatArray], _Triplets | None],
    starts: range, n_free: int, points: FloatArray, tets: IntArray
) -> tuple[sp.csr_matrix, FloatArray]:
    """Sum the upper-triangle triplets of ``block(slice, diag, b)`` over the blocks of `starts`, mirror, csr.

    The per-tet temporaries exist for one block at a time.  Each block's triplets
    are summed at once; the summed blocks are summed together whenever they
    outnumber the triplets already summed (a geometric schedule: few passes, and
    about one triplet per matrix entry of the mesh lives until the end).
    Indices keep the dtype of the free-dof map (int32 below 2^31 dofs).  A
    block with a tet that is not positively oriented gets the whole mesh's
    message (count, first index).
    """
    diag = np.zeros(n_free)
    b = np.zeros(n_free)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[FloatArray] = []
    n_summed = n_pending = 0
    for s0 in starts:
        got = block(slice(s0, s0 + starts.step), diag, b)
        if got is None:  # the message counts the bad tets of the whole mesh
            _check_orientation(_gradients_cm(points, tets)[1])
        blk = _summed([got[0]], [got[1]], [got[2]], n_free) if len(starts) > 1 else got
        del got
        rows.append(blk[0])
        cols.append(blk[1])
        vals.append(blk[2])
        n_pending += len(blk[0])
        del blk
        if n_pending >= n_summed and len(rows) > 1:
            r, c, v = _summed(rows, cols, vals, n_free)
            rows.append(r)
            cols.append(c)
            vals.append(v)
            n_summed, n_pending = len(r), 0
            del r, c, v
    if len(rows) > 1:
        r, c, v = _summed(rows, cols, vals, n_free)
    elif rows:  # one block: its triplets go unsummed to the csr below
        r, c, v = rows.pop(), cols.pop(), vals.pop()
    else:
        r = c = np.zeros(0, np.int64)
        v = np.zeros(0)
    upper = sp.coo_matrix((v, (r, c)), shape=(n_free, n_free)).tocsr().tocoo()
    del r, c, v
    ar = np.arange(n_free, dtype=upper.row.dtype)
    data = np.concatenate([upper.data, upper.data, diag])
    ri = np.concatenate([upper.row, upper.col, ar])
    ci = np.concatenate([upper.col, upper.row, ar])
    del upper, ar
    a = sp.coo_matrix((data, (ri, ci)), shape=(n_free, n_free))
    del data, ri, ci
    return a.tocsr(), b


def _assemble_general(
    points: FloatArray,
    tets: IntArray,
    tet_dofs: IntArray,
    order: int,
    eps: FloatArray,
    fmap: IntArray,
    is_d: np.ndarray,
    g: FloatArray,
) -> tuple[sp.csr_matrix, FloatArray]:
    """Reduced stiffness matrix and right-hand side of any order, in blocks of `P2_BLOCK` tets.

    Each block's (k, nb, nb) element matrices give the diagonal (``bincount``),
    the Dirichlet columns of the right-hand side and the upper-triangle triplets
    (nb (nb - 1) / 2 per tet, 45 for P2, not nb^2); :func:`_assemble_blocks` sums
    and mirrors them, so the element matrices of one block exist at a time.
    """
    n_free = int(fmap.max()) + 1 if len(fmap) else 0
    gd = np.where(is_d, g, 0.0)
    table = _stiffness_table(order)

    def block(sl: slice, diag: FloatArray, b: FloatArray) -> tuple[IntArray, IntArray, FloatArray] | None:
        return _general_block(points, tets[sl], tet_dofs[sl], table, eps[sl], fmap, gd, diag, b)

    return _assemble_blocks(block, _blocks(len(tets), order), n_free, points, tets)
