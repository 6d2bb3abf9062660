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
import re
from collections.abc import Callable, Iterable
from pathlib import Path

ROOT = "doorlog"
PACKAGE_DIR = Path(__file__).resolve().parents[1]
_IMPORT_RE = re.compile(
    r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]+)|import[ \t]+([^\n#]+))",
    re.MULTILINE,
)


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


@functools.cache
def _source(name: str) -> bytes:
    f = _module_file(name)
    return f.read_bytes() if f else b""


def _resolve(target: str, module: str) -> str:
    """The absolute name of ``from TARGET import ...`` written in ``module`` (``..x`` allowed)."""
    level = len(target) - len(target.lstrip("."))
    if not level:
        return target
    f = _module_file(module)
    base = module if f is not None and f.name == "__init__.py" else module.rpartition(".")[0]
    for _ in range(level - 1):
        base = base.rpartition(".")[0]
    rest = target[level:]
    return f"{base}.{rest}" if rest else base


def _scan(text: str, module: str) -> set[str]:
    """doorlog modules imported in source ``text`` of ``module`` (``from pkg import sub`` counts
    ``sub``). A textual scan: a docstring line that reads like an import can only add a
    dependency, never lose one."""
    found: set[str] = set()
    for m in _IMPORT_RE.finditer(text):
        if m.group(3):
            found.update(a.split()[0] for a in m.group(3).split(",") if a.strip())
            continue
        base = _resolve(m.group(1), module)
        found.add(base)
        names = m.group(2).strip("()").replace("\\", " ").split(",")
        found.update(f"{base}.{n.split()[0]}" for n in names if n.strip() and n.split()[0] != "*")
    return {x for x in found if (x == ROOT or x.startswith(ROOT + ".")) and _module_file(x)}


@functools.cache
def _module_imports(name: str) -> frozenset[str]:
    """doorlog modules imported anywhere in module ``name``, function-local imports included."""
    return frozenset(_scan(_source(name).decode(errors="replace"), name))


def _with_parents(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts) + 1)}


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


_LINE_RE = re.compile(r"[^\r\n]*(?:\r\n|\r|\n)|[^\r\n]+$")


def split_lines(src: str) -> list[str]:
    """Lines with their ends, split on ``\\r\\n``, ``\\r`` and ``\\n`` only (as
    :func:`ast.get_source_segment` splits)."""
    return _LINE_RE.findall(src)


@functools.cache
def _parsed(module: str) -> tuple[ast.Module, list[str]]:
    src = _source(module).decode(errors="replace")
    return ast.parse(src), split_lines(src)


def segment(lines: list[str], node: ast.AST) -> str:
    """``ast.get_source_segment(src, node) or ""`` from the source's :func:`split_lines`, without
    splitting the source again for every node."""
    end, end_col = getattr(node, "end_lineno", None), getattr(node, "end_col_offset", None)
    if end is None or end_col is None:
        return ""
    first, col = node.lineno - 1, node.col_offset
    if first == end - 1:
        return lines[first].encode()[col:end_col].decode()
    head = lines[first].encode()[col:].decode()
    tail = lines[end - 1].encode()[:end_col].decode()
    return "".join([head, *lines[first + 1 : end - 1], tail])


def function_roots(fn: Callable) -> set[str]:
    """The modules ``fn`` needs: its module's top-level imports, and the imports inside ``fn``
    and inside the functions of its module that it calls (transitively)."""
    module = fn.__module__
    tree, lines = _parsed(module)
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
    top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    roots = _scan("\n".join(segment(lines, n) for n in top), module)
    roots.add(module)
    todo = [funcs[fn.__name__]] if fn.__name__ in funcs else []
    seen = {fn.__name__}
    while todo:
        node = todo.pop()
        roots |= _scan(segment(lines, node), module)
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
