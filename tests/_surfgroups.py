"""Helpers of the planar-group remeshing tests (tests/test_surfmesh.py, tests/test_surfmesh_mmg.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _shapes import two_boxes

import tetpipe as tp
from tetpipe._kernels.locate import TriangleLocator
from tetpipe._triangulate import triangulate_plc
from tetpipe.backends.gmsh import _surface_groups, surface_cells


def one_marker_two_boxes() -> tp.PLC:
    """Two boxes sharing the face x = 1, every outer face marker 1: the outer planes are one
    group each, and the interface meets the bottom, top, front and back groups inside them
    (3 triangles an edge)."""
    plc = two_boxes(-1.0, -1.0)
    return dataclasses.replace(plc, facet_markers=np.where(plc.facet_markers == 2, 1, plc.facet_markers))


def groups_of(plc: tp.PLC) -> tuple[np.ndarray, np.ndarray, int]:
    """The PLC's triangles, the gmsh backend's planar group of each, and the number of groups."""
    tris, tri_facet = triangulate_plc(plc)
    side_shell = surface_cells(plc, tris)[0]
    g, n = _surface_groups(plc, tris, tri_facet, side_shell)
    return tris, g, n


def angles(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(m, 3) corner angles of triangles `t` in degrees."""
    a = p[t]
    out = []
    for i in range(3):
        u, v = a[:, (i + 1) % 3] - a[:, i], a[:, (i + 2) % 3] - a[:, i]
        c = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.stack(out, axis=1)


def fin_on_square() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A fin (group 1, x = 0.5) standing on the middle line of a square (group 0, z = 0, in two
    halves): points, triangles, groups."""
    pts = np.array(
        [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 1, 0], [1, 1, 0], [0.5, 0, 0.5], [0.5, 1, 0.5]], float
    )
    sq = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]
    fin = [[1, 4, 7], [1, 7, 6]]
    return pts, np.array(sq + fin), np.array([0, 0, 0, 0, 1, 1])


def assert_fin_line_kept(p: np.ndarray, t: np.ndarray, tg: np.ndarray) -> None:
    """The fin's line survives the square's remesh at size 0.1: no square triangle crosses it, and
    it carries the two halves and the fin, 3 triangles on each of its 10 pieces."""
    xs = p[t[tg == 0]][..., 0]
    assert not np.any((xs.min(axis=1) < 0.5 - 1e-12) & (xs.max(axis=1) > 0.5 + 1e-12))
    e, cnt = edges_of(t)
    on_line = np.all(np.abs(p[e][..., 0] - 0.5) < 1e-15, axis=1) & np.all(np.abs(p[e][..., 2]) < 1e-15, axis=1)
    assert on_line.sum() == 10 and np.all(cnt[on_line] == 3)
    assert set(cnt[~on_line].tolist()) == {1, 2}


def edges_of(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The triangles' unique edges (sorted id pairs) and how many triangles use each."""
    return np.unique(np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0, return_counts=True)


def assert_groups_kept(plc: tp.PLC, tris: np.ndarray, g: np.ndarray, n: int, pts, t, tg) -> None:
    """A remesh (`pts`, `t`, `tg`) of the PLC's grouped triangles keeps what every mesher must: the
    input points first, unchanged; every group, on its plane (to 1e-14), with its area (1e-12) and
    orientation; closed and conforming (as many triangles on every edge as before: 2, or 3 on an
    interface's rim)."""
    assert np.array_equal(pts[: len(plc.points)], plc.points)
    assert np.array_equal(np.unique(tg), np.arange(n))
    for k in range(n):
        old, new = tris[g == k], t[tg == k]
        a = plc.points[old]
        nrm = np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]).sum(axis=0)
        nrm /= np.linalg.norm(nrm)
        assert np.abs((pts[new] - a[0, 0]) @ nrm).max() <= 1e-14
        b = pts[new]
        area_new = np.cross(b[:, 1] - b[:, 0], b[:, 2] - b[:, 0]) @ nrm
        assert np.all(area_new > 0)
        assert area_new.sum() == pytest.approx((np.cross(a[:, 1] - a[:, 0], a[:, 2] - a[:, 0]) @ nrm).sum(), rel=1e-12)
    assert set(edges_of(t)[1].tolist()) == set(edges_of(tris)[1].tolist())


def on_input_facets(plc: tp.PLC, m: tp.TetMesh) -> None:
    """Every boundary / interface triangle of `m` lies on an input facet and carries its marker."""
    tris, tri_facet = triangulate_plc(plc)
    lo, hi = plc.bounding_box
    diag = float(np.linalg.norm(hi - lo))
    loc = TriangleLocator(plc.points, tris)
    d_v, _, _ = loc.query(m.points[m.faces].reshape(-1, 3))
    d_c, tri, _ = loc.query(m.points[m.faces].mean(axis=1))
    assert d_v.max() <= 1e-12 * diag and d_c.max() <= 1e-12 * diag
    assert np.array_equal(plc.facet_markers[tri_facet[tri]], m.face_markers)


def near_flat_facet_pairs(plc: tp.PLC, deg: float = 1e-4) -> int:
    """Edges where two different facets meet within `deg` of flat without being flat: facets in
    one plane to round-off only, where TetGen leaves flat tets."""
    from tetpipe._surfremesh import _manifold_pairs

    t, tf = triangulate_plc(plc)[:2]
    t = np.asarray(t)
    p = plc.points
    nrm = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    _, _, pair = _manifold_pairs(t)
    sep = pair[tf[pair[:, 0]] != tf[pair[:, 1]]]
    cos = np.einsum("ij,ij->i", nrm[sep[:, 0]], nrm[sep[:, 1]])
    return int(((cos > np.cos(np.radians(deg))) & (cos < 1.0)).sum())
