"""Run a stage graph over one log with a per-stage cache.

A stage is skipped when its cache record (``DIR/.doorlog/<stage>.json``) holds the same key and
all its outputs exist. The key hashes the stage's code (doorlog version and the source of its
modules), its parameters, and its inputs (the log's size, mtime and head/tail bytes; other inputs by
content). Outputs are written atomically and the record last, so a run killed mid-stage redoes
only that stage.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from doorlog import __version__
from doorlog.errors import ConfigError, DoorlogError
from doorlog.pipeline.registry import LOG, STAGES, StageContext, StageSpec
from doorlog.util.atomic import atomic_path

log = logging.getLogger(__name__)
STATE_DIR = ".doorlog"


@dataclass(frozen=True)
class PipelineStage:
    spec: StageSpec
    params: dict[str, Any]


@dataclass(frozen=True)
class Pipeline:
    name: str
    stages: tuple[PipelineStage, ...]

    @property
    def names(self) -> list[str]:
        return [s.spec.name for s in self.stages]


@dataclass
class StageRecord:
    stage: str
    status: str  # done, cached, failed, skipped
    seconds: float = 0.0
    reason: str = ""
    warnings: list[str] = field(default_factory=list)


@dataclass
class RunResult:
    out: Path
    records: list[StageRecord]

    @property
    def ok(self) -> bool:
        return all(r.status in ("done", "cached") for r in self.records)


def pipelines_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "pipelines"


def _import_stages() -> None:
    importlib.import_module("doorlog.pipeline.stages")


def load_pipeline(
    path_or_name: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> Pipeline:
    """A pipeline from a YAML file, or by name from ``pipelines/`` (default: ``default``)."""
    _import_stages()
    p = Path(path_or_name) if path_or_name else pipelines_dir() / "default.yaml"
    if not p.suffix and not p.exists():
        p = pipelines_dir() / f"{p}.yaml"
    if not p.is_file():
        raise ConfigError(f"pipeline {path_or_name}: no such file")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: invalid YAML: {str(exc).splitlines()[0]}") from None
    entries = data.get("stages") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{p}: expected a non-empty 'stages' list")
    overrides = overrides or {}
    unknown = set(overrides) - {e if isinstance(e, str) else e.get("name") for e in entries}
    if unknown:
        raise ConfigError(
            f"config names stage(s) not in pipeline {p.stem}: {', '.join(sorted(unknown))}"
        )
    stages = []
    produced = {LOG}
    for e in entries:
        name, params = (
            (e, {}) if isinstance(e, str) else (e.get("name"), dict(e.get("params") or {}))
        )
        if name not in STAGES:
            raise ConfigError(f"{p}: unknown stage {name!r} (known: {', '.join(sorted(STAGES))})")
        spec = STAGES[name]
        missing = [i for i in spec.inputs if i not in produced]
        if missing:
            raise ConfigError(
                f"{p}: stage {name} needs {', '.join(missing)}, produced by no earlier stage"
            )
        produced.update(spec.outputs)
        params.update(overrides.get(name) or {})
        stages.append(PipelineStage(spec, params))
    return Pipeline(str(data.get("name", p.stem)), tuple(stages))


def _file_digest(path: Path, whole: bool) -> str:
    h = hashlib.sha256()
    if path.is_dir():
        for f in sorted(path.rglob("*")):
            if f.is_file():
                h.update(f.name.encode())
                h.update(_file_digest(f, whole).encode())
        return h.hexdigest()
    st = path.stat()
    h.update(f"{st.st_size}".encode())
    with path.open("rb") as f:
        if whole or st.st_size <= 4 << 20:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        else:  # large logs: size, mtime and the first and last MiB
            h.update(f"{st.st_mtime_ns}".encode())
            h.update(f.read(1 << 20))
            f.seek(-(1 << 20), 2)
            h.update(f.read())
    return h.hexdigest()


def _code_digest(spec: StageSpec) -> str:
    h = hashlib.sha256(__version__.encode())
    for mod in spec.modules:
        try:
            h.update(inspect.getsource(importlib.import_module(mod)).encode())
        except (OSError, TypeError, ImportError):
            h.update(mod.encode())
    return h.hexdigest()


def stage_key(spec: StageSpec, params: dict[str, Any], log_path: Path | None, out: Path) -> str:
    h = hashlib.sha256()
    h.update(_code_digest(spec).encode())
    h.update(json.dumps(params, sort_keys=True, default=str).encode())
    for f in spec.key_files(params) if spec.key_files else []:
        h.update(_file_digest(Path(f), whole=True).encode() if Path(f).exists() else b"-")
    for name in spec.inputs:
        p = log_path if name == LOG else out / name
        h.update(name.encode())
        h.update(
            _file_digest(p, whole=name != LOG).encode() if p is not None and p.exists() else b"-"
        )
    return h.hexdigest()


def run_pipeline(
    pipeline: Pipeline,
    log_path: Path | None,
    out: Path,
    force: bool = False,
    from_stage: str | None = None,
    on_stage: Any = None,
) -> RunResult:
    """Run ``pipeline`` on ``log_path`` into ``out``; failures stop dependent stages only."""
    if from_stage is not None and from_stage not in pipeline.names:
        raise DoorlogError(
            f"--from {from_stage}: not a stage of {pipeline.name} ({', '.join(pipeline.names)})"
        )
    out.mkdir(parents=True, exist_ok=True)
    state = out / STATE_DIR
    state.mkdir(exist_ok=True)
    records: list[StageRecord] = []
    failed_outputs: set[str] = set()
    rerun = force
    for ps in pipeline.stages:
        spec = ps.spec
        if from_stage == spec.name:
            rerun = True
        rec_path = state / f"{spec.name}.json"
        blocked = [i for i in spec.inputs if i in failed_outputs]
        if blocked:
            records.append(
                StageRecord(
                    spec.name, "skipped", reason=f"needs {', '.join(blocked)} (failed upstream)"
                )
            )
            failed_outputs.update(spec.outputs)
            continue
        key = stage_key(spec, ps.params, log_path, out)
        if not rerun and rec_path.is_file():
            try:
                rec = json.loads(rec_path.read_text())
            except (OSError, ValueError):
                rec = {}
            if rec.get("key") == key and all((out / o).exists() for o in spec.outputs):
                records.append(
                    StageRecord(
                        spec.name,
                        "cached",
                        rec.get("seconds", 0.0),
                        warnings=rec.get("warnings", []),
                    )
                )
                if on_stage:
                    on_stage(records[-1])
                continue
        ctx = StageContext(log_path, out, dict(ps.params))
        t0 = time.perf_counter()
        try:
            spec.run(ctx)
        except Exception as exc:  # noqa: BLE001 - one stage's failure must not stop the others
            dt = time.perf_counter() - t0
            if isinstance(exc, DoorlogError):
                reason = str(exc)
            else:  # a bug, not bad input: say so, keep the traceback in the debug log
                log.debug("stage %s crashed", spec.name, exc_info=True)
                reason = f"internal error: {type(exc).__name__}: {exc}"
            records.append(StageRecord(spec.name, "failed", dt, reason, ctx.warnings))
            failed_outputs.update(spec.outputs)
            rec_path.unlink(missing_ok=True)
            log.error("stage %s failed: %s", spec.name, reason)

            if on_stage:
                on_stage(records[-1])
            continue
        dt = time.perf_counter() - t0
        missing = [o for o in spec.outputs if not (out / o).exists()]
        if missing:
            raise RuntimeError(f"stage {spec.name} did not write {', '.join(missing)}")
        with atomic_path(rec_path) as tmp:
            tmp.write_text(json.dumps({"key": key, "seconds": dt, "warnings": ctx.warnings}))
        records.append(StageRecord(spec.name, "done", dt, warnings=ctx.warnings))
        if on_stage:
            on_stage(records[-1])
    return RunResult(out, records)
