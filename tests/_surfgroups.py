"""Helpers of the planar-group remeshing tests (tests/test_surfmesh.py, tests/test_surfmesh_mmg.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
from _shapes import two_boxes

import tetpipe as tp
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
