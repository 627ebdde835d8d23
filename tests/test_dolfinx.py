"""The real dolfinx reads and solves what tetpipe writes (serial and ``mpirun -n 2``), and tetpipe reads dolfinx's files.

dolfinx runs as Debian's ``python3-dolfinx`` under ``/usr/bin/python3`` (not in .venv):
each test starts it as a subprocess on the files tetpipe wrote.  Where it is missing
(no apt, another OS) the tests skip, saying so.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_tetgen

import tetpipe as tp
from tetpipe.formats import load_mesh

HERE = Path(__file__).resolve().parent
SYSTEM_PYTHON = os.environ.get("TETPIPE_DOLFINX_PYTHON", "/usr/bin/python3")
EPS0 = 8.8541878128e-14  # F/cm: the capacitor is in cm
VOLTS = 3500.0


def _env() -> dict[str, str]:
    """The caller's environment without .venv's Python settings; OpenMPI allowed to run as root."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1")
    return env


@functools.lru_cache(maxsize=1)
def _dolfinx_missing() -> str | None:
    if not Path(SYSTEM_PYTHON).exists():
        return f"{SYSTEM_PYTHON} does not exist (dolfinx is taken from Debian's python3-dolfinx)"
    r = subprocess.run(
        [SYSTEM_PYTHON, "-c", "import dolfinx; print(dolfinx.__version__)"],
        capture_output=True, text=True, env=_env(), timeout=300,
    )
    if r.returncode != 0:
        return f"dolfinx is not importable by {SYSTEM_PYTHON} (apt-get install python3-dolfinx): {r.stderr.strip()[-200:]}"
    return None


@pytest.fixture(scope="module")
def dolfinx_python() -> str:
    why = _dolfinx_missing()
    if why:
        pytest.skip(why)
    return SYSTEM_PYTHON


def _run(cmd: list[str], cwd: Path) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=cwd, timeout=1200)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def capacitor(tmp_path_factory):
    """The capacitor mesh written as cap.xdmf + cap.h5, and tetpipe's own P1 capacitance on it."""
    plc = tp.geometry.MODELS["capacitor"]().to_plc()
    mesh = tp.tetrahedralize(plc, max_volume=2e-9, radius_edge=1.414)
    folder = tmp_path_factory.mktemp("dolfinx")
    mesh.save(folder / "cap.xdmf")
    sol = tp.fem.solve_laplace(mesh, {1: VOLTS, 2: 0.0}, permittivity=EPS0, rtol=1e-12)
    return folder / "cap.xdmf", mesh, sol.capacitance()


@requires_tetgen
def test_dolfinx_solves_the_capacitor_tetpipe_wrote(dolfinx_python, capacitor):
    path, mesh, c_tp = capacitor
    out = _run([dolfinx_python, str(HERE / "_dolfinx_capacitor.py"), path.name, str(VOLTS), "0", str(EPS0)], path.parent)
    assert out["n_cells"] == mesh.n_tets and out["n_dofs"] == mesh.n_points and out["ranks"] == 1
    assert out["cell_tag_values"] == mesh.regions.tolist()
    assert abs(out["capacitance"] / c_tp - 1) < 1e-6, (out, c_tp)


@requires_tetgen
def test_dolfinx_under_mpirun_partitions_and_solves_it(dolfinx_python, capacitor):
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        pytest.skip("mpirun is not installed (it comes with python3-dolfinx's OpenMPI)")
    path, mesh, c_tp = capacitor
    cmd = [mpirun, "-n", "2", dolfinx_python, str(HERE / "_dolfinx_capacitor.py"), path.name, str(VOLTS), "0", str(EPS0)]
    out = _run(cmd, path.parent)
    assert out["ranks"] == 2 and out["n_cells"] == mesh.n_tets and out["n_dofs"] == mesh.n_points
    assert abs(out["capacitance"] / c_tp - 1) < 1e-6, (out, c_tp)


DOLFINX_WRITES = """
import numpy as np, dolfinx
from dolfinx.io import XDMFFile
from mpi4py import MPI
m = dolfinx.mesh.create_box(MPI.COMM_WORLD, [[0, 0, 0], [2, 1, 1]], [4, 2, 2], dolfinx.mesh.CellType.tetrahedron)
m.topology.create_connectivity(2, 3)
f = dolfinx.mesh.locate_entities_boundary(m, 2, lambda x: np.isclose(x[0], 0) | np.isclose(x[0], 2))
mid = dolfinx.mesh.compute_midpoints(m, 2, f)
ft = dolfinx.mesh.meshtags(m, 2, f, np.where(mid[:, 0] < 1, 1, 2).astype(np.int32))
ft.name = "facet_tags"
c = np.arange(m.topology.index_map(3).size_local, dtype=np.int32)
cmid = dolfinx.mesh.compute_midpoints(m, 3, c)
ct = dolfinx.mesh.meshtags(m, 3, c, np.where(cmid[:, 0] < 1, 5, 6).astype(np.int32))
ct.name = "cell_tags"
with XDMFFile(m.comm, "dx.xdmf", "w") as x:
    x.write_mesh(m)
    x.write_meshtags(ct)
    x.write_meshtags(ft)
print("{}")
"""


def test_tetpipe_reads_what_dolfinx_writes(dolfinx_python, tmp_path):
    (tmp_path / "w.py").write_text(DOLFINX_WRITES)
    _run([dolfinx_python, "w.py"], tmp_path)
    mesh = load_mesh(tmp_path / "dx.xdmf")
    mesh.validate(check_faces=False)
    assert mesh.n_tets == 4 * 2 * 2 * 6 and mesh.volume() == pytest.approx(2.0)
    assert mesh.region_volumes() == pytest.approx({5: 1.0, 6: 1.0})
    assert mesh.marker_areas() == pytest.approx({1: 1.0, 2: 1.0})
    # the tags sit where dolfinx put them: region 5 left of x = 1, marker 1 at x = 0
    centroid_x = mesh.points[mesh.tets].mean(1)[:, 0]
    assert np.all((centroid_x < 1) == (mesh.tet_regions == 5))
    assert np.allclose(mesh.points[mesh.faces[mesh.face_markers == 1]][..., 0], 0.0)
