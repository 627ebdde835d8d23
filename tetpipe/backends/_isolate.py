"""The one process runner: crash isolation for in-process backends (pytetwild, tetgen-lib,
gmsh) and for the cases of a sweep (:func:`call_case`), with one way to end a child.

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

:func:`call_case` runs any picklable call ``fn(*args)`` (a sweep case, one Dask
task) in a child started the same way, killed past its timeout; its faults come
back as a small dict.

Failure injection for tests is owned by the tests: the environment variable
``TETPIPE_TEST_FAULT`` (``abort``, ``segfault``, ``sleep``, ``raise``) makes every
isolated kernel child fail that way before the backend's work (:func:`_fault`).

A subprocess rather than :mod:`multiprocessing` (spawn/forkserver) because those
re-import the caller's ``__main__`` script in the child, which breaks scripts
without an ``if __name__ == "__main__"`` guard.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import select
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BackendError, BackendTimeout, TetpipeError

__all__ = ["call", "run_kernel", "call_case", "kill_group", "case_deadline", "CaseTimeout", "CaseCrashed"]

#: seconds a child gets to exit after sending its result before it is killed
_GRACE = 10.0


def _resolve(target: str) -> Any:
    mod, _, fn = target.partition(":")
    return getattr(importlib.import_module(mod), fn)


#: environment variable naming a fault every isolated kernel child injects (tests only)
FAULT_ENV = "TETPIPE_TEST_FAULT"


def _fault() -> None:
    """Test-only failure injection in a kernel child, from ``$TETPIPE_TEST_FAULT``.

    ``"abort"`` (``os.abort()``, like a C++ ``terminate``), ``"segfault"``
    (SIGSEGV), ``"sleep"`` (hang for 10 minutes), ``"raise"`` (a Python exception
    inside the kernel).
    """
    fault = os.environ.get(FAULT_ENV)
    if not fault:
        return
    sys.stdout.write(f"tetpipe test hook: {fault}\n")
    sys.stdout.flush()
    if fault == "abort":
        os.abort()
    elif fault == "segfault":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif fault == "sleep":
        time.sleep(600)
    elif fault == "raise":
        raise RuntimeError("tetpipe test hook: exception inside the kernel")
    else:
        raise ValueError(f"unknown ${FAULT_ENV} {fault!r}")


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
        _fault()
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
def kill_group(proc: subprocess.Popen[bytes], grace: float | None = None) -> None:
    """End a child started in its own session, with its whole process group.

    With `grace`, SIGTERM first (the child's handler unwinds, so backends kill
    their own programs), then SIGKILL if it is still there after `grace` seconds
    (and wait up to 10 s for it); without, SIGKILL at once (the caller waits).
    """
    steps = ((signal.SIGTERM, grace), (signal.SIGKILL, 10.0)) if grace else ((signal.SIGKILL, None),)
    for sig, wait_s in steps:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        if wait_s is None:
            return
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=wait_s)
            return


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
            kill_group(proc)
            proc.wait()
            raise
        finally:
            cin.close()
            if not cout.closed:
                cout.close()
        try:
            proc.wait(timeout=_GRACE)
        except subprocess.TimeoutExpired:
            kill_group(proc)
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
        kill_group(proc)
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


# ----------------------------------------------------------------------------- sweep cases
#: seconds a case's child process gets to import tetpipe before its own timeout starts
_STARTUP_SECONDS = 120.0
#: seconds a case's child gets past its timeout to stop itself (and on SIGTERM) before SIGKILL
_CASE_GRACE = 5.0
#: deadline (time.monotonic()) of the case running in this process, set in a case child
_CASE_DEADLINE: float | None = None


class CaseTimeout(TetpipeError, TimeoutError):
    """A case ran past its timeout (becomes reason ``"timeout"``)."""


class CaseCrashed(TetpipeError, RuntimeError):
    """A case's child process died (signal or exit without a result): counted like a lost worker."""


def case_deadline() -> float | None:
    """Deadline (``time.monotonic()``) of the case running in this process, None outside a case child."""
    return _CASE_DEADLINE


