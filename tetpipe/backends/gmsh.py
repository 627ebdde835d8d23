"""``gmsh``: Gmsh's 3D Delaunay or HXT mesher, with the PLC handed over as discrete entities.

No CAD kernel is involved (no OCC round trip).  The PLC becomes a Gmsh model
directly:

1. Its facets are triangulated (:func:`tetpipe._triangulate.triangulate_plc`) and
   the triangle surface is split into *cells* exactly as TetGen sees them:
   shells of triangle sides (:func:`tetpipe._kernels.shells.surface_shells`)
   grouped by their generalized winding-number signature (a probe just off each
   shell); the all-zero signature is the outside.  A cell holding a hole point is
   a hole, one holding a region seed gets its attribute, other enclosed cells get
   attribute 0 -- TetGen's ``-A`` meaning.
2. Triangles with the same facet marker, the same cell on each side and the same
   plane, connected through shared edges, form one planar *group*.  With
   ``surface="remesh"`` (default) a group of one triangle whose edges are no
   longer than the mesh size asked for on it (any, when no size is asked for) is
   kept as it is: there is nothing to remesh in its plane (Gmsh would split it
   anyway, see :func:`_groups_to_remesh`), and on a curved scan every triangle is
   such a group (parametrizing each as a Gmsh surface took minutes on 30k
   triangles; kept, seconds).  The kept triangles of one marker,
   cells and shells form one discrete surface
   (``gmsh.model.addDiscreteEntity(2)``, nodes and triangles set directly); every
   other group is a discrete surface of its own.  When some group is remeshed,
   ``createTopology`` builds the discrete curves and points and ``createGeometry``
   gives the remeshed surfaces, and the curves between remeshed surfaces only,
   their exact planar parametrization, so Gmsh remeshes them to the requested
   size: new boundary nodes lie on the input facets' planes to round-off, and a
   curve along a kept surface keeps its input edges (the two conform).
   ``surface="triangle"`` remeshes every planar surface in tetpipe, with
   Shewchuk's Triangle (:mod:`tetpipe._surfmesh`), before Gmsh sees it: Gmsh then
   meshes only the volumes, needs no curves (no ``createTopology``), and the
   surface step takes ~1 s where Gmsh's own takes ~5 s (the motor at 2.5M tets).
   Triangle is free for research and non-commercial use only (its own licence),
   which is why it is not the default;
   ``surface="keep"`` keeps every input triangle as it is (no curves either).
3. Every meshed cell becomes one volume: a surface loop per shell, the cell's
   outer shell first (positive enclosed volume), its cavities after.  Hole
   cells and the outside get no volume.  A facet with the same cell on both
   sides is embedded in that cell's volume.  Physical groups name the regions
   (``"region <attribute>"``, dim 3) and facet markers (``"marker <m>"``, dim 2).
4. Gmsh meshes in 3D (``Mesh.Algorithm3D``: 1 Delaunay, 10 HXT) without
   touching the surface mesh; the tets of each volume get their cell's
   attribute, the triangles of each surface their facet marker.

Shared options: ``max_volume`` becomes the mesh size ``(6 sqrt(2) V)^(1/3)`` (the
edge of the regular tet of that volume), per-region volume bounds become
``Constant`` size fields on their volumes (combined with ``Min``).
``radius_edge``/``min_dihedral`` have no Gmsh counterpart and are ignored with a
warning.  Gmsh runs in a child process by default (:mod:`~tetpipe.backends._isolate`:
Gmsh can abort on bad input).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from .. import poly
from ..errors import BackendError, BackendUnavailable, OptionError
from ..mesh import Handover, TetMesh
from ..sizefield import SizeField, evaluate
from . import _isolate
from ._common import drop_unused, edge_length_for_volume, package_available, package_version

__all__ = ["tetrahedralize", "available", "version", "ALGORITHMS", "surface_cells"]

NAME = "gmsh"
#: Gmsh meshes intersecting facets silently wrong (an overlap counted twice): check them first
HANDLES_INTERSECTIONS = False

#: option value -> Gmsh's ``Mesh.Algorithm3D``
ALGORITHMS = {"delaunay": 1, "hxt": 10}

#: facets whose unit normals and offsets (/ bounding-box diagonal) agree to this many parts
#: share one discrete surface; far above round-off, far below any real surface's curvature
PLANE_RESOLUTION = 1e12

#: ways to make the surface mesh (the ``surface`` option)
SURFACES = ("remesh", "triangle", "mmg", "keep")
#: the surfaces tetpipe remeshes itself (:mod:`tetpipe._surfmesh`) before Gmsh meshes the volumes
OWN_SURFACES = ("triangle", "mmg")


def available() -> bool:
    """True when the gmsh package can be imported here."""
    return package_available("gmsh")


def version() -> str:
    """The gmsh package's version, as a display string."""
    return package_version("gmsh", "{name} {version}")


