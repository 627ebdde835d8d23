"""The paper's four-model refinement sweep (Fig. 23), serial vs on a Dask cluster.

Twelve cases: c-magnet, turbocompressor, klein-bottle and pm-motor, each raw
and refined to about ``--target / 3`` and ``--target`` tets (TetGen
``-q1.414/10``), built, meshed and measured.  The same cases run one by one in
this process, then as one :func:`tetpipe.sweep` on a cluster: by default a
LocalCluster of one single-threaded worker process per core, or the scheduler
given by ``--scheduler``.  Prints the per-case table, both wall times, the
speed-up and the load average (the machine may be shared).

    python benchmarks/bench_sweep.py                    # 2-worker local cluster here
    python benchmarks/bench_sweep.py --target 100000    # smaller, about a minute
    python benchmarks/bench_sweep.py --repeat 3 --ceiling  # alternate 3 times; the machine's own 2-process scaling
    python benchmarks/bench_sweep.py --scheduler tcp://head:8786 --skip-serial

Not part of the default test run (it takes minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import time

MODELS = ("c-magnet", "turbocompressor", "klein-bottle", "pm-motor")
QUALITY = {"radius_edge": 1.414, "min_dihedral": 10.0}


def build_cases(target: int, levels: int) -> list[dict]:
    """Raw plus `levels - 1` refined levels per model, bounds calibrated on a V/20000 mesh (untimed)."""
    import tetpipe as tp
    from tetpipe.study import resolve_model

    cases = []
    for model in MODELS:
        _, plc = resolve_model(model)
        raw = tp.tetrahedralize(plc, **QUALITY)
        volume = raw.volume()
        probe = tp.tetrahedralize(plc, max_volume=volume / 20_000, **QUALITY)
        fill = probe.n_tets / 20_000  # tets per (volume / bound): > 1, the quality bound adds tets
        cases.append({"name": f"{model}-raw", "model": model, "mesh": dict(QUALITY), "_size": raw.n_tets})
        for k in range(1, levels):
            want = target * (3.0 ** (k - (levels - 1)))
            cases.append({"name": f"{model}-{int(want / 1000)}k", "model": model,
                          "mesh": {**QUALITY, "max_volume": fill * volume / want}, "_size": want})
    # biggest first: the last case to start is a small one, so the workers finish together
    cases.sort(key=lambda c: -c["_size"])
    for c in cases:
        del c["_size"]
    return cases


def _warm() -> None:
    import tetpipe.geometry  # noqa: F401
    import tetpipe.parallel  # noqa: F401
    import tetpipe.quality  # noqa: F401


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=int, default=300_000, help="tets at the finest level (default 300,000)")
    ap.add_argument("--levels", type=int, default=3, help="levels per model including the raw mesh (default 3)")
    ap.add_argument("--scheduler", help="Dask scheduler address; default a LocalCluster here")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="local workers (default: cores)")
    ap.add_argument("--skip-serial", action="store_true", help="only the cluster run")
    ap.add_argument("--ceiling", action="store_true",
                    help="first time the biggest case alone and two copies at once on the cluster")
    ap.add_argument("--repeat", type=int, default=1, help="alternate serial and cluster runs this many times")
    ap.add_argument("--json", help="write the numbers there")
    args = ap.parse_args()

    import warnings

    import tetpipe as tp
    from tetpipe import parallel

    warnings.simplefilter("ignore")  # the models' recommendation warnings, once per build
    steps = ("mesh", "quality")
    cases = build_cases(args.target, args.levels)
    print(f"{len(cases)} cases; {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} (1 min)", flush=True)

    t0 = time.perf_counter()
    if args.scheduler:
        from distributed import Client

        client = Client(args.scheduler)
    else:
        import dask
        from distributed import Client, LocalCluster

        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=50)
            client = Client(cluster)
    t_start = time.perf_counter() - t0
    # warm the workers' imports (a real sweep pays this once per worker, not per case)
    client.run(_warm)
    n_workers = len(client.scheduler_info()["workers"])

    ceiling = None
    if args.ceiling:
        # what the machine gives right now: the biggest case alone, then two copies at once
        big = cases[0]
        t0 = time.perf_counter()
        tp.sweep([big], steps=steps, client=client, progress=False)
        t_one = time.perf_counter() - t0
        t0 = time.perf_counter()
        tp.sweep([big, {**big, "name": big["name"] + "-copy"}], steps=steps, client=client, progress=False)
        t_two = time.perf_counter() - t0
        ceiling = 2 * t_one / t_two
        print(f"ceiling: {big['name']} alone {t_one:.1f} s, two copies at once {t_two:.1f} s -> "
              f"{ceiling:.2f}x is the most two workers can give now (load {os.getloadavg()[0]:.2f})", flush=True)

    # serial and cluster runs alternate, so a change in the machine's load hits both
    runs = []
    for rep in range(args.repeat):
        run: dict = {"load_start": os.getloadavg()[0]}
        if not args.skip_serial:
            t0 = time.perf_counter()
            serial_rows = [parallel.run_case(c, steps) for c in cases]
            run["serial_s"] = time.perf_counter() - t0
            run["load_after_serial"] = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = tp.sweep(cases, steps=steps, client=client, progress=None)
        run["dask_s"] = time.perf_counter() - t0
        run["load_after_dask"] = os.getloadavg()[0]
        run["case_seconds_dask"] = res.totals["case_seconds"]
        if not args.skip_serial:
            run["case_seconds_serial"] = sum(r["seconds_total"] for r in serial_rows)
            run["same_counts"] = [a["n_tets"] for a in serial_rows] == [b["n_tets"] for b in res.rows]
            run["speedup"] = run["serial_s"] / run["dask_s"]
        runs.append(run)
        print(f"run {rep + 1}: " + ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                                             for k, v in run.items()), flush=True)
    client.close()
    if not args.scheduler:
        cluster.close()

    print(res.to_markdown())
    print(f"\ncluster start: {t_start:.1f} s; {n_workers} workers; {os.cpu_count()} cores")
    if not args.skip_serial:
        import statistics

        sp = [r["speedup"] for r in runs]
        pooled = sum(r["serial_s"] for r in runs) / sum(r["dask_s"] for r in runs)
        print(f"speed-up per run: {', '.join(f'{x:.2f}x' for x in sp)}; median {statistics.median(sp):.2f}x; "
              f"pooled (total serial / total cluster) {pooled:.2f}x")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"runs": runs, "ceiling": ceiling, "cluster_start_s": t_start, "n_workers": n_workers,
                       "rows": res.rows, "failures": res.failures}, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
