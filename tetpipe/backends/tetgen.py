"""The reference backend: the TetGen program, run as a subprocess.

The PLC is written as a ``.poly`` into a temporary folder, TetGen runs there with
switches built from the shared options, and ``.node``/``.ele``/``.face`` are read
back with numpy.  A crash of TetGen (abort, segfault) or a timeout never takes the
caller's process with it: it becomes a :class:`~tetpipe.errors.BackendError`
carrying what TetGen printed.

Switches (TetGen 1.5 manual, section 4.2): ``-p`` tetrahedralize a PLC, ``-q``
quality bound (radius-edge ratio, ``/`` minimum dihedral angle), ``-a`` volume
bound (a number: global; bare: per-region bounds from the region list), ``-A``
region attributes, ``-z`` number output from zero, ``-Q`` quiet, ``-V`` verbose.

Exact boundary by default (issue 19): ``-p180`` sets TetGen's facet-separation
angle (``facet_separate_ang_tol``, 179.9 degrees by default) to 180, so TetGen no
longer merges adjacent facets that are only *nearly* coplanar and re-triangulates
them (which moves the boundary of curved, finely triangulated surfaces: volume
errors of 1e-7 to 1e-5 relative).  Steiner points TetGen puts on the boundary
lie on the input facets, so every input facet stays the union of output
boundary triangles with its marker and the mesh encloses the input's volume to
round-off.  ``exact_boundary=False`` restores TetGen's default merging (a little
more freedom for quality, the boundary may move); ``-Y`` (``switches="Y"``)
additionally keeps the input surface triangles themselves.
"""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import poly
from ..errors import BackendError, BackendTimeout, BackendUnavailable, OptionError
from ..mesh import TetMesh
from ..sizefield import SizeField
from ._common import drop_unused
from ._follow import Follower
from ._isolate import kill_group

__all__ = [
    "tetrahedralize",
    "available",
    "version",
    "executable",
    "build_switches",
    "run",
    "run_on_mesh",
    "write_background",
]

NAME = "tetgen"
#: TetGen reports intersecting facets itself (a BackendError)
HANDLES_INTERSECTIONS = True
#: the mesh keeps the PLC's boundary exactly: a lost region or volume is TetGen's failure
CONFORMING = True

#: messages with which TetGen says the input is bad even when it exits 0
_FAILURE_MARKERS = (
    "self-intersection",
    "self-intersect",
    "no valid",
    "failed",
    "invalid",
    "error:",
    "segmentation",
    "terminate called",
)


def executable() -> str | None:
    """Path of the TetGen program: ``$TETPIPE_TETGEN`` or ``tetgen`` on PATH."""
    env = os.environ.get("TETPIPE_TETGEN")
    if env:
        return env if (os.path.isfile(env) and os.access(env, os.X_OK)) else shutil.which(env)
    return shutil.which("tetgen")


def available() -> bool:
    """True when the TetGen program is found ($TETPIPE_TETGEN or PATH)."""
    return executable() is not None


def version() -> str:
    """TetGen's version (from the Debian package when it is the system program)."""
    exe = executable()
    if exe is None:
        return "not installed"
    real = os.path.realpath(exe)
    try:
        st = os.stat(real)
    except OSError:
        return "unknown"
    return _version_of(real, st.st_mtime_ns, st.st_ino)


@functools.lru_cache(maxsize=8)
def _version_of(real: str, mtime_ns: int, inode: int) -> str:
    """:func:`version` of the program at `real`, asked once per file (an upgrade changes its inode or time).

    Every mesh's info names the version, and ``dpkg-query`` costs 20-50 ms a call.
    """
    if real.startswith("/usr/bin/") and shutil.which("dpkg-query"):
        r = subprocess.run(
            ["dpkg-query", "-W", "-f", "${Version}", "tetgen"], capture_output=True, text=True, timeout=10
        )
        if r.returncode == 0 and r.stdout:
            return r.stdout.strip()
    return "unknown"


def switch_number(x: float) -> str:
    """`x` as TetGen reads it in a switch: the shortest repr, no trailing ``.0`` (``1.414``, ``1e-08``, ``2``)."""
    s = repr(float(x))
    return s[:-2] if s.endswith(".0") else s


