"""The tetrahedron's local faces and edges (one table each, used by every stage)."""

from __future__ import annotations

import numpy as np

#: local faces of a tet, each oriented outward for a positively oriented tet (face i is opposite vertex i)
TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)
#: the six local edges of a tet (the P2 edge-dof order)
TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]], dtype=np.int64)
#: the three local edges of a triangle
TRI_EDGES = np.array([[0, 1], [1, 2], [0, 2]], dtype=np.int64)

for _t in (TET_FACES, TET_EDGES, TRI_EDGES):
    _t.setflags(write=False)
