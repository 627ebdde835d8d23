"""P1 Laplace with dolfinx on an .xdmf tetpipe wrote: run by /usr/bin/python3 (Debian's python3-dolfinx).

    python3 _dolfinx_capacitor.py MESH.xdmf V1 V2 EPS [RTOL]
    mpirun -n 2 python3 _dolfinx_capacitor.py MESH.xdmf V1 V2 EPS [RTOL]

Reads Grid "mesh" and meshtags "facet_tags" (and "cell_tags"), puts V1 on facet
tag 1 and V2 on tag 2, solves -div(eps grad u) = 0 with CG + hypre BoomerAMG
(PETSc), and prints one JSON line on rank 0: capacitance 2 W / (V1 - V2)^2 with
W = 1/2 int eps |grad u|^2, the global counts and the number of ranks.
Written against dolfinx 0.5 (Debian bookworm).
"""

import json
import sys


def main() -> None:
    # imported here: pytest's doctest collection imports this file in .venv, where dolfinx is not
    import numpy as np
    import ufl
    from dolfinx import fem, io
    from dolfinx.fem.petsc import LinearProblem
    from mpi4py import MPI
    from petsc4py import PETSc

    path, v1, v2, eps = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    rtol = float(sys.argv[5]) if len(sys.argv) > 5 else 1e-12
    comm = MPI.COMM_WORLD
    with io.XDMFFile(comm, path, "r") as xdmf:
        mesh = xdmf.read_mesh(name="mesh")
        mesh.topology.create_connectivity(2, 3)
        facets = xdmf.read_meshtags(mesh, name="facet_tags")
        cells = xdmf.read_meshtags(mesh, name="cell_tags")
    V = fem.FunctionSpace(mesh, ("Lagrange", 1))
    bcs = [
        fem.dirichletbc(PETSc.ScalarType(v), fem.locate_dofs_topological(V, 2, facets.find(tag)), V)
        for tag, v in ((1, v1), (2, v2))
    ]
    u, w = ufl.TrialFunction(V), ufl.TestFunction(V)
    e = fem.Constant(mesh, PETSc.ScalarType(eps))
    a = e * ufl.inner(ufl.grad(u), ufl.grad(w)) * ufl.dx
    L = fem.Constant(mesh, PETSc.ScalarType(0.0)) * w * ufl.dx
    opts = {"ksp_type": "cg", "pc_type": "hypre", "pc_hypre_type": "boomeramg", "ksp_rtol": rtol, "ksp_atol": 0.0}
    problem = LinearProblem(a, L, bcs=bcs, petsc_options=opts)
    uh = problem.solve()
    energy = comm.allreduce(fem.assemble_scalar(fem.form(0.5 * e * ufl.inner(ufl.grad(uh), ufl.grad(uh)) * ufl.dx)), MPI.SUM)
    n_cells = comm.allreduce(mesh.topology.index_map(3).size_local, MPI.SUM)
    cell_tags = sorted(set().union(*comm.allgather(set(np.unique(cells.values).tolist()))))
    if comm.rank == 0:
        print(
            json.dumps(
                {
                    "capacitance": 2.0 * energy / (v1 - v2) ** 2,
                    "energy": energy,
                    "n_cells": n_cells,
                    "n_dofs": V.dofmap.index_map.size_global,
                    "cell_tag_values": cell_tags,
                    "iterations": problem.solver.getIterationNumber(),
                    "ranks": comm.size,
                }
            )
        )


if __name__ == "__main__":
    main()