# ============================================================================ cells of the PLC
def surface_cells(plc: poly.PLC, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cells of the PLC's triangulated surface and what each one is.

    Parameters
    ----------
    plc : PLC
    tris : (t, 3) int64
        The triangulated facets.

    Returns
    -------
    side_shell : (t, 2) int64
        Shell of each triangle's front (normal side) and back side.
    shell_cell : (s,) int64
        Cell of each shell.
    shell_outer : (s,) bool
        The shell bounds its cell from outside (encloses it).
    cell_label : (c,) int64
        -1 outside, -2 hole, else the region attribute (0 when unseeded).
    cell_region : (c,) int64
        Row of the region list whose seed lies in the cell (the last one, as in TetGen), or -1.
    """
    from .._kernels.shells import shell_volumes, surface_shells, winding_signatures

    pts = plc.points
    side_shell, n_shells = surface_shells(pts, tris)
    a, b, c = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
    cr = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cr, axis=1)
    shell_outer = shell_volumes(pts, tris, side_shell, n_shells) > 0
    # one probe per shell, just off the centroid of its largest triangle side
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    sides = np.r_[side_shell[:, 0], side_shell[:, 1]]
    t = len(tris)
    order = np.lexsort((-np.r_[area2, area2], sides))
    first = order[np.r_[True, sides[order][1:] != sides[order][:-1]]]
    ti = first % t
    sign = np.where(first < t, 1.0, -1.0)  # front side: along the normal
    unit = cr[ti] / np.maximum(area2[ti], 1e-300)[:, None]
    eps = np.minimum(1e-6 * diag, 0.05 * np.sqrt(area2[ti]))
    probe = (a[ti] + b[ti] + c[ti]) / 3.0 + (sign * eps)[:, None] * unit
    shell_of_probe = sides[first]
    sig = winding_signatures(probe, pts, tris, side_shell, n_shells)
    uniq, inv = np.unique(sig, axis=0, return_inverse=True)
    shell_cell = np.zeros(n_shells, np.int64)
    shell_cell[shell_of_probe] = inv.reshape(-1)
    n_cells = len(uniq)
    label = np.zeros(n_cells, np.int64)
    label[~np.any(uniq != 0, axis=1)] = -1
    seeded = np.full(n_cells, -1, np.int64)

    def match(x: np.ndarray) -> np.ndarray:
        if len(x) == 0:
            return np.zeros(0, np.int64)
        sp = winding_signatures(x, pts, tris, side_shell, n_shells)
        eq = np.all(sp[:, None, :] == uniq[None, :, :], axis=2)
        return np.where(eq.any(axis=1), np.argmax(eq, axis=1), -1)

    for row, (cid, attr) in enumerate(zip(match(plc.regions[:, :3]), plc.regions[:, 3])):
        if cid >= 0 and label[cid] != -1:
            label[cid] = int(attr)
            seeded[cid] = row
    for cid in match(plc.holes):
        if cid >= 0 and label[cid] != -1:
            label[cid] = -2
    return side_shell, shell_cell, shell_outer, label, seeded


def _surface_groups(
    plc: poly.PLC, tris: np.ndarray, tri_facet: np.ndarray, side_shell: np.ndarray
) -> tuple[np.ndarray, int]:
    """Discrete surface of each triangle: same marker, shells and plane, connected by edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pts = plc.points
    t = len(tris)
    cr = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    nf = np.zeros((plc.n_facets, 3))
    np.add.at(nf, tri_facet, cr)
    nf /= np.maximum(np.linalg.norm(nf, axis=1, keepdims=True), 1e-300)
    cen = np.zeros((plc.n_facets, 3))
    cnt = np.bincount(tri_facet, minlength=plc.n_facets).astype(float)
    np.add.at(cen, tri_facet, pts[tris].mean(axis=1))
    cen /= np.maximum(cnt, 1)[:, None]
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    d = np.einsum("ij,ij->i", nf, cen) / diag
    # exactly coplanar facets only (to round-off): nearly coplanar ones grouped at a coarser
    # resolution (1e-7 before issue 19) were remeshed in one fitted plane, moving curved boundaries
    plane = np.rint(np.c_[nf, d] * PLANE_RESOLUTION).astype(np.int64)
    key = np.c_[plc.facet_markers[tri_facet], side_shell, plane[tri_facet]]
    _, kid = np.unique(key, axis=0, return_inverse=True)
    kid = kid.reshape(-1)
    # triangles sharing an edge with the same key are joined
    e = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(t), 3)
    order = np.lexsort((kid[owner], e[:, 1], e[:, 0]))
    es, ow = e[order], owner[order]
    same = np.all(es[1:] == es[:-1], axis=1) & (kid[ow[1:]] == kid[ow[:-1]])
    g = coo_matrix((np.ones(int(same.sum())), (ow[:-1][same], ow[1:][same])), shape=(t, t))
    n, comp = connected_components(g, directed=False)
    return comp.astype(np.int64), int(n)


