"""Per-tetrahedron quality metrics, summaries and histograms.

The metrics follow the paper's "Performance evaluation measures" section and
TetGen's own quality report (``tetgen -V``):

- ``volume``: signed volume, det[p1-p0, p2-p0, p3-p0] / 6.
- ``aspect_ratio``: circumradius / (3 x inradius); 1 for the regular tet (Euler's
  inequality R >= 3r in 3D), the paper's "aspect ratio at most 5" statistic.
- ``leng_q``: Leng et al. (2013), the paper's Eq. 2,
  Q = 8 * 3**(5/2) * V / (sum of the six squared edge lengths)**(3/2):
  1 for the regular tet, 0 for a flat one.
- ``radius_edge``: circumradius / shortest edge, the measure TetGen's ``-q``
  bounds (sqrt(6)/4 = 0.612 for the regular tet).
- ``min_dihedral`` / ``max_dihedral``: in degrees (70.5288 for the regular tet).
- ``edge_ratio``: longest / shortest edge.

Degenerate tets never produce NaN: a tet with volume <= 0 gets aspect_ratio and
radius_edge = inf; a flat tet (volume exactly 0) gets leng_q = 0 and dihedral
angles 0 and 180.

>>> import numpy as np
>>> from tetpipe.mesh import TetMesh
>>> regular = TetMesh(points=[[1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]], tets=[[0, 1, 2, 3]])
>>> q = measure(regular)
>>> round(float(q.aspect_ratio[0]), 12), round(float(q.leng_q[0]), 12)
(1.0, 1.0)
>>> round(float(q.min_dihedral[0]), 4)
70.5288
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._kernels.arrays import bin_counts
from ._kernels.tets import TET_EDGES
from ._typing import ArrayLike, FloatArray, Int32Array, IntArray
from .errors import MeshError, OptionError
from .mesh import TetMesh
from .sizefield import evaluate

__all__ = [
    "Quality",
    "measure",
    "tet_metrics",
    "METRICS",
    "DEFAULT_BINS",
    "DIHEDRAL_BINS",
    "ASPECT_BINS",
    "EDGES",
    "SizeConformity",
    "size_conformity",
    "SIZE_PERCENTILES",
]

#: local vertex pairs of the six edges; the order of the columns of ``dihedral_angles``.
EDGES = TET_EDGES

#: TetGen 1.5's ``-V`` dihedral angle histogram bins (degrees); note the single 80-110 bin.
DIHEDRAL_BINS = np.array([0, 5, 10, 20, 30, 40, 50, 60, 70, 80, 110, 120, 130, 140, 150, 160, 170, 175, 180], float)

#: the paper's aspect ratio intervals 1-2, 2-3, ..., 9-10, then 10 and above.
ASPECT_BINS = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, np.inf], float)

#: default histogram bin edges per metric; ``None`` means 10 equal bins over the data.
DEFAULT_BINS: dict[str, FloatArray | None] = {
    "aspect_ratio": ASPECT_BINS,
    "leng_q": np.linspace(0.0, 1.0, 11),
    "radius_edge": np.array([0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 5.0, 10.0, np.inf]),
    "min_dihedral": DIHEDRAL_BINS,
    "max_dihedral": DIHEDRAL_BINS,
    "dihedral": DIHEDRAL_BINS,
    "edge_ratio": np.array([1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 10.0, np.inf]),
    "volume": None,
}

#: metric names accepted by :meth:`Quality.histogram` (``dihedral``: all six angles per tet).
METRICS = tuple(DEFAULT_BINS)

_LENG_C = 8.0 * 3.0**2.5 / 6.0  # Eq. 2 written in terms of 6V
_DEG = 180.0 / math.pi
_CHUNK = 1 << 14  # tets per kernel pass: keeps the ~60 temporaries in cache


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _kernel(pts: FloatArray, t: IntArray, out: dict[str, np.ndarray], s: int) -> None:
    """Fill ``out[name][s:s+len(t)]`` for the tets `t` (c, 4); see :func:`tet_metrics`."""
    e = s + len(t)
    # one gather of whole (x, y, z) rows (one cache line per vertex, not three), then an
    # in-cache transpose to (4, 3, c) so that all the arithmetic below is unit-stride
    g = np.ascontiguousarray(pts.take(t.T, axis=0).transpose(0, 2, 1))
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = g
    # edge vectors from p0, and the three edges of the face opposite p0
    ax, ay, az = x1 - x0, y1 - y0, z1 - z0
    bx, by, bz = x2 - x0, y2 - y0, z2 - z0
    cx, cy, cz = x3 - x0, y3 - y0, z3 - z0
    ux, uy, uz = x2 - x1, y2 - y1, z2 - z1
    vx, vy, vz = x3 - x1, y3 - y1, z3 - z1
    wx, wy, wz = x3 - x2, y3 - y2, z3 - z2
    # squared edge lengths, in EDGES order
    l01 = ax * ax + ay * ay + az * az
    l02 = bx * bx + by * by + bz * bz
    l03 = cx * cx + cy * cy + cz * cz
    l12 = ux * ux + uy * uy + uz * uz
    l13 = vx * vx + vy * vy + vz * vz
    l23 = wx * wx + wy * wy + wz * wz
    # n_k: normal of the face opposite vertex k, |n_k| = 2 x its area, pointing
    # inward for a positively oriented tet (all outward for an inverted one, so
    # the dihedral angles below come out the same either way).
    n1x, n1y, n1z = _cross(bx, by, bz, cx, cy, cz)
    n2x, n2y, n2z = _cross(cx, cy, cz, ax, ay, az)
    n3x, n3y, n3z = _cross(ax, ay, az, bx, by, bz)
    n0x, n0y, n0z = _cross(vx, vy, vz, ux, uy, uz)  # computed directly: -(n1+n2+n3) cancels for needles
    v6 = ax * n1x + ay * n1y + az * n1z  # 6 x signed volume
    out["volume"][s:e] = v6 / 6.0
    g00 = n0x * n0x + n0y * n0y + n0z * n0z
    g11 = n1x * n1x + n1y * n1y + n1z * n1z
    g22 = n2x * n2x + n2y * n2y + n2z * n2z
    g33 = n3x * n3x + n3y * n3y + n3z * n3z
    a0, a1, a2, a3 = np.sqrt(g00), np.sqrt(g11), np.sqrt(g22), np.sqrt(g33)
    # circumcentre - p0 = (l01 n1 + l02 n2 + l03 n3) / (2 * 6V), so R = |m| / (2 * 6V)
    mx = l01 * n1x + l02 * n2x + l03 * n3x
    my = l01 * n1y + l02 * n2y + l03 * n3y
    mz = l01 * n1z + l02 * n2z + l03 * n3z
    mlen = np.sqrt(mx * mx + my * my + mz * mz)
    lmin = np.minimum(np.minimum(np.minimum(l01, l02), np.minimum(l03, l12)), np.minimum(l13, l23))
    lmax = np.maximum(np.maximum(np.maximum(l01, l02), np.maximum(l03, l12)), np.maximum(l13, l23))
    lsum = l01 + l02 + l03 + l12 + l13 + l23
    pos = v6 > 0
    flat = v6 == 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # inradius r = 3V / total area = 6V / (a0+a1+a2+a3); R / (3r) = |m| (sum a) / (6 (6V)^2)
        asp = mlen * (a0 + a1 + a2 + a3) / (6.0 * v6 * v6)
        # Euler's inequality: R >= 3r; rounding may land a few ulps below 1
        out["aspect_ratio"][s:e] = np.where(pos, np.maximum(asp, 1.0), np.inf)
        out["radius_edge"][s:e] = np.where(pos, mlen / (2.0 * v6 * np.sqrt(lmin)), np.inf)
        q = _LENG_C * v6 / (lsum * np.sqrt(lsum))
        out["leng_q"][s:e] = np.where(lsum > 0, np.minimum(q, 1.0), 0.0)
        out["edge_ratio"][s:e] = np.where(lmin > 0, np.sqrt(lmax / lmin), np.inf)
    # unit normals (a zero-area face keeps a zero normal: its cosines are 0, never NaN)
    r0, r1, r2, r3 = (np.divide(1.0, a, out=np.zeros_like(a), where=a > 0) for a in (a0, a1, a2, a3))
    n0x, n0y, n0z = n0x * r0, n0y * r0, n0z * r0
    n1x, n1y, n1z = n1x * r1, n1y * r1, n1z * r1
    n2x, n2y, n2z = n2x * r2, n2y * r2, n2z * r2
    n3x, n3y, n3z = n3x * r3, n3y * r3, n3z * r3
    # cosine of the dihedral angle at edge (i, j) = -n_k . n_l, with {k, l} the two
    # other vertices (the faces opposite them share the edge); kept here without the
    # minus sign, so the smallest angle comes from the smallest dot product.
    dots = (
        n2x * n3x + n2y * n3y + n2z * n3z,  # edge 01
        n1x * n3x + n1y * n3y + n1z * n3z,  # edge 02
        n1x * n2x + n1y * n2y + n1z * n2z,  # edge 03
        n0x * n3x + n0y * n3y + n0z * n3z,  # edge 12
        n0x * n2x + n0y * n2y + n0z * n2z,  # edge 13
        n0x * n1x + n0y * n1y + n0z * n1z,  # edge 23
    )
    dlo = np.minimum(
        np.minimum(np.minimum(dots[0], dots[1]), np.minimum(dots[2], dots[3])), np.minimum(dots[4], dots[5])
    )
    dhi = np.maximum(
        np.maximum(np.maximum(dots[0], dots[1]), np.maximum(dots[2], dots[3])), np.maximum(dots[4], dots[5])
    )
    cmax, cmin = np.negative(dlo, out=dlo), np.negative(dhi, out=dhi)
    # a flat tet's dihedral angles are exactly 0 and 180; rounding would leave ~1e-6 degrees
    dmin = np.arccos(np.clip(cmax, -1.0, 1.0, out=cmax), out=cmax)
    dmin *= _DEG
    dmax = np.arccos(np.clip(cmin, -1.0, 1.0, out=cmin), out=cmin)
    dmax *= _DEG
    out["min_dihedral"][s:e] = np.where(flat, 0.0, dmin)
    out["max_dihedral"][s:e] = np.where(flat, 180.0, dmax)
    if "dihedral_angles" in out:
        d = out["dihedral_angles"][s:e]
        for k in range(6):
            d[:, k] = np.arccos(np.clip(-dots[k], -1.0, 1.0))
        d *= _DEG


def tet_metrics(points: ArrayLike, tets: ArrayLike, *, dihedrals: bool = False) -> dict[str, FloatArray]:
    """Quality metrics of each tet, as plain arrays (the kernel behind :func:`measure`).

    Parameters
    ----------
    points : (n, 3) float64
    tets : (m, 4) int
        Vertex indices; any orientation (metrics that need a positive volume are
        inf for tets with volume <= 0).
    dihedrals : bool
        Also return ``dihedral_angles``.

    Returns
    -------
    dict of str to ndarray
        ``volume``, ``aspect_ratio``, ``leng_q``, ``radius_edge``,
        ``min_dihedral``, ``max_dihedral``, ``edge_ratio``: (m,) float64;
        ``dihedral_angles``: (m, 6) float64 degrees, columns in :data:`EDGES` order
        (only if `dihedrals`).
    """
    pts = np.asarray(points, dtype=np.float64)
    tt = np.asarray(tets)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MeshError(f"`points` must have shape (n, 3), got {pts.shape}")
    if tt.ndim != 2 or tt.shape[1] != 4:
        raise MeshError(f"`tets` must have shape (m, 4), got {tt.shape}")
    if not np.issubdtype(tt.dtype, np.integer):
        raise MeshError(f"`tets` must hold integer vertex indices, got dtype {tt.dtype}")
    m = len(tt)
    if m and (tt.min() < 0 or tt.max() >= len(pts)):
        raise MeshError(f"`tets` holds a vertex index outside [0, {len(pts)})")
    names = ("volume", "aspect_ratio", "leng_q", "radius_edge", "min_dihedral", "max_dihedral", "edge_ratio")
    out: dict[str, np.ndarray] = {k: np.zeros(m) for k in names}
    if dihedrals:
        out["dihedral_angles"] = np.zeros((m, 6))
    pts = np.ascontiguousarray(pts)
    for s in range(0, m, _CHUNK):
        _kernel(pts, tt[s : s + _CHUNK], out, s)
    return out


@dataclass(frozen=True, eq=False, repr=False)
class Quality:
    """Per-tet quality of a :class:`~tetpipe.mesh.TetMesh`; build it with :func:`measure`.

    All arrays are read-only and have one entry per tet, in the mesh's order.

    Parameters
    ----------
    mesh : TetMesh
        The measured mesh (kept by reference, not copied).
    volume : (m,) float64
        Signed volume.
    aspect_ratio : (m,) float64
        Circumradius / (3 x inradius); 1 regular, inf when volume <= 0.
    leng_q : (m,) float64
        Leng et al. (2013) Eq. 2; 1 regular, 0 flat, negative when inverted.
    radius_edge : (m,) float64
        Circumradius / shortest edge (TetGen's ``-q``); inf when volume <= 0.
    min_dihedral, max_dihedral : (m,) float64
        Smallest and largest of the six dihedral angles, degrees.
    edge_ratio : (m,) float64
        Longest / shortest edge; inf when an edge has length 0.
    dihedral_angles : (m, 6) float64 or None
        All six dihedral angles in degrees, columns in :data:`EDGES` order;
        ``None`` unless measured with ``dihedrals=True``.
    """

    mesh: TetMesh = field(repr=False)
    volume: FloatArray  #: (m,)
    aspect_ratio: FloatArray  #: (m,)
    leng_q: FloatArray  #: (m,)
    radius_edge: FloatArray  #: (m,)
    min_dihedral: FloatArray  #: (m,)
    max_dihedral: FloatArray  #: (m,)
    edge_ratio: FloatArray  #: (m,)
    dihedral_angles: FloatArray | None = None  #: (m, 6)

    def __repr__(self) -> str:
        return (
            f"Quality(n_tets={self.n_tets}, dihedral=[{self.min_dihedral.min():.4g}, {self.max_dihedral.max():.4g}] deg, "
            f"aspect_ratio_max={self.aspect_ratio.max():.4g}, leng_q_min={self.leng_q.min():.4g})"
        )

    @property
    def n_tets(self) -> int:
        """Number of tetrahedra measured."""
        return len(self.volume)

    @property
    def n_points(self) -> int:
        """Number of points of the measured mesh."""
        return self.mesh.n_points

    @property
    def tet_regions(self) -> Int32Array:
        """(m,) int32 region attribute of each tet (the mesh's)."""
        return self.mesh.tet_regions

    def metric(self, name: str) -> FloatArray:
        """The values of metric `name` (one of :data:`METRICS`); ``dihedral`` is all six angles, flattened."""
        if name not in METRICS:
            raise OptionError(f"unknown quality metric {name!r}; choose one of {', '.join(METRICS)}")
        if name == "dihedral":
            if self.dihedral_angles is None:
                raise OptionError("all six dihedral angles were not measured; use `measure(mesh, dihedrals=True)`")
            return self.dihedral_angles.reshape(-1)
        return getattr(self, name)

    # ----------------------------------------------------------------- summaries
    def summary(self) -> dict[str, Any]:
        """Whole-mesh statistics as plain Python numbers.

        Keys: ``n_points``, ``n_tets``, ``min_dihedral``, ``max_dihedral`` (degrees,
        over all tets), ``frac_aspect_le_5`` (fraction of tets with aspect ratio
        at most 5), ``aspect_p99`` (99th percentile, nearest rank), ``leng_q_min``,
        ``leng_q_mean``; also ``aspect_max``, ``aspect_mean`` (inf if any tet is
        degenerate), ``radius_edge_max``, ``edge_ratio_max``, ``volume_min``,
        ``volume_max``, ``volume_total``, ``n_degenerate`` (tets with volume <= 0).
        """
        return _summarize(self, None)

    def summary_by_region(self) -> dict[int, dict[str, Any]]:
        """:meth:`summary` for the tets of each region attribute; ``n_points`` counts the region's vertices."""
        regs = self.tet_regions
        return {int(r): _summarize(self, regs == r) for r in np.unique(regs)}

    def histogram(
        self, metric: str = "aspect_ratio", bins: ArrayLike | int | None = None
    ) -> tuple[IntArray, FloatArray]:
        """Count tets (or dihedral angles) per interval.

        Parameters
        ----------
        metric : str
            One of :data:`METRICS`. ``"dihedral"`` counts all six angles of every
            tet (as TetGen's ``-V`` histogram does; needs ``dihedrals=True``).
        bins : (k+1,) float or int or None
            Bin edges (increasing; may end with inf), a number of equal bins over
            the finite data range, or ``None`` for :data:`DEFAULT_BINS` (the
            paper's aspect ratio intervals, TetGen's dihedral angle bins).

        Returns
        -------
        counts : (k,) int64
            Bin i counts values in [edges[i], edges[i+1]); the last bin also
            holds values equal to its right edge. Values outside are not counted.
        edges : (k+1,) float64
        """
        values = self.metric(metric)
        if bins is None:
            bins = DEFAULT_BINS[metric]
        edges = _edges(values, 10 if bins is None else bins)
        return bin_counts(values, edges), edges


def _edges(values: FloatArray, bins: ArrayLike | int) -> FloatArray:
    if np.ndim(bins) == 0:
        k = int(bins)  # type: ignore[arg-type]
        if k < 1:
            raise OptionError(f"`bins` must be a positive number of bins, got {bins!r}")
        finite = values[np.isfinite(values)]
        lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
        if hi <= lo:
            lo, hi = lo - 0.5, hi + 0.5
        return np.linspace(lo, hi, k + 1)
    edges = np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2:
        raise OptionError(f"`bins` must be an int or at least two bin edges, got shape {edges.shape}")
    if np.any(np.isnan(edges)) or np.any(np.diff(edges) <= 0):
        raise OptionError("`bins` edges must increase strictly")
    return edges


def _summarize(q: Quality, mask: np.ndarray | None) -> dict[str, Any]:
    def pick(a: np.ndarray) -> np.ndarray:
        return a if mask is None else a[mask]

    asp, lq, vol = pick(q.aspect_ratio), pick(q.leng_q), pick(q.volume)
    if mask is None:
        n_points = q.n_points
    else:
        used = np.zeros(q.n_points, bool)
        used[q.mesh.tets[mask].reshape(-1)] = True
        n_points = int(used.sum())
    m = len(asp)
    if m == 0:
        raise MeshError("cannot summarise zero tetrahedra")
    return {
        "n_points": int(n_points),
        "n_tets": int(m),
        "min_dihedral": float(pick(q.min_dihedral).min()),
        "max_dihedral": float(pick(q.max_dihedral).max()),
        "frac_aspect_le_5": float(np.count_nonzero(asp <= 5.0) / m),
        # nearest rank: no interpolation between a finite value and inf (which gives NaN)
        "aspect_p99": float(np.quantile(asp, 0.99, method="inverted_cdf")),
        "leng_q_min": float(lq.min()),
        "leng_q_mean": float(lq.mean()),
        "aspect_max": float(asp.max()),
        "aspect_mean": float(asp.mean()),
        "radius_edge_max": float(pick(q.radius_edge).max()),
        "edge_ratio_max": float(pick(q.edge_ratio).max()),
        "volume_min": float(vol.min()),
        "volume_max": float(vol.max()),
        "volume_total": float(vol.sum()),
        "n_degenerate": int(np.count_nonzero(vol <= 0)),
    }


def measure(mesh: TetMesh, dihedrals: bool = False) -> Quality:
    """Measure the quality of every tet of `mesh`.

    Parameters
    ----------
    mesh : TetMesh
    dihedrals : bool
        Also keep all six dihedral angles per tet (``Quality.dihedral_angles``,
        (m, 6) float64, 48 bytes per tet), needed for ``histogram("dihedral")``.

    Returns
    -------
    Quality
        Read-only per-tet arrays; see :class:`Quality`.

    Raises
    ------
    MeshError
        If `mesh` is not a TetMesh or has no tetrahedra.
    """
    if not isinstance(mesh, TetMesh):
        raise MeshError(f"`mesh` must be a tetpipe.TetMesh, got {type(mesh).__name__}")
    if mesh.n_tets == 0:
        raise MeshError("mesh has no tetrahedra")
    out = tet_metrics(mesh.points, mesh.tets, dihedrals=dihedrals)
    return Quality(mesh=mesh, **{k: _ro(v) for k, v in out.items()})


#: the percentiles :func:`size_conformity` reports (0 and 100: min and max)
SIZE_PERCENTILES = {"min": 0.0, "p5": 5.0, "p50": 50.0, "p95": 95.0, "max": 100.0}


@dataclass(frozen=True)
class SizeConformity:
    """How closely a mesh follows a size field: one ratio per edge.

    ``ratio[e] = length(e) / h(midpoint(e))`` over the mesh's unique edges: 1
    where an edge has exactly the requested length, < 1 finer, > 1 coarser.

    Attributes
    ----------
    ratios : (e,) float64
    lengths, requested : (e,) float64
        Edge lengths and the target ``h`` at their midpoints.
    midpoints : (e, 3) float64
    """

    ratios: FloatArray
    lengths: FloatArray
    requested: FloatArray
    midpoints: FloatArray

    def percentiles(self) -> dict[str, float]:
        """``min``, ``p5``, ``p50`` (the median), ``p95``, ``max`` of the ratios."""
        v = np.percentile(self.ratios, list(SIZE_PERCENTILES.values()))
        return {k: float(x) for k, x in zip(SIZE_PERCENTILES, v)}

    def as_dict(self) -> dict[str, Any]:
        """The percentiles and the edge count (what ``mesh.info["size_conformity"]`` holds)."""
        return {**self.percentiles(), "n_edges": int(len(self.ratios))}


def size_conformity(mesh: TetMesh, size: Any) -> SizeConformity:
    """Achieved / requested edge length over the edges of `mesh`.

    Parameters
    ----------
    mesh : TetMesh
    size : float, callable or TetMesh
        As ``tp.tetrahedralize(..., size=)``: a target edge length, a function
        (n, 3) -> (n,) of it, or a background TetMesh with a point field ``"size"``.

    Returns
    -------
    SizeConformity
        Per edge ``length / h(midpoint)``; ``.percentiles()`` summarizes it.

    Raises
    ------
    MeshError
        `mesh` is not a TetMesh with tets.
    OptionError
        A bad `size` (see :func:`tetpipe.sizefield.resolve`).
    """
    if not isinstance(mesh, TetMesh):
        raise MeshError(f"`mesh` must be a tetpipe.TetMesh, got {type(mesh).__name__}")
    if mesh.n_tets == 0:
        raise MeshError("mesh has no tetrahedra")
    e = np.unique(np.sort(mesh.tets[:, TET_EDGES].reshape(-1, 2), axis=1), axis=0)
    a, b = mesh.points[e[:, 0]], mesh.points[e[:, 1]]
    mid = 0.5 * (a + b)
    length = np.linalg.norm(b - a, axis=1)
    h = evaluate(size, mid)
    return SizeConformity(ratios=length / h, lengths=length, requested=h, midpoints=mid)
