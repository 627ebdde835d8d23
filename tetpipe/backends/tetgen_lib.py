"""``tetgen-lib``: TetGen 1.6 in process through the pip ``tetgen`` package (no files).

Same switches as the :mod:`~tetpipe.backends.tetgen` reference
(:func:`tetpipe.backends.tetgen.build_switches`), given to TetGen as its own
switch string.  The package's loader takes triangles only, so the PLC's polygons
are triangulated first (:func:`tetpipe._triangulate.triangulate_plc`; every
triangle keeps its facet's marker, and TetGen merges coplanar triangles of one
facet back).  Regions (with their volume bounds) and holes go through the
package's low-level ``PyTetgen`` object (``load_region``, ``load_hole``,
``load_facet_markers``); region attributes come back per tet and facet markers
per boundary/interface triangle (``return_triface_markers``).

The native call runs in a child process by default (see
:mod:`tetpipe.backends._isolate`): TetGen aborts or segfaults on some invalid
inputs, and that must not take the caller with it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .. import poly
from ..errors import BackendError, BackendTimeout, BackendUnavailable, OptionError
from ..mesh import TetMesh
from ..sizefield import SizeField
from . import _isolate
from ._common import package_available, package_version

__all__ = ["tetrahedralize", "available", "version"]

NAME = "tetgen-lib"
#: TetGen reports intersecting facets itself (a BackendError)
HANDLES_INTERSECTIONS = True
#: the mesh keeps the PLC's boundary exactly: a lost region or volume is TetGen's failure
CONFORMING = True


def available() -> bool:
    """True when the pip package ``tetgen`` can be imported here."""
    return package_available("tetgen")


def version() -> str:
    """The pip package's version (it embeds TetGen 1.6)."""
    return package_version("tetgen", "{name} {version} (TetGen 1.6)")


