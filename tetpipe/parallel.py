"""Sweeps of cases on Dask: build, mesh, measure and solve many variants at once.

A *case* is a model (a name in ``tp.geometry.MODELS``, a callable returning an
Assembly or a PLC, or an Assembly/PLC itself), its parameters, mesh options and
an optional FEM spec.  :func:`sweep` runs each case as **one** ``dask.distributed``
task that builds, meshes, measures and (optionally) solves on the worker and
sends back a small summary dict; meshes are written by the worker (``out=``) and
travel back only when asked (``return_meshes=True``).

Faults stay inside their case:

* an exception becomes a failure with reason ``"<ExceptionType>: <message>"``;
* a case past its ``timeout`` is killed and reported with reason ``"timeout"``.
  With a timeout the case body runs in a child process of the worker
  (``python -c ...`` with :mod:`subprocess`, started in its own session), so a
  hung native call or a Python loop can be killed without touching the worker;
  TetGen also receives the time left as its own ``timeout``;
* a case that takes its worker down (a native abort, ``os._exit``, the OOM killer)
  comes back as :class:`distributed.KilledWorker` -- or, with a timeout, as a
  child that died of a signal -- and is submitted once more (``retries``); if
  it dies again it is reported with reason ``"worker died"`` (``"crashed (SIGABRT)"``
  for a child).  A local cluster started here sets the scheduler's
  ``allowed-failures`` to 0 so that the retry count is the one asked for.

The other cases go on.  Dask is imported inside the functions that need it, so
``import tetpipe`` does not load it.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import logging
import os
import re
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._dask import n_workers, run_many, session
from .backends import _isolate
from .errors import OptionError

__all__ = ["Case", "SweepResult", "sweep", "run_case", "load_config", "main_sweep", "STEPS"]

log = logging.getLogger(__name__)

#: the steps a case can run, in order ("mesh" is needed by the other two)
STEPS = ("mesh", "quality", "fem")
#: mesh options accepted at the top level of a case dict (others go under ``mesh:``)
_TOP_MESH_KEYS = ("backend", "max_volume", "radius_edge", "min_dihedral")
_CASE_KEYS = {"model", "params", "mesh", "fem", "name", "timeout", *_TOP_MESH_KEYS}


# ============================================================================ cases
@dataclass
class Case:
    """One variant of a sweep.

    Parameters
    ----------
    model : str, callable, Assembly or PLC
        A name in ``tp.geometry.MODELS``, ``"package.module:function"``, a callable
        ``model(**params) -> Assembly | PLC``, or an Assembly or PLC.
    params : dict
        Keyword arguments of the model factory.
    mesh : dict
        Options of :func:`tetpipe.tetrahedralize`: ``backend`` (default "tetgen"),
        ``max_volume``, ``radius_edge``, ``min_dihedral``, ``timeout`` and any
        backend-specific ones.
    fem : dict, False or None
        ``{"dirichlet": {marker: value}, "permittivity": ..., "order": 1, "rtol": ...,
        "solver": ...}``.  None: the capacitor model gets the paper's
        ``{1: 3500, 2: 0}`` V with eps0 in F/cm, other models are not solved.
        False: never solved.
    name : str, optional
        Unique in the sweep; default ``"<model>-<index>"``.
    timeout : float, optional
        Seconds for the whole case (overrides the sweep's `timeout`).
    """

    model: Any
    params: dict[str, Any] = field(default_factory=dict)
    mesh: dict[str, Any] = field(default_factory=dict)
    fem: dict[str, Any] | bool | None = None
    name: str | None = None
    timeout: float | None = None

    @classmethod
    def coerce(cls, spec: Case | Mapping[str, Any], index: int = 0) -> Case:
        """A :class:`Case` from a Case or a dict (top-level mesh keys allowed); names default to ``model-index``."""
        if isinstance(spec, Case):
            case = Case(spec.model, dict(spec.params), dict(spec.mesh), spec.fem, spec.name, spec.timeout)
        elif isinstance(spec, Mapping):
            unknown = sorted(set(spec) - _CASE_KEYS)
            if unknown:
                raise OptionError(f"case {index}: unknown key(s) {', '.join(map(repr, unknown))}; "
                                  f"expected {', '.join(sorted(_CASE_KEYS))} (other mesh options go under 'mesh')")
            if "model" not in spec:
                raise OptionError(f"case {index}: no 'model' given")
            mesh = dict(spec.get("mesh") or {})
            for k in _TOP_MESH_KEYS:
                if k in spec:
                    mesh[k] = spec[k]
            case = Case(spec["model"], dict(spec.get("params") or {}), mesh, spec.get("fem"), spec.get("name"),
                        spec.get("timeout"))
        else:
            raise OptionError(f"case {index}: expected a dict or a Case, got {type(spec).__name__}")
        if case.name is None:
            case.name = f"{_model_label(case.model)}-{index}"
        if case.timeout is not None and not (float(case.timeout) > 0):
            raise OptionError(f"case {case.name!r}: `timeout` must be positive, got {case.timeout!r}")
        return case


def _model_label(model: Any) -> str:
    if isinstance(model, str):
        return model
    return str(getattr(model, "name", None) or getattr(model, "__name__", None) or type(model).__name__)


def _build(model: Any, params: Mapping[str, Any]) -> Any:
    """The PLC of a case's model (see :class:`Case`)."""
    from .poly import PLC

    if isinstance(model, str) and ":" in model:
        import importlib

        mod, _, attr = model.partition(":")
        model = getattr(importlib.import_module(mod), attr)
    if isinstance(model, str):
        from .geometry import MODELS

        if model not in MODELS:
            raise OptionError(f"unknown model {model!r}; known models: {', '.join(sorted(MODELS))}")
        model = MODELS[model]
    obj = model(**params) if callable(model) and not hasattr(model, "to_plc") else model
    if isinstance(obj, PLC):
        return obj
    to_plc = getattr(obj, "to_plc", None)
    if to_plc is None:
        raise OptionError(f"the model must give an Assembly or a PLC, got {type(obj).__name__}")
    return to_plc()


def _fem_spec(case: Case) -> dict[str, Any] | None:
    if case.fem is False:
        return None
    if case.fem is None or case.fem is True:
        if case.model != "capacitor":
            return None
        from .study import EPS0_F_PER_CM

        return {"dirichlet": {1: 3500.0, 2: 0.0}, "permittivity": EPS0_F_PER_CM}
    spec = dict(case.fem)
    if "dirichlet" not in spec:
        raise OptionError(f"case {case.name!r}: the fem spec needs 'dirichlet' ({{marker: value}})")
    return spec


def _check_steps(steps: Iterable[str]) -> tuple[str, ...]:
    steps = tuple(steps)
    bad = [s for s in steps if s not in STEPS]
    if bad:
        raise OptionError(f"unknown step(s) {', '.join(map(repr, bad))}; choose among {', '.join(STEPS)}")
    if steps and "mesh" not in steps:
        raise OptionError(f"the steps {steps} need 'mesh'")
    return steps


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", name).strip("_") or "case"


def _write_mesh(mesh: Any, out: str, name: str, fmt: str = ".vtu") -> str:
    """Write `mesh` as ``<out>/<name><fmt>``: atomically for local folders, through fsspec for URLs."""
    fname = _safe(name) + fmt
    if "://" in out and not out.startswith("file://"):
        import fsspec

        url = out.rstrip("/") + "/" + fname
        with tempfile.TemporaryDirectory(prefix="tetpipe-out-") as tmp:
            local = Path(tmp) / fname
            mesh.save(local)
            fs, fs_path = fsspec.core.url_to_fs(url)
            with contextlib.suppress(Exception):  # object stores have no folders
                fs.makedirs(fs_path.rsplit("/", 1)[0], exist_ok=True)
            fs.put_file(str(local), fs_path)
        return url
    folder = Path(out.removeprefix("file://"))
    folder.mkdir(parents=True, exist_ok=True)
    return str(mesh.save(folder / fname))  # formats.save_mesh writes a temporary file and renames it


def run_case(
    case: Case | Mapping[str, Any],
    steps: Sequence[str] = STEPS,
    out: str | os.PathLike[str] | None = None,
    return_mesh: bool = False,
    *,
    keep_quality: bool = False,
) -> dict[str, Any]:
    """Run one case in this process: build, mesh, measure, solve; the body of every sweep task.

    Parameters
    ----------
    case : Case or dict
    steps : sequence of {"mesh", "quality", "fem"}
    out : str or path, optional
        Folder or fsspec URL the mesh is written to (``<name>.vtu``).
    return_mesh : bool
        Put the TetMesh under ``"mesh"`` in the returned dict.
    keep_quality : bool
        Put the :class:`~tetpipe.quality.Quality` under ``"quality_object"``.

    Returns
    -------
    dict
        ``name, model, params, backend, max_volume, radius_edge, min_dihedral,
        n_points, n_tets, volume, seconds_build, seconds_mesh, seconds_backend,
        seconds_quality, seconds_fem, seconds_total, peak_memory_mb, switches,
        quality`` (the summary dict or None), ``energy, capacitance, iterations,
        mesh_path``.
    """
    from .backends import tetrahedralize

    case = Case.coerce(case)
    steps = _check_steps(steps)
    t_start = time.perf_counter()
    row: dict[str, Any] = {
        "name": case.name, "model": _model_label(case.model), "params": dict(case.params),
        "backend": case.mesh.get("backend", "tetgen"), "max_volume": case.mesh.get("max_volume"),
        "radius_edge": case.mesh.get("radius_edge"), "min_dihedral": case.mesh.get("min_dihedral"),
        "n_points": None, "n_tets": None, "volume": None,
        "seconds_build": None, "seconds_mesh": None, "seconds_backend": None, "seconds_quality": None,
        "seconds_fem": None, "seconds_total": None, "peak_memory_mb": None, "switches": None,
        "quality": None, "energy": None, "capacitance": None, "iterations": None, "mesh_path": None,
    }
    t0 = time.perf_counter()
    plc = _build(case.model, case.params)
    row["seconds_build"] = time.perf_counter() - t0
    extras: dict[str, Any] = {}
    if "mesh" in steps:
        opts = dict(case.mesh)
        backend = opts.pop("backend", "tetgen")
        deadline = _isolate.case_deadline()
        if deadline is not None:  # the backend gets the time left (TetGen is killed at it)
            left = deadline - time.monotonic()
            if left <= 0:
                raise _isolate.CaseTimeout("the case ran past its timeout before meshing")
            opts["timeout"] = min(float(opts.get("timeout") or left), left)
        t0 = time.perf_counter()
        mesh = tetrahedralize(plc, backend=backend, **opts)
        row["seconds_mesh"] = time.perf_counter() - t0
        row.update(n_points=mesh.n_points, n_tets=mesh.n_tets, volume=float(mesh.volume()),
                   seconds_backend=mesh.info.get("seconds_backend"), peak_memory_mb=mesh.info.get("peak_memory_mb"),
                   switches=mesh.info.get("switches"))
        if "quality" in steps:
            from . import quality

            t0 = time.perf_counter()
            # a kept Quality carries all six dihedral angles, like the serial study's raw/fine ones
            q = quality.measure(mesh, dihedrals=True) if keep_quality else quality.measure(mesh)
            row["quality"] = q.summary()
            row["seconds_quality"] = time.perf_counter() - t0
            if keep_quality:
                extras["quality_object"] = q
        spec = _fem_spec(case) if "fem" in steps else None
        if spec is not None:
            from . import fem

            spec = dict(spec)
            dirichlet = {int(k): v for k, v in dict(spec.pop("dirichlet")).items()}
            t0 = time.perf_counter()
            sol = fem.solve_laplace(mesh, dirichlet, **spec)
            row["seconds_fem"] = time.perf_counter() - t0
            row["energy"] = sol.energy()
            row["iterations"] = sol.info.get("iterations")
            numbers = [float(v) for v in dirichlet.values() if isinstance(v, (int, float))]
            if len(numbers) == len(dirichlet) and max(numbers) != min(numbers):
                row["capacitance"] = sol.capacitance()
        if out is not None:
            row["mesh_path"] = _write_mesh(mesh, os.fspath(out), case.name or "case")
        if return_mesh:
            extras["mesh"] = mesh
    row["seconds_total"] = time.perf_counter() - t_start
    row.update(extras)
    return row


# ============================================================================ results
def _flat(row: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if k == "params" and isinstance(v, Mapping):
            out.update({f"p_{pk}": pv for pk, pv in v.items()})
        elif k == "quality" and isinstance(v, Mapping):
            out.update({f"q_{qk}": qv for qk, qv in v.items() if qk not in ("n_points", "n_tets")})
        elif k == "quality":
            continue
        else:
            out[k] = v
    return out


@dataclass
class SweepResult:
    """What :func:`sweep` returns: one row per successful case, the failures and totals.

    Attributes
    ----------
    rows : list of dict
        Summaries of the cases that succeeded, in case order (see :func:`run_case`),
        plus ``attempts`` and ``worker_seconds`` (submission to result).
    failures : list of dict
        ``name, reason, attempts, detail``; reason is ``"timeout"``, ``"worker died"``,
        ``"crashed (SIGABRT)"`` or ``"<ExceptionType>: <message>"``.
    seconds : float
        Wall time of the sweep (client side, cluster start included).
    meshes : dict
        name -> TetMesh, only with ``return_meshes=True``.
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    n_workers: int | None = None
    meshes: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def n_ok(self) -> int:
        """Number of cases that succeeded."""
        return len(self.rows)

    @property
    def n_failed(self) -> int:
        """Number of cases that failed."""
        return len(self.failures)

    @property
    def totals(self) -> dict[str, Any]:
        """``cases, ok, failed, seconds`` (wall), ``case_seconds`` (sum of the cases' own seconds), ``n_workers``."""
        return {"cases": self.n_ok + self.n_failed, "ok": self.n_ok, "failed": self.n_failed,
                "seconds": self.seconds, "case_seconds": sum(r.get("seconds_total") or 0.0 for r in self.rows),
                "n_workers": self.n_workers}

    def table(self) -> list[dict[str, Any]]:
        """The rows flattened for a CSV: parameters as ``p_<name>``, the quality summary as ``q_<key>``."""
        return [_flat(r) for r in self.rows]

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`table` (and the failures, status ``failed``) as CSV, atomically; returns the path."""
        from ._io import atomic_write

        rows = [{"status": "ok", **r} for r in self.table()]
        rows += [{"status": "failed", "name": f["name"], "reason": f["reason"], "attempts": f["attempts"]}
                 for f in self.failures]
        cols: list[str] = []
        for r in rows:
            cols.extend(k for k in r if k not in cols)
        with atomic_write(path, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if v is None else v) for k, v in r.items()})
        return Path(path)

    def to_markdown(self) -> str:
        """The rows, the failures and the totals as Markdown."""
        lines = ["| case | points | tets | mesh s | quality s | fem s | min dih. | max dih. | AR<=5 | C or energy |",
                 "|---|" + "---:|" * 9]

        def num(v: Any, fmt: str) -> str:
            return "" if v is None else format(v, fmt)

        for r in self.rows:
            q = r.get("quality") or {}
            if r.get("capacitance") is not None:
                fe = f"C = {r['capacitance']:.6g}"
            elif r.get("energy") is not None:
                fe = f"W = {r['energy']:.6g}"
            else:
                fe = ""
            ar = "" if "frac_aspect_le_5" not in q else f"{100 * q['frac_aspect_le_5']:.2f}%"
            lines.append(
                f"| {r['name']} | {num(r.get('n_points'), ',')} | {num(r.get('n_tets'), ',')} | "
                f"{num(r.get('seconds_mesh'), '.2f')} | {num(r.get('seconds_quality'), '.2f')} | "
                f"{num(r.get('seconds_fem'), '.2f')} | {num(q.get('min_dihedral'), '.1f')} | "
                f"{num(q.get('max_dihedral'), '.1f')} | {ar} | {fe} |"
            )
        if self.failures:
            lines += ["", "| failed case | reason | attempts |", "|---|---|---:|"]
            lines += [f"| {f['name']} | {f['reason']} | {f['attempts']} |" for f in self.failures]
        t = self.totals
        workers = "" if t["n_workers"] is None else f" on {t['n_workers']} workers"
        lines.append(f"\n{t['ok']} of {t['cases']} cases ok, {t['failed']} failed; {t['seconds']:.1f} s wall{workers} "
                     f"({t['case_seconds']:.1f} s in the cases).")
        return "\n".join(lines)


def sweep(
    cases: Iterable[Case | Mapping[str, Any]],
    steps: Sequence[str] = STEPS,
    client: Any = None,
    timeout: float | None = None,
    retries: int = 1,
    out: str | os.PathLike[str] | None = None,
    return_meshes: bool = False,
    progress: bool | None = None,
) -> SweepResult:
    """Run every case as one Dask task: build, mesh, measure, optionally solve.

    Parameters
    ----------
    cases : iterable of Case or dict
        See :class:`Case`; dicts may give ``backend``, ``max_volume``,
        ``radius_edge``, ``min_dihedral`` at the top level.  Names must be unique.
    steps : sequence of {"mesh", "quality", "fem"}
        What each case does after building its model; "fem" solves only cases
        with a FEM spec (the capacitor has one by default).
    client : distributed.Client, str or None
        A Client, a scheduler address (``"tcp://host:8786"``), or None to start a
        LocalCluster on this machine (one single-threaded worker process per
        core, at most one per case), closed at the end.
    timeout : float, optional
        Seconds per case (a case's own ``timeout`` wins).  Cases with a timeout
        run in a child process of the worker, which is killed at the deadline.
    retries : int
        How many more times a case whose worker died is submitted (default 1).
        Exceptions and timeouts are not retried.  On a cluster of your own the
        scheduler first re-runs such a task ``distributed.scheduler.allowed-failures``
        times (default 3) by itself; set it to 0 for exact counts.
    out : str or path, optional
        Folder or fsspec URL (``s3://bucket/run``) each worker writes
        ``<name>.vtu`` to; local files are written atomically.
    return_meshes : bool
        Bring the meshes back (``SweepResult.meshes``); off by default.
    progress : bool, optional
        A tqdm bar on stderr; default: when stderr is a terminal.

    Returns
    -------
    SweepResult

    Notes
    -----
    The local cluster's workers are started with ``spawn``: a script calling
    ``sweep(client=None)`` needs the usual ``if __name__ == "__main__":`` guard.
    Functions given as models are pickled (cloudpickle) to the workers.

    Examples
    --------
    >>> import tetpipe as tp
    >>> cases = [{"model": "cube", "max_volume": v} for v in (0.1, 0.01)]
    >>> res = tp.sweep(cases, steps=("mesh", "quality"))  # doctest: +SKIP
    >>> [r["n_tets"] > 0 for r in res.rows]  # doctest: +SKIP
    [True, True]
    """
    t0 = time.perf_counter()
    steps = _check_steps(steps)
    if not isinstance(retries, int) or retries < 0:
        raise OptionError(f"`retries` must be a whole number >= 0, got {retries!r}")
    if timeout is not None and not (float(timeout) > 0):
        raise OptionError(f"`timeout` must be positive, got {timeout!r}")
    todo = [Case.coerce(c, i) for i, c in enumerate(cases)]
    names = [c.name for c in todo]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise OptionError(f"case names must be unique; repeated: {', '.join(map(str, dup))}")
    out_s = None if out is None else os.fspath(out)
    tasks = [(str(c.name), run_case, (c, steps, out_s, return_meshes),
              c.timeout if c.timeout is not None else timeout) for c in todo]
    result = SweepResult()
    if not tasks:
        return result
    with session(client, len(tasks)) as cl:
        result.n_workers = n_workers(cl)
        outcomes, failures = run_many(cl, tasks, retries=retries, progress=progress, desc="sweep")
    for o in outcomes:
        if o is None:
            continue
        row = dict(o["value"])
        mesh = row.pop("mesh", None)
        row["attempts"] = o["attempts"]
        row["worker_seconds"] = o["seconds"]
        result.rows.append(row)
        if mesh is not None:
            result.meshes[row["name"]] = mesh
    result.failures = [{k: v for k, v in f.items() if k != "exception"} for f in failures]
    result.seconds = time.perf_counter() - t0
    return result


# ============================================================================ YAML configs
def _grid(spec: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The cases of one grid block: the product of every list under model, params and mesh."""
    models = spec.get("model")
    models = models if isinstance(models, list) else [models]
    params = dict(spec.get("params") or {})
    mesh = dict(spec.get("mesh") or {})
    for k in _TOP_MESH_KEYS:
        if k in spec:
            mesh[k] = spec[k]
    axes = [("model", None, models)]
    axes += [("params", k, v if isinstance(v, list) else [v]) for k, v in params.items()]
    axes += [("mesh", k, v if isinstance(v, list) else [v]) for k, v in mesh.items()]
    out = []
    for combo in itertools.product(*[a[2] for a in axes]):
        case: dict[str, Any] = {"params": {}, "mesh": {}}
        label = []
        for (where, key, values), v in zip(axes, combo):
            if where == "model":
                case["model"] = v
            else:
                case[where][key] = v
                if len(values) > 1:
                    label.append(f"{key}={v}")
        for k in ("fem", "timeout"):
            if k in spec:
                case[k] = spec[k]
        prefix = spec.get("name", str(case["model"]))
        case["name"] = "-".join([prefix, *label])
        out.append(case)
    return out


def load_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a sweep config (YAML) into ``{"cases": [...], "steps", "timeout", "retries", "out", "csv", "client"}``.

    Schema::

        steps: [mesh, quality, fem]    # optional, default all three
        timeout: 600                   # seconds per case, optional
        retries: 1                     # resubmissions after a lost worker
        out: meshes/                   # folder or fsspec URL for <name>.vtu, optional
        csv: sweep.csv                 # where main_sweep writes the table, optional
        client: tcp://scheduler:8786   # optional; default a LocalCluster
        defaults:                      # merged under every case (params, mesh, fem)
          mesh: {backend: tetgen, radius_edge: 1.414}
        cases:                         # explicit cases ...
          - {name: cube-fine, model: cube, mesh: {max_volume: 0.01}}
        grid:                          # ... and/or grids: every combination of the lists
          - model: pm-motor
            params: {n_poles: [4, 6]}
            mesh: {max_volume: [5.0, 1.0]}

    A model is a name in ``tp.geometry.MODELS`` or ``package.module:function``.
    Grid cases are named ``<name or model>-<key>=<value>...`` over the varied keys.
    """
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise OptionError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise OptionError(f"{path}: expected a mapping with 'cases' and/or 'grid' at the top")
    known = {"steps", "timeout", "retries", "out", "csv", "client", "defaults", "cases", "grid"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise OptionError(f"{path}: unknown key(s) {', '.join(map(repr, unknown))}; expected {', '.join(sorted(known))}")
    cases = list(data.get("cases") or [])
    grids = data.get("grid") or []
    for g in grids if isinstance(grids, list) else [grids]:
        if not isinstance(g, dict) or "model" not in g:
            raise OptionError(f"{path}: every grid block needs a 'model'")
        cases += _grid(g)
    if not cases:
        raise OptionError(f"{path}: no cases (give 'cases' and/or 'grid')")
    defaults = dict(data.get("defaults") or {})
    merged = []
    for i, c in enumerate(cases):
        if not isinstance(c, dict):
            raise OptionError(f"{path}: case {i} is not a mapping")
        c = dict(c)
        for k in ("params", "mesh"):
            if k in defaults:
                c[k] = {**dict(defaults[k]), **dict(c.get(k) or {})}
        for k, v in defaults.items():
            if k not in ("params", "mesh"):
                c.setdefault(k, v)
        merged.append(c)
    return {"cases": merged, "steps": tuple(data.get("steps") or STEPS), "timeout": data.get("timeout"),
            "retries": int(data.get("retries", 1)), "out": data.get("out"), "csv": data.get("csv"),
            "client": data.get("client")}


def main_sweep(
    config_path: str | os.PathLike[str],
    *,
    client: Any = None,
    out: str | None = None,
    csv_path: str | os.PathLike[str] | None = None,
    progress: bool | None = None,
) -> SweepResult:
    """``tetpipe sweep CONFIG.yaml``: run the config's cases (see :func:`load_config`), write its CSV.

    `client`, `out` and `csv_path` override the config's ``client``, ``out`` and
    ``csv``; a relative ``out``/``csv`` in the file is taken from the config's folder.
    """
    cfg = load_config(config_path)
    base = Path(config_path).parent

    def here(p: Any) -> Any:
        if p is None or "://" in str(p) or Path(p).is_absolute():
            return p
        return str(base / p)

    res = sweep(cfg["cases"], steps=cfg["steps"], client=client if client is not None else cfg["client"],
                timeout=cfg["timeout"], retries=cfg["retries"], out=out if out is not None else here(cfg["out"]),
                progress=progress)
    dest = csv_path if csv_path is not None else here(cfg["csv"])
    if dest is not None:
        Path(dest).parent.mkdir(parents=True, exist_ok=True)
        res.to_csv(dest)
    return res


def add_cli(sub: Any, parents: Sequence[Any] = ()) -> Any:
    """Add the ``sweep`` subcommand to an argparse subparsers object (for ``tetpipe/cli.py``)."""
    s = sub.add_parser("sweep", parents=list(parents), help="run a YAML sweep of cases on Dask",
                       description="Run the cases of CONFIG.yaml (a list and/or grids of models, parameters and mesh "
                                   "options) on a Dask cluster; print the table, write the CSV. Exit status 1 if a case failed.")
    s.add_argument("config", metavar="CONFIG.yaml")
    s.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address, default a local cluster")
    s.add_argument("-o", "--out", metavar="DIR|URL", help="write each case's mesh there (<name>.vtu)")
    s.add_argument("--csv", metavar="OUT.csv", help="write the table there")
    s.set_defaults(func=_cmd_sweep)
    return s


def _cmd_sweep(args: Any, out: Any) -> int:
    res = main_sweep(args.config, client=args.scheduler, out=args.out, csv_path=args.csv,
                     progress=getattr(out, "progress", None))
    out.result(res.to_markdown())
    return 1 if res.failures else 0

