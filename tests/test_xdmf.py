"""XDMF + HDF5 in dolfinx's layout (tetpipe/io/xdmf.py): round trips, the layout itself, bad files."""

from __future__ import annotations

import re

import h5py
import numpy as np
import pytest

import tetpipe as tp
from tetpipe.errors import MeshError
from tetpipe.formats import load_mesh


def kuhn_box(cells: int = 4) -> tp.TetMesh:
    """[-1, 1]^3 in 6 tets per cell; region 1 (x < 0) and 2; markers 1 (z = -1), 2 (z = 1), 3 (other
    outer faces), 4 (the interface x = 0)."""
    g = np.linspace(-1, 1, cells + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    idx = np.arange((cells + 1) ** 3).reshape((cells + 1,) * 3)
    n = cells
    corner = np.stack(
        [idx[i : n + i, j : n + j, k : n + k].reshape(-1) for i in (0, 1) for j in (0, 1) for k in (0, 1)], 1
    )
    paths = [(4, 2, 1), (4, 1, 2), (2, 4, 1), (2, 1, 4), (1, 4, 2), (1, 2, 4)]
    tets = np.concatenate([corner[:, [0, p[0], p[0] + p[1], 7]] for p in paths])
    mesh = tp.TetMesh(pts, tets).oriented()
    regions = np.where(pts[mesh.tets].mean(1)[:, 0] < 0, 1, 2).astype(np.int32)
    mesh = mesh.replace(tet_regions=regions)
    faces, _ = mesh.boundary_faces(interfaces=True)
    c = pts[faces].mean(1)
    mk = np.where(np.isclose(c[:, 2], -1), 1, np.where(np.isclose(c[:, 2], 1), 2, 3))
    mk = np.where(np.isclose(pts[faces][:, :, 0], 0).all(1), 4, mk).astype(np.int32)
    return mesh.replace(faces=faces, face_markers=mk)


def same(a: tp.TetMesh, b: tp.TetMesh) -> None:
    for f in ("points", "tets", "tet_regions", "faces", "face_markers"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


def test_roundtrip_writes_xdmf_and_h5_and_keeps_everything(tmp_path):
    mesh = kuhn_box()
    before = {f: getattr(mesh, f).copy() for f in ("points", "tets", "tet_regions", "faces", "face_markers")}
    assert mesh.save(tmp_path / "m.xdmf") == tmp_path / "m.xdmf"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.h5", "m.xdmf"]  # no temporary files left
    back = load_mesh(tmp_path / "m.xdmf")
    same(back, mesh)
    assert set(back.markers.tolist()) == {1, 2, 3, 4} and back.regions.tolist() == [1, 2]
    for f, v in before.items():  # the input is not mutated
        assert np.array_equal(getattr(mesh, f), v)


def test_layout_is_what_dolfinx_reads(tmp_path):
    """Grid names, topology types and HDF5 datasets as dolfinx's XDMFFile writes and reads them."""
    mesh = kuhn_box(2)
    mesh.save(tmp_path / "d.xdmf")
    xml = (tmp_path / "d.xdmf").read_text()
    grids = re.findall(r'<Grid Name="(\w+)"', xml)
    assert grids == ["mesh", "cell_tags", "facet_tags"]
    assert xml.count('TopologyType="Tetrahedron"') == 2 and xml.count('TopologyType="Triangle"') == 1
    assert 'Attribute Name="cell_tags"' in xml and 'Attribute Name="facet_tags"' in xml
    with h5py.File(tmp_path / "d.h5", "r") as f:
        assert f["Mesh/mesh/geometry"].shape == (mesh.n_points, 3) and f["Mesh/mesh/geometry"].dtype == np.float64
        assert f["Mesh/mesh/topology"].shape == (mesh.n_tets, 4) and f["Mesh/mesh/topology"].dtype == np.int64
        assert f["MeshTags/cell_tags/Values"].dtype == np.int32
        assert np.array_equal(f["MeshTags/cell_tags/Values"][:, 0], mesh.tet_regions)
        assert np.array_equal(f["MeshTags/facet_tags/topology"][()], mesh.faces)
        assert np.array_equal(f["MeshTags/facet_tags/Values"][:, 0], mesh.face_markers)
        assert f["Mesh/mesh/topology"].chunks is None  # contiguous: MPI-IO reads slices of it
    # the tets are stored once: the cell_tags grid names the mesh's topology dataset
    assert xml.count("d.h5:/Mesh/mesh/topology") == 2


def test_meshio_layout_on_request_and_both_layouts_load(tmp_path):
    """meshio reads one Grid per file only (meshio issue 568), so dolfinx's three Grids are not for it;
    ``layout="meshio"`` writes meshio's own one-grid file, and load_mesh reads either."""
    import meshio

    mesh = kuhn_box(2)
    mesh.save(tmp_path / "io.xdmf", layout="meshio")
    m = meshio.read(tmp_path / "io.xdmf")
    assert m.cells_dict["tetra"].shape == mesh.tets.shape
    same(load_mesh(tmp_path / "io.xdmf"), mesh)
    mesh.save(tmp_path / "dx.xdmf")
    same(load_mesh(tmp_path / "dx.xdmf"), mesh)
    # and meshio takes what the dolfinx layout holds through tetpipe
    assert load_mesh(tmp_path / "dx.xdmf").to_meshio().cells_dict["triangle"].shape == mesh.faces.shape
    with pytest.raises(MeshError, match="layout"):
        mesh.save(tmp_path / "x.xdmf", layout="paraview")


def test_reads_tags_in_another_order(tmp_path):
    """Files from other tools (dolfinx itself) list tagged cells in any order, vertices in any order."""
    mesh = kuhn_box(2)
    path = mesh.save(tmp_path / "p.xdmf")
    rng = np.random.default_rng(1)
    perm = rng.permutation(mesh.n_tets)
    tets = np.roll(mesh.tets[perm], 1, axis=1)
    with h5py.File(tmp_path / "p.h5", "a") as f:
        f["MeshTags/cell_tags/topology"] = tets
        del f["MeshTags/cell_tags/Values"]
        f["MeshTags/cell_tags/Values"] = mesh.tet_regions[perm].reshape(-1, 1)
    xml = path.read_text()
    head, tail = xml.split('<Grid Name="cell_tags"')
    tail = tail.replace("p.h5:/Mesh/mesh/topology", "p.h5:/MeshTags/cell_tags/topology", 1)
    path.write_text(head + '<Grid Name="cell_tags"' + tail)
    back = load_mesh(path)
    assert np.array_equal(back.tet_regions, mesh.tet_regions)


def test_inline_xml_data_items(tmp_path):
    """dolfinx's ASCII encoding puts the arrays into the XML (Format="XML")."""
    mesh = kuhn_box(1)
    p = tmp_path / "a.xdmf"
    p.write_text(
        '<?xml version="1.0"?>\n<Xdmf Version="3.0"><Domain><Grid Name="mesh">'
        f'<Topology TopologyType="Tetrahedron" NumberOfElements="{mesh.n_tets}">'
        f'<DataItem Dimensions="{mesh.n_tets} 4" NumberType="Int" Format="XML">'
        + " ".join(map(str, mesh.tets.ravel()))
        + f'</DataItem></Topology><Geometry GeometryType="XYZ"><DataItem Dimensions="{mesh.n_points} 3" '
        'Format="XML" Precision="8">'
        + " ".join(repr(float(x)) for x in mesh.points.ravel())
        + "</DataItem></Geometry></Grid></Domain></Xdmf>"
    )
    back = load_mesh(p)
    assert np.array_equal(back.tets, mesh.tets) and np.array_equal(back.points, mesh.points)
    assert len(back.faces) == 0 and back.regions.tolist() == [0]


@pytest.fixture
def written(tmp_path):
    kuhn_box(2).save(tmp_path / "w.xdmf")
    return tmp_path / "w.xdmf"


def test_missing_h5_names_it(written):
    written.with_suffix(".h5").unlink()
    with pytest.raises(MeshError, match=r"w\.xdmf.*w\.h5 does not exist"):
        load_mesh(written)


def test_truncated_h5_names_it(written):
    h5 = written.with_suffix(".h5")
    data = h5.read_bytes()
    for keep in (len(data) // 2, 100):
        h5.write_bytes(data[:keep])
        with pytest.raises(MeshError, match=r"w\.h5.*(truncated|damaged)"):
            load_mesh(written)


def test_wrong_names_say_what_is_missing(written):
    xml = written.read_text()
    written.write_text(xml.replace("/Mesh/mesh/geometry", "/Mesh/mesh/coordinates"))
    with pytest.raises(MeshError, match=r"w\.h5: no dataset /Mesh/mesh/coordinates \(named by w\.xdmf, Grid 'mesh' Geometry\)"):
        load_mesh(written)
    written.write_text(xml.replace('Grid Name="mesh"', 'Grid Name="Grid"'))
    with pytest.raises(MeshError, match=r"w\.xdmf: no Grid named 'mesh'.*'Grid'"):
        load_mesh(written)
    written.write_text(xml.replace('TopologyType="Triangle"', 'TopologyType="Quadrilateral"'))
    with pytest.raises(MeshError, match=r"w\.xdmf: Grid 'facet_tags' has TopologyType 'Quadrilateral'"):
        load_mesh(written)
    n = re.search(r'Dimensions="(\d+) 3"', xml).group(1)
    written.write_text(xml.replace(f'Dimensions="{n} 3"', f'Dimensions="{int(n) + 1} 3"', 1))
    with pytest.raises(MeshError, match=r"w\.xdmf: Grid 'mesh' Geometry says Dimensions"):
        load_mesh(written)
    written.write_text(xml[: len(xml) // 2])
    with pytest.raises(MeshError, match=r"w\.xdmf: not an XML file"):
        load_mesh(written)


def test_tag_grids_under_other_names_are_named_not_dropped(written):
    """A tag Grid renamed (as another tool may write "boundaries") is a MeshError naming the Grid that
    holds the tags and the option that reads it; with the option the markers come back."""
    kept = load_mesh(written)
    xml = written.read_text()
    written.write_text(xml.replace('Grid Name="facet_tags"', 'Grid Name="boundaries"'))
    with pytest.raises(MeshError, match=r"w\.xdmf: no Grid named 'facet_tags'.*Grid 'boundaries' holds triangle "
                       r"tags; load_mesh\(path, facet_tags='boundaries'\)"):
        load_mesh(written)
    same(load_mesh(written, facet_tags="boundaries"), kept)
    written.write_text(xml.replace('Grid Name="cell_tags"', 'Grid Name="subdomains"'))
    with pytest.raises(MeshError, match=r"no Grid named 'cell_tags'.*Grid 'subdomains' holds tetrahedron tags"):
        load_mesh(written)
    same(load_mesh(written, cell_tags="subdomains"), kept)
    written.write_text(xml.replace('Grid Name="mesh"', 'Grid Name="volume"'))
    same(load_mesh(written, mesh="volume"), kept)
    with pytest.raises(MeshError, match=r"no Grid named 'none'.*Grid 'facet_tags' holds triangle tags"):
        load_mesh(written, mesh="volume", facet_tags="none")
    written.write_text(xml)
    with pytest.raises(MeshError, match=r"no Grid named 'volume'"):
        load_mesh(written, mesh="volume")
    # a file with only the mesh (no tags at all) is fine: no tags, not an error
    written.write_text(re.sub(r'<Grid Name="(cell|facet)_tags".*?</Grid>', "", xml, flags=re.S))
    only = load_mesh(written)
    assert np.array_equal(only.tets, kept.tets) and len(only.faces) == 0


def test_load_mesh_dispatches_on_suffix_before_importing_meshio(written, tmp_path):
    """.xdmf and TetGen files are read without importing meshio (1-3 s on a loaded machine)."""
    import subprocess
    import sys

    load_mesh(written).save(tmp_path / "t.node")
    code = (
        "import sys; from tetpipe.formats import load_mesh; "
        f"load_mesh({str(written)!r}); load_mesh({str(tmp_path / 't.node')!r}); "
        "print('meshio' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_missing_xdmf_is_a_mesh_error(tmp_path):
    with pytest.raises(MeshError, match="no such file"):
        load_mesh(tmp_path / "none.xdmf")
