"""crosscheck: several backends against the exact input, and the case for having both."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _shapes import BOX_QUADS, box, box_points, nested_boxes, two_boxes

import tetpipe as tp
from tetpipe.compare import crosscheck, exact_input

BACKENDS = tp.backends.available()
needs_both = pytest.mark.skipif(
    not {"tetgen", "pytetwild"} <= set(BACKENDS), reason="needs the tetgen and pytetwild backends"
)


def _max_volume(plc: tp.PLC) -> float:
    lo, hi = plc.bounding_box
    return (float(np.linalg.norm(hi - lo)) / 7) ** 3 / (6 * np.sqrt(2))


def test_exact_input_of_hand_made_shapes():
    ex = exact_input(two_boxes(-1, -1))
    assert ex.region_volumes == pytest.approx({1: 1.0, 2: 1.0}, rel=1e-14)
    assert ex.marker_areas == pytest.approx({1: 5.0, 2: 5.0, 3: 1.0}, rel=1e-14)
    ex = exact_input(nested_boxes(hole=True, regions=False))
    assert ex.volume == pytest.approx(56.0, rel=1e-14) and list(ex.region_volumes) == [0]
    ex = exact_input(nested_boxes(hole=False, regions=True))
    assert ex.region_volumes == pytest.approx({1: 56.0, 2: 8.0}, rel=1e-14)
    assert ex.region_areas == pytest.approx({1: 120.0, 2: 24.0}, rel=1e-14)


@pytest.fixture(scope="module")
def cc_two():
    plc = two_boxes(-1, -1)
    return crosscheck(plc, backends=BACKENDS, max_volume=_max_volume(plc))


def test_crosscheck_two_regions(cc_two):
    assert set(cc_two.results) == set(BACKENDS)
    assert cc_two.exact.valid
    assert cc_two.passed, cc_two.failures
    for r in cc_two.results.values():
        assert r.ok and r.n_tets > 0 and r.seconds > 0
        assert sorted(r.region_volumes) == [1, 2]
        if "envelope" not in r.mesh.info:  # boundary-conforming: exact up to round-off
            assert r.volume_error < 1e-12 and max(r.region_errors.values()) < 1e-12
            assert r.hausdorff < 1e-12
            assert max(r.marker_errors.values()) < 1e-12
        else:  # within the envelope's bound
            assert r.hausdorff <= 2 * r.mesh.info["envelope"] / cc_two.exact.diagonal
            assert r.volume_error <= 11.0 * r.mesh.info["envelope"] / 2.0
        assert r.quality["n_tets"] == r.n_tets and r.quality["min_dihedral"] > 0
    # region volumes agree between backends within the envelope's bound (area 6 x envelope / volume 1)
    env = max(r.mesh.info.get("envelope", 0.0) for r in cc_two.results.values())
    agree = cc_two.region_agreement()
    assert all(v <= 2 * 6.0 * env + 1e-12 for v in agree.values()), agree


def test_crosscheck_report_forms(cc_two):
    text = str(cc_two)
    for name in cc_two.results:
        assert name in text
    assert "Hausdorff" in text and "region 2" in text and "marker 3" in text
    d = cc_two.to_dict()
    json.dumps(d)  # plain data
    assert d["passed"] is True and set(d["results"]) == set(cc_two.results)
    assert "mesh" not in d["results"][BACKENDS[0]]


def test_tolerances_are_the_callers():
    cc = crosscheck(box(), backends=("tetgen",), tolerances={"hausdorff": -1.0}, max_volume=0.01)
    assert not cc.passed
    assert any("Hausdorff" in f for f in cc.failures)
    cc = crosscheck(box(), backends=("tetgen",), tolerances={"hausdorff": {"tetgen": 1e-9}}, max_volume=0.01)
    assert cc.passed
    with pytest.raises(tp.OptionError, match="unknown tolerance"):
        crosscheck(box(), backends=("tetgen",), tolerances={"volumes": 1e-3})


@needs_both
def test_crosscheck_cube():
    plc = box()
    cc = crosscheck(plc, backends=("tetgen", "pytetwild"), max_volume=_max_volume(plc))
    assert cc.passed, cc.failures
    assert cc.results["tetgen"].volume_error < 1e-12
    assert cc.results["pytetwild"].volume == pytest.approx(1.0, rel=6 * cc.results["pytetwild"].mesh.info["envelope"])


@needs_both
def test_self_intersecting_input_tetgen_rejects_pytetwild_meshes():
    """Two unit cubes overlapping in a 0.5^3 corner, given as one triangle soup."""
    pts = np.vstack([box_points((0, 0, 0), (1, 1, 1)), box_points((0.5, 0.5, 0.5), (1.5, 1.5, 1.5))])
    plc = tp.PLC.from_triangles(pts, np.vstack([BOX_QUADS, BOX_QUADS + 8]), np.repeat([1, 2], 6), name="overlap")
    names = [b for b in ("tetgen", "tetgen-lib", "pytetwild") if b in BACKENDS]
    # check=False: tetpipe's own validation (which rejects this input for every backend) is
    # skipped, so each mesher shows what it does with a self-intersecting surface
    cc = crosscheck(plc, backends=names, max_volume=0.0015, check=False)
    assert not cc.exact.valid and "self-intersection" in cc.exact.problems[0]
    assert not cc.passed
    tg = cc.results["tetgen"]  # the program aborts; the backend says why
    assert not tg.ok and "BackendError" in tg.error and "intersecting facets" in tg.error
    if "tetgen-lib" in cc.results:
        assert not cc.results["tetgen-lib"].ok and "self-intersection" in cc.results["tetgen-lib"].error
    pw = cc.results["pytetwild"]
    assert pw.ok, pw.error
    mesh = pw.mesh.validate()
    env = mesh.info["envelope"]
    # the union: 2 - 0.5^3, within the envelope's bound (union area 10.5 x envelope)
    assert mesh.volume() == pytest.approx(1.875, abs=10.5 * env)
    # its boundary stays within the envelope of the input surface
    assert pw.hausdorff_mesh_to_input * cc.exact.diagonal <= 2 * env
    assert mesh.markers.tolist() == [1, 2]
    assert "INVALID INPUT" in str(cc)


@pytest.mark.skipif("pytetwild" not in tp.backends.available(), reason="pytetwild is not installed")
def test_checked_self_intersection_rejected_for_tetgen_tolerated_for_pytetwild():
    from tetpipe.errors import GeometryError
    from tetpipe.recommendations import GeometryWarning

    a = box((0, 0, 0), (1, 1, 1))
    b = box((0.5, 0.5, 0.5), (1.5, 1.5, 1.5))
    plc = tp.PLC.from_triangles(np.vstack([a.points, b.points]), np.vstack([a.polygons_of_size(4)[0], b.polygons_of_size(4)[0] + 8]))
    with pytest.raises(GeometryError, match="intersect"):
        tp.tetrahedralize(plc, backend="tetgen")
    with pytest.warns(GeometryWarning, match="intersect"):
        mesh = tp.tetrahedralize(plc, backend="pytetwild", max_volume=0.01)
    mesh.validate()
    assert mesh.volume() == pytest.approx(2 - 0.125, rel=2e-2)  # the union, within fTetWild's envelope
