"""Structure of doorlog.sim: short functions, no import circle between scene and geometry."""

from __future__ import annotations

import ast
from pathlib import Path

import doorlog.sim

SIM_DIR = Path(doorlog.sim.__file__).parent
MAX_FUNCTION_LINES = 100


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (at module level or inside functions)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_sim_functions_are_short():
    long = []
    for path in sorted(SIM_DIR.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.name}:{node.name} ({n} lines)")
    assert not long, long


def test_parts_is_a_leaf_and_geometry_does_not_import_scene():
    assert not any(m.startswith("doorlog.sim") for m in _imports(SIM_DIR / "parts.py"))
    assert "doorlog.sim.scene" not in _imports(SIM_DIR / "geometry.py")


def test_part_is_reexported_from_scene():
    from doorlog.sim.parts import Part
    from doorlog.sim.scene import Part as ScenePart

    assert ScenePart is Part
