"""tetpipe.parallel: sweeps on a LocalCluster of two worker processes.

One module-scoped cluster (closed at the end) serves every test; the helpers
below are pickled by value so the workers need not import this file.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")
pytest.importorskip("tetpipe.backends.tetgen")

import cloudpickle  # noqa: E402  (a distributed dependency)

import tetpipe as tp  # noqa: E402
from tetpipe import parallel  # noqa: E402
from tetpipe.errors import OptionError  # noqa: E402

if "tetgen" not in tp.backends.available():  # pragma: no cover
    pytest.skip("the TetGen program is not installed", allow_module_level=True)

cloudpickle.register_pickle_by_value(sys.modules[__name__])


# ---------------------------------------------------------------- case helpers
def kill_worker(**params):
    """A model whose build takes its process down, like a native abort."""
    os._exit(int(params.get("code", 3)))


def abort_worker(**params):
    os.abort()


def hang(**params):
    time.sleep(600)
    return tp.geometry.MODELS["cube"]()


def raises(**params):
    raise ValueError("bad parameters on purpose")


def small_box(side=1.0, **params):
    return tp.geometry.MODELS["cube"](side=side)


#: a volume bound far too small for a 2 s timeout, unique to this test process
SLOW_BOUND = 1e-6 * (1 + (os.getpid() % 9973) / 1e4)


def _tetgen_running(bound):
    """TetGen processes meshing with volume bound `bound` (a few seconds' grace to be killed)."""
    import psutil

    from tetpipe.backends.tetgen import build_switches

    switch = build_switches(max_volume=bound)
    key = switch[switch.index("a"):].split("A")[0].split("z")[0]
    for _ in range(50):
        found = []
        for p in psutil.process_iter(["cmdline"]):
            cmd = p.info["cmdline"] or []
            if cmd and cmd[0].endswith("tetgen") and any(key in a for a in cmd[1:]):
                found.append(p.pid)
        if not found:
            return []
        time.sleep(0.2)
    return found


EIGHT = [
    {"name": "cube-a", "model": "cube", "max_volume": 0.5, "radius_edge": 1.414},
    {"name": "cube-b", "model": "cube", "max_volume": 0.05, "radius_edge": 1.414},
    {"name": "cube-c", "model": "cube", "params": {"side": 3.0}, "max_volume": 0.2, "radius_edge": 1.6},
    {"name": "cube-d", "model": "cube", "max_volume": 0.02, "radius_edge": 1.414, "min_dihedral": 12.0},
    {"name": "box-callable", "model": small_box, "params": {"side": 0.5}, "mesh": {"max_volume": 0.001}},
    {"name": "cap-raw", "model": "capacitor", "radius_edge": 5.0},
    {"name": "cap-q", "model": "capacitor", "radius_edge": 1.6},
    {"name": "cube-fem", "model": "cube", "max_volume": 0.1, "radius_edge": 1.414,
     "fem": {"dirichlet": {1: lambda p: p[:, 0]}}},
]


# ---------------------------------------------------------------- the cluster
@pytest.fixture(scope="module")
def client():
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=50)
        c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _same(row, ref):
    for k in ("name", "n_points", "n_tets", "volume", "switches"):
        assert row[k] == ref[k], k
    assert row["quality"] == pytest.approx(ref["quality"], rel=1e-12, abs=1e-12)
    for k in ("energy", "capacitance"):
        assert (row[k] is None) == (ref[k] is None), k
        if ref[k] is not None:
            assert row[k] == pytest.approx(ref[k], rel=1e-9), k


# ---------------------------------------------------------------- tests
def test_sweep_of_eight_matches_serial(client, tmp_path):
    res = tp.sweep(EIGHT, client=client, out=tmp_path / "meshes", progress=False)
    assert res.failures == []
    assert [r["name"] for r in res.rows] == [c["name"] for c in EIGHT]
    assert res.meshes == {}  # meshes stay on the workers
    for case, row in zip(EIGHT, res.rows):
        ref = parallel.run_case(case)
        _same(row, ref)
        assert row["attempts"] == 1
        assert row["n_tets"] > 0 and row["quality"]["min_dihedral"] > 0
        back = tp.TetMesh.load(row["mesh_path"])
        assert (back.n_points, back.n_tets) == (row["n_points"], row["n_tets"])
    assert sorted(p.name for p in (tmp_path / "meshes").iterdir()) == sorted(f"{c['name']}.vtu" for c in EIGHT)
    # the capacitor is solved by default (paper's 3500 V / 0 V, F/cm); a cube with no spec is not
    cap = {r["name"]: r for r in res.rows}
    assert 1e-14 < cap["cap-q"]["capacitance"] < 1e-13
    assert cap["cube-a"]["energy"] is None and cap["cube-a"]["seconds_fem"] is None
    # V = x on the whole boundary: P1 reproduces it, energy 1/2 |grad V|^2 x volume 8 = 4; no capacitance
    assert cap["cube-fem"]["energy"] == pytest.approx(4.0, rel=1e-9) and cap["cube-fem"]["capacitance"] is None
    assert res.totals["ok"] == 8 and res.totals["failed"] == 0 and res.totals["n_workers"] == 2


