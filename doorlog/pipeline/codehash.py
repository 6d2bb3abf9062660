"""The code version of a stage: a hash over the source of every doorlog module it can run.

The closure starts at the stage function (its own imports and those of the helper functions of
its module that it calls, plus the module's top-level imports) and follows every ``doorlog``
import found in those modules, function-local imports included, through package ``__init__``
files. The stage function's own module counts as a whole, but only the imports that the function
(and the helpers it calls) needs are followed from it. A change to any module in the closure
changes the stage's key, so results made by other code are never reused; modules outside the
closure (another stage's) do not invalidate it. Modules are found on disk, nothing is imported.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import re
import textwrap
from collections.abc import Callable, Iterable
from pathlib import Path

ROOT = "doorlog"


PACKAGE_DIR = Path(__file__).resolve().parents[1]


@functools.cache
def _module_file(name: str) -> Path | None:
    """The source file of doorlog module ``name``, found on disk without importing anything."""
    parts = name.split(".")
    if parts[0] != ROOT:
        return None
    base = PACKAGE_DIR.joinpath(*parts[1:])
    for f in (base / "__init__.py", base.with_name(base.name + ".py") if len(parts) > 1 else None):
        if f is not None and f.is_file():
            return f
    return None


def _is_package(name: str) -> bool:
    f = _module_file(name)
    return f is not None and f.name == "__init__.py"


def _resolve(node: ast.ImportFrom, module: str) -> str:
    if not node.level:
        return node.module or ""
    base = module if _is_package(module) else module.rpartition(".")[0]
    for _ in range(node.level - 1):
        base = base.rpartition(".")[0]
    return f"{base}.{node.module}" if node.module else base


def _imports(tree: ast.AST, module: str) -> set[str]:
    """doorlog modules imported anywhere in ``tree`` (``from pkg import sub`` counts ``sub``)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node, module)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names if a.name != "*")
    return {m for m in found if (m == ROOT or m.startswith(ROOT + ".")) and _module_file(m)}


_IMPORT_RE = re.compile(
    r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]+)|import[ \t]+([^\n#]+))",
    re.MULTILINE,
)


@functools.cache
def _module_imports(name: str) -> frozenset[str]:
    """doorlog modules imported anywhere in module ``name`` (a fast textual scan of its source:
    a docstring line that reads like an import can only add a dependency, never lose one)."""
    src = _source(name).decode(errors="replace")
    found: set[str] = set()
    for m in _IMPORT_RE.finditer(src):
        if m.group(3):
            found.update(a.split()[0] for a in m.group(3).split(",") if a.strip())
            continue
        dots = len(m.group(1)) - len(m.group(1).lstrip("."))
        node = ast.ImportFrom(module=m.group(1).lstrip(".") or None, names=[], level=dots)
        base = _resolve(node, name)
        found.add(base)
        names = m.group(2).strip("()").replace("\\", " ").split(",")
        found.update(f"{base}.{n.split()[0]}" for n in names if n.strip() and n.split()[0] != "*")
    return frozenset(
        x for x in found if (x == ROOT or x.startswith(ROOT + ".")) and _module_file(x)
    )


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts) + 1)}


@functools.cache
def _source(name: str) -> bytes:
    f = _module_file(name)
    return f.read_bytes() if f else b""


def module_closure(roots: Iterable[str], opaque: Iterable[str] = ()) -> set[str]:
    """Every doorlog module reachable from ``roots`` by imports, parents included; ``opaque``
    modules count, but their imports are not followed."""
    todo = [p for r in roots for p in _with_parents(r)]
    seen: set[str] = set(opaque)
    while todo:
        m = todo.pop()
        if m in seen or not _module_file(m):
            continue
        seen.add(m)
        for dep in _module_imports(m):
            todo.extend(_with_parents(dep) - seen)
    return seen


def function_roots(fn: Callable) -> set[str]:
    """The modules ``fn`` needs: its module's top-level imports, and the imports inside ``fn``
    and inside the functions of its module that it calls (transitively)."""
    module = fn.__module__
    tree = ast.parse(_source(module))
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
    top = ast.Module(
        body=[n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)], type_ignores=[]
    )
    roots = _imports(top, module) | {module}
    try:
        start = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):
        return roots
    todo, seen = [start], set()
    while todo:
        node = todo.pop()
        roots |= _imports(node, module)
        for n in ast.walk(node):
            if isinstance(n, ast.Name) and n.id in funcs and n.id not in seen:
                seen.add(n.id)
                todo.append(funcs[n.id])
    return roots


def code_digest(fn: Callable, extra_modules: Iterable[str] = ()) -> tuple[str, list[str]]:
    """(sha256 over the sources of ``fn``'s module closure, the sorted module names)."""
    # fn's own module counts as a whole, but only the imports fn needs are followed from it
    mods = sorted(module_closure(function_roots(fn) | set(extra_modules), opaque=[fn.__module__]))
    h = hashlib.sha256()
    for m in mods:
        h.update(m.encode())
        h.update(hashlib.sha256(_source(m)).digest())
    return h.hexdigest(), mods
