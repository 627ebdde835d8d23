"""tetpipe's Laplace solve beside NGSolve's on the same capacitor mesh: time, capacitance, memory.

The capacitor model (cm, eps0 in F/cm, 3500 V on marker 1, 0 V on marker 2) is
meshed once by TetGen near the target tet count (cached as .xdmf/.h5 in
``--cache``), handed to NGSolve through ``TetMesh.to_ngsolve()``, then solved in
one process, alternating tetpipe and NGSolve, ``--rounds`` times each:

* tetpipe: ``tp.fem.solve_laplace(mesh, {1: 3500, 2: 0}, permittivity=eps0,
  order=p, rtol=1e-8)`` (dof set-up, assembly with Dirichlet elimination, pyamg
  smoothed aggregation, CG);
* NGSolve: ``H1(order=p, dirichlet="marker1|marker2")``, ``BilinearForm``
  assembled with the preconditioner registered before it (as NGSolve's docs do),
  ``solvers.BVP(..., tol=1e-8)`` (CG).  P1: ``h1amg``.  P2: each preconditioner
  of ``--p2-pre`` (``local`` = Jacobi, ``bddc`` with an h1amg coarse grid,
  ``h1amg``), the best one is the reference.  NGSolve runs as installed (no
  ``TaskManager``: one thread, as tetpipe's sparse kernels).

Times are wall seconds of assembly + solve (medians over the rounds); the
conversion ``to_ngsolve`` is timed apart.  The capacitance is 2 W / V^2 with
W = 1/2 int eps |grad V|^2 from each solver's own solution.  Peak memory is
the process's resident high-water mark (``ru_maxrss``) after each phase, so
only its growth is meaningful, and only in the first round.

    python benchmarks/bench_ngsolve.py --tets 600000 --order 1 --rounds 3
    python benchmarks/bench_ngsolve.py --tets 600000 --order 2 --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import time
from pathlib import Path

import numpy as np

import tetpipe as tp
from tetpipe.formats import load_mesh

EPS0 = 8.8541878128e-14
VOLTS = 3500.0
TOL = 1e-8


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def capacitor_mesh(target: int, cache: Path) -> tp.TetMesh:
    path = cache / f"capacitor-{target}.xdmf"
    if path.exists():
        return load_mesh(path)
    from tetpipe.study import mesh_near

    plc = tp.geometry.MODELS["capacitor"]().to_plc()
    mesh = mesh_near(plc, target, radius_edge=1.414, tol=0.1)
    cache.mkdir(parents=True, exist_ok=True)
    mesh.save(path)
    return mesh


def run_tetpipe(mesh: tp.TetMesh, order: int) -> dict:
    t0 = time.perf_counter()
    sol = tp.fem.solve_laplace(mesh, {1: VOLTS, 2: 0.0}, permittivity=EPS0, order=order, rtol=TOL)
    dt = time.perf_counter() - t0
    return {
        "seconds": dt,
        "capacitance": sol.capacitance(),
        "iterations": sol.info["iterations"],
        "phases": {k: round(v, 3) for k, v in sol.info["seconds"].items()},
        "n_dofs": sol.info["n_dofs"],
    }


def run_ngsolve(m, order: int, pre: str) -> dict:
    import ngsolve as ngs

    t0 = time.perf_counter()
    flags = {}
    fes_flags = {}
    if pre == "bddc":
        flags = {"coarsetype": "h1amg"}
        fes_flags = {"wb_withedges": False}
    fes = ngs.H1(m, order=order, dirichlet="marker1|marker2", **fes_flags)
    u, v = fes.TnT()
    a = ngs.BilinearForm(EPS0 * ngs.grad(u) * ngs.grad(v) * ngs.dx)
    p = ngs.Preconditioner(a, pre, **flags)
    a.Assemble()
    f = ngs.LinearForm(fes).Assemble()
    gfu = ngs.GridFunction(fes)
    gfu.Set(m.BoundaryCF({"marker1": VOLTS, "marker2": 0.0}, default=0), ngs.BND)
    t_asm = time.perf_counter() - t0
    its = ngs.solvers.BVP(bf=a, lf=f, gf=gfu, pre=p, tol=TOL, maxsteps=5000, print=False)
    dt = time.perf_counter() - t0
    energy = 0.5 * ngs.Integrate(EPS0 * ngs.grad(gfu) * ngs.grad(gfu), m, order=2 * order)
    return {
        "seconds": dt,
        "assemble_and_setup": round(t_asm, 3),
        "capacitance": 2 * energy / VOLTS**2,
        "n_dofs": fes.ndof,
        "iterations": getattr(its, "iterations", None),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tets", type=int, default=600_000)
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--p2-pre", default="local,bddc,h1amg", help="NGSolve preconditioners tried for P2")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/tetpipe-bench-meshes"))
    ap.add_argument("--json", type=Path, default=None, help="append the result as one JSON line")
    args = ap.parse_args()

    t0 = time.perf_counter()
    mesh = capacitor_mesh(args.tets, args.cache)
    t_mesh = time.perf_counter() - t0
    print(f"mesh: {mesh} ({t_mesh:.1f} s incl. cache)", flush=True)
    rows: dict[str, list[dict]] = {}
    mem: dict[str, float] = {"after_mesh": rss_mb()}
    t0 = time.perf_counter()
    m = mesh.to_ngsolve()
    t_conv = time.perf_counter() - t0
    mem["after_to_ngsolve"] = rss_mb()
    pres = ["h1amg"] if args.order == 1 else args.p2_pre.split(",")
    for r in range(args.rounds):
        order = ["tetpipe"] + [f"ngsolve-{p}" for p in pres]
        if r % 2:  # alternate who goes first
            order = order[::-1]
        for name in order:
            res = run_tetpipe(mesh, args.order) if name == "tetpipe" else run_ngsolve(m, args.order, name.split("-", 1)[1])
            rows.setdefault(name, []).append(res)
            if r == 0:
                mem[f"after_{name}"] = rss_mb()
            print(f"round {r} {name}: {res['seconds']:.2f} s, C = {res['capacitance']:.9e} F, its {res['iterations']}",
                  flush=True)
    med = {k: statistics.median(x["seconds"] for x in v) for k, v in rows.items()}
    best_ng = min((k for k in med if k.startswith("ngsolve")), key=med.get)
    out = {
        "n_tets": mesh.n_tets,
        "n_points": mesh.n_points,
        "order": args.order,
        "rounds": args.rounds,
        "to_ngsolve_seconds": round(t_conv, 3),
        "median_seconds": {k: round(v, 3) for k, v in med.items()},
        "ratio_tetpipe_to_best_ngsolve": round(med["tetpipe"] / med[best_ng], 3),
        "best_ngsolve": best_ng,
        "capacitance": {k: v[0]["capacitance"] for k, v in rows.items()},
        "rel_diff_capacitance": {k: abs(v[0]["capacitance"] / rows["tetpipe"][0]["capacitance"] - 1) for k, v in rows.items()},
        "tetpipe_phases": rows["tetpipe"][0]["phases"],
        "iterations": {k: v[0]["iterations"] for k, v in rows.items()},
        "n_dofs": {k: v[0]["n_dofs"] for k, v in rows.items()},
        "peak_rss_mb": {k: round(v) for k, v in mem.items()},
        "env": {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS") if k in os.environ},
        "loadavg_end": os.getloadavg()[0],
    }
    print(json.dumps(out, indent=1))
    if args.json:
        with args.json.open("a") as fh:
            fh.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
