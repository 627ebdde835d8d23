"""Crash isolation for in-process backends (pytetwild, tetgen-lib).

A native abort or segfault inside fTetWild or TetGen must not take the caller's
Python process (a Jupyter kernel, a long script) with it.  :func:`call` runs a
backend *kernel* -- a plain function ``kernel(arrays, options) -> (arrays, info)``
named ``"module:function"`` -- either

* in a child process (``isolate=True``, the default): ``python -m
  tetpipe.backends._worker`` started with :mod:`subprocess` in its own session.
  Arrays travel both ways through two OS pipes as raw bytes (one pickled header
  with names, dtypes and shapes, then one message per array, received straight
  into preallocated numpy buffers with ``recv_bytes_into``: no text, no temporary
  array files, one copy per direction).  The child's stdout/stderr -- where the
  native code prints -- go to a temporary log file, so what the backend said
  before dying ends up in the error.  ``timeout`` kills the child's process
  group (:class:`~tetpipe.errors.BackendTimeout`); a signal becomes
  :class:`~tetpipe.errors.BackendError` naming it; Ctrl-C kills the child too.
* or in the caller's process (``isolate=False``) for the last bit of speed.

A subprocess rather than :mod:`multiprocessing` (spawn/forkserver) because those
re-import the caller's ``__main__`` script in the child, which breaks scripts
without an ``if __name__ == "__main__"`` guard.
"""

from __future__ import annotations

import importlib
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import time
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BackendError, BackendTimeout, TetpipeError

__all__ = ["call", "run_kernel", "failure_hook"]

#: seconds a child gets to exit after sending its result before it is killed
_GRACE = 10.0


def _resolve(target: str) -> Any:
    mod, _, fn = target.partition(":")
    return getattr(importlib.import_module(mod), fn)


def failure_hook(options: dict[str, Any]) -> None:
    """Test-only failure injection, called by kernels before the native work.

    ``options["_test_hook"]``: ``"abort"`` (``os.abort()``, like a C++ ``terminate``),
    ``"segfault"`` (SIGSEGV), ``"sleep"`` (hang for 10 minutes), ``"raise"`` (a
    Python exception inside the kernel).
    """
    hook = options.pop("_test_hook", None)
    if hook is None:
        return
    print(f"tetpipe test hook: {hook}", flush=True)
    if hook == "abort":
        os.abort()
    elif hook == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif hook == "sleep":
        time.sleep(600)
    elif hook == "raise":
        raise RuntimeError("tetpipe test hook: exception inside the kernel")
    else:
        raise ValueError(f"unknown _test_hook {hook!r}")


