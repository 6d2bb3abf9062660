"""The stage registry: the contract every stage declares.

A stage declares its typed parameters (a dataclass, validated with :func:`doorlog.config.from_dict`
when the pipeline is loaded), the files it reads (``inputs``: required, produced by an earlier
stage; ``optional``: read when present), the files it writes (``outputs``), data files outside the
output folder whose content it depends on (``key_files``, e.g. detector weights or the log's
ground truth) and whether it reads the log. Its code version is the import closure of its function
(:mod:`doorlog.pipeline.codehash`).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from doorlog.config import LogConfig

log = logging.getLogger(__name__)

LOG = "log"  # the input name of the log itself


@dataclass(frozen=True)
class NoParams:
    """A stage without parameters."""


@dataclass
class StageContext:
    """What a stage sees: the log, the output folder, its typed parameters, the pipeline's log
    configuration (topics, frame assembly) and where to warn."""

    log: Path | None
    out: Path
    params: Any = field(default_factory=NoParams)
    log_config: LogConfig = field(default_factory=LogConfig)
    warnings: list[str] = field(default_factory=list)
    # the boxes stream (doorlog.geometry.detections.LiveDetections) the detect stage publishes to
    # and the grasp stage reads from while the engine runs them side by side; None otherwise
    live: Any = None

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
    params: type = NoParams
    optional: tuple[str, ...] = ()
    doc: str = ""
    # data files whose content counts too (e.g. model weights), from the stage's parameters and log
    key_files: Callable[[Any, Path | None], list[Path]] | None = None
    # extra modules whose source counts, beyond the import closure of ``run``
    modules: tuple[str, ...] = ()

    @property
    def reads_log(self) -> bool:
        return LOG in self.inputs

    def param_names(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self.params)]


STAGES: dict[str, StageSpec] = {}


def stage(
    name: str,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    params: type = NoParams,
    optional: tuple[str, ...] = (),
    key_files: Callable[[Any, Path | None], list[Path]] | None = None,
    modules: tuple[str, ...] = (),
) -> Callable[[Callable[[StageContext], None]], Callable[[StageContext], None]]:
    """Register ``fn`` as stage ``name``."""

    def deco(fn: Callable[[StageContext], None]) -> Callable[[StageContext], None]:
        STAGES[name] = StageSpec(
            name,
            inputs,
            outputs,
            fn,
            params,
            optional,
            (fn.__doc__ or "").strip(),
            key_files,
            modules,
        )
        return fn

    return deco
