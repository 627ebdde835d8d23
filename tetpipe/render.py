"""Pictures of tet meshes: a cut plane that shows the tetrahedra inside (pyvista, off screen).

The cut keeps whole tets on one side of the plane (a "crinkle" clip), so the
cut face shows the actual elements, coloured by region attribute, inside a
faint outline of the whole boundary.  pyvista/VTK are imported inside the
functions; :func:`cut_plotter` builds the scene, :func:`render_cut` writes it
to a PNG (atomically) and :func:`png_bytes` returns the PNG in memory.

>>> import tetpipe as tp  # doctest: +SKIP
>>> mesh = tp.tetrahedralize(tp.geometry.MODELS["c-magnet"](), radius_edge=1.414)  # doctest: +SKIP
>>> tp.render.render_cut(mesh, "c-magnet.png", labels={1: "core", 2: "coil"})  # doctest: +SKIP
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._io import atomic_path
from ._typing import ArrayLike
from .errors import MeshError, OptionError
from .mesh import TetMesh

if TYPE_CHECKING:  # pragma: no cover
    import pyvista

__all__ = ["cut_plotter", "render_cut", "png_bytes", "default_normal"]

#: region colours (matplotlib's tab10, then tab20's light shades): region k gets PALETTE[k % len]
PALETTE = (
    "#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3",
    "#937860", "#DA8BC3", "#8C8C8C", "#CCB974", "#64B5CD",
)  # fmt: skip


def default_normal(mesh: TetMesh) -> np.ndarray:
    """(3,) unit normal of the default cut: along the mesh's thinnest bounding-box axis."""
    ext = np.ptp(np.asarray(mesh.points), axis=0)
    n = np.zeros(3)
    n[int(np.argmin(ext))] = 1.0
    return n


def _pyvista() -> Any:
    try:
        import pyvista as pv
    except ImportError:  # pragma: no cover - pyvista is in the viz extra
        raise OptionError("rendering needs pyvista: `pip install tetpipe[viz]`") from None
    pv.OFF_SCREEN = True
    # VTK complains on stderr that there is no X display before falling back to
    # off-screen (EGL/OSMesa) rendering; that is expected here, not news.
    try:
        pv.vtk_verbosity("off")
    except Exception:  # pragma: no cover - older pyvista
        pass
    try:
        import vtk

        vtk.vtkObject.GlobalWarningDisplayOff()
    except Exception:  # pragma: no cover
        pass
    return pv


def cut_plotter(
    mesh: TetMesh,
    *,
    normal: ArrayLike | None = None,
    origin: ArrayLike | None = None,
    labels: Mapping[int, str] | None = None,
    title: str | None = None,
    window_size: tuple[int, int] = (900, 700),
    show_edges: bool = True,
    off_screen: bool = True,
) -> pyvista.Plotter:
    """A pyvista Plotter showing `mesh` cut by a plane, the tets on the cut coloured by region.

    Parameters
    ----------
    mesh : TetMesh
    normal : (3,) float, optional
        The tets on the side the normal points to are removed; the camera looks
        at the cut from that side.  Default: :func:`default_normal`.
    origin : (3,) float, optional
        A point of the plane; default the centre of the bounding box.
    labels : {region attribute: name}, optional
        Adds a legend (e.g. the assembly's part names).
    title : str, optional
        Text in the upper left corner.
    window_size : (2,) int
        Pixels.
    show_edges : bool
        Draw the tet edges (off for very large cuts).
    off_screen : bool
        Render without a window (the default; no display needed).

    Returns
    -------
    pyvista.Plotter
    """
    if not isinstance(mesh, TetMesh):
        raise MeshError(f"`mesh` must be a tetpipe.TetMesh, got {type(mesh).__name__}")
    if mesh.n_tets == 0:
        raise MeshError("mesh has no tetrahedra")
    pv = _pyvista()
    pts = np.asarray(mesh.points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    diag = float(np.linalg.norm(hi - lo)) or 1.0
    n = default_normal(mesh) if normal is None else np.asarray(normal, dtype=np.float64).reshape(3)
    if not np.linalg.norm(n) > 0:
        raise OptionError(f"`normal` must be a non-zero vector, got {normal!r}")
    n = n / np.linalg.norm(n)
    o = center if origin is None else np.asarray(origin, dtype=np.float64).reshape(3)

    grid = mesh.to_pyvista()
    # crinkle: keep whole cells, so the cut face shows the tets themselves
    kept = grid.clip(normal=n, origin=o, invert=True, crinkle=True)
    regions = np.unique(np.asarray(mesh.tet_regions))
    colors = {int(r): PALETTE[i % len(PALETTE)] for i, r in enumerate(regions)}

    p = pv.Plotter(off_screen=off_screen, window_size=list(window_size))
    p.set_background("white")
    if kept.n_cells:
        reg = np.asarray(kept.cell_data["region"])
        for r in regions:
            part = kept.extract_cells(np.flatnonzero(reg == r))
            if part.n_cells == 0:
                continue
            p.add_mesh(
                part,
                color=colors[int(r)],
                show_edges=show_edges,
                edge_color="#1a1a1a",
                line_width=0.5,
                lighting=True,
                smooth_shading=False,
            )
    # the whole boundary, faint, so the removed half's shape stays visible
    # (outer boundary and holes only: interfaces would veil the coloured regions)
    faces = np.asarray(mesh.boundary_faces(interfaces=False)[0])
    surf = pv.PolyData(pts, np.hstack([np.full((len(faces), 1), 3, np.int64), faces]).reshape(-1))
    p.add_mesh(surf.extract_feature_edges(45.0), color="#555555", line_width=1.0)
    # the veil only over the removed half: the kept tets stay unveiled
    removed = surf.clip(normal=n, origin=o, invert=False)
    if removed.n_cells:
        p.add_mesh(removed, color="#B0B0B0", opacity=0.12, lighting=False)
    if labels:
        # one coloured line of text per region, lower left (vtkLegendBoxActor crops long names)
        names = [(str(labels.get(int(r), f"region {int(r)}")), colors[int(r)]) for r in regions]
        for i, (name, color) in enumerate(reversed(names)):
            p.add_text(name, position=(12, 10 + 24 * i), font_size=11, color=color)
    if title:
        p.add_text(title, position="upper_left", font_size=11, color="black")
    # look at the cut face from the removed side, from above and a little aside
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    side = np.cross(up, n)
    view = n + 0.55 * up + 0.35 * side
    view /= np.linalg.norm(view)
    p.camera_position = [tuple(center + 2.2 * diag * view), tuple(center), tuple(up)]
    p.reset_camera()
    p.camera.zoom(1.0)
    return p


def png_bytes(mesh: TetMesh, **kwargs: Any) -> bytes:
    """The picture of :func:`cut_plotter` as PNG bytes (keyword arguments as there)."""
    from PIL import Image

    p = cut_plotter(mesh, **kwargs)
    try:
        img = p.screenshot(return_img=True)
    finally:
        p.close()
    buf = io.BytesIO()
    Image.fromarray(np.asarray(img)).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def render_cut(mesh: TetMesh, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write the picture of :func:`cut_plotter` to the PNG `path` (atomically); returns `path`."""
    path = Path(path)
    data = png_bytes(mesh, **kwargs)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path
