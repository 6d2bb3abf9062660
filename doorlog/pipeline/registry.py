"""The stage registry: each stage declares its inputs and outputs (files in the output folder)."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

LOG = "log"  # the input name of the log itself


@dataclass
class StageContext:
    """What a stage sees: the log, the output folder, its parameters, and where to warn."""

    log: Path | None
    out: Path
    params: dict[str, Any]
    warnings: list[str] = field(default_factory=list)

    def path(self, name: str) -> Path:
        return self.out / name

    def warn(self, text: str) -> None:
        self.warnings.append(text)
        log.warning("%s", text)


@dataclass(frozen=True)
class StageSpec:
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    run: Callable[[StageContext], None]
    modules: tuple[str, ...]  # modules whose source counts as the stage's code version
    doc: str = ""
    # data files (e.g. model weights) whose content counts too, from the stage's parameters
    key_files: Callable[[dict[str, Any]], list[Path]] | None = None


STAGES: dict[str, StageSpec] = {}


def stage(
    name: str,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    modules: tuple[str, ...] = (),
    key_files: Callable[[dict[str, Any]], list[Path]] | None = None,
) -> Callable[[Callable[[StageContext], None]], Callable[[StageContext], None]]:
    """Register ``fn`` as stage ``name``."""

    def deco(fn: Callable[[StageContext], None]) -> Callable[[StageContext], None]:
        mods = (fn.__module__, *modules)
        STAGES[name] = StageSpec(
            name, inputs, outputs, fn, mods, (fn.__doc__ or "").strip(), key_files
        )
        return fn

    return deco