def call_case(fn: Callable[..., Any], args: tuple[Any, ...], timeout: float | None) -> dict[str, Any]:
    """Body of every Dask task: ``fn(*args)`` with faults turned into a small dict.

    Returns ``{"ok": True, "value": ...}`` or ``{"ok": False, "reason", "detail",
    "lost", "exception"}``; ``lost`` marks failures that count like a lost worker.
    """
    try:
        value = fn(*args) if timeout is None else _isolated(fn, args, float(timeout))
        return {"ok": True, "value": value}
    except (CaseTimeout, BackendTimeout) as exc:
        return {"ok": False, "reason": "timeout", "detail": str(exc).splitlines()[0] if str(exc) else "",
                "lost": False, "exception": None}
    except CaseCrashed as exc:
        return {"ok": False, "reason": exc.args[0], "detail": exc.args[1] if len(exc.args) > 1 else "",
                "lost": True, "exception": None}
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [""])[0]
        detail = getattr(exc, "_tetpipe_traceback", None) or traceback.format_exc()
        try:
            import pickle

            pickle.loads(pickle.dumps(exc))
            keep: BaseException | None = exc
        except Exception:
            keep = None
        return {"ok": False, "reason": f"{type(exc).__name__}: {first}".rstrip(": "), "detail": detail,
                "lost": False, "exception": keep}


def _isolated(fn: Callable[..., Any], args: tuple[Any, ...], timeout: float) -> Any:
    """``fn(*args)`` in a child process killed after `timeout` seconds (counted once tetpipe is imported)."""
    import cloudpickle

    with tempfile.TemporaryDirectory(prefix="tetpipe-case-") as tmp:
        inp, outp, logp = Path(tmp, "in.pkl"), Path(tmp, "out.pkl"), Path(tmp, "log.txt")
        inp.write_bytes(cloudpickle.dumps((fn, args, timeout)))
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        r, w = os.pipe()
        try:
            with open(logp, "wb") as logf:
                proc = subprocess.Popen(
                    [sys.executable, "-c", "import sys, tetpipe.backends._isolate as r; sys.exit(r._case_child(sys.argv[1:]))",
                     str(inp), str(outp), str(w)],
                    stdin=subprocess.DEVNULL, stdout=logf, stderr=subprocess.STDOUT, pass_fds=(w,),
                    start_new_session=True, env=env,
                )
        finally:
            os.close(w)
        try:
            # the case's clock starts when the child is ready (imports done, case unpickled)
            ready, _, _ = select.select([r], [], [], _STARTUP_SECONDS)
            if ready:
                os.read(r, 1)  # b"r", or b"" when the child died first (handled below)
            try:
                # the child stops itself at `timeout` (SIGALRM, TetGen killed by its backend);
                # the grace covers that clean-up, then its process group is ended from here
                proc.wait(timeout=timeout + _CASE_GRACE if ready else 0.1)
            except subprocess.TimeoutExpired:
                kill_group(proc, grace=_CASE_GRACE)
                if not ready:
                    raise CaseTimeout(f"the case process did not start within {_STARTUP_SECONDS:g} s") from None
                raise CaseTimeout(f"killed after {timeout:g} s") from None
        finally:
            os.close(r)
            if proc.poll() is None:
                kill_group(proc, grace=_CASE_GRACE)
        said = logp.read_text(errors="replace")[-2000:]
        if proc.returncode != 0 or not outp.exists():
            code = proc.returncode
            if code is not None and code < 0:
                with contextlib.suppress(ValueError):
                    code_name = signal.Signals(-code).name
                    raise CaseCrashed(f"crashed ({code_name})", said)
                raise CaseCrashed(f"crashed (signal {-code})", said)
            raise CaseCrashed(f"crashed (exit status {code})", said)
        import pickle

        status, value, tb = pickle.loads(outp.read_bytes())
        if status == "ok":
            return value
        with contextlib.suppress(Exception):
            value._tetpipe_traceback = tb
        raise value


def _case_child(argv: Sequence[str]) -> int:
    """Entry point of a case's child process: run the pickled call, pickle the outcome."""
    global _CASE_DEADLINE
    import pickle

    import cloudpickle

    inp, outp, fd = argv[0], argv[1], int(argv[2])
    fn, args, timeout = pickle.loads(Path(inp).read_bytes())

    def on_alarm(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"stopped after {timeout:g} s")

    def on_term(signum: int, frame: Any) -> None:
        raise SystemExit(143)

    # an exception raised in the main thread unwinds the case: TetGen's backend kills
    # TetGen on any BaseException, so nothing is left running after the deadline
    signal.signal(signal.SIGALRM, on_alarm)
    signal.signal(signal.SIGTERM, on_term)
    _CASE_DEADLINE = time.monotonic() + timeout
    signal.setitimer(signal.ITIMER_REAL, timeout)
    os.write(fd, b"r")
    os.close(fd)
    try:
        payload = ("ok", fn(*args), "")
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the worker
        try:
            cloudpickle.dumps(exc)
            payload = ("error", exc, traceback.format_exc())
        except Exception:
            payload = ("error", TetpipeError(f"{type(exc).__name__}: {exc}"), traceback.format_exc())
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    tmp = outp + ".tmp"
    Path(tmp).write_bytes(cloudpickle.dumps(payload))
    os.replace(tmp, outp)
    return 0