def build_switches(
    plc: poly.PLC | None = None,
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    quality: bool = True,
    optimize: int | None = None,
    verbose: bool = False,
    refine: bool = False,
    switches: str = "",
    exact_boundary: bool = True,
    metric: bool = False,
) -> str:
    """TetGen's command-line switches for the shared options.

    ``quality=True`` with no bound given uses TetGen's defaults (``-q``: radius-edge
    2.0, min dihedral 0).  `exact_boundary` (default) gives ``-p180``: no merging of
    nearly coplanar facets (see the module docstring).  Extra raw `switches` are
    appended as given.  `metric` adds ``-m``: the sizing function of a background
    mesh (``.b.node/.b.ele/.b.mtr``).
    """
    s = "r" if refine else ("p180" if exact_boundary else "p")
    if quality or radius_edge is not None or min_dihedral is not None:
        s += "q"
        if radius_edge is not None:
            s += switch_number(radius_edge)
        if min_dihedral is not None:
            s += "/" + switch_number(min_dihedral)
    if max_volume is not None:
        s += "a" + switch_number(max_volume)
    has_regions = plc is not None and len(plc.regions) > 0
    if has_regions and np.any(plc.regions[:, 4] > 0):
        s += "a"  # bare -a: per-region volume bounds from the region list
    if has_regions or refine:
        s += "A"
    if metric:
        s += "m"
    if optimize is not None:
        s += f"O{int(optimize)}"
    s += "z"  # 0-based output
    s += "V" if verbose else "Q"
    extra = switches.lstrip("-")
    return s + extra


def write_background(base: Path, field: SizeField) -> None:
    """Write `field` as TetGen's background mesh ``<base>.node/.ele/.mtr`` (0-based)."""
    poly.write_node(f"{base}.node", field.points)
    poly.write_ele(f"{base}.ele", field.tets)
    poly.write_mtr(f"{base}.mtr", field.values)


def default_timeout(plc: poly.PLC, max_volume: float | None, size_field: SizeField | None = None) -> float:
    """A generous timeout that grows with the requested mesh size (issue: bounded calls)."""
    lo, hi = plc.bounding_box
    box = float(np.prod(np.maximum(hi - lo, 0)))
    est = 0.0
    if max_volume:
        est = box / max_volume
    if size_field is not None:  # at most the tets of the smallest size everywhere
        est = max(est, 8.5 * box / size_field.smallest**3)
    if len(plc.regions) and np.any(plc.regions[:, 4] > 0):
        est = max(est, box / float(plc.regions[:, 4][plc.regions[:, 4] > 0].min()))
    est = max(est, 20.0 * plc.n_polygons)
    # ~2e-5 s per tet on one slow core, 10x margin, at least 2 minutes
    return max(120.0, 10 * 2e-5 * est)


def run(
    args: list[str], cwd: str, timeout: float, poll: Callable[[], None] | None = None
) -> tuple[int, str, float, float]:
    """Run TetGen unbuffered in its own process group; kill the group on timeout.

    `poll`, if given, is called while TetGen runs, about every 10 ms (the
    streaming reader of :mod:`._follow` parses TetGen's outputs there).

    Returns (returncode, combined output, seconds, peak resident memory in MB of
    the TetGen process, from ``wait4``'s rusage).
    """
    cmd = list(args)
    stdbuf = shutil.which("stdbuf")
    if stdbuf:  # so TetGen's explanation is not lost in a buffer when it aborts
        cmd = [stdbuf, "-o0", "-e0", *cmd]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
    )
    chunks: list[bytes] = []
    reader = threading.Thread(target=lambda: chunks.append(proc.stdout.read()), daemon=True)  # type: ignore[union-attr]
    reader.start()
    try:
        status, peak_mb = _wait(proc, t0 + timeout, poll)
    except BaseException:  # timeout or Ctrl-C: never leave TetGen running
        kill_group(proc)
        with contextlib.suppress(ChildProcessError):
            os.wait4(proc.pid, 0)
        proc.returncode = -9
        reader.join(5)
        if proc.stdout:
            proc.stdout.close()
        raise
    secs = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    reader.join()
    if proc.stdout:
        proc.stdout.close()
    out = b"".join(chunks).decode("utf-8", "replace")
    return proc.returncode, out, secs, peak_mb