def test_return_meshes_and_markdown_csv(client, tmp_path):
    res = tp.sweep(EIGHT[:2], steps=("mesh",), client=client, return_meshes=True, progress=False)
    assert set(res.meshes) == {"cube-a", "cube-b"}
    assert res.meshes["cube-b"].n_tets == res.rows[1]["n_tets"]
    assert res.rows[0]["quality"] is None and res.rows[0]["seconds_quality"] is None
    md = res.to_markdown()
    assert "| cube-b |" in md and "2 of 2 cases ok" in md
    path = res.to_csv(tmp_path / "t.csv")
    rows = list(csv.DictReader(path.open()))
    assert [r["name"] for r in rows] == ["cube-a", "cube-b"]
    assert int(rows[1]["n_tets"]) == res.rows[1]["n_tets"]
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]  # no temporary file left


def test_case_that_kills_its_worker_fails_others_succeed(client):
    cases = [
        EIGHT[0],
        {"name": "dies", "model": kill_worker},
        EIGHT[1],
        {"name": "aborts", "model": abort_worker},
        EIGHT[2],
    ]
    res = tp.sweep(cases, client=client, progress=False)
    assert [r["name"] for r in res.rows] == ["cube-a", "cube-b", "cube-c"]
    assert all(r["attempts"] == 1 for r in res.rows)
    by = {f["name"]: f for f in res.failures}
    assert set(by) == {"dies", "aborts"}
    for f in by.values():
        assert f["reason"] == "worker died"
        assert f["attempts"] == 2  # retried once, as a lost worker
    assert "| dies | worker died | 2 |" in res.to_markdown()
    # the cluster is whole again afterwards
    assert tp.sweep([EIGHT[0]], client=client, progress=False).n_ok == 1


def test_timeout_and_exceptions_are_reported_not_retried(client):
    cases = [
        {"name": "hangs", "model": hang, "timeout": 3},
        {"name": "raises", "model": raises},
        {"name": "unknown", "model": "no-such-model"},
        {"name": "child-dies", "model": kill_worker, "params": {"code": 7}, "timeout": 60},
        # a TetGen run far too long for its case timeout: TetGen gets the time left and is killed
        {"name": "tetgen-slow", "model": "cube", "max_volume": SLOW_BOUND, "timeout": 2},
        {"name": "isolated-ok", "model": "cube", "max_volume": 0.5, "radius_edge": 1.414, "timeout": 120},
    ]
    t0 = time.perf_counter()
    res = tp.sweep(cases, client=client, progress=False)
    assert time.perf_counter() - t0 < 400  # the 600 s sleep was cut short
    by = {f["name"]: f for f in res.failures}
    assert set(by) == {"hangs", "raises", "unknown", "child-dies", "tetgen-slow"}
    assert by["hangs"]["reason"] == "timeout" and by["hangs"]["attempts"] == 1
    assert by["tetgen-slow"]["reason"] == "timeout" and by["tetgen-slow"]["attempts"] == 1
    assert by["raises"]["reason"] == "ValueError: bad parameters on purpose"
    assert "Traceback" in by["raises"]["detail"] and by["raises"]["attempts"] == 1
    assert by["unknown"]["reason"].startswith("OptionError: unknown model 'no-such-model'")
    assert by["child-dies"]["reason"] == "crashed (exit status 7)" and by["child-dies"]["attempts"] == 2
    assert [r["name"] for r in res.rows] == ["isolated-ok"]
    _same(res.rows[0], parallel.run_case(cases[-1]))
    # the killed case left no TetGen running (TetGen runs in a session of its own)
    assert _tetgen_running(SLOW_BOUND) == []


def test_refine_and_capacitor_studies_on_a_client(client):
    from tetpipe.study import capacitor_study, refine_study

    bounds = [0.2, 0.05]
    serial = refine_study("cube", max_volumes=bounds, progress=False)
    dist = refine_study("cube", max_volumes=bounds, client=client, progress=False)
    assert [lv.n_tets for lv in dist.levels] == [lv.n_tets for lv in serial.levels]
    assert [lv.max_volume for lv in dist.levels] == [lv.max_volume for lv in serial.levels]
    assert dist.levels[-1].summary == pytest.approx(serial.levels[-1].summary, rel=1e-12)
    assert dist.fine_quality.mesh.n_tets == serial.fine_quality.mesh.n_tets
    # calibrated bounds: raw and level 1 run first, later levels are planned from level 1's fill;
    # with three levels that is exactly the serial schedule (level 2 is aimed from level 1 there too)
    auto_s = refine_study("cube", levels=3, target_tets=20_000, progress=False)
    auto_d = refine_study("cube", levels=3, target_tets=20_000, client=client, progress=False)
    # the raw level has no bound (None) on both sides; pytest >= 9.2 refuses None inside approx
    vd, vs = ([lv.max_volume for lv in r.levels] for r in (auto_d, auto_s))
    assert [v is None for v in vd] == [v is None for v in vs]
    assert [v for v in vd if v is not None] == pytest.approx([v for v in vs if v is not None], rel=1e-12)
    assert [lv.n_tets for lv in auto_d.levels] == [lv.n_tets for lv in auto_s.levels]
    assert auto_d.fine_quality.dihedral_angles is not None  # kept like the serial path's

    cs = capacitor_study((148, 3_251), keep_solutions=1, progress=False)
    cd = capacitor_study((148, 3_251), keep_solutions=1, client=client, progress=False)
    assert [lv.n_tets for lv in cd.levels] == [lv.n_tets for lv in cs.levels]
    assert [lv.capacitance for lv in cd.levels] == pytest.approx([lv.capacitance for lv in cs.levels], rel=1e-9)
    assert cd.levels[0].solution is not None and cd.levels[1].solution is None
    assert cd.palmer == cs.palmer


