"""Shared fixtures. Keep module-specific fixtures in their own test files."""

from __future__ import annotations

import shutil

import pytest

CUBE_POLY = """\
# The paper's Fig. 8 cube (side 2), in TetGen's documented style
# Part 1 - node list: node count, 3 dim, no attribute, no boundary marker
8 3 0 0
1 2.0 2.0 0.0
2 2.0 0.0 0.0
3 0.0 0.0 0.0
4 0.0 2.0 0.0
5 2.0 2.0 2.0
6 2.0 0.0 2.0
7 0.0 0.0 2.0
8 0.0 2.0 2.0
# Part 2 - facet list: facet count, no boundary marker
6 0
1 # 1 polygon, no hole, no boundary marker
4 1 2 3 4
1
4 5 8 7 6
1
4 1 5 6 2
1
4 2 6 7 3
1
4 3 7 8 4
1
4 5 1 4 8
# Part 3 - hole list
0 # no hole
# Part 4 - region list
0 # no region
"""

requires_tetgen = pytest.mark.skipif(shutil.which("tetgen") is None, reason="the TetGen program is not installed")


@pytest.fixture
def cube_poly_path(tmp_path):
    p = tmp_path / "cube.poly"
    p.write_text(CUBE_POLY)
    return p