def _group_sizes(
    size: float,
    cell_size: np.ndarray,
    surf_cells: np.ndarray,
    field: SizeField | None,
    tri_pts: np.ndarray,
    tri_surf: np.ndarray,
) -> np.ndarray:
    """The mesh size asked for on each group: the smallest of the global one, its cells' own and a
    varying field's at its triangles' corners and centroids; ``inf`` where nothing asks."""
    cand = np.where(surf_cells >= 0, cell_size[np.maximum(surf_cells, 0)], 0.0)
    cand = np.c_[np.full(len(cand), size), cand]
    cand[cand <= 0] = np.inf
    surf_size = cand.min(axis=1)
    if field is not None:
        t = len(tri_pts)
        at = evaluate(field, np.concatenate([tri_pts.reshape(-1, 3), tri_pts.mean(axis=1)]))
        per_tri = np.minimum(at[: 3 * t].reshape(-1, 3).min(axis=1), at[3 * t :])
        np.minimum.at(surf_size, tri_surf, per_tri)
    return surf_size


def _groups_to_remesh(points: np.ndarray, tris: np.ndarray, tri_surf: np.ndarray, surf_size: np.ndarray) -> np.ndarray:
    """``surface="remesh"``: the groups Gmsh remeshes; the others keep the input triangles.

    A group of one triangle whose edges are no longer than the size asked for on it
    (any edge when no size is asked for) has nothing to remesh in its plane.  Gmsh
    would still parametrize it as a surface of its own (the whole cost on a curved
    scan, where every triangle is such a group) and split it whatever the size
    (a discrete curve gets at least ``Mesh.MinimumCurvePoints`` = 3 nodes, and
    the 2D mesher adds inner ones: 432 triangles of a dome became 4238 at 1.01 and
    at 1.5 times their longest edge).  It is kept, with its edges; the groups of
    several triangles and the triangles too large for the size are remeshed.
    """
    n = len(surf_size)
    count = np.bincount(tri_surf, minlength=n)
    p = points[tris]
    longest = np.sqrt(np.max([((p[:, i] - p[:, (i + 1) % 3]) ** 2).sum(axis=1) for i in range(3)], axis=0))
    big = np.zeros(n)
    np.maximum.at(big, tri_surf, longest)
    return (count > 1) | (big > surf_size)


# ============================================================================ the kernel (child side)
def read_mesh(gmsh: Any, volumes: list[tuple[int, int]], surfaces: list[tuple[int, int]]) -> dict[str, np.ndarray]:
    """Gmsh's current mesh as arrays (0-based node ids, Gmsh may renumber its nodes).

    `volumes` and `surfaces` are ``(label, entity tag)`` pairs: the tets of each volume
    and the triangles of each surface are taken out with their entity's label.
    Returns ``points``, ``tets``, ``tet_label``, ``faces``, ``face_label``.
    """
    ntags, xyz, _ = gmsh.model.mesh.getNodes()
    ntags = np.asarray(ntags, np.int64)
    idx = np.full(int(ntags.max()) + 1 if len(ntags) else 1, -1, np.int64)
    idx[ntags] = np.arange(len(ntags))
    out = {"points": np.asarray(xyz, np.float64).reshape(-1, 3)}
    # Gmsh element types: 4 = 4-node tet, 2 = 3-node triangle
    for etype, k, name, pairs in ((4, 4, "tet", volumes), (2, 3, "face", surfaces)):
        elems, labels = [np.zeros((0, k), np.int64)], [np.zeros(0, np.int32)]
        for label, tag in pairs:
            _, en = gmsh.model.mesh.getElementsByType(etype, tag)
            e = idx[np.asarray(en, np.int64)].reshape(-1, k)
            elems.append(e)
            labels.append(np.full(len(e), label, np.int32))
        out[f"{name}s"] = np.concatenate(elems)
        out[f"{name}_label"] = np.concatenate(labels)
    return out


