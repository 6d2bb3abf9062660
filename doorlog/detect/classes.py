"""Canonical class names (METHOD.md), the one list every module uses, and their YOLO ids."""

from __future__ import annotations

from doorlog.errors import DoorlogError

CLASS_NAMES: tuple[str, ...] = ("door", "handle", "cabinet_door", "refrigerator_door")
HANDLE = "handle"
DOOR_CLASSES: tuple[str, ...] = tuple(c for c in CLASS_NAMES if c != HANDLE)  # what opens


def canonical_name(name: str) -> str:
    """``"cabinet door"`` / ``"Cabinet-Door"`` -> ``"cabinet_door"``."""
    return "_".join(name.strip().lower().replace("-", " ").split())


def read_names(path: str) -> tuple[str, ...]:
    """Read a darknet ``obj.names`` file (one name a line) as canonical names."""
    try:
        with open(path, encoding="utf-8") as f:
            names = tuple(canonical_name(line) for line in f if line.strip())
    except OSError as exc:
        raise DoorlogError(f"cannot read class names {path}: {exc}") from exc
    if not names:
        raise DoorlogError(f"class names file {path} is empty")
    return names
