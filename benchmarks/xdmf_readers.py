"""Which XDMF layouts meshio 5.3.5 and dolfinx 0.5 each read: the evidence behind tetpipe's layout.

Writes one small tagged mesh in four layouts (same ``.h5``), then tries
``meshio.read(x.xdmf)`` (in this process) and, in a ``/usr/bin/python3``
subprocess (Debian's ``python3-dolfinx``), ``XDMFFile.read_mesh(name="mesh")``
and ``read_meshtags(mesh, name=...)`` for ``cell_tags`` and ``facet_tags`` with
their default ``xpath="/Xdmf/Domain"``.  Prints one line per layout and reader.

* ``dolfinx``: tetpipe's default, three Grids under ``/Xdmf/Domain`` (as dolfinx writes);
* ``one-grid``: the single Grid ``mesh`` (tets, Attribute ``cell_tags``), meshio's shape;
* ``collection``: one ``GridType="Collection"`` Grid holding the three;
* ``information``: the single Grid ``mesh`` with the tag Grids inside an ``Information``
  element (meshio reads only an Information's text; dolfinx then needs
  ``xpath="/Xdmf/Domain/Grid/Information"``, tried when the default fails).

    python benchmarks/xdmf_readers.py
"""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import tetpipe as tp

DOLFINX = r"""
import json, sys
from mpi4py import MPI
from dolfinx import io
out = {}
with io.XDMFFile(MPI.COMM_WORLD, sys.argv[1], "r") as f:
    try:
        mesh = f.read_mesh(name="mesh")
        out["read_mesh"] = f"ok ({mesh.topology.index_map(3).size_global} tets)"
    except Exception as e:
        out["read_mesh"] = f"fails: {e}"
        mesh = None
    for name in ("cell_tags", "facet_tags"):
        if mesh is None:
            break
        try:
            if name == "facet_tags":
                mesh.topology.create_connectivity(2, 3)
            t = f.read_meshtags(mesh, name=name)
            out[name] = f"ok ({len(t.values)} entities, dim {t.dim})"
        except Exception as e:
            out[name] = f"fails: {e}"
            try:  # the same with the xpath of the 'information' layout
                t = f.read_meshtags(mesh, name=name, xpath="/Xdmf/Domain/Grid/Information")
                out[name] += f"; with xpath='/Xdmf/Domain/Grid/Information': ok ({len(t.values)} entities)"
            except Exception:
                pass
print(json.dumps(out))
"""


def layouts(xml: str) -> dict[str, str]:
    """The four layouts, from tetpipe's own XML (same datasets)."""
    head, rest = xml.split("<Domain>")
    body, tail = rest.split("</Domain>")
    grids = dict(re.findall(r'(<Grid Name="(\w+)".*?</Grid>)', body, flags=re.S)[i][::-1] for i in range(3))
    mesh = grids["mesh"]
    attr = re.search(r"<Attribute.*?</Attribute>", grids["cell_tags"], flags=re.S).group(0)
    one = mesh.replace("</Grid>", attr + "\n    </Grid>")
    coll = '<Grid Name="all" GridType="Collection" CollectionType="Spatial">' + body + "</Grid>"
    info = mesh.replace(
        "</Grid>", '<Information Name="tags">&lt;main/&gt;' + grids["cell_tags"] + grids["facet_tags"] + "</Information>\n    </Grid>"
    )
    wrap = lambda b: f"{head}<Domain>\n    {b}\n  </Domain>{tail}"  # noqa: E731
    return {"dolfinx": xml, "one-grid": wrap(one), "collection": wrap(coll), "information": wrap(info)}


def main() -> None:
    import meshio

    g = np.linspace(0, 1, 4)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    from scipy.spatial import Delaunay

    mesh = tp.TetMesh(pts, Delaunay(pts).simplices).oriented()
    faces, _ = mesh.boundary_faces()
    mesh = mesh.replace(faces=faces, face_markers=np.where(pts[faces].mean(1)[:, 2] < 1e-9, 1, 2).astype(np.int32))
    with tempfile.TemporaryDirectory() as d:
        base = Path(d) / "x.xdmf"
        mesh.save(base)
        xml = base.read_text()
        for name, text in layouts(xml).items():
            base.write_text(text)
            try:
                m = meshio.read(base)
                mio = f"ok ({sum(len(c.data) for c in m.cells if c.type == 'tetra')} tets)"
            except (Exception, SystemExit) as e:  # noqa: BLE001 - meshio even exits; the message is the result
                mio = f"fails: {type(e).__name__}: {e}"
            try:
                r = subprocess.run(["/usr/bin/python3", "-c", DOLFINX, str(base)], capture_output=True, text=True, timeout=300)
                dx = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {"error": r.stderr[-300:]}
            except (OSError, ValueError, IndexError) as e:
                dx = {"error": str(e)}
            print(json.dumps({"layout": name, "meshio.read": mio, "dolfinx": dx}))


if __name__ == "__main__":
    main()