def _vm_hwm_mb(pid: int) -> float:
    """Peak resident memory (VmHWM) of a live process in MB, 0 if unknown."""
    try:
        with open(f"/proc/{pid}/status", "rb") as fh:
            for line in fh:
                if line.startswith(b"VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return 0.0


def _wait(proc: subprocess.Popen[bytes], deadline: float, poll: Callable[[], None] | None = None) -> tuple[int, float]:
    """Wait for `proc` (polling ``wait4``), raising BackendTimeout past `deadline`.

    Returns the wait status and TetGen's peak resident memory in MB: the largest
    VmHWM seen while polling (``wait4``'s ``ru_maxrss`` would include the memory
    of the Python parent at fork time, which Linux hands down to the child).
    """
    delay = 0.001
    peak = 0.0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            return status, peak if peak > 0 else usage.ru_maxrss / 1024.0
        peak = max(peak, _vm_hwm_mb(proc.pid))
        if poll is not None:
            poll()
        now = time.perf_counter()
        if now >= deadline:
            raise BackendTimeout("TetGen did not finish within its timeout and was killed", "", NAME)
        time.sleep(min(delay, deadline - now))
        delay = min(delay * 2, 0.01 if poll is not None else 0.05)


def tetrahedralize(
    plc: poly.PLC,
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    timeout: float | None = None,
    quality: bool = True,
    optimize: int | None = None,
    switches: str = "",
    verbose: bool = False,
    keep_files: str | os.PathLike[str] | None = None,
    exact_boundary: bool = True,
    size_field: SizeField | None = None,
    **unknown: Any,
) -> TetMesh:
    """Mesh `plc` with the TetGen program.

    Parameters
    ----------
    plc : PLC
    max_volume, radius_edge, min_dihedral, timeout
        Shared options (see :func:`tetpipe.tetrahedralize`).
    quality : bool
        Add ``-q`` even without explicit bounds (TetGen's default radius-edge 2.0).
    optimize : int, optional
        TetGen's mesh optimization level ``-O`` (0-10).
    switches : str
        Extra raw TetGen switches, appended (e.g. ``"Y"`` to keep the boundary).
    verbose : bool
        ``-V`` instead of ``-Q``; TetGen's report goes into ``info["output"]``.
    keep_files : path, optional
        Copy the ``.poly`` and TetGen's outputs into this folder.
    exact_boundary : bool
        Default: ``-p180``, TetGen merges no nearly coplanar facets, so the mesh
        keeps the input boundary (volume to round-off, every facet the union of
        boundary triangles).  ``False``: TetGen's own facet merging (179.9
        degrees), which may move the boundary of curved surfaces.
    size_field : SizeField, optional
        From ``tp.tetrahedralize(size=...)``: written as the background mesh
        ``plc.b.node/.b.ele/.b.mtr`` and applied with ``-m`` (TetGen 1.5 manual,
        section 4.2.2: the sizes are interpolated linearly from the background
        mesh; ``-a`` bounds still apply, the tighter wins).

    Returns
    -------
    TetMesh
        ``info``: backend version, switches, ``seconds_backend`` (TetGen's own run),
        ``seconds_write``, ``seconds_read``, ``n_steiner`` and TetGen's output.
    """
    if unknown:
        raise OptionError(f"unknown option(s) for the tetgen backend: {', '.join(sorted(unknown))}")
    exe = executable()
    if exe is None:
        raise BackendUnavailable("the TetGen program was not found on PATH or in $TETPIPE_TETGEN", backend=NAME)
    sw = build_switches(
        plc,
        max_volume=max_volume,
        radius_edge=radius_edge,
        min_dihedral=min_dihedral,
        quality=quality,
        optimize=optimize,
        verbose=verbose,
        switches=switches,
        exact_boundary=exact_boundary,
        metric=size_field is not None,
    )
    if timeout is None:
        timeout = default_timeout(plc, max_volume, size_field)
    with tempfile.TemporaryDirectory(prefix="tetpipe-tetgen-") as tmp:
        t0 = time.perf_counter()
        src = Path(tmp) / "plc.poly"
        poly.write_poly(plc, src, first_index=0, markers=True)
        if size_field is not None:
            write_background(Path(tmp) / "plc.b", size_field)
        t_write = time.perf_counter() - t0
        follower = Follower(Path(tmp) / "plc.1")  # parses the outputs while TetGen writes them
        try:
            try:
                rc, out, secs, peak_mb = run([exe, "-" + sw, src.name], tmp, timeout, poll=follower.poll)
            except BackendTimeout as exc:
                raise BackendTimeout(
                    f"TetGen did not finish within {timeout:g} s and was killed (switches -{sw}); "
                    "raise `timeout` or coarsen the mesh",
                    exc.output,
                    NAME,
                ) from None
            raise_for_failure(rc, out, Path(tmp))
            t1 = time.perf_counter()
            mesh = follower.result()
        finally:
            follower.close()
        streamed = mesh is not None
        if mesh is None:  # not TetGen's usual layout: the strict readers say what is wrong
            mesh = read_output(Path(tmp) / "plc.1")
        t_read = time.perf_counter() - t1
        if keep_files is not None:
            dest = Path(keep_files)
            dest.mkdir(parents=True, exist_ok=True)
            for f in Path(tmp).iterdir():
                shutil.copy2(f, dest / f.name)
    n_bound_pass = 0
    if size_field is not None:
        mesh, n_bound_pass = _meet_volume_bounds(plc, mesh, max_volume, radius_edge, min_dihedral, quality, timeout)
    mesh.info.update(
        backend=NAME,
        version=version(),
        switches="-" + sw,
        seconds_backend=secs,
        peak_memory_mb=peak_mb,
        seconds_write=t_write,
        seconds_read=t_read,
        read_while_running=streamed,
        n_steiner=max(mesh.n_points - plc.n_points, 0),
        output=out if verbose else out[-2000:],
    )
    if size_field is not None:
        mesh.info["volume_bound_passes"] = n_bound_pass
    return mesh


def _meet_volume_bounds(
    plc: poly.PLC,
    mesh: TetMesh,
    max_volume: float | None,
    radius_edge: float | None,
    min_dihedral: float | None,
    quality: bool,
    timeout: float,
) -> tuple[TetMesh, int]:
    """Refine a ``-m`` mesh (``-r`` with a ``.vol``) until `max_volume` and the region bounds hold.

    TetGen 1.5 with ``-m`` does not apply ``-a`` (measured on the cube: tets 5.7 x
    `max_volume`, 2.4 x a region bound), so the tightest of size field and
    volume bounds takes a second run: refine mode, per-tet bounds, the same
    quality switches, ``-O0`` (the optimizer ignores volume bounds).  Returns
    the mesh and the number of refine runs (0 when every bound already held).
    """
    bound = np.full(mesh.n_tets, np.inf if max_volume is None else float(max_volume))
    for attr, vol in zip(plc.regions[:, 3], plc.regions[:, 4]) if len(plc.regions) else ():
        if vol > 0:
            sel = mesh.tet_regions == int(attr)
            bound[sel] = np.minimum(bound[sel], vol)
    if not np.any(mesh.signed_volumes() > bound):
        return mesh, 0
    sw = "r"
    if quality or radius_edge is not None or min_dihedral is not None:
        sw += "q" + ("" if radius_edge is None else switch_number(radius_edge))
        if min_dihedral is not None:
            sw += "/" + switch_number(min_dihedral)
    sw += "aAO0zQ"
    vol = np.where(np.isfinite(bound), bound, -1.0)
    out = run_on_mesh(mesh, sw, timeout, volumes=vol, what="TetGen's volume-bound pass after -m")
    info = dict(mesh.info)
    info["switches_volume_pass"] = out.info["switches"]
    return out.replace(info=info), 1


def raise_for_failure(rc: int, out: str, folder: Path) -> None:
    """Raise the :class:`~tetpipe.errors.BackendError` a failed TetGen run (exit code `rc`, output `out`, in `folder`) deserves."""
    low = out.lower()
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        hint = ""
        if "terminate called" in low:
            hint = " (TetGen aborts like this on invalid input: intersecting facets, NaN coordinates, a malformed file)"
        raise BackendError(f"TetGen was killed by {name}{hint}", out, NAME)
    if rc != 0:
        raise BackendError(f"TetGen exited with status {rc}", out, NAME)
    for marker in ("self-intersection", "self-intersect"):
        if marker in low:
            raise BackendError("TetGen found self-intersecting facets in the input", out, NAME)
    if "no valid" in low or "failed" in low or "terminate called" in low:
        raise BackendError("TetGen reported that it could not mesh the input", out, NAME)
    if not (folder / "plc.1.ele").exists() or not (folder / "plc.1.node").exists():
        raise BackendError(
            "TetGen exited normally but wrote no mesh (typical of an open surface, a facet index out of "
            "range, or a volume hole that removed everything)",
            out,
            NAME,
        )


def read_output(base: Path) -> TetMesh:
    """Read ``base.node/.ele/.face`` written by TetGen into a positively oriented TetMesh."""
    nd = poly.read_node(Path(f"{base}.node"))
    n = len(nd.points)
    ele = poly.read_ele(Path(f"{base}.ele"), node_base=nd.first_index, n_nodes=n)
    if len(ele.cells) == 0:
        raise BackendError(f"TetGen wrote an empty mesh ({base.name}.ele has no tetrahedra)", "", NAME)
    regions = ele.attributes[:, 0].astype(np.int32) if ele.attributes.shape[1] else None
    faces = markers = None
    face_path = Path(f"{base}.face")
    if face_path.exists():
        fc = poly.read_face(face_path, node_base=nd.first_index, n_nodes=n)
        faces = fc.cells
        markers = fc.attributes[:, 0].astype(np.int32) if fc.attributes.shape[1] else None
    tets = ele.cells[:, :4]
    points = nd.points
    # TetGen jettisons unused input points by default; compact if some remain anyway
    points, tets, faces, markers = drop_unused(points, tets, faces, markers)
    return TetMesh(points=points, tets=tets, tet_regions=regions, faces=faces, face_markers=markers).oriented()


def run_on_mesh(
    mesh: TetMesh,
    switches: str,
    timeout: float,
    *,
    volumes: np.ndarray | None = None,
    what: str = "TetGen",
) -> TetMesh:
    """Run TetGen in refine mode (``-r...`` in `switches`) on an existing `mesh`.

    The mesh goes in as ``.node``, ``.ele`` (region attribute as the one element
    attribute, for ``-A``) and ``.face`` (the boundary and interface triangles
    with their markers: TetGen 1.5 reads them with ``-r`` as the mesh's subfaces,
    so they and their markers survive); `volumes`, if given, as the ``.vol``
    file of per-tet volume bounds (``-1`` for none) that ``-ra`` reads (TetGen
    1.5 manual, sections 4.2.2 and 5.2.4).  The result is read back with
    :func:`read_output`.

    Parameters
    ----------
    mesh : TetMesh
    switches : str
        TetGen's switches without the leading ``-`` (e.g. ``"rYYAq1.5O2zQ"``).
    timeout : float
        Seconds; TetGen's process group is killed past it (:class:`BackendTimeout`,
        the message starts with `what`).
    volumes : (m,) float64, optional
        Per-tet volume bounds, ``-1`` where none.
    what : str
        Who runs TetGen, for the messages (``"TetGen's optimizer"``).
    """
    exe = executable()
    if exe is None:
        raise BackendUnavailable("the TetGen program was not found on PATH or in $TETPIPE_TETGEN", backend=NAME)
    with tempfile.TemporaryDirectory(prefix="tetpipe-refine-") as tmp:
        base = Path(tmp) / "plc"
        poly.write_node(f"{base}.node", mesh.points)
        poly.write_ele(f"{base}.ele", mesh.tets, mesh.tet_regions.astype(np.float64)[:, None])
        poly.write_face(f"{base}.face", mesh.faces, mesh.face_markers)
        if volumes is not None:
            vol = np.asarray(volumes, dtype=np.float64).reshape(-1)
            with open(f"{base}.vol", "w") as fh:  # "<n>" then "<tet #> <bound>", 0-based like the .ele
                fh.write(f"{len(vol)}\n")
                np.savetxt(fh, np.column_stack([np.arange(len(vol)), vol]), fmt=["%d", "%.17g"])
        try:
            rc, out, _, _ = run([exe, "-" + switches, base.name], tmp, timeout)
        except BackendTimeout as exc:
            raise BackendTimeout(
                f"{what} did not finish within {timeout:g} s and was killed (switches -{switches})", exc.output, NAME
            ) from None
        raise_for_failure(rc, out, Path(tmp))
        res = read_output(Path(f"{base}.1"))
    res.info.update(backend=NAME, version=version(), switches="-" + switches, output=out[-2000:])
    return res
