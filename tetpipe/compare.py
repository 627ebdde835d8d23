"""Mesh one input with several backends and compare each to the exact input.

:func:`crosscheck` meshes a PLC (or an Assembly) with every backend asked for
and reports, side by side:

* total and per-region volume against the PLC's exact volume: the cells of the
  PLC are found with the shell/winding-number machinery of
  :mod:`tetpipe.backends.pytetwild`, and each cell's volume is the divergence
  theorem summed over the triangles of its shells (``V = sum a.(b x c) / 6``);
* the two-sided Hausdorff distance between the mesh boundary (with interfaces)
  and the input surface (boundary and interface facets), relative to the
  bounding-box diagonal: both surfaces are sampled on barycentric lattices and
  each sample's exact distance to the other surface is taken (so it is exact up
  to the sampling step, a lower bound);
* per-marker boundary areas against the input's, the quality summary, point and
  tet counts, and seconds.

``str()`` gives a table, :meth:`CrossCheck.to_dict` plain data, and
:attr:`CrossCheck.passed` the verdict against tolerances the caller can set.
Default tolerances: round-off (1e-9) for the exact backends (``tetgen``,
``tetgen-lib``, and any backend whose ``info`` reports no ``envelope``); for envelope backends (``pytetwild``) the envelope's own
bound -- volume within ``area x envelope`` per region, Hausdorff within
``2 x epsilon`` -- and 5 % on marker areas (fTetWild does not keep facet
borders exactly).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import OptionError, TetpipeError
from .mesh import TetMesh
from .poly import PLC

__all__ = ["crosscheck", "CrossCheck", "BackendResult", "ExactInput", "exact_input", "DEFAULT_TOLERANCES"]

#: backends whose boundary is the input's, up to round-off
EXACT_BACKENDS = ("tetgen", "tetgen-lib")

#: tolerance keys: relative errors (volume, region_volume, marker_area) and the
#: Hausdorff distance relative to the bounding-box diagonal.  ``"auto"``: see the module doc.
DEFAULT_TOLERANCES: dict[str, Any] = {
    "volume": "auto",
    "region_volume": "auto",
    "hausdorff": "auto",
    "marker_area": "auto",
}


# ============================================================================ the exact input
@dataclass
class ExactInput:
    """What the PLC says the mesh should be.

    Attributes
    ----------
    volume : float
        Total meshed volume (cells not removed as holes or outside).
    region_volumes : dict
        Attribute -> volume (attribute 0: enclosed cells without a seed).
    region_areas : dict
        Attribute -> area of its cells' boundary (for the envelope bound).
    marker_areas : dict
        Marker -> area of the boundary and interface facets.
    diagonal : float
        Bounding-box diagonal.
    tris : (t, 3) int64
        Boundary and interface triangles of the input.
    points : (n, 3) float64
    """

    volume: float
    region_volumes: dict[int, float]
    region_areas: dict[int, float]
    marker_areas: dict[int, float]
    diagonal: float
    tris: np.ndarray
    points: np.ndarray
    problems: list[str] = field(default_factory=list)

    @property
    def valid(self) -> bool:
        """No validity error was found (then the exact values are a reference)."""
        return not self.problems


def exact_input(plc: PLC) -> ExactInput:
    """The exact volumes, areas and boundary of `plc` (its cells, as the backends should mesh them)."""
    from ._kernels.shells import shell_volumes, surface_shells, winding_signatures
    from ._triangulate import triangulate_plc

    tris, tri_facet = triangulate_plc(plc)
    P = plc.points
    lo, hi = P[np.unique(tris)].min(axis=0), P[np.unique(tris)].max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    c0 = 0.5 * (lo + hi)
    a, b, c = (P[tris[:, i]] - c0 for i in range(3))
    cr = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    side_shell, n_shells = surface_shells(P, tris)
    shell_vol = shell_volumes(P - c0, tris, side_shell, n_shells)
    # probe each shell just off its fattest triangle, on the side the shell is made of
    la = np.linalg.norm(b - a, axis=1)
    lb = np.linalg.norm(c - b, axis=1)
    lc = np.linalg.norm(a - c, axis=1)
    inr = 2 * area / np.maximum(la + lb + lc, 1e-300)
    probe = np.zeros((n_shells, 3))
    for side in (0, 1):
        s = side_shell[:, side]
        order = np.lexsort((inr, s))  # per shell, the largest inradius last
        last = np.r_[s[order][1:] != s[order][:-1], True]
        ids = order[last]
        nrm = cr[ids] / np.maximum(np.linalg.norm(cr[ids], axis=1, keepdims=True), 1e-300)
        sign = 1.0 if side == 0 else -1.0  # front side: in front of the normal
        probe[s[ids]] = P[tris[ids]].mean(axis=1) + sign * 1e-3 * inr[ids, None] * nrm
    sig = winding_signatures(probe, P, tris, side_shell, n_shells)
    cells, shell_cell = np.unique(sig, axis=0, return_inverse=True)
    shell_cell = shell_cell.reshape(-1)
    cell_vol = np.bincount(shell_cell, shell_vol, len(cells))
    label = np.zeros(len(cells), np.int64)
    outside = ~np.any(cells != 0, axis=1)
    label[outside] = -1

    def locate(pts: np.ndarray) -> np.ndarray:
        if len(pts) == 0:
            return np.zeros(0, np.int64)
        sp = winding_signatures(pts, P, tris, side_shell, n_shells)
        eq = np.all(sp[:, None, :] == cells[None], axis=2)
        return np.where(eq.any(axis=1), np.argmax(eq, axis=1), -1)

    for cid, attr in zip(locate(plc.regions[:, :3]), plc.regions[:, 3]):
        if cid >= 0 and not outside[cid]:
            label[cid] = int(attr)
    for cid in locate(plc.holes):
        if cid >= 0:
            label[cid] = -2
    kept = label >= 0
    regions: dict[int, float] = {}
    for lab in np.unique(label[kept]).tolist():
        regions[int(lab)] = float(cell_vol[label == lab].sum())
    side_label = label[shell_cell[side_shell]]  # (t, 2)
    bnd = (side_label[:, 0] != side_label[:, 1]) & (side_label.max(axis=1) >= 0)
    r_areas: dict[int, float] = {}
    for lab in regions:
        on = bnd & np.any(side_label == lab, axis=1)
        r_areas[lab] = float(area[on].sum())
    mk = plc.facet_markers[tri_facet]
    m_areas = {int(m): float(area[bnd & (mk == m)].sum()) for m in np.unique(mk[bnd]).tolist()}
    return ExactInput(
        volume=float(sum(regions.values())),
        region_volumes=regions,
        region_areas=r_areas,
        marker_areas=m_areas,
        diagonal=diag,
        tris=tris[bnd],
        points=P,
    )


# ============================================================================ measuring a mesh
def _boundary_faces_listed(mesh: TetMesh) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's listed faces that are boundary or interface faces, and their markers."""
    from ._kernels.arrays import rows_in as _rows_in

    bf, _ = mesh.boundary_faces(interfaces=True)
    if len(mesh.faces) == 0:
        return bf, np.zeros(len(bf), np.int32)
    ok = _rows_in(np.sort(mesh.faces, axis=1), np.sort(bf, axis=1))
    return mesh.faces[ok], mesh.face_markers[ok]


