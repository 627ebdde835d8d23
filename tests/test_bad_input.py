"""Bad input never crashes, hangs or lies (issue 9): the battery, against every backend.

Every case runs in a child process (a fork of a warm ``forkserver``, so that a
segfault or abort is a failed test, not a dead pytest) with a deadline, and must
end in

* a correct mesh: ``TetMesh.validate()`` passes and the volume is the expected
  one (cases with a well-defined solid), or
* a :class:`~tetpipe.errors.TetpipeError` subclass -- the specific class where
  the shared validation decides -- whose message says what and where.

``python benchmarks/bad_input_table.py`` prints the case x backend outcome table.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _procs import descendants
from _shapes import BOX_QUADS, box, box_points

import tetpipe as tp
from tetpipe import errors
from tetpipe.validate import validate_plc

# ---------------------------------------------------------------------------- the cases


def _two(a: tp.PLC, b: tp.PLC, **kw) -> tp.PLC:
    """Two quad boxes in one PLC, coincident corners merged (so touching boxes share vertices)."""
    rows = np.vstack([a.polygons_of_size(4)[0], b.polygons_of_size(4)[0] + a.n_points])
    pts, inv = np.unique(np.vstack([a.points, b.points]), axis=0, return_inverse=True)
    return tp.PLC.from_triangles(pts, inv.reshape(-1)[rows], **kw)


def _sphere(radius: float, subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def _polyhedron_volume(points: np.ndarray, tris: np.ndarray) -> float:
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _hollow_sphere(hole: bool) -> tp.PLC:
    v1, f1 = _sphere(1.0)
    v2, f2 = _sphere(0.5)
    return tp.PLC.from_triangles(np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)]), holes=[(0, 0, 0)] if hole else [])


def _hollow_volume() -> float:
    v1, f1 = _sphere(1.0)
    v2, f2 = _sphere(0.5)
    return _polyhedron_volume(v1, f1) - _polyhedron_volume(v2, f2)


def _with(plc: tp.PLC, quads) -> tp.PLC:
    return tp.PLC.from_polygons(plc.points, [list(q) for q in quads])


def _poly_file(tmp: Path, mutate: Callable[[str], str]) -> tp.PLC:
    path = tmp / "case.poly"
    text = tp.poly.write_poly(box(), tmp / "good.poly").read_text()
    path.write_text(mutate(text))
    return tp.poly.read_poly(path)


def _wrong_count(text: str) -> str:
    lines = text.splitlines()
    i = lines.index("# Part 2 - facet list") + 1  # the facet-list header "6 1"
    lines[i] = "7" + lines[i][1:]
    return "\n".join(lines) + "\n"


def _fin() -> tp.PLC:
    # a unit box plus a square fin hanging off its edge (1, 3): that edge has three facets
    pts = np.vstack([box_points((0, 0, 0), (1, 1, 1)), [[2, 0, 0], [2, 1, 0]]])
    return tp.PLC.from_polygons(pts, [list(q) for q in BOX_QUADS] + [[1, 8, 9, 3]])


def _edge_touch() -> tp.PLC:
    # two unit boxes sharing only the edge x = y = 1: four facets on each of its sub-edges
    return _two(box((0, 0, 0), (1, 1, 1)), box((1, 1, 0), (2, 2, 1)))


def _flipped() -> tp.PLC:
    quads = BOX_QUADS.copy()
    quads[[0, 3]] = quads[[0, 3], ::-1]
    return tp.PLC.from_triangles(box().points, quads)


def _collinear() -> tp.PLC:
    pts = np.vstack([box().points, [[0.5, 0.0, 0.0]]])
    return tp.PLC.from_polygons(pts, [list(q) for q in BOX_QUADS] + [[0, 8, 1]])


def _nan(value: float) -> tp.PLC:
    pts = box().points.copy()
    pts[5, 1] = value
    return box().replace(points=pts)


@dataclasses.dataclass(frozen=True)
class Case:
    """One bad input: how to build it and what counts as a correct outcome."""

    build: Callable[[Path], tp.PLC]
    #: the volume a mesh must have; None: no mesh is correct, only an error
    volume: float | None = None
    #: the error classes accepted (the shared validation's specific class where it decides)
    errors: tuple[type[BaseException], ...] = (errors.TetpipeError,)
    #: what the message must mention (any of these words, case-insensitive)
    words: tuple[str, ...] = ()


CASES: dict[str, Case] = {
    # controls: valid input must still mesh
    "valid-box": Case(lambda t: box(), 1.0),
    "valid-hollow-sphere": Case(lambda t: _hollow_sphere(hole=True), _hollow_volume()),
    # surfaces
    "open-surface": Case(lambda t: _with(box(), BOX_QUADS[:5]), None, (errors.OpenSurfaceError,), ("not closed",)),
    "overlapping-solids": Case(lambda t: _two(box((0, 0, 0), (2, 2, 2)), box((1, 1, 1), (3, 3, 3))), 15.0,
                               (errors.BackendError, errors.GeometryError), ("intersect",)),
    "non-manifold-fin": Case(lambda t: _fin(), None, (errors.OpenSurfaceError,), ("not closed",)),
    "non-manifold-edge": Case(lambda t: _edge_touch(), 2.0),
    "duplicate-facet-reversed": Case(lambda t: _with(box(), list(BOX_QUADS) + [BOX_QUADS[2][::-1]]), None,
                                     (errors.FacetError,), ("twice",)),
    "same-facet-twice": Case(lambda t: _with(box(), list(BOX_QUADS) + [BOX_QUADS[2]]), None,
                             (errors.FacetError,), ("twice",)),
    "collinear-facet": Case(lambda t: _collinear(), None, (errors.FacetError,), ("collinear",)),
    "flipped-faces": Case(lambda t: _flipped(), 1.0),
    "hollow-sphere-no-hole": Case(lambda t: _hollow_sphere(hole=False), None, (errors.NestedShellError,), ("hole",)),
    # arrays
    "nan-coordinate": Case(lambda t: _nan(math.nan), None, (errors.InputError,), ("point 5",)),
    "inf-coordinate": Case(lambda t: _nan(math.inf), None, (errors.InputError,), ("point 5",)),
    "empty-input": Case(lambda t: tp.PLC.from_triangles(np.zeros((0, 3)), np.zeros((0, 3), np.int64)), None,
                        (errors.InputError,), ("at least 4 points",)),
    "index-out-of-range": Case(lambda t: _with(box(), list(BOX_QUADS[:5]) + [[1, 3, 7, 99]]), None,
                               (errors.InputError,), ("point 99",)),
    "index-negative": Case(lambda t: _with(box(), list(BOX_QUADS[:5]) + [[1, 3, 7, -1]]), None,
                           (errors.InputError,), ("point -1",)),
    # scale
    "thin-box-1e-6": Case(lambda t: box((0, 0, 0), (1, 1, 1e-6)), None, (errors.ScaleError,), ("thin",)),
    "offset-1e12": Case(lambda t: box((1e12,) * 3, (1e12 + 1,) * 3), None, (errors.ScaleError,), ("offset",)),
    "scale-1e-12": Case(lambda t: box((0, 0, 0), (1e-12,) * 3), 1e-36, (errors.ScaleError,), ("scale",)),
    # files
    "truncated-poly": Case(lambda t: _poly_file(t, lambda s: s[: len(s) // 2]), None, (errors.PolyFormatError,),
                           ("end of file",)),
    "garbage-poly": Case(lambda t: _poly_file(t, lambda s: "\x00\x01 garbage \x7f" * 20), None,
                         (errors.PolyFormatError,), ("expected",)),
    "wrong-count-poly": Case(lambda t: _poly_file(t, _wrong_count), None, (errors.PolyFormatError,), ("facet",)),
}

#: relative volume tolerance per backend (pytetwild approximates the boundary within an envelope)
VOLUME_RTOL = {"pytetwild": 2e-2}
#: faster settings where the default run is slow (the battery is about failures, not quality)
BACKEND_OPTIONS = {"pytetwild": {"edge_length_fac": 0.2, "optimize": False}}
#: variants run as backends of their own: name -> (backend, options)
VARIANTS = {"gmsh+triangle": ("gmsh", {"surface": "triangle"})}
#: seconds a backend gets (the `timeout` option) and the child process altogether
BACKEND_TIMEOUT = 60.0
CHILD_DEADLINE = 150.0


# ---------------------------------------------------------------------------- the child


def _child(case: str, backend: str, tmp: str, conn, env: dict[str, str], check: bool, timeout: float) -> None:
    """Run one case (in a child process) and send back a plain-data outcome."""
    os.environ.update(env)
    t0 = time.perf_counter()
    try:
        c = CASES[case]
        plc = c.build(Path(tmp))
        name, opts = VARIANTS.get(backend, (backend, {}))
        opts = {**BACKEND_OPTIONS.get(backend, {}), **opts}
        if opts.get("surface") == "triangle":  # Triangle's surface needs a size: a tenth of the diagonal
            pts = np.asarray(getattr(plc, "points", np.zeros((0, 3))), float)
            diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) if len(pts) else 0.0
            opts["mesh_size"] = diag / 10 if np.isfinite(diag) and diag > 0 else 1.0
        mesh = tp.tetrahedralize(plc, backend=name, timeout=timeout, check=check, **opts)
        out = {"kind": "mesh", "volume": mesh.volume(), "n_tets": mesh.n_tets}
        try:
            mesh.validate()
            out["valid"] = ""
        except errors.MeshError as exc:
            out["valid"] = str(exc)
    except errors.TetpipeError as exc:
        out = {"kind": "error", "cls": type(exc).__name__, "mro": [k.__name__ for k in type(exc).__mro__],
               "message": str(exc)}
    except BaseException as exc:  # noqa: BLE001 - a non-tetpipe exception is a failed case, reported
        out = {"kind": "foreign", "cls": type(exc).__name__, "message": str(exc)[:2000]}
    out["seconds"] = time.perf_counter() - t0
    conn.send(out)
    conn.close()


_CTX: mp.context.BaseContext | None = None


def _context() -> mp.context.BaseContext:
    """A forkserver with tetpipe preloaded: a fork per case costs milliseconds, not an import."""
    global _CTX
    if _CTX is None:
        _CTX = mp.get_context("forkserver")
        _CTX.set_forkserver_preload(["tetpipe", "tetpipe.validate", "tetpipe.backends", "tetpipe.recommendations",
                                     "scipy.sparse.csgraph",
                                     "trimesh", "test_bad_input"])
    return _CTX


def run_cases(
    pairs: list[tuple[str, str]],
    tmp: Path,
    workers: int = 3,
    env: dict[str, str] | None = None,
    check: bool = True,
    timeout: float = BACKEND_TIMEOUT,
) -> dict[tuple[str, str], dict]:
    """Run (case, backend) pairs, `workers` at a time, each in its own child process.

    `check` and `timeout` are passed to :func:`tetpipe.tetrahedralize` (``check=False``
    shows what the backends do without the validation).

    Returns an outcome dict per pair: ``kind`` is ``mesh``, ``error`` (a TetpipeError),
    ``foreign`` (any other exception), ``crash`` (the child died) or ``hang``.
    """
    ctx = _context()
    results: dict[tuple[str, str], dict] = {}
    todo = list(pairs)
    running: list[tuple[tuple[str, str], mp.Process, object, float]] = []
    while todo or running:
        while todo and len(running) < workers:
            pair = todo.pop(0)
            folder = tmp / f"{pair[0]}--{pair[1]}"
            folder.mkdir(parents=True, exist_ok=True)
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_child, args=(pair[0], pair[1], str(folder), send, env or {}, check, timeout),
                               daemon=True)
            proc.start()
            send.close()
            running.append((pair, proc, recv, time.monotonic()))
        time.sleep(0.02)
        for item in list(running):
            pair, proc, recv, t0 = item
            out = None
            if recv.poll():
                try:
                    out = recv.recv()
                except EOFError:
                    out = None
            if out is not None:
                proc.join(10)
            elif not proc.is_alive():
                proc.join()
                code = proc.exitcode
                name = signal.Signals(-code).name if code is not None and code < 0 else f"exit status {code}"
                out = {"kind": "crash", "message": f"the child process died ({name})", "seconds": time.monotonic() - t0}
            elif time.monotonic() - t0 > max(CHILD_DEADLINE, 2 * timeout):
                proc.kill()
                proc.join()
                out = {"kind": "hang", "message": f"no outcome within {CHILD_DEADLINE:g} s",
                       "seconds": time.monotonic() - t0}
            else:
                continue
            results[pair] = out
            running.remove(item)
    return results


def judge(case: str, backend: str, out: dict) -> tuple[bool, str]:
    """(correct?, short outcome text for the table)."""
    c = CASES[case]
    secs = f"{out.get('seconds', 0):.1f} s"
    if out["kind"] == "mesh":
        if out["valid"]:
            return False, f"INVALID mesh ({out['valid'][:60]})"
        if c.volume is None:
            return False, f"WRONG: a mesh (volume {out['volume']:.6g}) of invalid input"
        rtol = VOLUME_RTOL.get(backend, 1e-6)
        if not math.isclose(out["volume"], c.volume, rel_tol=rtol):
            return False, f"WRONG volume {out['volume']:.6g} (expected {c.volume:.6g})"
        return True, f"mesh, volume ok ({out['n_tets']} tets, {secs})"
    if out["kind"] == "error":
        want = {k.__name__ for k in c.errors}
        if not want & set(out["mro"]):
            return False, f"{out['cls']} (expected {' or '.join(sorted(want))}): {out['message'][:80]}"
        if c.words and not any(w.lower() in out["message"].lower() for w in c.words):
            return False, f"{out['cls']} without {c.words[0]!r} in: {out['message'][:80]}"
        return True, f"{out['cls']} ({secs})"
    return False, f"{out['kind'].upper()}: {out.get('cls', '')} {out['message'][:100]}"


# ---------------------------------------------------------------------------- the tests
BACKENDS = tp.backends.available()
if "gmsh" in BACKENDS and importlib.util.find_spec("triangle") is not None:
    BACKENDS = [*BACKENDS, "gmsh+triangle"]
PAIRS = [(c, b) for c in CASES for b in BACKENDS]


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    return run_cases(PAIRS, tmp_path_factory.mktemp("bad-input"))


@pytest.mark.parametrize("case, backend", PAIRS)
def test_bad_input_ends_in_a_correct_mesh_or_a_tetpipe_error(outcomes, case, backend):
    ok, text = judge(case, backend, outcomes[(case, backend)])
    assert ok, f"{case} x {backend}: {text}\n{outcomes[(case, backend)].get('message', '')}"


def test_judge_can_fail():
    """The judge rejects what it must (so the battery can fail)."""
    assert not judge("open-surface", "tetgen", {"kind": "mesh", "valid": "", "volume": 1.0, "n_tets": 6})[0]
    assert not judge("valid-box", "tetgen", {"kind": "mesh", "valid": "", "volume": 0.9, "n_tets": 6})[0]
    assert not judge("nan-coordinate", "tetgen", {"kind": "foreign", "cls": "ValueError", "message": "x"})[0]
    assert not judge("nan-coordinate", "tetgen", {"kind": "crash", "message": "SIGSEGV"})[0]
    err = {"kind": "error", "cls": "BackendError", "mro": ["BackendError", "TetpipeError"], "message": "x"}
    assert not judge("open-surface", "tetgen", err)[0]  # the shared validation must catch it first


def test_a_crash_in_the_child_is_reported_not_fatal(tmp_path):
    # a case whose backend kills its own process the hard way
    out = run_cases([("valid-box", "tetgen")], tmp_path)
    assert out[("valid-box", "tetgen")]["kind"] == "mesh"
    fake = tmp_path / "tetgen"
    fake.write_text("#!/bin/sh\nkill -SEGV $PPID\nsleep 5\n")  # takes the *caller* down: the worst case
    fake.chmod(0o755)
    out = run_cases([("valid-box", "tetgen")], tmp_path / "b", env={"TETPIPE_TETGEN": str(fake)})
    assert out[("valid-box", "tetgen")]["kind"] == "crash"
    assert "SIGSEGV" in out[("valid-box", "tetgen")]["message"]


# ---------------------------------------------------------------------------- validation units
def test_scale_floor_is_a_fact_the_backend_states(monkeypatch):
    """validate keeps no table of backends: the floor is the backend module's own MIN_EXTENT."""
    from tetpipe.backends import tetgen as tg

    assert tp.backends.fact("pytetwild", "MIN_EXTENT") == 1e-5
    assert tp.backends.fact("tetgen", "MIN_EXTENT") is None and tp.backends.fact("no-such", "MIN_EXTENT", 7) == 7
    small = box((0, 0, 0), (1e-3,) * 3)
    validate_plc(small, "tetgen")
    monkeypatch.setattr(tg, "MIN_EXTENT", 1e-2, raising=False)
    with pytest.raises(errors.ScaleError, match=r"outside what backend 'tetgen' handles \(\[0\.01, 1e\+30\]\)"):
        validate_plc(small, "tetgen")
    validate_plc(small)  # no backend: floating point's floor only


