"""The package's import graph, read from the source: no cycles, no hidden imports.

Every module of the package (a package's ``__init__`` is a module of its own) is
parsed; relative, absolute and function-local imports that resolve inside the
package are edges. Imports under ``if TYPE_CHECKING:`` are not run and are not
edges. Importing ``a.b.c`` also runs ``a`` and ``a.b`` (edges to them, except
to the importer's own ancestors, which are already running). A function-local
import must say why on its line with a ``# lazy:`` comment (only imports of
Blender that must wait are expected), and nothing may load modules by name
(``importlib``, ``__import__``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "space_time_sketch"
SOURCE_DIRS = ("stc_core", "addon", "operators", "panels")


@dataclass(frozen=True)
class Import:
    source: str  # importing module
    target: str  # imported module
    line: int
    local: bool  # inside a function
    explained: bool  # a ``# lazy:`` comment on the line


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = [PACKAGE, *rel.parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_files() -> list[Path]:
    files = [ROOT / "__init__.py"]
    for d in SOURCE_DIRS:
        files += sorted((ROOT / d).rglob("*.py"))
    return files


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    if level == 0:
        return name or ""
    base = module.split(".")
    if not is_package:
        base.pop()
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, *([name] if name else [])])


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                ids.update(id(n) for n in ast.walk(sub))
    return ids


def imports_of(path: Path, modules: set[str]) -> list[Import]:
    """Every import of *path* that lands in the package, with where it stands."""
    src = path.read_text()
    lines = src.splitlines()
    tree = ast.parse(src)
    me = module_name(path)
    is_pkg = path.name == "__init__.py"
    skip = _type_checking_nodes(tree)
    local_ids: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            local_ids.update(id(n) for n in ast.walk(node) if n is not node)
    out: list[Import] = []
    for node in ast.walk(tree):
        if id(node) in skip or not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            base = _resolve(me, is_pkg, node.level, node.module)
            for a in node.names:
                sub = f"{base}.{a.name}" if base else a.name
                targets.append(sub if sub in modules else base)
        local = id(node) in local_ids
        text = lines[node.lineno - 1]
        explained = "# lazy:" in text
        for t in targets:
            out.append(Import(me, t, node.lineno, local, explained))
            # Importing a.b.c runs a/__init__ and a/b/__init__ first: edges too, but not
            # to the importer's own ancestors (they are already initialising).
            parts = t.split(".")
            for k in range(1, len(parts)):
                parent = ".".join(parts[:k])
                if parent in modules and not (me == parent or me.startswith(parent + ".")):
                    out.append(Import(me, parent, node.lineno, local, explained))
    return out


def graph() -> tuple[set[str], list[Import]]:
    files = package_files()
    modules = {module_name(f) for f in files}
    edges = [imp for f in files for imp in imports_of(f, modules)]
    return modules, edges


def find_cycles(modules: set[str], edges: list[Import]) -> list[list[str]]:
    """Strongly connected components with more than one module (or a self-loop)."""
    adj: dict[str, set[str]] = {m: set() for m in modules}
    for e in edges:
        if e.target in modules:
            adj[e.source].add(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    sccs: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:  # Tarjan; the graph is small, recursion is fine
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(adj[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in adj[v]:
                sccs.append(sorted(comp))

    for m in sorted(modules):
        if m not in index:
            visit(m)
    return sccs


def test_graph_sees_the_whole_package() -> None:
    modules, edges = graph()
    # A sanity check of the reader itself: known modules and edges are found.
    assert f"{PACKAGE}.stc_core.dloa.surface" in modules
    assert f"{PACKAGE}.addon.registration" in modules
    pairs = {(e.source, e.target) for e in edges}
    assert (f"{PACKAGE}.stc_core.dloa.surface", f"{PACKAGE}.stc_core.dloa.polar") in pairs
    assert (f"{PACKAGE}.addon.registration", f"{PACKAGE}.operators") in pairs


def test_no_import_cycles() -> None:
    modules, edges = graph()
    assert find_cycles(modules, edges) == []


def test_cycle_finder_finds_a_cycle() -> None:
    e = [Import("a", "b", 1, False, False), Import("b", "c", 1, True, False)]
    e.append(Import("c", "a", 1, False, False))
    assert find_cycles({"a", "b", "c", "d"}, e) == [["a", "b", "c"]]


def test_function_local_imports_are_explained() -> None:
    _, edges = graph()
    bad = [f"{e.source}:{e.line} imports {e.target}" for e in edges if e.local and not e.explained]
    assert bad == []


@pytest.mark.parametrize("path", package_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_modules_loaded_by_name(path: Path) -> None:
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id == "__import__":
            pytest.fail(f"{path}:{node.lineno}: __import__")
        if isinstance(node, ast.Attribute) and node.attr == "import_module":
            pytest.fail(f"{path}:{node.lineno}: import_module")


def test_core_imports_nothing_from_the_blender_side() -> None:
    _, edges = graph()
    core = f"{PACKAGE}.stc_core"
    bad = [
        f"{e.source}:{e.line} -> {e.target}"
        for e in edges
        if e.source.startswith(core)
        and e.target.startswith(PACKAGE)
        and not e.target.startswith(core)
    ]
    assert bad == []
