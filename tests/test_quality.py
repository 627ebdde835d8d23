"""tetpipe.quality against closed forms, slow from-the-definition references, and TetGen's -V report."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import warnings

import numpy as np
import pytest

from tetpipe import quality
from tetpipe.errors import MeshError, OptionError
from tetpipe.mesh import TetMesh

requires_tetgen = pytest.mark.skipif(shutil.which("tetgen") is None, reason="the TetGen program is not installed")

REGULAR = np.array([[1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]], float)  # edge 2*sqrt(2)
CORNER = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
REG_DIHEDRAL = math.degrees(math.acos(1 / 3))  # 70.528779...


def one(p: np.ndarray) -> TetMesh:
    """A one-tet mesh, positively oriented."""
    m = TetMesh(points=p, tets=[[0, 1, 2, 3]])
    return m.oriented()


def sliver(h: float) -> np.ndarray:
    # a square's corners alternately lifted by +-h: four nearly coplanar points
    return np.array([[1, 0, -h], [-1, 0, -h], [0, 1, h], [0, -1, h]], float)


def needle(height: float) -> np.ndarray:
    # equilateral base of side 1 in z=0, centred on the z axis; apex far above
    ang = np.radians([90, 210, 330])
    rad = 1 / math.sqrt(3)
    base = np.c_[rad * np.cos(ang), rad * np.sin(ang), np.zeros(3)]
    return np.vstack([base, [0, 0, height]])


# ----------------------------------------------------------------- references
def ref_metrics(p: np.ndarray) -> dict[str, object]:
    """One tet's metrics straight from the definitions, with no shared code."""
    edges = [np.linalg.norm(p[j] - p[i]) for i, j in quality.EDGES]
    vol = np.linalg.det(np.array([p[1] - p[0], p[2] - p[0], p[3] - p[0]])) / 6
    # circumcentre c: |c - p_i|^2 equal for all i -> 2 (p_i - p_0) . c = |p_i|^2 - |p_0|^2
    a = 2 * (p[1:] - p[0])
    b = (p[1:] ** 2).sum(1) - (p[0] ** 2).sum()
    centre = np.linalg.solve(a, b)
    big_r = np.linalg.norm(centre - p[0])
    faces = [(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)]
    area = sum(0.5 * np.linalg.norm(np.cross(p[j] - p[i], p[k] - p[i])) for i, j, k in faces)
    r = 3 * abs(vol) / area
    dihedral = []
    for i, j in quality.EDGES:
        k, l_ = [v for v in range(4) if v not in (i, j)]
        u = (p[j] - p[i]) / np.linalg.norm(p[j] - p[i])
        pk = p[k] - p[i] - np.dot(p[k] - p[i], u) * u  # project off the edge
        pl = p[l_] - p[i] - np.dot(p[l_] - p[i], u) * u
        c = np.dot(pk, pl) / (np.linalg.norm(pk) * np.linalg.norm(pl))
        dihedral.append(math.degrees(math.acos(np.clip(c, -1, 1))))
    s2 = sum(e * e for e in edges)
    return {
        "volume": vol,
        "aspect_ratio": big_r / (3 * r),
        "leng_q": 8 * 3**2.5 * vol / s2**1.5,
        "radius_edge": big_r / min(edges),
        "edge_ratio": max(edges) / min(edges),
        "dihedral_angles": np.array(dihedral),
    }


