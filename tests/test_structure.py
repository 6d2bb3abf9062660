"""Structure guards: no import cycle among doorlog modules, no function over 100 lines.

Both tests read the sources with :mod:`ast` (nothing is imported). The allow-lists name what was
there when the guards were added and is being worked on; a new cycle or a new long function
fails, and so does a KNOWN_CYCLES entry that is no longer a cycle. A third guard keeps one class
list: the canonical class names are spelled out only in ``doorlog/detect/classes.py``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "doorlog"
MAX_FUNCTION_LINES = 100

# Import cycles tolerated for now, each as the sorted modules of one strongly connected component
# (with a comment saying why). Empty: once the reader <-> format-reader cycle in doorlog.io was
# broken (doorlog.io.base), the graph had no other cycle. Add none; whoever breaks one removes it.
KNOWN_CYCLES: set[tuple[str, ...]] = set()

# Functions over MAX_FUNCTION_LINES lines ("path:qualified name") tolerated for now. Empty: add
# none; split a long function along its sections instead.
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_pkg: bool, known: set[str]):
    """The doorlog modules an import statement (at any depth, in any function) loads by name."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name
        return
    if node.level:
        base = module.split(".") if is_pkg else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    # ``from pkg import submodule`` imports the submodule; ``pkg`` itself counts only for names
    # that are not submodules (a submodule's package is imported before it in any case)
    subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in known]
    if len(subs) < len(node.names):
        yield target
    yield from subs


def import_graph() -> dict[str, set[str]]:
    """Module -> doorlog modules it imports, top-level and function-local imports alike."""
    mods = _modules()
    known = set(mods)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                for target in _imported(node, mod, is_pkg, known):
                    if target in known and target != mod:
                        graph[mod].add(target)
    return graph


def strongly_connected(graph: dict[str, set[str]]) -> list[tuple[str, ...]]:
    """Tarjan's algorithm (iterative): the components of more than one module, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[tuple[str, ...]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    comp.append(m)
                    if m == node:
                        break
                if len(comp) > 1:
                    out.append(tuple(sorted(comp)))
    return sorted(out)


def _describe(comp: tuple[str, ...], graph: dict[str, set[str]]) -> str:
    members = set(comp)
    edges = [f"{a} -> {b}" for a in comp for b in sorted(graph[a] & members)]
    return f"{', '.join(comp)} ({'; '.join(edges)})"


def test_cycle_finder_finds_cycles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert strongly_connected(graph) == [("a", "b", "c")]


def test_import_graph_sees_function_local_imports():
    graph = import_graph()
    assert "doorlog.io.mcap_source" in graph["doorlog.io.reader"]  # inside open_log
    assert "doorlog.io.base" in graph["doorlog.io.mcap_source"]


def test_no_import_cycles():
    graph = import_graph()
    cycles = strongly_connected(graph)
    new = [c for c in cycles if c not in KNOWN_CYCLES]
    assert not new, "import cycles among doorlog modules:\n" + "\n".join(
        _describe(c, graph) for c in new
    )
    stale = KNOWN_CYCLES - set(cycles)
    assert not stale, f"KNOWN_CYCLES entries no longer cycles, remove them: {sorted(stale)}"


def long_functions() -> dict[str, int]:
    """``path:qualified name`` -> lines of every function over MAX_FUNCTION_LINES."""
    found: dict[str, int] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        rel = path.relative_to(ROOT).as_posix()

        def visit(node: ast.AST, prefix: str, rel: str = rel) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    name = f"{prefix}{child.name}"
                    if not isinstance(child, ast.ClassDef):
                        n = child.end_lineno - child.lineno + 1
                        if n > MAX_FUNCTION_LINES:
                            found[f"{rel}:{name}"] = n
                    visit(child, name + ".")
                else:
                    visit(child, prefix)

        visit(tree, "")
    return found


@pytest.mark.parametrize("path", ["doorlog/manip/session.py", "doorlog/detect/train.py"])
def test_split_modules_have_no_long_functions(path):
    long = {k: n for k, n in long_functions().items() if k.startswith(path + ":")}
    assert not long, long


def test_no_long_functions():
    found = long_functions()
    new = {k: n for k, n in found.items() if k not in LONG_FUNCTIONS_ALLOWED}
    assert not new, f"functions over {MAX_FUNCTION_LINES} lines: " + ", ".join(
        f"{k} ({n})" for k, n in sorted(new.items())
    )


def test_one_class_list():
    """The class names live in doorlog.detect.classes; no other module spells the list out."""
    owners = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Tuple | ast.List | ast.Set) and len(node.elts) >= 3:
                values = {e.value for e in node.elts if isinstance(e, ast.Constant)}
                if {"door", "cabinet_door", "refrigerator_door"} <= values:
                    owners.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert owners == ["doorlog/detect/classes.py:7"], owners