def hausdorff(
    points_a: np.ndarray, tris_a: np.ndarray, points_b: np.ndarray, tris_b: np.ndarray, max_samples: int = 200_000
) -> tuple[float, float]:
    """Sampled two-sided Hausdorff distance between two triangle surfaces.

    Parameters
    ----------
    points_a : (n, 3) float64
    tris_a : (t, 3) int64
    points_b : (m, 3) float64
    tris_b : (s, 3) int64
    max_samples : int
        Lattice samples per surface.

    Returns
    -------
    a_to_b, b_to_a : float
        Largest distance from a sample of one surface to the other surface.
    """
    from ._kernels.locate import TriangleLocator

    la = TriangleLocator(points_a, tris_a, max_samples=max_samples)
    lb = TriangleLocator(points_b, tris_b, max_samples=max_samples)
    d_ab, _, _ = lb.query(la.samples)
    d_ba, _, _ = la.query(lb.samples)
    return float(d_ab.max()), float(d_ba.max())


@dataclass
class BackendResult:
    """One backend's mesh measured against the exact input (see :func:`crosscheck`)."""

    backend: str
    ok: bool
    error: str | None = None
    n_points: int = 0
    n_tets: int = 0
    seconds: float = math.nan
    seconds_backend: float = math.nan
    volume: float = math.nan
    volume_error: float = math.nan  #: relative
    region_volumes: dict[int, float] = field(default_factory=dict)
    region_errors: dict[int, float] = field(default_factory=dict)  #: relative
    hausdorff: float = math.nan  #: two-sided, relative to the diagonal
    hausdorff_mesh_to_input: float = math.nan
    hausdorff_input_to_mesh: float = math.nan
    marker_areas: dict[int, float] = field(default_factory=dict)
    marker_errors: dict[int, float] = field(default_factory=dict)  #: relative
    quality: dict[str, Any] = field(default_factory=dict)
    tolerances: dict[str, Any] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    mesh: TetMesh | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        """True when this backend met every check."""
        return self.ok and not self.failures

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict of this result."""
        d = {k: v for k, v in self.__dict__.items() if k != "mesh"}
        d["passed"] = self.passed
        return d


def _rel(x: float, ref: float) -> float:
    if ref == 0:
        return 0.0 if x == 0 else math.inf
    return abs(x - ref) / abs(ref)


def _measure(
    name: str, mesh: TetMesh, exact: ExactInput, seconds: float, tol: dict[str, Any], hausdorff_samples: int
) -> BackendResult:
    """Measure `mesh`; judge it against `exact` only when the input is valid."""
    from . import quality

    r = BackendResult(backend=name, ok=True, mesh=mesh, n_points=mesh.n_points, n_tets=mesh.n_tets, seconds=seconds)
    r.seconds_backend = float(mesh.info.get("seconds_backend", math.nan))
    r.volume = mesh.volume()
    r.volume_error = _rel(r.volume, exact.volume)
    r.region_volumes = mesh.region_volumes()
    for k in set(r.region_volumes) | set(exact.region_volumes):
        r.region_errors[k] = _rel(r.region_volumes.get(k, 0.0), exact.region_volumes.get(k, 0.0))
    faces, markers = _boundary_faces_listed(mesh)
    p = mesh.points[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    r.marker_areas = {int(m): float(area[markers == m].sum()) for m in np.unique(markers).tolist()}
    for k in set(r.marker_areas) | set(exact.marker_areas):
        r.marker_errors[k] = _rel(r.marker_areas.get(k, 0.0), exact.marker_areas.get(k, 0.0))
    if len(faces) and len(exact.tris):
        m2i, i2m = hausdorff(mesh.points, faces, exact.points, exact.tris, hausdorff_samples)
        r.hausdorff_mesh_to_input = m2i / exact.diagonal
        r.hausdorff_input_to_mesh = i2m / exact.diagonal
        r.hausdorff = max(r.hausdorff_mesh_to_input, r.hausdorff_input_to_mesh)
    r.quality = quality.measure(mesh).summary()
    # tolerances
    eps = mesh.info.get("options", {}).get("epsilon", 1e-3) if isinstance(mesh.info.get("options"), dict) else 1e-3
    envelope = float(mesh.info.get("envelope", eps * exact.diagonal))
    # boundary-conforming backends report no envelope: judged at round-off
    exact_backend = name in EXACT_BACKENDS or "envelope" not in mesh.info

    def pick(key: str, auto_exact: float, auto_env: float) -> float:
        v = tol.get(key, "auto")
        return (auto_exact if exact_backend else auto_env) if v == "auto" else float(v)

    t_vol = pick("volume", 1e-9, sum(exact.region_areas.values()) * envelope / max(exact.volume, 1e-300))
    t_haus = pick("hausdorff", 1e-9, 2.0 * envelope / exact.diagonal)
    t_mark = pick("marker_area", 1e-9, 0.05)
    r.tolerances = {"volume": t_vol, "hausdorff": t_haus, "marker_area": t_mark, "region_volume": {}}
    if not exact.valid:  # no reference to judge against: report the numbers only
        return r
    if not r.volume_error <= t_vol:
        r.failures.append(f"volume error {r.volume_error:.3g} > {t_vol:.3g}")
    for k, e in sorted(r.region_errors.items()):
        auto = exact.region_areas.get(k, 0.0) * envelope / max(exact.region_volumes.get(k, 0.0), 1e-300)
        t_reg = pick("region_volume", 1e-9, auto)
        r.tolerances["region_volume"][k] = t_reg
        if not e <= t_reg:
            r.failures.append(f"region {k} volume error {e:.3g} > {t_reg:.3g}")
    if not r.hausdorff <= t_haus:
        r.failures.append(f"Hausdorff distance {r.hausdorff:.3g} x diagonal > {t_haus:.3g}")
    for k, e in sorted(r.marker_errors.items()):
        if not e <= t_mark:
            r.failures.append(f"marker {k} area error {e:.3g} > {t_mark:.3g}")
    return r


# ============================================================================ the report
@dataclass
class CrossCheck:
    """Side-by-side report of :func:`crosscheck`.

    Attributes
    ----------
    name : str
    exact : ExactInput
    results : dict
        Backend name -> :class:`BackendResult`.
    """

    name: str
    exact: ExactInput
    results: dict[str, BackendResult]

    @property
    def passed(self) -> bool:
        """The input is valid, and every backend meshed it and met its tolerances."""
        return self.exact.valid and all(r.passed for r in self.results.values())

    @property
    def failures(self) -> list[str]:
        """The results that did not pass."""
        out = [f"input: {p}" for p in self.exact.problems]
        for name, r in self.results.items():
            if not r.ok:
                out.append(f"{name}: {r.error}")
            out += [f"{name}: {f}" for f in r.failures]
        return out

    def region_agreement(self) -> dict[int, float]:
        """Per region, the largest relative difference of its volume between the backends that succeeded."""
        ok = [r for r in self.results.values() if r.ok]
        out: dict[int, float] = {}
        for k, ref in self.exact.region_volumes.items():
            vals = [r.region_volumes.get(k, 0.0) for r in ok]
            out[k] = (max(vals) - min(vals)) / abs(ref) if vals and ref else math.nan
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict of the whole cross-check."""
        return {
            "name": self.name,
            "exact": {
                "volume": self.exact.volume,
                "region_volumes": self.exact.region_volumes,
                "marker_areas": self.exact.marker_areas,
                "diagonal": self.exact.diagonal,
                "valid": self.exact.valid,
                "problems": list(self.exact.problems),
            },
            "results": {k: r.to_dict() for k, r in self.results.items()},
            "region_agreement": self.region_agreement(),
            "passed": self.passed,
        }

    def __str__(self) -> str:
        names = list(self.results)
        rows: list[tuple[str, list[str]]] = []

        def row(label: str, fn: Any) -> None:
            cells = []
            for n in names:
                r = self.results[n]
                try:
                    cells.append(fn(r) if r.ok else "-")
                except Exception:
                    cells.append("?")
            rows.append((label, cells))

        row("status", lambda r: "pass" if r.passed else "FAIL")
        rows[0] = (
            "status",
            ["pass" if self.results[n].passed else ("FAIL" if self.results[n].ok else "ERROR") for n in names],
        )
        row("points", lambda r: f"{r.n_points}")
        row("tets", lambda r: f"{r.n_tets}")
        row("seconds (backend)", lambda r: f"{r.seconds:.2f} ({r.seconds_backend:.2f})")
        row(f"volume (exact {self.exact.volume:.6g})", lambda r: f"{r.volume:.6g}")
        row("  rel. error", lambda r: f"{r.volume_error:.2e}")
        for k, v in sorted(self.exact.region_volumes.items()):
            row(f"region {k} (exact {v:.6g}) rel. err", lambda r, k=k: f"{r.region_errors.get(k, math.nan):.2e}")
        row("Hausdorff / diagonal", lambda r: f"{r.hausdorff:.2e}")
        row("  mesh->input, input->mesh", lambda r: f"{r.hausdorff_mesh_to_input:.1e}, {r.hausdorff_input_to_mesh:.1e}")
        for k, v in sorted(self.exact.marker_areas.items()):
            row(f"marker {k} area (exact {v:.6g}) rel. err", lambda r, k=k: f"{r.marker_errors.get(k, math.nan):.2e}")
        row("min / max dihedral", lambda r: f"{r.quality['min_dihedral']:.1f} / {r.quality['max_dihedral']:.1f}")
        row("frac aspect <= 5", lambda r: f"{r.quality['frac_aspect_le_5']:.4f}")
        row("Leng Q min / mean", lambda r: f"{r.quality['leng_q_min']:.3f} / {r.quality['leng_q_mean']:.3f}")
        w0 = max(len(label) for label, _ in rows)
        ws = [max(len(n), *(len(c[i]) for _, c in rows)) for i, n in enumerate(names)]
        head = f"crosscheck {self.name!r}"
        if not self.exact.valid:
            head += " -- INVALID INPUT: the 'exact' values are not a reference, errors are not judged"
        lines = [head, " " * w0 + "  " + "  ".join(n.rjust(w) for n, w in zip(names, ws))]
        for label, cells in rows:
            lines.append(label.ljust(w0) + "  " + "  ".join(c.rjust(w) for c, w in zip(cells, ws)))
        for f in self.failures:
            lines.append("! " + f.split("\n")[0])
        return "\n".join(lines)