def random_tets(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    pts = rng.normal(size=(4 * m, 3)) * rng.uniform(0.01, 100, size=(4 * m, 1))
    tets = np.arange(4 * m).reshape(m, 4)
    return pts, TetMesh(points=pts, tets=tets).oriented().tets


# ------------------------------------------------------------ closed forms
@pytest.mark.parametrize("scale", [1.0, 1e-4, 3e5])
def test_regular_tet_scores_one_at_any_scale_and_pose(scale):
    rng = np.random.default_rng(1)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(rot) < 0:
        rot[:, 0] *= -1
    q = quality.measure(one(REGULAR @ rot.T * scale + rng.normal(size=3) * scale), dihedrals=True)
    edge = 2 * math.sqrt(2) * scale
    assert q.volume[0] == pytest.approx(edge**3 / (6 * math.sqrt(2)), rel=1e-12)
    assert q.aspect_ratio[0] == pytest.approx(1.0, abs=1e-12)
    assert q.leng_q[0] == pytest.approx(1.0, abs=1e-12)
    assert q.edge_ratio[0] == pytest.approx(1.0, abs=1e-12)
    assert q.radius_edge[0] == pytest.approx(math.sqrt(6) / 4, rel=1e-12)
    np.testing.assert_allclose(q.dihedral_angles[0], REG_DIHEDRAL, atol=1e-9)
    assert q.min_dihedral[0] == pytest.approx(70.5288, abs=5e-5)
    assert q.max_dihedral[0] == pytest.approx(70.5288, abs=5e-5)


def test_right_corner_tet():
    q = quality.measure(one(CORNER), dihedrals=True)
    assert q.volume[0] == pytest.approx(1 / 6)
    assert q.aspect_ratio[0] == pytest.approx((1 + math.sqrt(3)) / 2)  # R = sqrt(3)/2, r = 1/(3+sqrt(3))
    assert q.leng_q[0] == pytest.approx(4 * math.sqrt(3) / 9)  # sum e^2 = 9
    assert q.radius_edge[0] == pytest.approx(math.sqrt(3) / 2)
    assert q.edge_ratio[0] == pytest.approx(math.sqrt(2))
    # right angles along the axes (edges 01, 02, 03), arccos(1/sqrt(3)) on the slanted face
    slanted = math.degrees(math.acos(1 / math.sqrt(3)))
    np.testing.assert_allclose(q.dihedral_angles[0], [90, 90, 90, slanted, slanted, slanted], atol=1e-10)
    assert q.min_dihedral[0] == pytest.approx(slanted)
    assert q.max_dihedral[0] == pytest.approx(90)


@pytest.mark.parametrize("h", [0.3, 1e-2, 1e-6])
def test_sliver(h):
    q = quality.measure(one(sliver(h)))
    assert q.volume[0] == pytest.approx(4 * h / 3, rel=1e-9)
    # circumcentre at the origin; every face has area sqrt(4h^2+1)
    big_r, r = math.sqrt(1 + h * h), h / math.sqrt(4 * h * h + 1)
    assert q.aspect_ratio[0] == pytest.approx(big_r / (3 * r), rel=1e-9)
    assert q.radius_edge[0] == pytest.approx(big_r / math.sqrt(2 + 4 * h * h), rel=1e-9)
    assert q.leng_q[0] == pytest.approx(8 * 3**2.5 * (4 * h / 3) / (16 + 16 * h * h) ** 1.5, rel=1e-9)
    assert q.min_dihedral[0] == pytest.approx(math.degrees(math.acos(1 / (1 + 4 * h * h))), rel=1e-6)
    # arccos near 180: about 1e-16 / sin(angle) radians of rounding
    assert q.max_dihedral[0] == pytest.approx(180 - 2 * math.degrees(math.atan(2 * h)), abs=1e-8)


@pytest.mark.parametrize("height", [5.0, 1e3])
def test_needle(height):
    q = quality.measure(one(needle(height)))
    vol = math.sqrt(3) / 4 * height / 3
    assert q.volume[0] == pytest.approx(vol, rel=1e-12)
    lateral2 = height**2 + 1 / 3
    assert q.edge_ratio[0] == pytest.approx(math.sqrt(lateral2), rel=1e-12)
    assert q.leng_q[0] == pytest.approx(8 * 3**2.5 * vol / (3 + 3 * lateral2) ** 1.5, rel=1e-9)
    # base edges: tan = height / (inradius of the base = 1/(2 sqrt 3)); lateral edges -> 60 from above
    assert q.max_dihedral[0] == pytest.approx(math.degrees(math.atan(2 * math.sqrt(3) * height)), rel=1e-9)
    assert 60 < q.min_dihedral[0] < q.max_dihedral[0]
    ref = ref_metrics(one(needle(height)).points)
    assert q.aspect_ratio[0] == pytest.approx(ref["aspect_ratio"], rel=1e-7)
    assert q.radius_edge[0] == pytest.approx(ref["radius_edge"], rel=1e-7)


@pytest.mark.parametrize(
    "p",
    [
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float),  # flat, convex
        np.array([[0, 0, 0], [3, 0, 0], [0, 3, 0], [1, 1, 0]], float),  # flat, one point inside
        np.zeros((4, 3)),  # all four points the same
        np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], float),  # collinear
    ],
    ids=["flat-convex", "flat-inner", "coincident", "collinear"],
)
def test_degenerate_tets_give_inf_and_zero_never_nan_nor_warnings(p):
    mesh = TetMesh(points=p, tets=[[0, 1, 2, 3]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = quality.measure(mesh, dihedrals=True)
        s = q.summary()
    for name in quality.METRICS[:-1]:
        assert not np.any(np.isnan(q.metric(name) if name != "dihedral" else q.dihedral_angles)), name
    assert not any(isinstance(v, float) and math.isnan(v) for v in s.values())
    assert q.volume[0] == 0
    assert q.aspect_ratio[0] == np.inf
    assert q.radius_edge[0] == np.inf
    assert q.leng_q[0] == 0
    assert (q.min_dihedral[0], q.max_dihedral[0]) == (0.0, 180.0)
    assert s["n_degenerate"] == 1 and s["frac_aspect_le_5"] == 0.0


def test_flat_convex_quad_edge_ratio():
    q = quality.measure(TetMesh(points=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], tets=[[0, 1, 2, 3]]))
    assert q.edge_ratio[0] == pytest.approx(math.sqrt(2))


def test_inverted_tet_flagged_and_angles_unchanged():
    good = quality.measure(one(CORNER), dihedrals=True)
    bad = quality.measure(TetMesh(points=CORNER, tets=[[0, 1, 3, 2]]), dihedrals=True)
    assert bad.volume[0] == pytest.approx(-1 / 6)
    assert bad.aspect_ratio[0] == np.inf and bad.radius_edge[0] == np.inf
    assert bad.leng_q[0] == pytest.approx(-good.leng_q[0])
    # swapping vertices 2 and 3 swaps edges 02<->03 and 12<->13
    np.testing.assert_allclose(bad.dihedral_angles[0], good.dihedral_angles[0][[0, 2, 1, 4, 3, 5]])


# --------------------------------------------------- random tets vs references
def test_random_tets_match_definitions(monkeypatch):
    rng = np.random.default_rng(7)
    pts, tets = random_tets(rng, 200)
    monkeypatch.setattr(quality, "_CHUNK", 37)  # exercise chunk boundaries
    out = quality.tet_metrics(pts, tets, dihedrals=True)
    for i in range(len(tets)):
        ref = ref_metrics(pts[tets[i]])
        for name in ("volume", "aspect_ratio", "leng_q", "radius_edge", "edge_ratio"):
            assert out[name][i] == pytest.approx(ref[name], rel=1e-6), (i, name)
        np.testing.assert_allclose(out["dihedral_angles"][i], ref["dihedral_angles"], atol=1e-6)
        assert out["min_dihedral"][i] == pytest.approx(ref["dihedral_angles"].min(), abs=1e-6)
        assert out["max_dihedral"][i] == pytest.approx(ref["dihedral_angles"].max(), abs=1e-6)


def test_chunking_does_not_change_results(monkeypatch):
    pts, tets = random_tets(np.random.default_rng(3), 500)
    whole = quality.tet_metrics(pts, tets)
    monkeypatch.setattr(quality, "_CHUNK", 64)
    parts = quality.tet_metrics(pts, tets)
    for k, v in whole.items():
        np.testing.assert_array_equal(parts[k], v)


# ------------------------------------------------------------- the Quality API
def two_region_mesh() -> TetMesh:
    # a regular tet (region 1) and a sliver (region 2), sharing no points
    pts = np.vstack([REGULAR, sliver(0.01) + 10])
    m = TetMesh(points=pts, tets=[[0, 1, 2, 3], [4, 5, 6, 7]], tet_regions=[1, 2])
    return m.oriented()


def test_arrays_are_read_only():
    q = quality.measure(two_region_mesh(), dihedrals=True)
    for name in ("volume", "aspect_ratio", "leng_q", "radius_edge", "min_dihedral", "max_dihedral", "edge_ratio"):
        arr = getattr(q, name)
        assert arr.shape == (2,) and arr.dtype == np.float64
        with pytest.raises(ValueError):
            arr[0] = 0
    assert q.dihedral_angles.shape == (2, 6)
    assert quality.measure(two_region_mesh()).dihedral_angles is None


def test_summary_values():
    mesh = two_region_mesh()
    q = quality.measure(mesh)
    s = q.summary()
    for key in ("n_points", "n_tets", "min_dihedral", "max_dihedral", "frac_aspect_le_5", "aspect_p99"):
        assert key in s
    assert s["n_points"] == 8 and s["n_tets"] == 2
    sl = ref_metrics(mesh.points[mesh.tets[1]])
    assert s["frac_aspect_le_5"] == 0.5  # the sliver's aspect ratio is about 17
    assert s["aspect_p99"] == pytest.approx(sl["aspect_ratio"])
    assert s["min_dihedral"] == pytest.approx(sl["dihedral_angles"].min())
    assert s["max_dihedral"] == pytest.approx(sl["dihedral_angles"].max())
    assert s["leng_q_min"] == pytest.approx(sl["leng_q"])
    assert s["leng_q_mean"] == pytest.approx((1 + sl["leng_q"]) / 2)
    assert s["volume_total"] == pytest.approx(mesh.volume())
    assert all(type(v) in (int, float) for v in s.values())


def test_summary_by_region():
    mesh = two_region_mesh()
    by = quality.measure(mesh).summary_by_region()
    assert sorted(by) == [1, 2]
    assert by[1]["n_tets"] == 1 and by[1]["n_points"] == 4
    assert by[1]["aspect_p99"] == pytest.approx(1.0)
    assert by[2]["frac_aspect_le_5"] == 0.0


def test_histogram_defaults_and_explicit_bins():
    rng = np.random.default_rng(5)
    pts, tets = random_tets(rng, 300)
    q = quality.measure(TetMesh(points=pts, tets=tets), dihedrals=True)
    counts, edges = q.histogram("aspect_ratio")
    np.testing.assert_array_equal(edges, [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, np.inf])
    assert counts.sum() == 300  # every finite aspect ratio >= 1 lands in a bin
    assert counts[:4].sum() == np.count_nonzero(q.aspect_ratio < 5)
    counts, edges = q.histogram("dihedral")
    np.testing.assert_array_equal(edges, quality.DIHEDRAL_BINS)
    assert counts.sum() == 6 * 300
    ref, _ = np.histogram(q.dihedral_angles, bins=edges)
    np.testing.assert_array_equal(counts, ref)
    counts, edges = q.histogram("leng_q", bins=4)
    ref, ref_edges = np.histogram(q.leng_q, bins=4)
    np.testing.assert_allclose(edges, ref_edges)
    np.testing.assert_array_equal(counts, ref)


def test_histogram_errors():
    q = quality.measure(two_region_mesh())
    with pytest.raises(OptionError, match="dihedrals=True"):
        q.histogram("dihedral")
    with pytest.raises(OptionError, match="unknown quality metric"):
        q.histogram("shape")
    with pytest.raises(OptionError, match="increase"):
        q.histogram("leng_q", bins=[0, 0.5, 0.5, 1])


def test_measure_rejects_bad_input():
    with pytest.raises(MeshError, match="TetMesh"):
        quality.measure(np.zeros((4, 3)))
    with pytest.raises(MeshError, match="no tetrahedra"):
        quality.measure(TetMesh(points=REGULAR, tets=np.zeros((0, 4), int)))
    with pytest.raises(MeshError, match=r"shape \(m, 4\)"):
        quality.tet_metrics(REGULAR, [[0, 1, 2]])


# ------------------------------------------------------------ TetGen's -V report
BIPYRAMID_POLY = """\
# an irregular triangular bipyramid: 5 nodes, 6 triangular (so planar) facets
5 3 0 0
1  0.0 0.0  0.0
2  2.3 0.1  0.2
3  0.7 1.9 -0.1
4  1.1 0.7  1.6
5  0.9 0.6 -1.3
6 0
1
3 1 2 4
1
3 2 3 4
1
3 3 1 4
1
3 2 1 5
1
3 3 2 5
1
3 1 3 5
0
0
"""


def _read_tetgen(stem) -> TetMesh:
    node = np.loadtxt(f"{stem}.node", skiprows=1, comments="#", ndmin=2)
    ele = np.loadtxt(f"{stem}.ele", skiprows=1, comments="#", dtype=np.int64, ndmin=2)
    first = int(node[0, 0])  # 1-based unless -z
    return TetMesh(points=node[:, 1:4], tets=ele[:, 1:5] - first)


def _last_digit(text: str) -> float:
    """The value of one unit in the last printed digit of `text` (e.g. '27.521' -> 0.001)."""
    mant, _, exp = text.lower().partition("e")
    decimals = len(mant.partition(".")[2])
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


@requires_tetgen
@pytest.mark.parametrize("case", ["bipyramid", "cube"])
def test_dihedral_extremes_and_histogram_match_tetgen_V(tmp_path, request, case):
    if case == "cube":  # the paper's Fig. 8 cube, from conftest
        text, switches = request.getfixturevalue("cube_poly_path").read_text(), "-pqVa0.1"
    else:
        text, switches = BIPYRAMID_POLY, "-pq1.2/10Va0.01"
    poly = tmp_path / f"{case}.poly"
    poly.write_text(text)
    run = subprocess.run(["tetgen", switches, poly.name], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    out = run.stdout
    small = re.search(r"Smallest dihedral:\s*(\S+)", out).group(1)  # printf %14.5g: rounded
    large = re.search(r"Largest dihedral:\s*(\S+)", out).group(1)  # %.17g cut to 8 characters: truncated
    mesh = _read_tetgen(tmp_path / f"{case}.1")
    n_tets = int(re.search(r"Mesh tetrahedra:\s*(\d+)", out).group(1))
    assert mesh.n_tets == n_tets
    q = quality.measure(mesh.validate(check_faces=False), dihedrals=True)
    s = q.summary()
    assert abs(s["min_dihedral"] - float(small)) <= 0.5 * _last_digit(small) * (1 + 1e-9)
    assert 0 <= s["max_dihedral"] - float(large) < _last_digit(large) + 1e-9
    # TetGen counts all six angles of every tet in the same bins
    block = out.split("Dihedral angle histogram:")[1].split("\n\n")[0]
    rows = re.findall(r"(\d+)\s*-\s*(\d+) degrees:\s*(\d+)", block)
    tg = dict(sorted(((float(a), float(b)), int(c)) for a, b, c in rows))  # printed in two columns
    counts, edges = q.histogram("dihedral")
    assert list(tg) == list(zip(edges[:-1], edges[1:]))
    diff = np.abs(counts - np.array(list(tg.values())))
    # angles landing exactly on an edge (the cube's meshes have exact 60-degree angles)
    # may fall either side of it, depending on rounding in TetGen's and our arithmetic
    on_edge = np.count_nonzero(np.abs(q.dihedral_angles.reshape(-1, 1) - edges[1:-1]) < 1e-9)
    assert counts.sum() == sum(tg.values()) == 6 * n_tets
    assert diff.sum() <= 2 * on_edge, (counts, tg)
    if case == "bipyramid":
        assert on_edge == 0 and diff.sum() == 0
