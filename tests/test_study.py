"""Refinement and capacitor studies."""

from __future__ import annotations

import math

import pytest
from _shapes import two_boxes
from conftest import requires_tetgen

from tetpipe import study

pytestmark = requires_tetgen


def test_refine_study_levels_grow_toward_target():
    s = study.refine_study(two_boxes(-1, -1), levels=4, target_tets=30_000, progress=False)
    n = [lv.n_tets for lv in s.levels]
    assert s.levels[0].max_volume is None  # the raw mesh comes first
    assert all(b > a for a, b in zip(n, n[1:]))
    assert 0.3 * 30_000 < n[-1] < 3 * 30_000
    for lv in s.levels:
        assert lv.seconds_total >= lv.seconds_backend > 0
        assert lv.summary["n_tets"] == lv.n_tets
        assert 0 < lv.summary["min_dihedral"] <= lv.summary["max_dihedral"] < 180
    a, b = s.power_law()
    assert math.isfinite(a) and math.isfinite(b)
    md = s.to_markdown()
    assert md.count("\n") == len(s.levels) + 1


def test_refine_study_explicit_bounds_respected():
    s = study.refine_study(two_boxes(-1, -1), max_volumes=[1e-2, 1e-3], progress=False, keep_meshes=True)
    assert [lv.max_volume for lv in s.levels] == [None, 1e-2, 1e-3]
    assert s.meshes[2].signed_volumes().max() <= 1e-3 * (1 + 1e-9)


def test_palmer_formula_limits():
    eps = study.EPS0_F_PER_CM
    # large plates: the fringing correction vanishes
    assert study.palmer_capacitance(100.0, 100.0, 1e-3) == pytest.approx(eps * 1e4 / 1e-3, rel=1e-4)
    assert study.palmer_capacitance(0.02, 0.02, 0.004) > eps * 0.02 * 0.02 / 0.004


def test_capacitor_study_converges_toward_palmer(tmp_path):
    s = study.capacitor_study(targets=(148, 3_251, 40_000), progress=False)
    n = [lv.n_tets for lv in s.levels]
    assert n == sorted(n)
    assert abs(n[1] / 3_251 - 1) < 0.3
    c = [lv.capacitance for lv in s.levels]
    # refinement lowers the (energy-minimising, hence upper-bound) capacitance toward the limit
    assert c[0] > c[1] > c[2]
    assert abs(c[2] / s.palmer - 1) < abs(c[0] / s.palmer - 1)
    assert abs(c[2] / s.palmer - 1) < 0.1
    assert all(lv.n_section_tets > 0 for lv in s.levels)
    out = s.plot(tmp_path / "cap.png")
    assert (tmp_path / "cap.png").stat().st_size > 10_000 and out == tmp_path / "cap.png"
    assert "Palmer" in s.to_markdown()
