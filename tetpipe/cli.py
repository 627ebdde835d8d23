"""The ``tetpipe`` command: the pipeline from a shell, with Gmsh/TetGen habits.

::

    tetpipe models                                   # the built-in models, their parts and defaults
    tetpipe mesh c-magnet --max-volume 0.01 -o c.vtu # mesh a model or a .poly/.smesh/.stl file
    tetpipe check part.poly                          # the paper's recommendations (exit 1 on errors)
    tetpipe study pm-motor --levels 4                # successive refinement, beside the paper
    tetpipe capacitor                                # the capacitor study (Laplace, Figs. 29-31)
    tetpipe crosscheck c-magnet                      # every available backend against the exact input
    tetpipe convert c.poly c.smesh                   # between formats (.poly -> mesh meshes it)
    tetpipe demo --quick                             # everything, written up in out/report.html
    tetpipe sweep runs.yaml                          # many cases on Dask (tetpipe.parallel.load_config)

A mistake of the user's (a missing file, a malformed file, a bad option, any
:class:`~tetpipe.errors.TetpipeError`) prints one line ``tetpipe: error: ...``
to stderr and exits with status 1; ``--debug`` shows the traceback instead.
Progress bars go to stderr, only when it is a terminal and ``--quiet`` is not given.
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

__all__ = ["main", "build_parser"]

PLC_SUFFIXES = (".poly", ".smesh")
SURFACE_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".blend")
MESH_SUFFIXES = (".vtu", ".vtk", ".msh", ".xdmf", ".node", ".ele", ".face", ".mesh", ".med")


class UsageError(Exception):
    """A command-line mistake (bad option, unknown input); printed as one line, exit status 1."""


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing the usage and exiting with status 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see `{self.prog} --help`)")


class _Out:
    """Where the command writes: results to stdout, progress and notes to stderr."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.progress = (not quiet) and sys.stderr.isatty()

    def result(self, text: str = "") -> None:
        print(text, flush=True)

    def note(self, text: str) -> None:
        if self.quiet:
            return
        try:
            from tqdm import tqdm

            tqdm.write(text, file=sys.stderr)
        except ImportError:  # pragma: no cover
            print(text, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------- inputs
def _models() -> dict[str, Any]:
    from . import geometry

    return geometry.MODELS


def load_source(source: str, *, allow_mesh: bool = False, repair: bool = False, out: Any = None) -> tuple[str, Any]:
    """(name, PLC or TetMesh) from a model name or a file (.poly/.smesh, .stl/.obj/.ply/.off, mesh files).

    `repair` makes a surface file a closed manifold first (``from_surface(..., repair=True)``);
    its report goes to ``out.result`` when `out` is given.
    """
    from . import poly

    models = _models()
    if source in models:
        return source, models[source]().to_plc()
    path = Path(source)
    suffix = path.suffix.lower()
    if suffix in PLC_SUFFIXES + SURFACE_SUFFIXES + MESH_SUFFIXES and not path.exists():
        if suffix not in (".node", ".ele", ".face") or not path.with_suffix(".ele").exists():
            raise UsageError(f"{source}: no such file")
    if suffix == ".poly":
        return path.stem, poly.read_poly(path)
    if suffix == ".smesh":
        return path.stem, poly.read_smesh(path)
    if suffix == ".blend":
        from .blender import from_blend

        return path.stem, from_blend(path).to_plc()
    if suffix in SURFACE_SUFFIXES:
        from .geometry import Assembly, from_surface

        part = from_surface(path, repair=repair)
        asm = part if isinstance(part, Assembly) else Assembly([part], name=path.stem)
        report = asm.parts[0].info.get("repair")
        if report is not None and out is not None:
            out.result(f"{path.stem}: {report}")
        return path.stem, asm.to_plc()
    if suffix in MESH_SUFFIXES:
        if not allow_mesh:
            raise UsageError(
                f"{source} is a tet mesh, not a solid; this command needs a model name or a "
                f"{'/'.join(PLC_SUFFIXES + SURFACE_SUFFIXES)} file (use `tetpipe convert` to change a mesh's format)"
            )
        return path.stem, load_mesh(path)
    if not path.exists() and not suffix:
        raise UsageError(f"{source!r} is neither a model ({', '.join(models)}) nor a file")
    if not path.exists():
        raise UsageError(f"{source}: no such file")
    raise UsageError(
        f"{source}: unknown file type {suffix or '(no suffix)'!r}; "
        f"expected one of {', '.join(PLC_SUFFIXES + SURFACE_SUFFIXES + MESH_SUFFIXES)}"
    )


def load_mesh(path: str | Path) -> Any:
    """``TetMesh.load`` that turns meshio's own prints and ``sys.exit`` on a bad file into one error."""
    import contextlib
    import io

    from .mesh import TetMesh

    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            return TetMesh.load(path)
    except SystemExit:  # meshio's _read_file exits the process on unreadable files
        said = [ln.strip() for ln in buf.getvalue().splitlines() if ln.strip()]
        reason = said[-1].removeprefix("Error: ") if said else "unreadable"
        raise UsageError(f"{path}: cannot read the mesh ({reason})") from None


def _backend_option(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set``: the value as int, float, bool or str."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE with KEY a Python name, got {text!r}")
    v: Any = value.strip()
    if v.lower() in ("true", "false"):
        v = v.lower() == "true"
    else:
        for conv in (int, float):
            try:
                v = conv(v)
                break
            except ValueError:
                pass
    return key.strip(), v


def _mesh_options(args: argparse.Namespace) -> dict[str, Any]:
    opts = {"max_volume": args.max_volume, "radius_edge": _radius_edge(args), "min_dihedral": args.min_dihedral}
    if getattr(args, "timeout", None) is not None:
        opts["timeout"] = args.timeout
    opts.update(dict(getattr(args, "set", None) or []))
    return opts


def _radius_edge(args: argparse.Namespace) -> float | None:
    """``--radius-edge``, or the paper's 1.414 with the TetGen backends (other backends have no such bound)."""
    if args.radius_edge is None and getattr(args, "backend", "tetgen") in ("tetgen", "tetgen-lib"):
        return 1.414
    return args.radius_edge


def _summary_lines(s: dict[str, Any]) -> list[str]:
    return [
        f"  dihedral angles   {s['min_dihedral']:.2f} .. {s['max_dihedral']:.2f} degrees",
        f"  aspect ratio <= 5 {100 * s['frac_aspect_le_5']:.2f}% of tets (99th percentile {s['aspect_p99']:.2f})",
        f"  Leng Q            min {s['leng_q_min']:.3f}, mean {s['leng_q_mean']:.3f}",
    ]


# ---------------------------------------------------------------------------- commands
def cmd_models(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe models``: list the built-in models."""
    models = _models()
    for name, factory in models.items():
        sig = inspect.signature(factory)
        defaults = ", ".join(f"{p.name}={p.default!r}" for p in sig.parameters.values() if p.default is not inspect.Parameter.empty)
        doc = (inspect.getdoc(factory) or "").splitlines()
        out.result(f"{name}")
        if doc:
            out.result(f"  {doc[0]}")
        try:
            asm = factory()
            parts = [f"{p.name} (marker {p.marker}, {'hole' if p.hole else f'region {p.region_attribute}'})" for p in asm.parts]
            if getattr(asm, "air", None) is not None:
                parts.append(f"air (marker {asm.air.marker}, region {asm.air.attribute})")
            out.result(f"  parts: {', '.join(parts)}")
        except Exception as exc:  # a model under construction must not hide the others
            out.result(f"  parts: (cannot build: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")
        out.result(f"  defaults: {defaults or '(none)'}")
    return 0


def cmd_mesh(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe mesh``: tetrahedralize a model or file and print its quality."""
    from . import poly, quality
    from .backends import tetrahedralize

    name, plc = load_source(args.source, repair=args.repair, out=out)
    if args.poly:
        poly.write_poly(plc, args.poly)
        out.note(f"wrote {args.poly}")
    t0 = time.perf_counter()
    mesh = tetrahedralize(plc, backend=args.backend, **_mesh_options(args))
    seconds = time.perf_counter() - t0
    raw_tets = mesh.n_tets
    backend_s = mesh.info.get("seconds_backend")
    switches = mesh.info.get("switches")
    opt_line = None
    if args.optimize:
        from .optimization import optimize

        before = quality.measure(mesh).summary()
        t1 = time.perf_counter()
        mesh = optimize(mesh)
        after = quality.measure(mesh).summary()
        opt_line = (
            f"  optimized in {time.perf_counter() - t1:.2f} s: {raw_tets:,} -> {mesh.n_tets:,} tets, dihedral "
            f"{before['min_dihedral']:.2f} .. {before['max_dihedral']:.2f} -> {after['min_dihedral']:.2f} .. "
            f"{after['max_dihedral']:.2f} degrees, boundary triangles kept: {mesh.info['boundary']['same_triangles']}"
        )
        step = mesh.info["optimize"][-1]
        if step.get("left"):
            opt_line += (
                f"; {step['left']:,} tets left outside 15 .. 150 degrees ({step['forced']:,} in a boundary wedge "
                f"narrower than 15 degrees, {step['left_all_corners_on_boundary']:,} with all corners on the boundary)"
            )
    q = quality.measure(mesh).summary()
    out.result(f"{name}: {mesh.n_points:,} points, {mesh.n_tets:,} tets, {len(mesh.faces):,} boundary/interface faces, "
               f"regions {mesh.regions.tolist()}")
    out.result(f"  {seconds:.2f} s end to end" + (f" ({args.backend} {backend_s:.2f} s)" if backend_s is not None else "")
               + (f", switches {switches}" if switches else ""))
    if opt_line:
        out.result(opt_line)
    for line in _summary_lines(q):
        out.result(line)
    if args.output:
        mesh.save(args.output)
        out.note(f"wrote {args.output}")
    return 0


def cmd_check(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe check``: check a model, PLC or mesh against the recommendations."""
    from . import quality, recommendations

    name, obj = load_source(args.source, allow_mesh=True, repair=args.repair, out=out)
    from .mesh import TetMesh

    if isinstance(obj, TetMesh):
        from .errors import MeshError

        try:
            obj.validate()
        except MeshError as exc:
            out.result(f"check of mesh {name!r}: invalid: {exc}")
            return 1
        out.result(f"check of mesh {name!r}: valid ({obj.n_points:,} points, {obj.n_tets:,} tets, "
                   f"regions {obj.regions.tolist()}, markers {obj.markers.tolist()})")
        for line in _summary_lines(quality.measure(obj).summary()):
            out.result(line)
        return 0
    rep = recommendations.check(obj, min_angle=args.min_angle, max_angle=args.max_angle)
    out.result(str(rep))
    return 1 if rep.errors else 0


def cmd_study(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe study``: the successive-refinement study of a model."""
    from .study import PAPER, refine_study

    name, plc = load_source(args.source)
    st = refine_study(plc, levels=args.levels, backend=args.backend, target_tets=args.target_tets,
                      radius_edge=_radius_edge(args), min_dihedral=args.min_dihedral, progress=out.progress,
                      callback=lambda lv: out.note(f"  level {lv.level}: {lv.n_tets:,} tets in {lv.seconds_total:.2f} s"))
    st.name = name
    out.result(f"successive refinement of {name} ({args.backend}, {len(st.levels)} levels)")
    out.result(st.to_markdown())
    if name in PAPER:
        out.result("")
        out.result(st.paper_table())
    a, b = st.power_law()
    if b == b:
        out.result(f"\nfitted meshing time: t = {a:.3g} s x n^{b:.2f}")
    return 0


def cmd_capacitor(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe capacitor``: the paper's capacitor study."""
    from . import study

    fn = getattr(study, "capacitor_study", None)
    if fn is None:
        raise UsageError("the capacitor study is not part of this build (tetpipe.study.capacitor_study is missing)")
    if args.adapt:
        return _capacitor_adapt(args, out)
    cs = fn(targets=tuple(args.targets), order=args.order, progress=out.progress)
    out.result(cs.to_markdown())
    if args.output:
        cs.plot(args.output)
        out.note(f"wrote {args.output}")
    return 0


def _capacitor_adapt(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe capacitor --adapt``: uniform and adaptive P1/P2 against the reference capacitance."""
    from pathlib import Path

    from .convergence import capacitor_convergence

    targets = [t for t in args.targets if t >= 1_000] or [3_000, 12_000]
    cc = capacitor_convergence(
        uniform_p1=targets, uniform_p2=[t for t in targets if t <= 50_000], adaptive_p1=args.max_tets,
        adaptive_p2=args.max_tets, callback=lambda label, row: out.note(f"{label}: {row['n_tets']:,} tets, "
                                                                         f"C = {row['capacitance_pF']:.6f} pF"),
    )
    out.result(cc.to_markdown())
    if args.output:
        path = Path(args.output)
        cc.plot(path)
        cc.sections(path.with_name(path.stem + "-sections.png"))
        cc.mesh_cut(path.with_name(path.stem + "-cut.png"))
        out.note(f"wrote {path}, {path.stem}-sections.png, {path.stem}-cut.png")
    return 0


def cmd_crosscheck(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe crosscheck``: mesh with every available backend and compare."""
    from .backends import available
    from .compare import crosscheck

    backends = args.backends.split(",") if args.backends else available()
    name, plc = load_source(args.source)
    cc = crosscheck(plc, backends=backends, **{k: v for k, v in _mesh_options(args).items() if v is not None})
    out.result(str(cc))
    return 0 if cc.passed else 1


def cmd_convert(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe convert``: convert between PLC and mesh formats."""
    from . import formats, poly
    from .backends import tetrahedralize

    src, dst = Path(args.input), Path(args.output)
    s_in, s_out = src.suffix.lower(), dst.suffix.lower()
    mesh_out = s_out in MESH_SUFFIXES
    if s_out not in PLC_SUFFIXES + MESH_SUFFIXES:
        raise UsageError(f"{dst}: cannot write {s_out or 'files without a suffix'!r}; "
                         f"choose one of {', '.join(PLC_SUFFIXES + MESH_SUFFIXES)}")
    if s_in in MESH_SUFFIXES and src.exists() or (s_in in formats.TETGEN_SUFFIXES and src.with_suffix(".ele").exists()):
        if not mesh_out:
            raise UsageError(f"{src} is a tet mesh and {dst} a PLC format: a mesh cannot be turned back into a PLC "
                             f"(write it as {', '.join(s for s in MESH_SUFFIXES[:5])})")
        mesh = load_mesh(src)
        mesh.save(dst)
        out.result(f"{src} -> {dst}: {mesh.n_points:,} points, {mesh.n_tets:,} tets")
        return 0
    name, plc = load_source(args.input)
    if mesh_out:
        mesh = tetrahedralize(plc, backend=args.backend, **_mesh_options(args))
        mesh.save(dst)
        out.result(f"{src} -> {dst}: meshed with {args.backend}: {mesh.n_points:,} points, {mesh.n_tets:,} tets")
        return 0
    (poly.write_poly if s_out == ".poly" else poly.write_smesh)(plc, dst)
    out.result(f"{src} -> {dst}: {plc.n_points:,} points, {plc.n_facets:,} facets")
    return 0


def cmd_demo(args: argparse.Namespace, out: _Out) -> int:
    """``tetpipe demo``: the paper's pipeline end to end, as a report."""
    from .demo import run_demo

    size = "tiny" if args.tiny else ("quick" if args.quick else "full")
    models = [m for m in args.models.split(",") if m] if args.models else None
    res = run_demo(args.out, size=size, models=models, backend=args.backend, progress=out.progress, log=out.note)
    failed = [m for m in res.models if m.error]
    out.result(f"{res.html}")
    if failed:
        for m in failed:
            print(f"tetpipe: warning: model {m.name} failed: {m.error.splitlines()[0]}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------- parser
def _positive(kind: type) -> Any:
    def conv(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {'number' if kind is float else 'whole number'}, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
        return v

    return conv


REPAIR_HELP = ("surface files: close an open, holed, multi-body or self-intersecting surface first (holes filled, "
               "fTetWild's winding-number filter where needed) and print what changed")


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser of the ``tetpipe`` command."""
    from . import __version__

    common = _Parser(add_help=False)
    g = common.add_argument_group("general")
    g.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="no progress bars or notes on stderr")
    g.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show the traceback of an error")

    meshopts = _Parser(add_help=False)
    m = meshopts.add_argument_group("meshing (TetGen switches in brackets)")
    m.add_argument("-a", "--max-volume", type=_positive(float), metavar="V", help="largest tet volume [-a]")
    m.add_argument("--radius-edge", type=_positive(float), default=None, metavar="Q",
                   help="radius-edge ratio bound [-q], default 1.414 with the TetGen backends (the paper's)")
    m.add_argument("--min-dihedral", type=_positive(float), metavar="D", help="smallest dihedral angle in degrees [-q/D]")
    m.add_argument("--backend", default="tetgen", help="meshing backend (see `tetpipe models`... and tetpipe.backends.available()); default tetgen")
    m.add_argument("--timeout", type=_positive(float), metavar="S", help="kill the backend after S seconds")
    m.add_argument("--set", action="append", type=_backend_option, default=[], metavar="KEY=VALUE",
                   help="a backend option, repeatable (e.g. --backend gmsh --set surface=triangle --set mesh_size=0.1); "
                   "numbers and true/false are converted")

    p = _Parser(
        prog="tetpipe",
        description="From a 3D solid to a finite-element-ready tetrahedral mesh and a solved field.",
        epilog="Inputs: a model name (`tetpipe models`), a PLC (.poly, .smesh), a closed surface "
        "(.stl, .obj, .ply, .off) or, where it makes sense, a mesh (.vtu, .msh, .xdmf, .node/.ele).",
    )
    p.add_argument("--version", action="version", version=f"tetpipe {__version__}")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars or notes on stderr")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    s = sub.add_parser("models", parents=[common], help="list the built-in models, their parts and defaults",
                       description="List the models in tetpipe.geometry.MODELS with their parts and default parameters.")
    s.set_defaults(func=cmd_models)

    s = sub.add_parser("mesh", parents=[common, meshopts], help="tetrahedralize a model or a file",
                       description="Tetrahedralize a model or a .poly/.smesh/.stl/.obj/.ply/.off file; print counts, "
                       "seconds and the quality summary.")
    s.add_argument("source", metavar="MODEL|FILE")
    s.add_argument("-o", "--output", metavar="OUT", help="write the mesh (.vtu, .msh, .xdmf, .node = .node/.ele/.face)")
    s.add_argument("--poly", metavar="OUT.poly", help="also write the PLC that was meshed")
    s.add_argument("--optimize", action="store_true",
                   help="improve the dihedral angles afterwards (tp.optimize: flips, insertion, smoothing; same boundary)")
    s.add_argument("--repair", action="store_true", help=REPAIR_HELP)
    s.set_defaults(func=cmd_mesh)

    s = sub.add_parser("check", parents=[common], help="check a PLC against the paper's recommendations",
                       description="Check a model, PLC or surface for validity and the paper's three recommendations; "
                       "a mesh file is validated instead. Exit status 1 if there are errors.")
    s.add_argument("source", metavar="FILE|MODEL")
    s.add_argument("--min-angle", type=float, default=30.0, help="smallest facet-polygon angle recommended (degrees), default 30")
    s.add_argument("--max-angle", type=float, default=160.0, help="largest facet-polygon angle recommended (degrees), default 160")
    s.add_argument("--repair", action="store_true", help=REPAIR_HELP)
    s.set_defaults(func=cmd_check)

    s = sub.add_parser("study", parents=[common], help="successive refinement study (the paper's Figs. 23-28)",
                       description="Mesh raw, then with smaller and smaller volume bounds; print the levels and, for "
                       "the paper's models, the paper's figures beside ours.")
    s.add_argument("source", metavar="MODEL|FILE")
    s.add_argument("--levels", type=_positive(int), default=6, metavar="N", help="levels including the raw mesh, default 6")
    s.add_argument("--target-tets", type=_positive(int), default=2_000_000, metavar="N",
                   help="tets at the finest level, default 2,000,000")
    s.add_argument("--radius-edge", type=_positive(float), default=1.414, metavar="Q", help="radius-edge bound, default 1.414")
    s.add_argument("--min-dihedral", type=_positive(float), metavar="D", help="dihedral angle bound in degrees")
    s.add_argument("--backend", default="tetgen", help="meshing backend, default tetgen")
    s.set_defaults(func=cmd_study)

    s = sub.add_parser("capacitor", parents=[common], help="the capacitor study (Laplace's equation, Figs. 29-31)",
                       description="Mesh the parallel-plate capacitor at the paper's refinements, solve Laplace's "
                       "equation (3,500 V / 0 V), count the tets crossing x = 0.011 cm, compute the capacitance.")
    s.add_argument("--targets", type=_positive(int), nargs="+", default=[148, 3_251, 122_842], metavar="N",
                   help="tet counts of the levels, default the paper's 148 3251 122842")
    s.add_argument("--order", type=int, choices=(1, 2), default=1, help="finite-element order, default 1")
    s.add_argument("-o", "--output", metavar="OUT.png", help="write the equipotential panels (the paper's Fig. 31); "
                   "with --adapt the convergence figure, and OUT-sections.png, OUT-cut.png")
    s.add_argument("--adapt", action="store_true", help="uniform and adaptive P1/P2 against the reference 0.014067 pF "
                   "(uniform levels at the --targets of 1,000 tets or more)")
    s.add_argument("--max-tets", type=_positive(int), default=60_000, metavar="N",
                   help="tet budget of each adaptive run (--adapt), default 60,000")
    s.set_defaults(func=cmd_capacitor)

    s = sub.add_parser("crosscheck", parents=[common, meshopts], help="mesh with every backend, compare with the input",
                       description="Mesh with each available backend and compare volumes, areas, the Hausdorff "
                       "distance to the input and quality. Exit status 1 if a backend fails its tolerances.")
    s.add_argument("source", metavar="MODEL|FILE")
    s.add_argument("--backends", metavar="A,B", help="comma-separated backends, default all available")
    s.set_defaults(func=cmd_crosscheck)

    s = sub.add_parser("convert", parents=[common, meshopts], help="convert between PLC and mesh formats",
                       description="Convert IN to OUT by suffix: PLC formats (.poly, .smesh; surfaces .stl/.obj/.ply/.off "
                       "as input) to PLC formats, mesh formats (.vtu, .msh, .xdmf, .node/.ele) to mesh formats, and a "
                       "PLC to a mesh format by meshing it (meshing options apply).")
    s.add_argument("input", metavar="IN")
    s.add_argument("output", metavar="OUT")
    s.set_defaults(func=cmd_convert)

    s = sub.add_parser("demo", parents=[common], help="the whole pipeline on every model, written up in a report",
                       description="Build, check, mesh (raw and refined), measure, cross-check and solve every model; "
                       "write report.html (self-contained), report.md, figures, .poly files and VTU meshes to --out.")
    s.add_argument("--out", default="out", metavar="DIR", help="output folder, default out")
    s.add_argument("--quick", action="store_true", help="stop at a few hundred thousand tets in all (about a minute)")
    s.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # for the test suite: seconds
    s.add_argument("--models", metavar="A,B", help="comma-separated models, default all")
    s.add_argument("--backend", default="tetgen", help="meshing backend of the studies, default tetgen")
    s.set_defaults(func=cmd_demo)
    from .parallel import add_cli  # `tetpipe sweep CONFIG.yaml` lives beside tetpipe.sweep

    add_cli(sub, [common])
    return p


#: findings (further lines of an error) shown on the one error line without --debug
SHOWN_FINDINGS = 5


def _one_line(exc: BaseException) -> str:
    """The error as one line: its first line and its first few findings (each with its own counts)."""
    text = str(exc).strip()
    lines = [ln.strip().removeprefix("- ").strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    first = lines[0] if lines else type(exc).__name__
    rest = lines[1:]
    if rest:
        first = first.rstrip(":") + ": " + "; ".join(rest[:SHOWN_FINDINGS])
    if len(rest) > SHOWN_FINDINGS:
        first += f" (and {len(rest) - SHOWN_FINDINGS} more; --debug shows them)"
    return first


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tetpipe`` command; returns the exit status."""
    import warnings

    from .errors import TetpipeError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    quiet = "-q" in argv or "--quiet" in argv

    def show(message: Any, category: type, filename: str, lineno: int, file: Any = None, line: Any = None) -> None:
        # one line per warning, as for errors (the source line means nothing to a shell user)
        if not quiet or debug:
            text = str(message).strip().splitlines()
            print(f"tetpipe: warning: {text[0] if text else category.__name__}", file=sys.stderr)

    if not debug:
        warnings.showwarning = show
    try:
        args = build_parser().parse_args(argv)
        debug = bool(getattr(args, "debug", False))
        out = _Out(bool(getattr(args, "quiet", False)))
        return int(args.func(args, out) or 0)
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if isinstance(exc.code, int) else 0
    except BrokenPipeError:  # `tetpipe models | head`: the reader left, nothing to report
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (so the interpreter's final flush is quiet)
        return 0
    except KeyboardInterrupt:
        print("tetpipe: interrupted", file=sys.stderr)
        return 130
    except (TetpipeError, UsageError, OSError, ValueError) as exc:
        if debug:
            raise
        msg = _one_line(exc)
        if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        print(f"tetpipe: error: {msg}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