def test_validation_messages_name_ids_and_fixes():
    with pytest.raises(errors.OpenSurfaceError) as info:
        validate_plc(CASES["open-surface"].build(Path(".")), "tetgen")
    assert info.value.facets == [0, 1, 2, 3] and sorted(info.value.points) == [1, 1, 3, 3, 5, 5, 7, 7]
    assert "(1, 3)" in str(info.value) and "check=False" in str(info.value)
    with pytest.raises(errors.FacetError, match="facets 2 and 6") as info:
        validate_plc(CASES["same-facet-twice"].build(Path(".")), "tetgen")
    assert info.value.facets == [2, 6]
    with pytest.raises(errors.NestedShellError, match=r"\[0\.0, 0\.0, 0\.0\].*`holes`"):
        validate_plc(_hollow_sphere(hole=False), "tetgen")
    with pytest.raises(errors.ScaleError, match="translate the geometry"):
        validate_plc(box((1e12,) * 3, (1e12 + 1,) * 3), "tetgen")
    # pytetwild segfaults on tiny geometry: the floor is per backend
    validate_plc(box((0, 0, 0), (1e-12,) * 3), "tetgen")
    with pytest.raises(errors.ScaleError, match="pytetwild"):
        validate_plc(box((0, 0, 0), (1e-12,) * 3), "pytetwild")
    # every new class is a GeometryError, so existing `except GeometryError` keeps working
    for cls in (errors.InputError, errors.FacetError, errors.OpenSurfaceError, errors.ScaleError,
                errors.NestedShellError):
        assert issubclass(cls, errors.GeometryError)


