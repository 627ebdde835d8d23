"""Render every model of ``tetpipe.geometry.MODELS`` like the paper's Figs. 11-15.

Each model is meshed raw (TetGen ``-pq``, no volume bound) and drawn twice:
left, the parts' surfaces coloured by region; right, a plane cut that keeps the
whole tetrahedra crossing the plane (pyvista's "crinkle" clip), edges shown.

    python examples/render_models.py [out_dir] [model ...]

Needs pyvista and an off-screen OpenGL (OSMesa or EGL), e.g. on Debian/Ubuntu
``apt-get install -y libosmesa6 libgl1 libegl1``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import tetpipe as tp

#: cut plane per model: (normal, point as a fraction of the bounding box)
CUTS = {
    "c-magnet": ((0.0, 0.0, 1.0), (0.5, 0.5, 0.5)),
    "turbocompressor": ((1.0, 0.0, 0.0), (0.5, 0.5, 0.5)),
    "klein-bottle": ((0.0, 1.0, 0.0), (0.5, 0.5, 0.5)),
    "pm-motor": ((0.0, 0.0, 1.0), (0.5, 0.5, 0.5)),
    "capacitor": ((1.0, 0.0, 0.0), (0.775, 0.5, 0.5)),  # x = 0.011 cm, the paper's section plane
    "cube": ((1.0, 1.0, 0.0), (0.5, 0.5, 0.5)),
}


def render(name: str, out_dir: Path) -> Path:
    """Mesh model `name` raw and write ``<out_dir>/<name>.png``."""
    import pyvista as pv

    pv.OFF_SCREEN = True
    asm = tp.geometry.MODELS[name]()
    mesh = tp.tetrahedralize(asm, backend="tetgen")
    grid = mesh.to_pyvista()
    lo, hi = grid.bounds[::2], grid.bounds[1::2]
    normal, frac = CUTS.get(name, ((1.0, 0.0, 0.0), (0.5, 0.5, 0.5)))
    origin = [lo[i] + frac[i] * (hi[i] - lo[i]) for i in range(3)]
    cut = grid.clip(normal=normal, origin=origin, crinkle=True)

    pl = pv.Plotter(shape=(1, 2), window_size=(1600, 800), off_screen=True)
    n_reg = max(len(mesh.regions), 2)
    clim = [float(mesh.regions.min()), float(mesh.regions.max()) + (1 if n_reg == 2 else 0)]
    pl.subplot(0, 0)
    surf = grid.extract_surface(algorithm="dataset_surface")
    pl.add_mesh(
        surf,
        scalars="region",
        cmap="tab10",
        clim=clim,
        show_edges=True,
        edge_color="#333333",
        line_width=0.3,
        opacity=0.35 if name == "capacitor" else 1.0,
        show_scalar_bar=False,
    )
    if name == "capacitor":  # the plates are holes: show their marked surfaces
        for marker, color in ((1, "red"), (2, "blue")):
            f = mesh.faces[mesh.face_markers == marker]
            cells = np.hstack([np.full((len(f), 1), 3), f]).ravel()
            pl.add_mesh(pv.PolyData(mesh.points, cells), color=color)
    pl.add_text(f"{name}: {mesh.n_points} vertices, {mesh.n_tets} tetrahedra", font_size=11)
    pl.view_isometric()
    pl.subplot(0, 1)
    pl.add_mesh(
        cut,
        scalars="region",
        cmap="tab10",
        clim=clim,
        show_edges=True,
        edge_color="black",
        line_width=0.4,
        show_scalar_bar=False,
    )
    pl.add_text(f"cut: normal {normal}, through {np.round(origin, 4).tolist()}", font_size=9)
    # look at the cut face from the removed side, a little from above
    pl.view_vector(tuple(np.asarray(normal, float) + np.array([0.25, 0.3, 0.45])))
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.png"
    pl.screenshot(str(path))
    pl.close()
    return path


def main(argv: list[str]) -> None:
    out_dir = Path(argv[0]) if argv else Path("renders")
    names = argv[1:] or sorted(tp.geometry.MODELS)
    for name in names:
        print(render(name, out_dir))


if __name__ == "__main__":
    main(sys.argv[1:])
