"""The architecture rules of issue 20, checked from the source with ``ast`` (nothing is imported or run).

- no import cycle among tetpipe's modules, counting imports inside functions
  (one allowed kind: ``TetMesh``'s save/load/plot conveniences deferring to
  ``tetpipe.io`` and ``tetpipe.render``, as scikit-fem's ``Mesh.load`` does);
- the ``_kernels`` layer imports nothing of tetpipe above it;
- no module over 800 lines;
- no private name imported from another public module (nor read through a
  module alias, ``tg._num``);
- no test-hook parameter in a public signature;
- every public function and class has a docstring.

Imports under ``if TYPE_CHECKING:`` are for annotations only and never run, so
they do not count as edges.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "tetpipe"
MAX_LINES = 800

#: the one allowed kind of back edge: TetMesh's conveniences (mesh.py, inside a
#: function) deferring to the io and render layers.
ALLOWED_DEFERRED = {("tetpipe.mesh", "tetpipe.io"), ("tetpipe.mesh", "tetpipe.render")}

#: parameter names that are test hooks, not user options
HOOK_WORDS = ("hook", "inject", "_fail", "crash", "hang")


def _modname(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _modules() -> dict[str, Path]:
    return {_modname(p): p for p in sorted(ROOT.rglob("*.py"))}


@cache
def _tree(name: str) -> ast.Module:
    return ast.parse(_modules()[name].read_text(), filename=str(_modules()[name]))


def _is_package(name: str) -> bool:
    return _modules()[name].name == "__init__.py"


def _is_public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def _resolve(name: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = name.split(".")
    if not _is_package(name):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
                isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
            ):
                for sub in node.body:
                    skip.update(id(n) for n in ast.walk(sub))
    return skip


def _imports(name: str):
    """Yield (target module, imported names, at module level?) for each tetpipe import of `name`."""
    tree = _tree(name)
    skip = _type_checking_nodes(tree)
    top = {id(n) for n in tree.body}
    mods = _modules()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "tetpipe":
                    yield alias.name, [], id(node) in top
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(name, node)
            if target.split(".")[0] != "tetpipe":
                continue
            names = [a.name for a in node.names]
            submods = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods]
            for sub in submods:
                yield sub, [], id(node) in top
            rest = [n for n in names if f"{target}.{n}" not in mods]
            if rest or not submods:
                yield target, rest, id(node) in top


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m in mods:
        for target, _names, _top in _imports(m):
            if target not in mods:
                # `import tetpipe.a.b.c` of something that is not a module: nearest module
                while target and target not in mods:
                    target = target.rpartition(".")[0]
            if not target or target == m:
                continue
            if any(m == a and (target == b or target.startswith(b + ".")) for a, b in ALLOWED_DEFERRED):
                continue
            graph[m].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    assert _cycles(_graph()) == []


def test_kernels_import_nothing_above_them():
    bad = [
        (m, t)
        for m in _modules()
        if m.startswith("tetpipe._kernels")
        for t in _graph()[m]
        if not t.startswith("tetpipe._kernels") and t not in ("tetpipe._typing", "tetpipe.errors")
    ]
    assert bad == []


def test_no_module_over_800_lines():
    long = {m: n for m, p in _modules().items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def _module_aliases(name: str) -> dict[str, str]:
    """Local names bound to public tetpipe modules in `name` (``from . import quality``, ``... as tg``)."""
    tree = _tree(name)
    mods = _modules()
    out: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and _resolve(name, node).split(".")[0] == "tetpipe":
            base = _resolve(name, node)
            for a in node.names:
                if f"{base}.{a.name}" in mods:
                    out[a.asname or a.name] = f"{base}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and a.name in mods:
                    out[a.asname] = a.name
    return out


def test_no_private_name_from_another_public_module():
    bad = set()
    for m in _modules():
        for target, names, _top in _imports(m):
            if target == m or not _is_public(target) or target not in _modules():
                continue
            bad |= {(m, f"{target}.{n}") for n in names if n.startswith("_") and not n.startswith("__")}
        # attribute access through a module alias: `tg._num(...)`
        aliases = {k: v for k, v in _module_aliases(m).items() if _is_public(v) and v != m}
        for node in ast.walk(_tree(m)):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                bad.add((m, f"{aliases[node.value.id]}.{node.attr}"))
    assert sorted(bad) == []


def _public_defs(name: str):
    """Yield (qualified name, node) for the public functions, classes and methods of a public module."""
    tree = _tree(name)
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
            yield node.name, node
            if isinstance(node, ast.ClassDef):
                for sub in node.body:
                    if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)) and not sub.name.startswith("_"):
                        if any(isinstance(d, ast.Name) and d.id == "overload" for d in sub.decorator_list):
                            continue
                        yield f"{node.name}.{sub.name}", sub


PUBLIC = sorted(m for m in _modules() if _is_public(m))


def test_no_test_hook_in_a_public_signature():
    bad = []
    for m in PUBLIC:
        for qual, node in _public_defs(m):
            if isinstance(node, ast.ClassDef):
                continue
            args = node.args
            for a in args.posonlyargs + args.args + args.kwonlyargs:
                low = a.arg.lower()
                if a.arg.startswith("_") or any(w in low for w in HOOK_WORDS):
                    bad.append(f"{m}.{qual}({a.arg})")
    assert bad == []


def test_every_public_function_and_class_has_a_docstring():
    bad = [f"{m}.{qual}" for m in PUBLIC for qual, node in _public_defs(m) if not ast.get_docstring(node)]
    assert bad == []


def test_the_checker_sees_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