def crosscheck(
    plc_or_assembly: Any,
    backends: tuple[str, ...] | list[str] = ("tetgen", "pytetwild"),
    *,
    tolerances: dict[str, Any] | None = None,
    backend_options: dict[str, dict[str, Any]] | None = None,
    hausdorff_samples: int = 200_000,
    keep_meshes: bool = True,
    check_input: bool = True,
    **options: Any,
) -> CrossCheck:
    """Mesh with each backend and compare each mesh to the exact input.

    Parameters
    ----------
    plc_or_assembly : PLC or Assembly
    backends : sequence of str
        Backend names (see :func:`tetpipe.backends.available`).
    tolerances : dict, optional
        ``volume``, ``region_volume``, ``marker_area`` (relative errors) and
        ``hausdorff`` (relative to the diagonal); a value, ``"auto"`` (see the
        module doc), or a dict backend -> value for any of them.
    backend_options : dict, optional
        Backend name -> extra options for that backend only (e.g.
        ``{"pytetwild": {"epsilon": 2e-3}}``).
    hausdorff_samples : int
        Lattice samples per surface for the Hausdorff distance.
    keep_meshes : bool
        Keep each mesh in its result (``result.mesh``).
    check_input : bool
        Run :func:`tetpipe.recommendations.check` first; its errors (e.g. a
        self-intersection) make the input *invalid*: the exact values are then
        no reference, the backends' numbers are reported but not judged, and
        :attr:`CrossCheck.passed` is False.
    **options
        Shared options for every backend (``max_volume``, ``timeout``, ...).

    Returns
    -------
    CrossCheck
        A backend that raises a :class:`~tetpipe.errors.TetpipeError` gets
        ``ok=False`` and the message in ``error``.
    """
    from . import backends as _backends

    plc = plc_or_assembly
    if not isinstance(plc, PLC):
        to_plc = getattr(plc, "to_plc", None)
        if to_plc is None:
            raise OptionError(f"`plc_or_assembly` must be a PLC or have to_plc(), got {type(plc).__name__}")
        plc = to_plc()
    tol_in = dict(DEFAULT_TOLERANCES)
    tol_in.update(tolerances or {})
    unknown = set(tol_in) - set(DEFAULT_TOLERANCES)
    if unknown:
        raise OptionError(f"unknown tolerance(s): {', '.join(sorted(unknown))}; known: {', '.join(DEFAULT_TOLERANCES)}")
    exact = exact_input(plc)
    if check_input:
        from . import recommendations

        exact.problems = [str(f).split("\n")[0] for f in recommendations.check(plc).errors]
    results: dict[str, BackendResult] = {}
    for name in backends:
        opts = dict(options)
        opts.update((backend_options or {}).get(name, {}))
        tol = {k: (v.get(name, "auto") if isinstance(v, dict) else v) for k, v in tol_in.items()}
        t0 = time.perf_counter()
        try:
            mesh = _backends.tetrahedralize(plc, backend=name, **opts)
        except TetpipeError as exc:
            results[name] = BackendResult(
                backend=name, ok=False, error=f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0
            )
            continue
        secs = time.perf_counter() - t0
        r = _measure(name, mesh, exact, secs, tol, hausdorff_samples)
        if not keep_meshes:
            r.mesh = None
        results[name] = r
    return CrossCheck(name=plc.name, exact=exact, results=results)