def run_kernel(
    target: str, arrays: dict[str, np.ndarray], options: dict[str, Any]
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run the kernel in this process; returns ``(arrays, info)`` with ``info["seconds_backend"]``."""
    fn = _resolve(target)
    t0 = time.perf_counter()
    out, info = fn(dict(arrays), dict(options))
    info = dict(info)
    info.setdefault("seconds_backend", time.perf_counter() - t0)
    return out, info


# ----------------------------------------------------------------------------- framing
def _send_arrays(conn: Connection, head: Any, arrays: dict[str, np.ndarray]) -> None:
    arrs = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    specs = [(k, a.dtype.str, a.shape) for k, a in arrs.items()]
    conn.send_bytes(pickle.dumps((head, specs), protocol=pickle.HIGHEST_PROTOCOL))
    for a in arrs.values():
        conn.send_bytes(memoryview(a).cast("B") if a.size else b"")


def _recv_arrays(conn: Connection) -> tuple[Any, dict[str, np.ndarray]]:
    head, specs = pickle.loads(conn.recv_bytes())
    out: dict[str, np.ndarray] = {}
    for name, dt, shape in specs:
        a = np.zeros(shape, dtype=np.dtype(dt))
        if a.size:
            n = conn.recv_bytes_into(memoryview(a).cast("B"))
            if n != a.nbytes:
                raise EOFError(f"array {name!r}: got {n} bytes, expected {a.nbytes}")
        else:
            conn.recv_bytes()
        out[name] = a
    return head, out


def _child(fd_in: int, fd_out: int) -> None:
    """Entry point of ``python -m tetpipe.backends._worker`` (one request, one reply)."""
    cin = Connection(fd_in, readable=True, writable=False)
    cout = Connection(fd_out, readable=False, writable=True)
    (target, options), arrays = _recv_arrays(cin)
    cin.close()
    try:
        out, info = run_kernel(target, arrays, options)
    except BaseException as exc:  # report every failure, never die silently
        err = {"type": type(exc).__name__, "message": str(exc)}
        if isinstance(exc, BackendError):
            err["output"] = exc.output
        try:
            err["pickled"] = pickle.dumps(exc)
        except Exception:
            pass
        _send_arrays(cout, ("error", err), {})
    else:
        _send_arrays(cout, ("ok", info), out)
    sys.stdout.flush()
    sys.stderr.flush()
    cout.close()


# ----------------------------------------------------------------------------- parent side
def _kill(proc: subprocess.Popen[bytes]) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _grow_pipes(*fds: int) -> None:
    """Ask Linux for 1 MiB pipe buffers (default 64 KiB): fewer context switches per array."""
    try:
        import fcntl

        for fd in fds:
            fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, 1 << 20)
    except (ImportError, AttributeError, OSError):
        pass


def _signal_name(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])  # folder holding the tetpipe package
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def call(
    target: str,
    arrays: dict[str, np.ndarray],
    options: dict[str, Any],
    *,
    backend: str,
    isolate: bool = True,
    timeout: float | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run kernel `target` on `arrays` and `options`, isolated in a child by default.

    Parameters
    ----------
    target : str
        ``"module:function"``; the function takes ``(arrays, options)`` and
        returns ``(arrays, info)``.
    arrays : dict of str to ndarray
        Inputs (any dtype and shape).
    options : dict
        Picklable keyword options for the kernel.
    backend : str
        Name used in error messages.
    isolate : bool
        Run in a child process (crash-proof, killable); ``False`` runs in this process.
    timeout : float, optional
        Seconds before the child is killed (only with ``isolate=True``).

    Returns
    -------
    arrays : dict of str to ndarray
    info : dict
        The kernel's info plus ``seconds_backend`` (the kernel alone) and, when
        isolated, ``seconds_isolation`` (start-up, transfer and tear-down) and
        ``isolated``.

    Raises
    ------
    BackendTimeout
        The child ran past `timeout` and was killed.
    BackendError
        The child died from a signal or exited without a result; or the kernel
        raised (re-raised as the same :class:`~tetpipe.errors.TetpipeError`
        subclass when it was one).
    """
    if not isolate:
        # fTetWild and pip tetgen drop scratch files (``__tracked_surface.stl``,
        # ``tetgen-tmpfile_skipped.*``) into the working directory: give them a
        # temporary one (this changes the process's cwd for the call's duration)
        with tempfile.TemporaryDirectory(prefix=f"tetpipe-{backend}-") as tmp:
            here = os.getcwd()
            os.chdir(tmp)
            try:
                out, info = run_kernel(target, arrays, options)
            finally:
                os.chdir(here)
        info["isolated"] = False
        return out, info
    t0 = time.perf_counter()
    p2c_r, p2c_w = os.pipe()
    c2p_r, c2p_w = os.pipe()
    _grow_pipes(p2c_w, c2p_w)
    with tempfile.TemporaryDirectory(prefix=f"tetpipe-{backend}-") as tmp:
        log_path = Path(tmp) / "output.log"
        with open(log_path, "wb") as log:
            try:
                proc = subprocess.Popen(
                    [sys.executable, "-m", "tetpipe.backends._worker", str(p2c_r), str(c2p_w)],
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    pass_fds=(p2c_r, c2p_w),
                    start_new_session=True,  # Ctrl-C reaches us, and we kill the whole group
                    env=_env(),
                    close_fds=True,
                    cwd=tmp,  # the backends' scratch files land here and are removed with it
                )
            finally:
                os.close(p2c_r)
                os.close(c2p_w)
        cin = Connection(c2p_r, readable=True, writable=False)
        cout = Connection(p2c_w, readable=False, writable=True)
        try:
            head, out = _exchange(proc, cin, cout, target, arrays, options, timeout, backend, log_path, t0)
        except BaseException:
            _kill(proc)
            proc.wait()
            raise
        finally:
            cin.close()
            if not cout.closed:
                cout.close()
        try:
            proc.wait(timeout=_GRACE)
        except subprocess.TimeoutExpired:
            _kill(proc)
            proc.wait()
        text = _read_log(log_path)
    status, payload = head
    if status == "error":
        raise _rebuild_error(payload, text, backend)
    info = dict(payload)
    info["isolated"] = True
    total = time.perf_counter() - t0
    info["seconds_isolation"] = max(total - float(info.get("seconds_backend", 0.0)), 0.0)
    if text.strip():
        info.setdefault("output", text[-4000:])
    return out, info


def _exchange(
    proc: subprocess.Popen[bytes],
    cin: Connection,
    cout: Connection,
    target: str,
    arrays: dict[str, np.ndarray],
    options: dict[str, Any],
    timeout: float | None,
    backend: str,
    log_path: Path,
    t0: float,
) -> tuple[Any, dict[str, np.ndarray]]:
    try:
        _send_arrays(cout, (target, options), arrays)
    except (BrokenPipeError, ConnectionResetError):
        pass  # the child died before reading; its exit status tells why
    cout.close()
    deadline = None if timeout is None else t0 + float(timeout)
    while True:
        remaining = None if deadline is None else max(deadline - time.perf_counter(), 0.0)
        ready = wait([cin], timeout=remaining)
        if ready:
            break
        _kill(proc)
        proc.wait()
        raise BackendTimeout(
            f"{backend} did not finish within {float(timeout):g} s and was killed", _read_log(log_path), backend
        )
    try:
        return _recv_arrays(cin)
    except (EOFError, OSError, pickle.UnpicklingError):
        pass
    rc = proc.wait()
    text = _read_log(log_path)
    if rc < 0:
        name = _signal_name(rc)
        hint = ""
        if "terminate called" in text.lower() or name == "SIGABRT":
            hint = " (a native abort: typically invalid input such as intersecting facets or NaN coordinates)"
        raise BackendError(f"{backend} crashed: the worker process was killed by {name}{hint}", text, backend)
    raise BackendError(f"{backend} worker exited with status {rc} without returning a mesh", text, backend)


def _read_log(path: Path) -> str:
    try:
        return path.read_bytes().decode("utf-8", "replace")
    except OSError:
        return ""


def _rebuild_error(err: dict[str, Any], text: str, backend: str) -> Exception:
    exc = None
    if "pickled" in err:
        try:
            exc = pickle.loads(err["pickled"])
        except Exception:
            exc = None
    if isinstance(exc, BackendError):
        return type(exc)(err["message"].split("\n--- backend output ---")[0], err.get("output") or text, backend)
    if isinstance(exc, TetpipeError):
        return exc
    return BackendError(f"{backend} failed: {err['type']}: {err['message']}", text, backend)
