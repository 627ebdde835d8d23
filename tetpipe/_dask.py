"""Tasks on a Dask cluster: the session, the scheduling loop (one case per free worker thread,
retries for lost workers), and :class:`DaskExecutor`, the executor studies take.

Below :mod:`tetpipe.study` and :mod:`tetpipe.parallel` (both use it); it knows no study.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

from ._progress import progress_bar
from .backends import _isolate
from .errors import TetpipeError

__all__ = ["DaskExecutor", "session", "run_many", "n_workers"]

log = logging.getLogger("tetpipe.parallel")


@contextlib.contextmanager
def session(client: Any, n_tasks: int) -> Any:
    """A ``distributed.Client``: the one given, one connected to an address, or a new LocalCluster's."""
    import dask
    from distributed import Client

    if client is not None and not isinstance(client, str):
        yield client
        return
    if isinstance(client, str):
        c = Client(client)
        try:
            yield c
        finally:
            c.close()
        return
    from distributed import LocalCluster

    n = max(1, min(os.cpu_count() or 1, n_tasks))
    # allowed-failures 0: a worker death erres the task at once, and `retries` is ours
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _threads(client: Any) -> dict[str, int]:
    """Worker address -> threads, for the workers running now."""
    try:
        info = client.scheduler_info(n_workers=-1)["workers"]
    except TypeError:  # pragma: no cover - older distributed without `n_workers`
        info = client.scheduler_info()["workers"]
    return {a: int(w.get("nthreads", 1)) for a, w in info.items() if w.get("status", "running") == "running"}


def run_many(
    client: Any,
    tasks: Sequence[tuple[str, Callable[..., Any], tuple[Any, ...], float | None]],
    *,
    retries: int = 1,
    progress: bool | None = None,
    desc: str = "sweep",
) -> tuple[list[dict[str, Any] | None], list[dict[str, Any]]]:
    """Run ``(name, fn, args, timeout)`` tasks on `client`, one Dask task each.

    Returns (outcomes in task order: ``{"value", "attempts", "seconds"}`` or None
    for a failure, failures as dicts ``name, reason, attempts, detail, exception``).
    """
    import uuid

    from distributed import as_completed
    from distributed.client import FutureCancelledError

    try:
        from distributed import KilledWorker
    except ImportError:  # pragma: no cover - older distributed
        from distributed.scheduler import KilledWorker

    tag = uuid.uuid4().hex[:8]
    outcomes: list[dict[str, Any] | None] = [None] * len(tasks)
    failures: list[dict[str, Any]] = []
    meta: dict[str, tuple[int, int, float, str]] = {}
    busy: dict[str, int] = {}  # worker -> our cases in flight there
    bar = progress_bar(len(tasks), progress, desc, "case")

    # Each case goes to a worker with a free thread, named in the submission, and no
    # more are in flight than there are free threads: a worker holds only the cases it
    # runs, so a case that kills its worker takes no queued bystander with it, and the
    # cases start in the order given (put the biggest first).
    def free_worker() -> str | None:
        for addr, n in _threads(client).items():
            if busy.get(addr, 0) < n:
                return addr
        return None

    def submit(i: int, attempt: int, addr: str) -> Any:
        _, fn, args, timeout = tasks[i]
        key = f"tetpipe_case-{tag}-{i}-a{attempt}"
        fut = client.submit(_isolate.call_case, fn, args, timeout, key=key, pure=False, priority=len(tasks) - i,
                            workers=[addr], allow_other_workers=True)
        meta[fut.key] = (i, attempt, time.perf_counter(), addr)
        busy[addr] = busy.get(addr, 0) + 1
        return fut

    pending = collections.deque((i, 1) for i in range(len(tasks)))
    ac = as_completed()
    try:
        while pending or ac.count():
            while pending:
                addr = free_worker()
                if addr is None:
                    break
                ac.add(submit(*pending.popleft(), addr))
            if not ac.count():  # every worker is restarting: wait for one
                time.sleep(0.2)
                continue
            fut = next(ac)
            i, attempt, t_sub, addr = meta.pop(fut.key)
            busy[addr] -= 1
            name = tasks[i][0]
            try:
                res = fut.result()
            except KilledWorker as exc:
                res = {"ok": False, "reason": "worker died", "detail": str(exc), "lost": True, "exception": None}
            except FutureCancelledError as exc:
                res = {"ok": False, "reason": "cancelled", "detail": str(exc), "lost": True, "exception": None}
            except Exception as exc:  # e.g. the task's arguments did not unpickle on the worker
                res = {"ok": False, "reason": f"{type(exc).__name__}: {exc}", "detail": traceback.format_exc(),
                       "lost": False, "exception": exc}
            finally:
                fut.release()
            if res["ok"]:
                outcomes[i] = {"value": res["value"], "attempts": attempt, "seconds": time.perf_counter() - t_sub}
            elif res["lost"] and attempt <= retries:
                log.warning("case %s: %s (attempt %d); submitting it again", name, res["reason"], attempt)
                pending.appendleft((i, attempt + 1))
                continue
            else:
                failures.append({"name": name, "reason": res["reason"], "attempts": attempt,
                                 "detail": res.get("detail", ""), "exception": res.get("exception")})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(failed=len(failures))
    finally:
        if bar is not None:
            bar.close()
    order = {t[0]: k for k, t in enumerate(tasks)}
    failures.sort(key=lambda f: order[f["name"]])
    return outcomes, failures


def n_workers(client: Any) -> int | None:
    with contextlib.suppress(Exception):
        return len(client.scheduler_info()["workers"])
    return None


def raise_first(failures: list[dict[str, Any]], what: str) -> None:
    if not failures:
        return
    f = failures[0]
    if f.get("exception") is not None:
        raise f["exception"]
    raise TetpipeError(f"{what} {f['name']} failed after {f['attempts']} attempt(s): {f['reason']}")


class DaskExecutor:
    """Run a study's tasks on a Dask cluster, one task each (see :func:`tetpipe.study.refine_study`).

    Parameters
    ----------
    client : distributed.Client, str or None
        A Client, a scheduler address, or None for a LocalCluster made here
        (closed with the executor).
    n_tasks : int
        Sizes a LocalCluster (one worker per task, at most one per core).
    retries : int
        Attempts after a lost worker.

    Use as a context manager (the session stays open across :meth:`run` calls).
    """

    def __init__(self, client: Any = None, n_tasks: int = 1, retries: int = 1) -> None:
        self.client = client
        self.n_tasks = int(n_tasks)
        self.retries = int(retries)
        self._stack: contextlib.ExitStack | None = None
        self._client: Any = None

    def __enter__(self) -> DaskExecutor:
        self._stack = contextlib.ExitStack()
        self._client = self._stack.enter_context(session(self.client, self.n_tasks))
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._stack is not None:
            self._stack.close()
        self._stack = self._client = None

    def run(
        self, tasks: Sequence[tuple[str, Callable[..., Any], tuple[Any, ...]]], *, progress: bool | None = None,
        desc: str = "tasks", what: str = "task",
    ) -> list[Any]:
        """Values of ``fn(*args)`` for each ``(name, fn, args)``, in order; the first failure is raised."""
        if self._client is None:
            with self:
                return self.run(tasks, progress=progress, desc=desc, what=what)
        outcomes, failures = run_many(self._client, [(n, f, a, None) for n, f, a in tasks], retries=self.retries,
                                      progress=progress, desc=desc)
        raise_first(failures, what)
        return [o["value"] for o in outcomes if o is not None]
