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


def check_model_classes(names: list[str] | tuple[str, ...], where: str) -> list[str]:
    """Warnings about a detector's class list against :data:`CLASS_NAMES`; a
    :class:`DoorlogError` when it holds none of them (a checkpoint for another task)."""
    canon = [canonical_name(n) for n in names]
    known = [n for n in CLASS_NAMES if n in canon]
    if not known:
        raise DoorlogError(
            f"{where}: the detector's classes ({', '.join(names) or 'none'}) include none of "
            f"{', '.join(CLASS_NAMES)}: a checkpoint for another class list"
        )
    out = []
    other = [n for n, c in zip(names, canon, strict=True) if c not in CLASS_NAMES]
    if other:
        out.append(f"{where}: boxes of class(es) {', '.join(other)} are dropped")
    missing = [n for n in CLASS_NAMES if n not in canon]
    if missing:
        out.append(f"{where}: the detector has no class {', '.join(missing)}")
    return out