def _find_rows(tris: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Row of `tris` holding each query triangle (the same three nodes, any order)."""
    a, q = np.sort(tris, axis=1), np.sort(queries, axis=1)
    both = np.concatenate([a, q])
    _, inv = np.unique(both, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    row_of = np.full(int(inv.max()) + 1, -1, np.int64)
    row_of[inv[: len(a)]] = np.arange(len(a))
    return row_of[inv[len(a) :]]


def _kernel(arrays: dict[str, np.ndarray], options: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Build the discrete model, mesh it in 3D, return nodes, tets per volume and triangles per surface."""
    import resource

    import gmsh

    points = np.asarray(arrays["points"], np.float64)
    tris = np.asarray(arrays["tris"], np.int64)
    tri_surf = np.asarray(arrays["tri_surf"], np.int64)
    surf_cells = np.asarray(arrays["surf_cells"], np.int64)  # (S, 2) meshed-cell index or -1
    surf_marker = np.asarray(arrays["surf_marker"], np.int64)
    cell_loops = [np.asarray(arrays[f"loop_{i}"], np.int64) for i in range(int(options["n_loops"]))]
    loop_cell = np.asarray(arrays["loop_cell"], np.int64)
    cell_size = np.asarray(arrays["cell_size"], np.float64)  # <= 0: none
    cell_attr = np.asarray(arrays["cell_attr"], np.int64)
    n_surf = len(surf_marker)
    # surface="triangle": tetpipe makes the final surface; Gmsh meshes no curve and no surface
    own_surface = options["surface"] in OWN_SURFACES
    t_surf = 0.0
    if own_surface:
        from .._surfmesh import remesh_groups

        ts0 = time.perf_counter()
        points, tris, tri_surf = remesh_groups(
            points,
            tris,
            tri_surf,
            np.asarray(arrays["surf_size"], np.float64),
            min_angle=options["min_angle_2d"],
            mesher=options["surface"],
        )
        t_surf = time.perf_counter() - ts0
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False)
    t0 = time.perf_counter()
    try:
        gmsh.option.setNumber("General.Terminal", 1 if options["verbose"] else 0)
        model = f"tetpipe-{id(arrays)}"
        gmsh.model.add(model)
        gmsh.model.setCurrent(model)
        # a surface Gmsh does not remesh (tetpipe's own, or input triangles kept) needs no curves or
        # points, and its groups need not be planar: one entity per marker, cells and shells
        # (`surf_ent`, made by the caller; `rep`: the first group of each entity)
        ent_of = np.asarray(arrays["surf_ent"], np.int64)
        remesh = np.asarray(arrays["surf_remesh"], bool)  # none when tetpipe made the surface
        topology = bool(remesh.any())
        n_ent = int(ent_of.max()) + 1
        rep = np.zeros(n_ent, np.int64)
        rep[ent_of[::-1]] = np.arange(n_surf)[::-1]
        tri_ent = ent_of[tri_surf]
        order = np.argsort(tri_ent, kind="stable")
        starts = np.searchsorted(tri_ent[order], np.arange(n_ent + 1))
        for s in range(n_ent):
            gmsh.model.addDiscreteEntity(2, s + 1)
        used = np.unique(tris)
        gmsh.model.mesh.addNodes(2, 1, used + 1, points[used].ravel())
        for s in range(n_ent):
            ts = tris[order[starts[s] : starts[s + 1]]]
            gmsh.model.mesh.addElementsByType(s + 1, 2, [], (ts + 1).ravel())
        tt = time.perf_counter()
        if topology:
            gmsh.model.mesh.createTopology()
        t_topo = time.perf_counter() - tt
        # createTopology may split a surface (pieces joined only at a vertex): map every
        # surface entity back to a group of its entity through one of its triangles
        ent_group: dict[int, int] = {}
        if not topology:
            ent_group = {e + 1: int(rep[e]) for e in range(n_ent)}
        else:
            tags, firsts = [], []
            for _, tag in gmsh.model.getEntities(2):
                _, enodes = gmsh.model.mesh.getElementsByType(2, tag)
                if len(enodes):
                    tags.append(tag)
                    firsts.append(np.asarray(enodes[:3], np.int64) - 1)
            if tags:
                ent_group = dict(zip(tags, tri_surf[_find_rows(tris, np.array(firsts))].tolist()))
            # the exact planar parametrization of the surfaces to remesh, and of the curves between
            # them only: a curve that bounds a kept surface keeps its input edges (the two conform)
            if remesh.all():
                gmsh.model.mesh.createGeometry()
            else:
                faces = [tag for tag, g in ent_group.items() if remesh[g]]
                curves: dict[int, bool] = {}
                for tag, g in ent_group.items():
                    for _, c in gmsh.model.getBoundary([(2, tag)], combined=False, oriented=False):
                        curves[abs(c)] = curves.get(abs(c), True) and bool(remesh[g])
                gmsh.model.mesh.createGeometry([(1, c) for c, r in curves.items() if r] + [(2, f) for f in faces])
        group_ents: dict[int, list[int]] = {}
        if not topology:  # every group of an entity: the loops and markers list groups
            group_ents = {g: [int(ent_of[g]) + 1] for g in range(n_surf)}
        else:
            for tag, g in ent_group.items():
                group_ents.setdefault(g, []).append(tag)
        n_cells = len(cell_attr)
        vols: list[int] = []
        for c in range(n_cells):
            loops = []
            for li in np.flatnonzero(loop_cell == c):
                ents = list(dict.fromkeys(e for g in cell_loops[li].tolist() for e in group_ents.get(g, [])))
                loops.append(gmsh.model.geo.addSurfaceLoop(ents))
            vols.append(gmsh.model.geo.addVolume(loops))
        gmsh.model.geo.synchronize()
        # facets inside one cell (the same cell on both sides): embedded
        embedded: dict[int, list[int]] = {}
        for g in np.flatnonzero(surf_cells[:, 0] == surf_cells[:, 1]).tolist():
            c = int(surf_cells[g, 0])
            if c >= 0:
                embedded.setdefault(c, []).extend(group_ents.get(g, []))
        for c, ents in embedded.items():
            if ents:
                gmsh.model.mesh.embed(2, list(dict.fromkeys(ents)), 3, vols[c])
        # physical groups: regions (dim 3) and facet markers (dim 2)
        for k, a in enumerate(np.unique(cell_attr).tolist()):
            tag = gmsh.model.addPhysicalGroup(3, [vols[c] for c in np.flatnonzero(cell_attr == a)], k + 1)
            gmsh.model.setPhysicalName(3, tag, f"region {a}")
        for k, m in enumerate(np.unique(surf_marker).tolist()):
            ents = list(
                dict.fromkeys(e for g in np.flatnonzero(surf_marker == m).tolist() for e in group_ents.get(g, []))
            )
            if ents:
                tag = gmsh.model.addPhysicalGroup(2, ents, k + 1)
                gmsh.model.setPhysicalName(2, tag, f"marker {m}")
        gmsh.option.setNumber("Mesh.Algorithm3D", int(options["algorithm3d"]))
        gmsh.option.setNumber("General.NumThreads", int(options["num_threads"]))
        gmsh.option.setNumber("Mesh.MaxNumThreads3D", int(options["num_threads"]))
        gmsh.option.setNumber("Mesh.Optimize", 1 if options["optimize"] else 0)
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1 if options["optimize_netgen"] else 0)
        gmsh.option.setNumber("Mesh.SaveAll", 0)
        if options["size"] > 0:
            gmsh.option.setNumber("Mesh.MeshSizeMax", float(options["size"]))
        fields = []
        for c in np.flatnonzero(cell_size > 0).tolist():
            f = gmsh.model.mesh.field.add("Constant")
            gmsh.model.mesh.field.setNumbers(f, "VolumesList", [vols[c]])
            gmsh.model.mesh.field.setNumber(f, "VIn", float(cell_size[c]))
            gmsh.model.mesh.field.setNumber(f, "VOut", 1e22)
            gmsh.model.mesh.field.setNumber(f, "IncludeBoundary", 1)
            fields.append(f)
        view = None
        if "bg_points" in arrays:  # a size field: a post-processing view of scalar tets ("SS")
            bp, bt = np.asarray(arrays["bg_points"], np.float64), np.asarray(arrays["bg_tets"], np.int64)
            data = np.concatenate([bp[bt].transpose(0, 2, 1).reshape(-1, 12), np.asarray(arrays["bg_values"])[bt]], 1)
            view = gmsh.view.add("tetpipe size")
            gmsh.view.addListData(view, "SS", len(bt), data.ravel().tolist())
            f = gmsh.model.mesh.field.add("PostView")
            gmsh.model.mesh.field.setNumber(f, "ViewTag", view)
            fields.append(f)
            # the field, not sizes spread from the boundary, governs the volume
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        if fields:
            fmin = gmsh.model.mesh.field.add("Min")
            gmsh.model.mesh.field.setNumbers(fmin, "FieldsList", fields)
            gmsh.model.mesh.field.setAsBackgroundMesh(fmin)
        for name, value in options["gmsh_options"].items():
            if isinstance(value, str):
                gmsh.option.setString(name, value)
            else:
                gmsh.option.setNumber(name, float(value))
        t_model = time.perf_counter() - t0
        t1 = time.perf_counter()
        gmsh.model.mesh.generate(3)
        t_gen = time.perf_counter() - t1
        t2 = time.perf_counter()
        mesh_out = read_mesh(gmsh, list(enumerate(vols)), [(g, tag) for tag, g in ent_group.items()])
        gmsh.model.remove()
        if view is not None:
            gmsh.view.remove(view)
    finally:
        if own:
            gmsh.finalize()
    out = {
        "points": mesh_out["points"],
        "tets": mesh_out["tets"],
        "tet_cell": mesh_out["tet_label"],
        "faces": mesh_out["faces"],
        "face_surf": mesh_out["face_label"],
    }
    info = {
        "seconds_backend": t_gen,
        "seconds_model": t_model,
        "seconds_extract": time.perf_counter() - t2,
        "seconds_surface": t_surf,
        "seconds_topology": t_topo,
        "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "n_surfaces": n_surf,
        "n_surface_entities": n_ent,
        "n_surfaces_remeshed": int(remesh.sum()),
        "n_volumes": len(vols),
    }
    return out, info