def test_thin_check_sees_rotated_slabs_and_spares_real_solids():
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    slab = box((0, 0, 0), (1, 1, 1e-7))
    with pytest.raises(errors.ScaleError, match="thin"):
        validate_plc(slab.replace(points=slab.points @ rot.T), "tetgen")
    validate_plc(box((0, 0, 0), (1, 1, 1e-4)), "tetgen")  # 1e-4 is thin but fine
    cube = box()
    validate_plc(cube.replace(points=cube.points @ rot.T), "tetgen")


def test_nesting_rules():
    from _shapes import nested_boxes, two_boxes

    validate_plc(nested_boxes(hole=True, regions=False), "tetgen")
    validate_plc(nested_boxes(hole=False, regions=True), "tetgen")
    validate_plc(two_boxes(0.1, 0.1), "tetgen")  # interface edges used by 3 facets are fine
    outer_only = nested_boxes(hole=False, regions=True)
    with pytest.raises(errors.NestedShellError):  # a seed only in the outer solid does not count for the inner
        validate_plc(outer_only.replace(regions=outer_only.regions[:1]), "tetgen")
    # side by side (not nested): no seed needed
    validate_plc(_two(box((0, 0, 0), (1, 1, 1)), box((2, 0, 0), (3, 1, 1))), "tetgen")
    # the recommendations module's own pre-check stays the cheap one
    validate_plc(_hollow_sphere(hole=False))