def _kernel(arrays: dict[str, np.ndarray], options: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker side: load the triangulated PLC into ``PyTetgen``, run, return arrays."""
    from tetgen import _tetgen

    tg = _tetgen.PyTetgen()
    tg.load_mesh(np.array(arrays["points"], dtype=np.float64), np.array(arrays["tris"], dtype=np.int32))
    tg.load_facet_markers(np.array(arrays["markers"], dtype=np.int32))
    for r in arrays["regions"]:
        tg.load_region([float(x) for x in r])
    for h in arrays["holes"]:
        tg.load_hole([float(x) for x in h])
    t0 = time.perf_counter()
    try:
        tg.tetrahedralize(switches_str=options["switches"])
    except Exception as exc:  # TetGen's own error (the package turns its throw into RuntimeError)
        raise BackendError(f"TetGen (in process) failed: {exc}", "", NAME) from None
    secs = time.perf_counter() - t0
    if tg.n_nodes == 0 or tg.n_cells == 0:
        raise BackendError(
            "TetGen (in process) produced no mesh (typical of an open or self-intersecting surface, or a volume "
            "hole that removed everything)",
            "",
            NAME,
        )
    attrs = np.asarray(tg.return_tetrahedron_attributes(), dtype=np.float64)
    out = {
        "points": np.asarray(tg.return_nodes(), dtype=np.float64),
        "tets": np.asarray(tg.return_tets(), dtype=np.int64),
        "attributes": attrs.reshape(len(attrs), -1) if attrs.size else np.zeros((0, 0)),
        "faces": np.asarray(tg.return_trifaces(), dtype=np.int64).reshape(-1, 3),
        "face_markers": np.asarray(tg.return_triface_markers(), dtype=np.int32),
    }
    return out, {"seconds_backend": secs}


def _diagnose(exc: BackendError, plc: poly.PLC, tris: np.ndarray, tri_facet: np.ndarray) -> None:
    """Raise a BackendError naming the intersecting facets when TetGen 1.6 failed on such input.

    On a self-intersecting surface TetGen 1.6 either reports it or aborts in its
    own clean-up (``munmap_chunk(): invalid pointer``, SIGABRT), which of the two
    varies from run to run; the exact test then says why, the same every time.
    """
    text = str(exc)
    if isinstance(exc, BackendTimeout) or "self-intersection" in text or not ("crashed" in text or "produced no mesh" in text or "failed" in text):
        return
    from .._kernels.arrays import ids_text
    from .._kernels.predicates import self_intersections

    pairs = self_intersections(plc.points, tris)
    if len(pairs) == 0:
        return
    facets = np.unique(np.sort(tri_facet[pairs], axis=1), axis=0)
    raise BackendError(
        f"{text.splitlines()[0]}; the input has self-intersections (exact test): {len(facets)} pairs of facets "
        f"meet away from shared edges and vertices: {ids_text(facets)}",
        exc.output,
        NAME,
    ) from None


def tetrahedralize(
    plc: poly.PLC,
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    timeout: float | None = None,
    quality: bool = True,
    optimize: int | None = None,
    switches: str = "",
    isolate: bool = True,
    exact_boundary: bool = True,
    size_field: SizeField | None = None,
    **unknown: Any,
) -> TetMesh:
    """Mesh `plc` with TetGen 1.6 in process (isolated in a child process by default).

    Parameters
    ----------
    plc : PLC
    max_volume, radius_edge, min_dihedral, timeout
        Shared options (see :func:`tetpipe.tetrahedralize`); the switches are
        those of the ``tetgen`` backend.  ``timeout`` needs ``isolate=True``.
    quality, optimize, switches, exact_boundary
        As for the ``tetgen`` backend (``exact_boundary``, default: ``-p180//0``,
        no merging of nearly coplanar facets and no small-angle facet treatment
        (TetGen 1.6's ``facet_small_ang_tol`` = 0): the input boundary is kept).
    isolate : bool
        Run TetGen in a child process (default), so an abort or segfault becomes
        a :class:`~tetpipe.errors.BackendError`; ``False`` runs it here.
    size_field : SizeField, optional
        Not supported: an :class:`~tetpipe.errors.OptionError`.  The package's
        background mesh (``load_bgmesh_from_arrays`` with ``-m``) segfaults in
        TetGen 1.6's size interpolation on some background meshes
        (pyvista/tetgen#65, open; measured: 7 of 16 Kuhn grids of the cube,
        the one-cube grid of a constant size among them); use ``backend="tetgen"``.

    Returns
    -------
    TetMesh
        ``info``: backend, version, switches, ``seconds_backend`` (TetGen alone),
        ``seconds_isolation``, ``seconds_triangulate``, ``n_steiner``.
    """
    if unknown:
        raise OptionError(f"unknown option(s) for the tetgen-lib backend: {', '.join(sorted(unknown))}")
    if not available():
        raise BackendUnavailable("the `tetgen` Python package is not installed: pip install tetgen", backend=NAME)
    if timeout is not None and not isolate:
        raise OptionError("`timeout` needs isolate=True (an in-process native call cannot be interrupted)")
    if size_field is not None:
        raise OptionError(
            "`size` is not supported by the tetgen-lib backend: the tetgen package's background mesh (-m) "
            "segfaults on some background meshes (pyvista/tetgen#65); use backend='tetgen' (the TetGen program)"
        )
    from .._triangulate import triangulate_plc
    from .tetgen import build_switches, default_timeout

    sw = build_switches(
        plc,
        max_volume=max_volume,
        radius_edge=radius_edge,
        min_dihedral=min_dihedral,
        quality=quality,
        optimize=optimize,
        switches=switches,
        exact_boundary=exact_boundary,
    )
    if exact_boundary and sw.startswith("p180"):
        # TetGen 1.6 also moves boundary vertices between facets meeting at small angles
        # (facet_small_ang_tol, 15 degrees): volume errors up to 1e-5 on corpus surfaces
        # (springer, penguin) with -p180 alone; -p180//0 keeps them exact (issue 19)
        sw = "p180//0" + sw[4:]
    t0 = time.perf_counter()
    tris, tri_facet = triangulate_plc(plc)
    t_tri = time.perf_counter() - t0
    if len(tris) == 0:
        raise BackendError("the PLC has no facet with area to mesh", "", NAME)
    arrays = {
        "points": plc.points,
        "tris": tris.astype(np.int32),
        "markers": plc.facet_markers[tri_facet],
        "regions": plc.regions,
        "holes": plc.holes,
    }
    opts: dict[str, Any] = {"switches": sw}
    if timeout is None and isolate:
        timeout = default_timeout(plc, max_volume)
    try:
        out, info = _isolate.call(f"{__name__}:_kernel", arrays, opts, backend=NAME, isolate=isolate, timeout=timeout)
    except BackendError as exc:
        _diagnose(exc, plc, tris, tri_facet)
        raise
    attrs = out["attributes"]
    regions = attrs[:, 0].astype(np.int32) if attrs.ndim == 2 and attrs.shape[1] and len(attrs) else None
    mesh = TetMesh(
        points=out["points"],
        tets=out["tets"],
        tet_regions=regions,
        faces=out["faces"],
        face_markers=out["face_markers"],
    ).oriented()
    mesh.info.update(
        info,
        backend=NAME,
        version=version(),
        switches="-" + sw,
        seconds_triangulate=t_tri,
        n_steiner=max(mesh.n_points - plc.n_points, 0),
    )
    return mesh