def test_yaml_config_grid_and_main_sweep(client, tmp_path):
    pytest.importorskip("yaml")
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(
        "steps: [mesh, quality]\n"
        "csv: out/table.csv\n"
        "defaults:\n"
        "  mesh: {radius_edge: 1.414}\n"
        "cases:\n"
        "  - {name: one, model: cube, mesh: {max_volume: 0.5}}\n"
        "grid:\n"
        "  - model: cube\n"
        "    params: {side: [1.0, 2.0]}\n"
        "    mesh: {max_volume: [0.1, 0.05], backend: tetgen}\n"
    )
    loaded = parallel.load_config(cfg)
    names = [c["name"] for c in loaded["cases"]]
    assert names == ["one", "cube-side=1.0-max_volume=0.1", "cube-side=1.0-max_volume=0.05",
                     "cube-side=2.0-max_volume=0.1", "cube-side=2.0-max_volume=0.05"]
    assert all(c["mesh"]["radius_edge"] == 1.414 for c in loaded["cases"])
    res = parallel.main_sweep(cfg, client=client, progress=False)
    assert res.n_ok == 5 and not res.failures
    table = list(csv.DictReader((tmp_path / "out" / "table.csv").open()))
    assert [r["name"] for r in table] == names
    assert {r["p_side"] for r in table} == {"", "1.0", "2.0"}
    # the same grid case meshed serially has the same count
    assert int(table[4]["n_tets"]) == parallel.run_case(loaded["cases"][4], ("mesh",))["n_tets"]


def test_bad_input_raises_before_any_task():
    with pytest.raises(OptionError, match="unique"):
        tp.sweep([{"model": "cube", "name": "a"}, {"model": "cube", "name": "a"}], client="unused")
    with pytest.raises(OptionError, match="unknown step"):
        tp.sweep([{"model": "cube"}], steps=("mesh", "plot"), client="unused")
    with pytest.raises(OptionError, match="unknown key"):
        tp.sweep([{"model": "cube", "max_volum": 0.1}], client="unused")
    with pytest.raises(OptionError, match="need 'mesh'"):
        parallel.run_case({"model": "cube"}, steps=("quality",))
    bad = Path(__file__).parent / "_no_such.yaml"
    with pytest.raises(OSError):
        parallel.load_config(bad)


def test_cli_sweep_on_a_scheduler_address(client, tmp_path, capsys):
    pytest.importorskip("yaml")
    from tetpipe import cli

    cfg = tmp_path / "runs.yaml"
    cfg.write_text("steps: [mesh, quality]\ncases:\n  - {name: ok, model: cube, max_volume: 0.5}\n"
                   "  - {name: broken, model: no-such-model}\n")
    rc = cli.main(["sweep", str(cfg), "--scheduler", client.scheduler.address, "--csv", str(tmp_path / "r.csv"),
                   "-o", str(tmp_path / "m")])
    printed = capsys.readouterr().out
    assert rc == 1  # a case failed
    assert "| ok |" in printed and "| broken | OptionError: unknown model" in printed
    assert (tmp_path / "m" / "ok.vtu").exists()
    table = list(csv.DictReader((tmp_path / "r.csv").open()))
    assert [(r["name"], r["status"]) for r in table] == [("ok", "ok"), ("broken", "failed")]


def test_out_to_an_fsspec_url_and_a_file_url(tmp_path):
    fsspec = pytest.importorskip("fsspec")
    row = parallel.run_case({"name": "to/url", "model": "cube", "max_volume": 0.5}, ("mesh",), out="memory://tp-run")
    assert row["mesh_path"] == "memory://tp-run/to_url.vtu"
    fs = fsspec.filesystem("memory")
    assert fs.size("/tp-run/to_url.vtu") > 0
    local = tmp_path / "back.vtu"
    fs.get_file("/tp-run/to_url.vtu", str(local))
    assert tp.TetMesh.load(local).n_tets == row["n_tets"]
    row = parallel.run_case({"name": "f", "model": "cube", "max_volume": 0.5}, ("mesh",), out=f"file://{tmp_path}/d")
    assert Path(row["mesh_path"]) == tmp_path / "d" / "f.vtu" and Path(row["mesh_path"]).exists()