def _uv_sphere(n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed UV sphere: 2 n_lon (n_lat - 1) triangles, built with numpy only."""
    theta = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    pts = np.vstack([ring, [[0, 0, 1], [0, 0, -1]]])
    north, south = len(ring), len(ring) + 1
    i, j = np.meshgrid(np.arange(n_lat - 2), np.arange(n_lon), indexing="ij")
    a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
    c, d = a + n_lon, b + n_lon
    body = np.vstack([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    j = np.arange(n_lon)
    caps = np.vstack([np.stack([np.full(n_lon, north), j, (j + 1) % n_lon], -1),
                      np.stack([np.full(n_lon, south), (n_lat - 2) * n_lon + (j + 1) % n_lon,
                                (n_lat - 2) * n_lon + j], -1)])
    return pts, np.vstack([body, caps])


def test_validation_of_a_million_triangles_is_vectorized():
    # a sphere of 1M triangles: validation must not loop in Python over facets (its speed is
    # measured, not asserted: a Python loop over a million facets would take minutes here)
    pts, tris = _uv_sphere(501, 1000)
    plc = tp.PLC.from_triangles(pts, tris)
    assert plc.n_facets >= 1_000_000
    validate_plc(plc, "tetgen")
    tris[123456] = tris[123456, ::-1]  # orientation is not judged
    with pytest.raises(errors.OpenSurfaceError, match="3 edges"):
        validate_plc(tp.PLC.from_triangles(pts, np.delete(tris, 777, axis=0)), "tetgen")


# ---------------------------------------------------------------------------- kill mid-way
KILL_SCRIPT = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, {tests!r})
    import tetpipe as tp
    from _shapes import box
    out = {out!r}
    tp.tetrahedralize(box(), max_volume=0.05).save(out)   # the previous result
    print("saved", flush=True)
    mesh = tp.tetrahedralize(box(), backend={backend!r}, max_volume=1e-8, timeout={timeout!r}, **{options!r})
    mesh.save(out)  # never reached
    """
)