# ============================================================================ the backend
def tetrahedralize(
    plc: poly.PLC,
    *,
    max_volume: float | None = None,
    radius_edge: float | None = None,
    min_dihedral: float | None = None,
    timeout: float | None = None,
    isolate: bool = True,
    algorithm: str = "hxt",
    num_threads: int = 0,
    mesh_size: float | None = None,
    surface: str = "remesh",
    min_angle_2d: float = 33.0,
    optimize: bool = True,
    optimize_netgen: bool = False,
    gmsh_options: dict[str, float | str] | None = None,
    verbose: bool = False,
    size_field: SizeField | None = None,
    **unknown: Any,
) -> TetMesh:
    """Mesh `plc` with Gmsh (HXT or Delaunay) from discrete entities.

    Parameters
    ----------
    plc : PLC
    max_volume : float, optional
        Mapped to the mesh size ``(6 sqrt(2) max_volume)^(1/3)`` (``Mesh.MeshSizeMax``).
        Per-region bounds (the PLC's region list) become size fields on their volumes.
    radius_edge, min_dihedral : float, optional
        No Gmsh counterpart: ignored with a warning.
    timeout : float, optional
        Seconds before the worker is killed (needs ``isolate=True``).
    isolate : bool
        Run Gmsh in a child process (default); ``False`` runs it in this process.
    algorithm : {"hxt", "delaunay"}
        Gmsh's 3D algorithm (``Mesh.Algorithm3D`` 10 or 1).
    num_threads : int
        Threads (``General.NumThreads``, ``Mesh.MaxNumThreads3D``); 0: Gmsh's default.
    mesh_size : float, optional
        Explicit mesh size, instead of the one derived from `max_volume`.
    surface : {"remesh", "triangle", "mmg", "keep"}
        ``"remesh"``: Gmsh remeshes the facets to the mesh size (its Frontal-Delaunay,
        new nodes on the facet planes); a triangle alone in its plane and no longer
        than the size (any, without a size: a curved scan's) is kept as it is.
        ``"triangle"``: tetpipe remeshes them itself, plane by plane, with Shewchuk's
        Triangle (:mod:`tetpipe._surfmesh`; needs a size), and Gmsh only meshes the
        volumes: much faster than Gmsh's surface step.  ``"mmg"``: the same with
        MMG2D (``mmgpy``; LGPL/MIT, commercially usable; slower than Triangle:
        ``docs/notes/issue-22-mmgsurf.md``).  ``"keep"``: the input triangles as
        they are (only sensible for a surface already fine).
    min_angle_2d : float
        ``surface="triangle"``: the smallest angle of the surface triangles (Triangle's ``-q``).
    optimize, optimize_netgen : bool
        Gmsh's tet optimizer (``Mesh.Optimize``) and the Netgen one (``Mesh.OptimizeNetgen``).
    gmsh_options : dict, optional
        Further raw Gmsh options (``{"Mesh.OptimizeThreshold": 0.4}``), set last.
    verbose : bool
        Let Gmsh print its log (to the worker's log, ``info["output"]``).
    size_field : SizeField, optional
        From ``tp.tetrahedralize(size=...)``.  A constant caps the mesh size
        (``Mesh.MeshSizeMax``, with `max_volume`'s: the smaller); a varying
        field becomes a ``PostView`` field on a view of its background tets,
        combined by ``Min`` with the region fields, and
        ``Mesh.MeshSizeExtendFromBoundary`` is set to 0 so that the field
        governs the volume (``gmsh_options`` may set it back).  With
        ``surface="triangle"`` each planar group is meshed at the smallest
        size the field asks for at its triangles' corners and centroids
        (Triangle takes one size per group).

    Returns
    -------
    TetMesh
        Regions and markers with TetGen's meaning; ``info``: backend, version,
        options, ``mesh_size``, ``seconds_backend`` (Gmsh's ``generate`` alone),
        ``seconds_model``, ``seconds_prepare``, ``peak_memory_mb`` (the Gmsh
        process), ``n_surfaces`` (planar groups), ``n_surfaces_remeshed`` (those Gmsh
        remeshed), ``n_surface_entities``, ``n_volumes``.
    """
    if unknown:
        raise OptionError(f"unknown option(s) for the gmsh backend: {', '.join(sorted(unknown))}")
    if not available():
        raise BackendUnavailable("gmsh is not installed: pip install gmsh", backend=NAME)
    if timeout is not None and not isolate:
        raise OptionError("`timeout` needs isolate=True (an in-process native call cannot be interrupted)")
    if algorithm not in ALGORITHMS:
        raise OptionError(f"`algorithm` must be one of {', '.join(map(repr, ALGORITHMS))}, got {algorithm!r}")
    if surface not in SURFACES:
        raise OptionError(f"`surface` must be one of {', '.join(map(repr, SURFACES))}, got {surface!r}")
    if surface == "triangle" and not package_available("triangle"):
        raise BackendUnavailable("surface='triangle' needs Shewchuk's Triangle: pip install triangle", backend=NAME)
    if surface == "mmg" and not package_available("mmgpy"):
        raise BackendUnavailable("surface='mmg' needs MMG's Python bindings: pip install mmgpy", backend=NAME)
    if not 0.0 < float(min_angle_2d) <= 34.0:
        raise OptionError(f"`min_angle_2d` must be in (0, 34] degrees (Triangle's -q), got {min_angle_2d!r}")
    if int(num_threads) < 0:
        raise OptionError(f"`num_threads` must be >= 0, got {num_threads!r}")
    if mesh_size is not None and not float(mesh_size) > 0:
        raise OptionError(f"`mesh_size` must be positive, got {mesh_size!r}")
    ignored = [n for n, v in (("radius_edge", radius_edge), ("min_dihedral", min_dihedral)) if v is not None]
    if ignored:
        warnings.warn(
            f"gmsh has no {' / '.join(ignored)} bound (its optimizer works on the gamma quality); ignored",
            stacklevel=3,
        )
    from .._triangulate import triangulate_plc
    from .tetgen import default_timeout

    t0 = time.perf_counter()
    tris, tri_facet = triangulate_plc(plc)
    if len(tris) < 4:
        raise BackendError(f"the PLC's facets give only {len(tris)} triangles; a closed surface needs 4", "", NAME)
    side_shell, shell_cell, shell_outer, cell_label, seeded = surface_cells(plc, tris)
    meshed = np.flatnonzero(cell_label >= 0)
    if len(meshed) == 0:
        raise BackendError(
            "no cell of the PLC is enclosed and not a hole (an open surface, or holes covering every cell?)", "", NAME
        )
    new_cell = np.full(len(cell_label), -1, np.int64)
    new_cell[meshed] = np.arange(len(meshed))
    tri_cells = new_cell[shell_cell[side_shell]]  # (t, 2) meshed-cell index or -1
    keep = (tri_cells >= 0).any(axis=1)
    tris_k, facet_k, shells_k = tris[keep], tri_facet[keep], side_shell[keep]
    tri_surf, n_surf = _surface_groups(plc, tris_k, facet_k, shells_k)
    first = np.zeros(n_surf, np.int64)
    first[tri_surf[::-1]] = np.arange(len(tri_surf))[::-1]
    surf_marker = plc.facet_markers[facet_k[first]].astype(np.int64)
    surf_shells = shells_k[first]
    surf_cells = tri_cells[keep][first]
    # loops: for every meshed cell, one per shell bounding it, the outer shell first
    arrays: dict[str, np.ndarray] = {"points": plc.points, "tris": tris_k, "tri_surf": tri_surf}
    loop_cell, n_loops = [], 0
    for c in meshed.tolist():
        shells = np.flatnonzero(shell_cell == c)
        shells = shells[np.argsort(~shell_outer[shells], kind="stable")]
        for s in shells.tolist():
            ss = np.flatnonzero(((surf_shells == s).any(axis=1)) & (surf_shells[:, 0] != surf_shells[:, 1]))
            if len(ss):
                arrays[f"loop_{n_loops}"] = ss
                loop_cell.append(new_cell[c])
                n_loops += 1
    attr = cell_label[meshed]
    size = float(mesh_size) if mesh_size is not None else (edge_length_for_volume(max_volume) if max_volume else 0.0)
    if size_field is not None and size_field.constant is not None:
        size = min(size, size_field.constant) if size > 0 else size_field.constant
    varying = size_field is not None and size_field.constant is None
    cell_size = np.zeros(len(meshed))
    for c_i, c in enumerate(meshed.tolist()):
        if seeded[c] >= 0 and plc.regions[seeded[c], 4] > 0:
            cell_size[c_i] = edge_length_for_volume(float(plc.regions[seeded[c], 4]))
    surf_size = _group_sizes(size, cell_size, surf_cells, size_field if varying else None, plc.points[tris_k], tri_surf)
    if surface in OWN_SURFACES:
        if not np.all(np.isfinite(surf_size)):
            raise OptionError(
                f"surface={surface!r} needs a mesh size: give `size`, `max_volume` or `mesh_size` "
                "(or a volume bound on every region)"
            )
        arrays["surf_size"] = surf_size
        surf_remesh = np.zeros(n_surf, bool)  # tetpipe remeshes, Gmsh keeps what it gets
    elif surface == "keep":
        surf_remesh = np.zeros(n_surf, bool)
    else:
        surf_remesh = _groups_to_remesh(plc.points, tris_k, tri_surf, surf_size)
    # one Gmsh entity per remeshed group; the kept ones merged per marker, cells and shells
    key = np.c_[surf_marker, surf_cells, surf_shells, np.where(surf_remesh, np.arange(n_surf), -1)]
    arrays["surf_ent"] = np.unique(key, axis=0, return_inverse=True)[1].reshape(-1)
    arrays["surf_remesh"] = surf_remesh
    if varying:
        arrays.update(bg_points=size_field.points, bg_tets=size_field.tets, bg_values=size_field.values)
    arrays.update(
        surf_cells=surf_cells,
        surf_marker=surf_marker,
        loop_cell=np.asarray(loop_cell, np.int64),
        cell_size=cell_size,
        cell_attr=attr,
    )
    opts: dict[str, Any] = {
        "n_loops": n_loops,
        "algorithm3d": ALGORITHMS[algorithm],
        "num_threads": int(num_threads),
        "surface": surface,
        "min_angle_2d": float(min_angle_2d),
        "size": size,
        "optimize": bool(optimize),
        "optimize_netgen": bool(optimize_netgen),
        "gmsh_options": dict(gmsh_options or {}),
        "verbose": bool(verbose),
    }
    t_prep = time.perf_counter() - t0
    if timeout is None and isolate:
        est_v = max_volume if max_volume else (size**3 / 8.5 if size else None)
        if varying:
            est_v = min(est_v or np.inf, size_field.smallest**3 / 8.5)
        timeout = 3 * default_timeout(plc, est_v)
    out, info = _isolate.call(f"{__name__}:_kernel", arrays, opts, backend=NAME, isolate=isolate, timeout=timeout)
    if len(out["tets"]) == 0:
        raise BackendError("Gmsh returned no tetrahedra", info.get("output", ""), NAME)
    pts, tets, faces = out["points"], out["tets"], out["faces"]
    markers = surf_marker[out["face_surf"]].astype(np.int32)
    pts, tets, faces, markers = drop_unused(pts, tets, faces, markers)  # nodes of no tet (Gmsh keeps the input's)
    # the arrays are this call's own (from the worker's pipe or the kernel): no defensive copies
    mesh = TetMesh(
        points=Handover(pts),
        tets=Handover(tets),
        tet_regions=Handover(attr[out["tet_cell"]].astype(np.int32)),
        faces=Handover(faces),
        face_markers=Handover(markers),
    ).oriented()
    info_opts = {k: v for k, v in opts.items() if k != "n_loops"}
    info_opts["algorithm"] = algorithm
    mesh.info.update(
        info,
        backend=NAME,
        version=version(),
        options=info_opts,
        mesh_size=size or None,
        seconds_prepare=t_prep,
    )
    return mesh
