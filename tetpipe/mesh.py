"""`TetMesh`: the tetrahedral mesh every backend returns and quality/fem consume."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._kernels.arrays import rows_in as _rows_in
from ._kernels.tets import TET_FACES
from ._typing import FloatArray, Int32Array, IntArray
from .errors import MeshError

if TYPE_CHECKING:  # pragma: no cover
    import meshio
    import pyvista

__all__ = ["TetMesh", "signed_volumes", "boundary_faces"]

class Handover:
    """An array handed to :class:`TetMesh` without its defensive copy.

    For readers that built the array themselves and keep no reference to it
    (copying a few hundred MB of fresh memory costs a noticeable share of a
    read).  The array is made read-only in place.
    """

    __slots__ = ("array",)

    def __init__(self, array: np.ndarray) -> None:
        self.array = array


def _arr(name: str, value: Any, dtype: Any, cols: int | None) -> np.ndarray:
    try:
        if isinstance(value, Handover):
            a = np.ascontiguousarray(value.array, dtype=dtype)
        else:
            a = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"`{name}` must be numeric: {exc}") from None
    if cols is not None:
        if a.size == 0:
            a = a.reshape(0, cols)
        if a.ndim != 2 or a.shape[1] != cols:
            raise MeshError(f"`{name}` must have shape (n, {cols}), got {a.shape}")
    elif a.ndim != 1:
        raise MeshError(f"`{name}` must be one-dimensional, got shape {a.shape}")
    a.setflags(write=False)
    return a


#: tets per block of :func:`signed_volumes`: its dozen per-tet temporaries (~130 bytes a tet)
#: live for one block, so reading or orienting a 14.5M-tet mesh does not double its memory
VOLUME_BLOCK = 2**18


def signed_volumes(points: FloatArray, tets: IntArray) -> FloatArray:
    """(m,) float64 signed volume of each tet: det[p1-p0, p2-p0, p3-p0] / 6."""
    # per-coordinate gathers on 1D arrays: ~10x faster than points[tets] -> (m,4,3)
    xyz = [np.ascontiguousarray(points[:, k]) for k in range(3)]
    out = np.empty(len(tets))
    step = max(1, int(VOLUME_BLOCK))
    for s0 in range(0, len(tets), step):
        blk = tets[s0 : s0 + step]
        t0, t1, t2, t3 = (np.ascontiguousarray(blk[:, i]) for i in range(4))
        a = [c[t1] - c[t0] for c in xyz]
        b = [c[t2] - c[t0] for c in xyz]
        c_ = [c[t3] - c[t0] for c in xyz]
        det = a[0] * (b[1] * c_[2] - b[2] * c_[1])
        det -= a[1] * (b[0] * c_[2] - b[2] * c_[0])
        det += a[2] * (b[0] * c_[1] - b[1] * c_[0])
        det /= 6.0
        out[s0 : s0 + step] = det
    return out


def boundary_faces(tets: IntArray, tet_regions: Int32Array | None = None) -> tuple[IntArray, IntArray]:
    """Faces on the boundary of the tet set, or between two regions.

    Returns
    -------
    faces : (k, 3) int64
        Oriented outward from the (first) tet that owns them.
    owner : (k,) int64
        Index of the owning tet.
    """
    m = len(tets)
    all_faces = tets[:, TET_FACES].reshape(-1, 3)
    key = np.sort(all_faces, axis=1)
    order = np.lexsort(key.T[::-1])
    ks = key[order]
    same_next = np.zeros(len(ks), bool)
    if len(ks) > 1:
        same_next[:-1] = np.all(ks[1:] == ks[:-1], axis=1)
    same_prev = np.zeros(len(ks), bool)
    same_prev[1:] = same_next[:-1]
    single = ~(same_next | same_prev)
    keep = order[single]
    if tet_regions is not None and m:
        # pairs whose two tets are in different regions: keep the first of the pair
        first = order[same_next]
        second = order[np.flatnonzero(same_next) + 1]
        r = np.asarray(tet_regions)
        diff = r[first // 4] != r[second // 4]
        keep = np.concatenate([keep, first[diff]])
    keep = np.sort(keep)
    return all_faces[keep], keep // 4


@dataclass(frozen=True, eq=False)
class TetMesh:
    """A tetrahedral mesh with region attributes and marked boundary faces.

    Parameters
    ----------
    points : (n, 3) float64
    tets : (m, 4) int64
        0-based, positively oriented (signed volume > 0).
    tet_regions : (m,) int32
        Region attribute of each tet (0 where none).
    faces : (k, 3) int64
        Boundary and interface triangles.
    face_markers : (k,) int32
        Marker of each face (0 where none).
    info : dict
        Backend name and version, switches/options, seconds.
    point_data : dict of str to (n,) or (n, k) float64
        Fields at the points, e.g. ``"size"``: a target edge length, which makes
        the mesh a background mesh for ``tp.tetrahedralize(..., size=mesh)``.
    """

    points: FloatArray  #: (n, 3)
    tets: IntArray  #: (m, 4), positively oriented
    tet_regions: Int32Array | None = None  #: (m,)
    faces: IntArray | None = None  #: (k, 3)
    face_markers: Int32Array | None = None  #: (k,)
    info: dict[str, Any] = field(default_factory=dict)
    point_data: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "points", _arr("points", self.points, np.float64, 3))
        s(self, "tets", _arr("tets", self.tets, np.int64, 4))
        m = len(self.tets)
        regions = Handover(np.zeros(m, np.int32)) if self.tet_regions is None else self.tet_regions
        s(self, "tet_regions", _arr("tet_regions", regions, np.int32, None))
        if len(self.tet_regions) != m:
            raise MeshError(f"`tet_regions` must have length {m} (one per tet), got {len(self.tet_regions)}")
        faces = Handover(np.zeros((0, 3), np.int64)) if self.faces is None else self.faces
        s(self, "faces", _arr("faces", faces, np.int64, 3))
        k = len(self.faces)
        markers = Handover(np.zeros(k, np.int32)) if self.face_markers is None else self.face_markers
        s(self, "face_markers", _arr("face_markers", markers, np.int32, None))
        if len(self.face_markers) != k:
            raise MeshError(f"`face_markers` must have length {k} (one per face), got {len(self.face_markers)}")
        s(self, "info", dict(self.info))
        n = len(self.points)
        pdata = {}
        for name, value in dict(self.point_data).items():
            try:
                a = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise MeshError(f"point_data[{name!r}] must be numbers, got {type(value).__name__}") from None
            if a.ndim not in (1, 2) or len(a) != n:
                raise MeshError(f"point_data[{name!r}] must have length {n} (one per point), got shape {a.shape}")
            pdata[str(name)] = a
        s(self, "point_data", pdata)

    # ------------------------------------------------------------------ basics
    @property
    def n_points(self) -> int:
        """Number of points."""
        return len(self.points)

    @property
    def n_tets(self) -> int:
        """Number of tetrahedra."""
        return len(self.tets)

    @property
    def regions(self) -> Int32Array:
        """Sorted distinct region attributes."""
        return np.unique(self.tet_regions)

    @property
    def markers(self) -> Int32Array:
        """Sorted distinct face markers."""
        return np.unique(self.face_markers)

    def replace(self, **changes: Any) -> TetMesh:
        """A copy with some fields changed (`dataclasses.replace`)."""
        return dataclasses.replace(self, **changes)

    def signed_volumes(self) -> FloatArray:
        """(m,) float64 signed volume of each tet."""
        return signed_volumes(self.points, self.tets)

    def volume(self) -> float:
        """Total volume."""
        return float(np.sum(self.signed_volumes()))

    def region_volumes(self) -> dict[int, float]:
        """Volume per region attribute."""
        v = self.signed_volumes()
        regs, inv = np.unique(self.tet_regions, return_inverse=True)
        sums = np.bincount(inv, weights=v, minlength=len(regs))
        return {int(r): float(x) for r, x in zip(regs, sums)}

    def marker_areas(self) -> dict[int, float]:
        """Area of the faces per face marker."""
        p = self.points[self.faces]
        a = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        ms, inv = np.unique(self.face_markers, return_inverse=True)
        sums = np.bincount(inv, weights=a, minlength=len(ms))
        return {int(m): float(x) for m, x in zip(ms, sums)}

    def oriented(self) -> TetMesh:
        """A copy whose negatively oriented tets have two vertices swapped."""
        neg = self.signed_volumes() < 0
        if not np.any(neg):
            return self
        tets = self.tets.copy()
        tets[neg, 2], tets[neg, 3] = self.tets[neg, 3], self.tets[neg, 2]
        return self.replace(tets=tets)

    def boundary_faces(self, interfaces: bool = True) -> tuple[IntArray, IntArray]:
        """Faces on the boundary (and region interfaces); see :func:`boundary_faces`."""
        return boundary_faces(self.tets, self.tet_regions if interfaces else None)

    # ------------------------------------------------------------------ checks
    def validate(self, *, check_faces: bool = True) -> TetMesh:
        """Check the contract; raise :class:`MeshError` naming the first violation.

        Checks: finite points, indices in range, positive orientation, no unused
        points, no tet using a vertex twice, and every face is a face of some tet
        lying on the boundary or on a region interface. Returns `self`.
        """
        n, m = self.n_points, self.n_tets
        if m == 0:
            raise MeshError("mesh has no tetrahedra")
        if not np.all(np.isfinite(self.points)):
            bad = np.flatnonzero(~np.all(np.isfinite(self.points), axis=1))
            raise MeshError(f"{len(bad)} points have non-finite coordinates (first: point {bad[0]})")
        if self.tets.min() < 0 or self.tets.max() >= n:
            bad = np.flatnonzero((self.tets < 0).any(1) | (self.tets >= n).any(1))
            raise MeshError(f"tet {bad[0]} has a vertex index outside [0, {n})")
        st = np.sort(self.tets, axis=1)
        if np.any(st[:, 1:] == st[:, :-1]):
            bad = np.flatnonzero(np.any(st[:, 1:] == st[:, :-1], axis=1))
            raise MeshError(f"{len(bad)} tets repeat a vertex (first: tet {bad[0]})")
        vol = self.signed_volumes()
        if np.any(vol <= 0):
            bad = np.flatnonzero(vol <= 0)
            raise MeshError(
                f"{len(bad)} tets are not positively oriented (first: tet {bad[0]}, signed volume {vol[bad[0]]:.3g})"
            )
        used = np.zeros(n, bool)
        used[self.tets.reshape(-1)] = True
        if not np.all(used):
            bad = np.flatnonzero(~used)
            raise MeshError(f"{len(bad)} points are used by no tet (first: point {bad[0]})")
        if check_faces and len(self.faces):
            if self.faces.min() < 0 or self.faces.max() >= n:
                raise MeshError(f"a face has a vertex index outside [0, {n})")
            bf, _ = self.boundary_faces(interfaces=True)
            allf = np.sort(self.tets[:, TET_FACES].reshape(-1, 3), axis=1)
            fk = np.sort(self.faces, axis=1)
            # every given face must be a face of some tet
            ok = _rows_in(fk, allf)
            if not np.all(ok):
                bad = np.flatnonzero(~ok)
                raise MeshError(f"{len(bad)} faces are not faces of any tet (first: face {bad[0]})")
            # every boundary face of the tet set must be listed
            missing = ~_rows_in(np.sort(boundary_faces(self.tets)[0], axis=1), fk)
            if np.any(missing):
                raise MeshError(f"{int(missing.sum())} boundary faces of the tets are missing from `faces`")
        return self

    # ------------------------------------------------------------------ interop
    def to_meshio(self) -> meshio.Mesh:
        """A `meshio.Mesh` with a ``tetra`` and a ``triangle`` block.

        Cell data: ``region`` (tets: attribute; triangles: 0) and ``marker``
        (tets: 0; triangles: face marker), Gmsh-style ``gmsh:physical`` too.
        """
        import meshio

        cells = [("tetra", self.tets)]
        region = [self.tet_regions]
        marker = [np.zeros(self.n_tets, np.int32)]
        if len(self.faces):
            cells.append(("triangle", self.faces))
            region.append(np.zeros(len(self.faces), np.int32))
            marker.append(self.face_markers)
        return meshio.Mesh(
            np.asarray(self.points),
            [(t, np.asarray(c)) for t, c in cells],
            point_data={k: np.asarray(v) for k, v in self.point_data.items()},
            cell_data={"region": [np.asarray(r) for r in region], "marker": [np.asarray(x) for x in marker]},
        )

    @classmethod
    def from_meshio(cls, m: meshio.Mesh) -> TetMesh:
        """Build from a `meshio.Mesh`; regions and markers from cell data if present.

        Looks for ``region``/``marker`` (tetpipe), ``gmsh:physical``, ``medit:ref``
        and ``tetgen:ref`` cell data.
        """
        tets, faces, regs, marks = [], [], [], []
        keys_r = ("region", "gmsh:physical", "medit:ref", "tetgen:ref", "cell_tags")
        keys_m = ("marker", "gmsh:physical", "medit:ref", "tetgen:ref", "cell_tags")
        for i, block in enumerate(m.cells):
            if block.type not in ("tetra", "triangle"):
                continue
            data = block.data.astype(np.int64)
            val = np.zeros(len(data), np.int32)
            for k in keys_r if block.type == "tetra" else keys_m:
                if k in m.cell_data and len(m.cell_data[k][i]) == len(data):
                    val = np.asarray(m.cell_data[k][i]).astype(np.int32).reshape(-1)
                    break
            if block.type == "tetra":
                tets.append(data)
                regs.append(val)
            else:
                faces.append(data)
                marks.append(val)
        if not tets:
            raise MeshError("the mesh has no tetra cells")
        pdata = {
            k: np.asarray(v, np.float64)
            for k, v in m.point_data.items()
            if ":" not in k and np.asarray(v).dtype.kind in "fiu" and len(v) == len(m.points)
        }  # format-specific data ("gmsh:dim_tags") stays behind
        return cls(
            points=np.asarray(m.points, dtype=np.float64)[:, :3],
            tets=np.concatenate(tets),
            tet_regions=np.concatenate(regs),
            faces=np.concatenate(faces) if faces else None,
            face_markers=np.concatenate(marks) if marks else None,
            point_data=pdata,
        ).oriented()

    def to_pyvista(self) -> pyvista.UnstructuredGrid:
        """A `pyvista.UnstructuredGrid` of the tets with cell data ``region``."""
        import pyvista as pv

        cells = np.hstack([np.full((self.n_tets, 1), 4, np.int64), self.tets]).reshape(-1)
        grid = pv.UnstructuredGrid(cells, np.full(self.n_tets, 10, np.uint8), np.asarray(self.points))
        grid.cell_data["region"] = np.asarray(self.tet_regions)
        for k, v in self.point_data.items():
            grid.point_data[k] = np.asarray(v)
        return grid

    @classmethod
    def from_pyvista(cls, grid: Any) -> TetMesh:
        """Build from a pyvista/VTK unstructured grid holding tetrahedra."""
        import pyvista as pv

        grid = pv.wrap(grid)
        tets = grid.cells_dict.get(10)
        if tets is None:
            raise MeshError("the grid has no tetrahedra (VTK cell type 10)")
        regs = None
        if "region" in grid.cell_data:
            mask = grid.celltypes == 10
            regs = np.asarray(grid.cell_data["region"])[mask]
        return cls(points=np.asarray(grid.points, np.float64), tets=tets, tet_regions=regs).oriented()

    def to_skfem(self) -> Any:
        """A ``skfem.MeshTet`` for going on with scikit-fem, regions and markers named.

        Subdomains ``"region_<k>"`` hold the tets (indices) of each region
        attribute k; boundaries ``"marker_<k>"`` hold the skfem facets (indices
        into ``MeshTet.facets``) of the faces with marker k, interfaces included.
        skfem's transposed layout is built here: ``doflocs`` (3, n), ``t`` (4, m).

        Examples
        --------
        >>> import tetpipe as tp  # doctest: +SKIP
        >>> m = tp.tetrahedralize(tp.geometry.MODELS["c-magnet"]()).to_skfem()  # doctest: +SKIP
        >>> sorted(m.subdomains), sorted(m.boundaries)  # doctest: +SKIP
        (['region_1', 'region_2'], ['marker_1', 'marker_2', 'marker_3'])
        """
        try:
            from skfem import MeshTet
        except ImportError:  # pragma: no cover - scikit-fem is in the test extra
            raise MeshError("to_skfem needs scikit-fem: `pip install scikit-fem`") from None
        m = MeshTet(np.ascontiguousarray(self.points.T), np.ascontiguousarray(self.tets.T))
        subdomains = {f"region_{int(r)}": np.flatnonzero(self.tet_regions == r) for r in self.regions}
        boundaries: dict[str, np.ndarray] = {}
        if len(self.faces):
            facets = np.sort(np.asarray(m.facets).T, axis=1)  # (f, 3), skfem's facet order
            fk = np.sort(self.faces, axis=1)
            # each face's position among the facets: search on rows viewed as one structured key
            dt = np.dtype([("a", np.int64), ("b", np.int64), ("c", np.int64)])
            kf_all = np.ascontiguousarray(facets, dtype=np.int64).view(dt).reshape(-1)
            order = np.argsort(kf_all, kind="stable")
            ks = kf_all[order]
            kf = np.ascontiguousarray(fk, dtype=np.int64).view(dt).reshape(-1)
            pos = np.searchsorted(ks, kf)
            pos[pos == len(ks)] = 0
            found = ks[pos] == kf
            if not np.all(found):
                raise MeshError(f"{int((~found).sum())} faces are not faces of any tet; see TetMesh.validate()")
            idx = order[pos]
            boundaries = {f"marker_{int(k)}": np.sort(idx[self.face_markers == k]) for k in self.markers}
        return MeshTet(m.doflocs, m.t, _boundaries=boundaries or None, _subdomains=subdomains)

    def to_ngsolve(self) -> Any:
        """An ``ngsolve.Mesh``: materials ``"region<k>"`` (region attribute k), boundaries ``"marker<k>"``.

        Every face with marker k is on boundary ``"marker<k>"``, region interfaces
        included; needs the ``ngsolve`` extra (see :mod:`tetpipe._ngsolve`).

        Examples
        --------
        >>> import tetpipe as tp  # doctest: +SKIP
        >>> m = tp.tetrahedralize(tp.geometry.MODELS["capacitor"]().to_plc()).to_ngsolve()  # doctest: +SKIP
        >>> fes = ngsolve.H1(m, order=1, dirichlet="marker1|marker2")  # doctest: +SKIP
        """
        from ._ngsolve import to_ngsolve

        return to_ngsolve(self)

    def plot(
        self,
        *,
        normal: Any = None,
        origin: Any = None,
        labels: dict[int, str] | None = None,
        window_size: tuple[int, int] = (700, 520),
        show: bool = True,
        **kwargs: Any,
    ) -> Any:
        """A quick look: the mesh cut by a plane, tets coloured by region (pyvista).

        Parameters
        ----------
        normal, origin : (3,) float, optional
            The cut plane (default: through the centre, across the thinnest axis);
            see :func:`tetpipe.render.cut_plotter`.
        labels : {region attribute: name}, optional
            Names written beside the colours.
        window_size : (2,) int
        show : bool
            False: return the ``pyvista.Plotter`` unshown (add to it, then ``show()``).

        Returns
        -------
        IPython.display.Image or pyvista.Plotter
            In a Jupyter notebook an inline PNG image; elsewhere the plotter,
            after ``show()`` when `show` is True (a window, if there is a display).
        """
        from . import render

        if show and _in_notebook():
            from IPython.display import Image

            return Image(
                data=render.png_bytes(
                    self, normal=normal, origin=origin, labels=labels, window_size=window_size, **kwargs
                )
            )
        p = render.cut_plotter(
            self, normal=normal, origin=origin, labels=labels, window_size=window_size, off_screen=not show, **kwargs
        )
        if show:
            p.show()
        return p

    def save(self, path: str | Path, **kwargs: Any) -> Path:
        """Write the mesh; the format follows the suffix (.vtu, .msh, .xdmf, .node, ...).

        ``.node``/``.ele``/``.face`` are written by tetpipe's own TetGen writer
        (all three files, beside each other); other suffixes go through meshio.
        The file is written under a temporary name and renamed into place.
        """
        from . import io

        return io.save_mesh(self, path, **kwargs)

    @classmethod
    def load(cls, path: str | Path, **kwargs: Any) -> TetMesh:
        """Read a mesh written by :meth:`save` or by another tool (TetGen, Gmsh, meshio)."""
        from . import io

        return io.load_mesh(path, **kwargs)

    def __repr__(self) -> str:
        return (
            f"TetMesh(points={self.n_points}, tets={self.n_tets}, regions={self.regions.tolist()}, "
            f"faces={len(self.faces)}, markers={self.markers.tolist()})"
        )


def _in_notebook() -> bool:
    """True inside a Jupyter kernel (for :meth:`TetMesh.plot`)."""
    import sys

    ip = sys.modules.get("IPython")
    if ip is None:
        return False
    shell = getattr(ip, "get_ipython", lambda: None)()
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"
