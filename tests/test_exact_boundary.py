"""Issue 19: the exact backends keep the user's boundary by default.

Curved, finely triangulated surfaces are where TetGen's default facet merging
(nearly coplanar facets, 179.9 degrees) and Gmsh's plane grouping used to move the
boundary: the mesh volume must equal the enclosed volume of the input to 1e-12
(relative), and every input facet must be the union of output boundary triangles
carrying its marker (one marker per input triangle here, so the area per marker
must equal that triangle's area).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from _shapes import cube_sphere, enclosed_volume, torus_surface

import tetpipe as tp
from tetpipe.io import read_surface

EXACT = [b for b in ("tetgen", "tetgen-lib", "gmsh") if b in tp.backends.available()]

SURFACES = {"cube-sphere": lambda: cube_sphere(10), "torus": lambda: torus_surface(40, 20)}


def _plc(name: str, one_marker: bool = False) -> tuple[tp.PLC, np.ndarray, float]:
    pts, tris = SURFACES[name]()
    p = pts[tris]
    areas = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    markers = np.ones(len(tris), np.int64) if one_marker else np.arange(1, len(tris) + 1)
    plc = tp.PLC.from_triangles(pts, tris, markers)
    return plc, areas, enclosed_volume(pts, tris)


def _options(backend: str, volume: float) -> dict:
    # gmsh remeshes the surface to its mesh size: keep it near the input's own size
    return {"max_volume": 2e-4 * volume} if backend == "gmsh" else {}


pytestmark = pytest.mark.filterwarnings("ignore::tetpipe.recommendations.GeometryWarning")  # the torus's thin triangles


@pytest.mark.parametrize("backend", EXACT)
@pytest.mark.parametrize("name", sorted(SURFACES))
def test_default_keeps_the_boundary(backend, name):
    plc, areas, volume = _plc(name)
    mesh = tp.tetrahedralize(plc, backend=backend, **_options(backend, volume))
    assert mesh.volume() == pytest.approx(volume, rel=1e-12, abs=0)
    got = mesh.marker_areas()
    assert sorted(got) == list(range(1, len(areas) + 1))  # every facet present, with its marker
    np.testing.assert_allclose([got[k] for k in range(1, len(areas) + 1)], areas, rtol=1e-9)


@pytest.mark.skipif("tetgen" not in EXACT, reason="the TetGen program is not installed")
def test_tetgen_merging_is_named_and_off_by_default():
    plc, _, volume = _plc("cube-sphere", one_marker=True)  # TetGen merges facets of one marker only
    exact = tp.tetrahedralize(plc, backend="tetgen")
    assert exact.info["switches"].startswith("-p180")
    merged = tp.tetrahedralize(plc, backend="tetgen", exact_boundary=False)
    assert merged.info["switches"].startswith("-pq")
    assert exact.volume() == pytest.approx(volume, rel=1e-12, abs=0)
    # TetGen's own merging of nearly coplanar facets moves this boundary (issue 19: 1e-7 .. 1e-5)
    assert abs(merged.volume() - volume) > 1e-10 * volume


CORPUS = Path(__file__).resolve().parents[1] / ".." / "shared" / "corpus"
#: closed, valid corpus surfaces where TetGen's defaults moved the boundary (1e-9 .. 3e-7 relative)
CORPUS_EXACT = ["bunny", "penguin", "spot_low_resolution", "torus"]


@pytest.mark.skipif(not CORPUS.is_dir(), reason=f"the shared corpus is not at {CORPUS} (a user's own clone)")
@pytest.mark.parametrize("backend", EXACT)
@pytest.mark.parametrize("name", CORPUS_EXACT)
def test_corpus_surfaces_mesh_to_their_enclosed_volume(backend, name):
    plc, volume, area = _corpus_plc(name)
    mesh = tp.tetrahedralize(plc, backend=backend)
    assert mesh.volume() == pytest.approx(volume, rel=1e-12, abs=0)
    assert sum(mesh.marker_areas().values()) == pytest.approx(area, rel=1e-12)


@functools.cache
def _corpus_plc(name: str) -> tuple[tp.PLC, float, float]:
    """The user's PLC of a corpus file (read, checked, through an Assembly: seconds), its enclosed
    volume and area; made once for every backend."""
    path = CORPUS / f"{name}.obj"
    s = read_surface(path)
    p = s.points[s.faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    return tp.Assembly((tp.geometry.from_surface(path),)).to_plc(), enclosed_volume(s.points, s.faces), float(area)