KILLS = [(b, "timeout") for b in BACKENDS] + [(b, "ctrl-c") for b in ("tetgen", "pytetwild") if b in BACKENDS]


@pytest.mark.parametrize("backend, how", KILLS)
def test_killed_meshing_leaves_no_temp_files_processes_or_damage(tmp_path, backend, how):
    """A meshing call killed mid-way (its timeout, or Ctrl-C) leaves nothing behind and damages nothing.

    The in-process backends share one isolation layer (``backends/_isolate.py``), so
    Ctrl-C is tried on the subprocess backend and on one of them.
    """
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "result.vtu"
    name, options = VARIANTS.get(backend, (backend, {}))
    script = KILL_SCRIPT.format(tests=str(Path(__file__).parent), out=str(out), backend=name, options=options,
                                timeout=2.0 if how == "timeout" else 600.0)
    env = dict(os.environ, TMPDIR=str(tmp))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=env, cwd=tmp_path, start_new_session=True)
    try:
        assert proc.stdout.readline().strip() == b"saved", proc.stderr.read().decode()
        before = out.read_bytes()
        if how == "ctrl-c":
            # wait until the backend is working (a process below the script), then press Ctrl-C
            t0 = time.monotonic()
            while not descendants(proc.pid) and time.monotonic() - t0 < 30:
                time.sleep(0.05)
            time.sleep(0.5)
            assert descendants(proc.pid), "the backend never started a process to interrupt"
        seen = {(p, _start(p)) for p in descendants(proc.pid)}  # (pid, start time) of every process below
        if how == "ctrl-c":
            os.kill(proc.pid, signal.SIGINT)
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < 60:
            seen |= {(p, _start(p)) for p in descendants(proc.pid)}
            time.sleep(0.05)
        rc = proc.wait(5)
        err = proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    expect = "BackendTimeout" if how == "timeout" else "KeyboardInterrupt"
    assert rc != 0 and expect in err, err[-3000:]
    # nothing left running: neither the backend's processes nor anything they started
    assert seen, "the backend ran no process: nothing was killed"
    alive = [p for p, start in seen if _start(p) == start and _state(p) != "Z"]
    assert not alive, f"processes left running: {alive}"
    assert sorted(os.listdir(tmp)) == [], f"temporary files left: {os.listdir(tmp)}"
    assert out.read_bytes() == before  # the previous output is intact
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".result")] == []


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


def _start(pid: int) -> str:
    """Start time of `pid` (to tell it from a later process with the same id)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except OSError:
        return ""
