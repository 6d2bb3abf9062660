"""Run a stage graph over one log with a per-stage cache.

The contract (see :mod:`doorlog.pipeline.registry`): every stage declares typed parameters, the
files it reads and writes, and data files it depends on. :func:`load_pipeline` validates the whole
configuration before anything runs. :func:`run_pipeline` then, holding the folder's lock:

- removes temporary files left by a killed run, and every output of an earlier run on another log
  (or another version of the log);
- skips a stage when its record (``DIR/.doorlog/<stage>.json``) holds the same key and its outputs
  are the very files it wrote (size and mtime). The key hashes the stage's code (the sources of its
  import closure inside doorlog), its parameters, the pipeline's log configuration when the stage
  reads the log, its data files and its inputs (the log by size, mtime and head/tail bytes; other
  inputs by content);
- otherwise removes the stage's record and outputs, runs it, and writes the record last, so a run
  killed at any moment redoes exactly the unfinished stages;
- removes the outputs of a failed stage and of the stages that needed them, so no result of an
  earlier run is ever shown as this run's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from doorlog import resources
from doorlog.config import LogConfig, from_dict
from doorlog.errors import ConfigError, DoorlogError
from doorlog.io.message_cache import message_cache
from doorlog.pipeline import overlap
from doorlog.pipeline.codehash import code_digest
from doorlog.pipeline.lock import STATE_DIR, folder_lock
from doorlog.pipeline.registry import LOG, STAGES, StageContext, StageSpec
from doorlog.util.atomic import atomic_path
from doorlog.util.memory import trim

log = logging.getLogger(__name__)
MANIFEST = "run.json"
EXTRA_OUTPUTS = ("plots",)  # written by stages besides their declared outputs (report plots)


@dataclass(frozen=True)
class PipelineStage:
    spec: StageSpec
    params: Any  # an instance of spec.params


@dataclass(frozen=True)
class Pipeline:
    name: str
    stages: tuple[PipelineStage, ...]
    log_config: LogConfig = field(default_factory=LogConfig)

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
    def unfinished(self) -> list[StageRecord]:
        """The stages that neither ran nor came from the cache (failed or skipped)."""
        return [r for r in self.records if r.status not in ("done", "cached")]

    @property
    def ok(self) -> bool:
        return not self.unfinished


def pipelines_dir() -> Path:
    """The named pipelines' folder (package data, :mod:`doorlog.resources`)."""
    return resources.pipelines_dir()


def _import_stages() -> None:
    import doorlog.pipeline.stages  # noqa: F401 - registers the stages


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` laid over ``base``, nested mappings merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def load_pipeline(
    path_or_name: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> Pipeline:
    """A pipeline from a YAML file, or by name from ``pipelines/`` (default: ``default``), with
    ``overrides`` (a ``--config`` mapping: a section per stage, and ``log``) laid over its
    parameters. Every parameter of every stage is validated here, before anything runs."""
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
    unknown_top = set(data) - {"name", "stages", "log"}
    if unknown_top:
        raise ConfigError(
            f"{p}: unknown key(s) {', '.join(sorted(unknown_top))} (known: log, name, stages)"
        )
    overrides = _mapping(overrides, "config")
    parsed: list[tuple[str, dict[str, Any]]] = []
    for i, e in enumerate(entries):
        if isinstance(e, str):
            name, params = e, {}
        elif isinstance(e, dict):
            name, params = (
                e.get("name"),
                _mapping(e.get("params"), f"{p}: stage {e.get('name')} params"),
            )
        else:
            raise ConfigError(f"{p}: stages[{i}] must be a name or a mapping with 'name'")
        if name not in STAGES:
            raise ConfigError(f"{p}: unknown stage {name!r} (known: {', '.join(sorted(STAGES))})")
        parsed.append((name, _merge(params, _mapping(overrides.get(name), f"config: {name}"))))
    unknown = set(overrides) - {n for n, _ in parsed} - {"log"}
    if unknown:
        raise ConfigError(
            f"config names stage(s) not in pipeline {p.stem}: {', '.join(sorted(unknown))}"
            f" (stages: {', '.join(n for n, _ in parsed)}; or log)"
        )
    # the log configuration is the pipeline's: top-level `log`, then `ingest: {log: ...}`
    log_dict = _merge(
        _mapping(data.get("log"), f"{p}: log"), _mapping(overrides.get("log"), "config: log")
    )
    for name, params in parsed:
        if name == "ingest" and "log" in params:
            log_dict = _merge(log_dict, _mapping(params["log"], "ingest.log"))
    log_config = from_dict(LogConfig, log_dict, "log")
    stages = []
    produced = {LOG}
    for name, params in parsed:
        spec = STAGES[name]
        if name == "ingest":
            params = {**params, "log": dataclasses.asdict(log_config)}
        missing = [i for i in spec.inputs if i not in produced]
        if missing:
            raise ConfigError(
                f"{p}: stage {name} needs {', '.join(missing)}, produced by no earlier stage"
            )
        produced.update(spec.outputs)
        stages.append(PipelineStage(spec, from_dict(spec.params, params, name)))
    return Pipeline(str(data.get("name", p.stem)), tuple(stages), log_config)


def file_digest(path: Path, whole: bool = True) -> str:
    """Content hash of a file or folder; a large log (``whole=False``) by size, mtime and its
    first and last MiB."""
    h = hashlib.sha256()
    if path.is_dir():
        for f in sorted(path.rglob("*")):
            if f.is_file():
                h.update(str(f.relative_to(path)).encode())
                h.update(file_digest(f, whole).encode())
        return h.hexdigest()
    st = path.stat()
    h.update(f"{st.st_size}".encode())
    with path.open("rb") as f:
        if whole or st.st_size <= 4 << 20:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        else:
            h.update(f"{st.st_mtime_ns}".encode())
            h.update(f.read(1 << 20))
            f.seek(-(1 << 20), 2)
            h.update(f.read())
    return h.hexdigest()


def _digest_or_dash(path: Path | None, whole: bool = True) -> bytes:
    return file_digest(path, whole).encode() if path is not None and path.exists() else b"-"


def _jsonable(obj: Any) -> Any:
    return dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else obj


def stage_key(
    spec: StageSpec,
    params: Any,
    log_path: Path | None,
    out: Path,
    log_config: LogConfig | None = None,
    log_digest: bytes | None = None,
) -> str:
    """The cache key of ``spec`` with ``params`` on ``log_path`` in ``out``."""
    h = hashlib.sha256()
    h.update(code_digest(spec.run, spec.modules)[0].encode())
    h.update(json.dumps(_jsonable(params), sort_keys=True, default=str).encode())
    if spec.reads_log:
        h.update(json.dumps(_jsonable(log_config or LogConfig()), sort_keys=True).encode())
    for f in spec.key_files(params, log_path) if spec.key_files else []:
        h.update(str(Path(f).name).encode())
        h.update(_digest_or_dash(Path(f)))
    for name in (*spec.inputs, *spec.optional):
        h.update(name.encode())
        if name == LOG:
            h.update(log_digest if log_digest is not None else _digest_or_dash(log_path, False))
        else:
            h.update(_digest_or_dash(out / name))
    return h.hexdigest()


def _stamp(p: Path) -> list[int]:
    st = p.stat()
    return [st.st_size, st.st_mtime_ns]


def _remove(out: Path, names: tuple[str, ...] | list[str]) -> None:
    for n in names:
        p = out / n
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


def clean_temporaries(out: Path) -> int:
    """Remove temporary files (``.NAME.*.tmp``) a killed writer left in ``out``; their count."""
    n = 0
    for d in (out, out / STATE_DIR, out / "plots"):
        for f in d.glob(".*.tmp") if d.is_dir() else []:
            with contextlib.suppress(OSError):
                f.unlink()
                n += 1
    return n


def _all_outputs() -> list[str]:
    return sorted({o for s in STAGES.values() for o in s.outputs} | set(EXTRA_OUTPUTS))


def _retarget(out: Path, state: Path, log_path: Path | None, log_digest: bytes) -> bool:
    """Forget every earlier result when ``out`` held a run on another log (or another version of
    it); write this run's manifest. True when something was removed."""
    manifest = state / MANIFEST
    now = {"log": str(log_path.resolve()) if log_path else None, "log_digest": log_digest.decode()}
    try:
        if json.loads(manifest.read_text()) == now:
            return False
    except (OSError, ValueError):
        pass
    had = [o for o in _all_outputs() if (out / o).exists()] + list(state.glob("*.json"))
    _remove(out, _all_outputs())
    for r in state.glob("*.json"):
        r.unlink(missing_ok=True)
    with atomic_path(manifest) as tmp:
        tmp.write_text(json.dumps(now))
    return bool(had)


def _cached(rec_path: Path, key: str, out: Path, spec: StageSpec) -> dict | None:
    try:
        rec = json.loads(rec_path.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("key") != key:
        return None
    stamps = rec.get("outputs", {})
    for o in spec.outputs:
        p = out / o
        if not p.exists() or stamps.get(o) != _stamp(p):
            return None
    return rec


def _execute(spec: StageSpec, ctx: StageContext) -> tuple[bool, float, str]:
    """Run one stage: (succeeded, seconds, the reason it failed)."""
    t0 = time.perf_counter()
    try:
        spec.run(ctx)
        missing = [o for o in spec.outputs if not (ctx.out / o).exists()]
        if missing:
            raise RuntimeError(f"stage {spec.name} did not write {', '.join(missing)}")
    except Exception as exc:  # noqa: BLE001 - one stage's failure must not stop the others
        if isinstance(exc, DoorlogError):
            reason = str(exc)
        else:  # a bug, not bad input: say so, keep the traceback in the debug log
            log.debug("stage %s crashed", spec.name, exc_info=True)
            reason = f"internal error: {type(exc).__name__}: {exc}"
        return False, time.perf_counter() - t0, reason
    return True, time.perf_counter() - t0, ""


def run_pipeline(
    pipeline: Pipeline,
    log_path: Path | None,
    out: Path,
    force: bool = False,
    from_stage: str | None = None,
    on_stage: Callable[[StageRecord], None] | None = None,
) -> RunResult:
    """Run ``pipeline`` on ``log_path`` into ``out``; failures stop dependent stages only."""
    if from_stage is not None and from_stage not in pipeline.names:
        raise DoorlogError(
            f"--from {from_stage}: not a stage of {pipeline.name} ({', '.join(pipeline.names)})"
        )
    if log_path is not None and not log_path.exists():
        raise DoorlogError(f"{log_path}: no such file or directory")
    with folder_lock(out, f"doorlog run {log_path}"), message_cache():
        return _run_locked(pipeline, log_path, out, force, from_stage, on_stage)


def _run_locked(
    pipeline: Pipeline,
    log_path: Path | None,
    out: Path,
    force: bool,
    from_stage: str | None,
    on_stage: Callable[[StageRecord], None] | None,
) -> RunResult:
    state = out / STATE_DIR
    state.mkdir(parents=True, exist_ok=True)
    n_tmp = clean_temporaries(out)
    if n_tmp:
        log.info("removed %d temporary file(s) of an interrupted run in %s", n_tmp, out)
    overlap.clean_staging(state)
    log_digest = _digest_or_dash(log_path, False)
    if _retarget(out, state, log_path, log_digest):
        log.info("%s held results of another log: removed", out)
    records: list[StageRecord] = []
    unavailable: set[str] = set()  # outputs of failed or skipped stages
    rerun = force

    def emit(rec: StageRecord) -> None:
        records.append(rec)
        if on_stage:
            on_stage(rec)

    prepared: dict[str, overlap.Staged] = {}  # stages run beside the one before them
    stages = list(pipeline.stages)
    try:
        for i, ps in enumerate(stages):
            spec = ps.spec
            if from_stage == spec.name:
                rerun = True
            rec_path = state / f"{spec.name}.json"
            blocked = [x for x in spec.inputs if x in unavailable]
            if blocked:
                rec_path.unlink(missing_ok=True)
                _remove(out, spec.outputs)
                unavailable.update(spec.outputs)
                reason = f"needs {', '.join(blocked)} (failed upstream)"
                emit(StageRecord(spec.name, "skipped", reason=reason))
                continue
            key = stage_key(spec, ps.params, log_path, out, pipeline.log_config, log_digest)
            if not rerun and (rec := _cached(rec_path, key, out, spec)) is not None:
                seconds, warnings = rec.get("seconds", 0.0), rec.get("warnings", [])
                emit(StageRecord(spec.name, "cached", seconds, warnings=warnings))
                continue
            # from here on the old results are gone: a kill now leaves the stage to be redone
            rec_path.unlink(missing_ok=True)
            _remove(out, spec.outputs)
            ctx = StageContext(log_path, out, ps.params, pipeline.log_config)
            staged = prepared.pop(spec.name, None)
            side = overlap.partner(stages, i, unavailable)
            if staged is not None and staged.adopt(out):
                ctx, (ok, dt, reason) = staged.ctx, (True, staged.seconds, "")
            elif side is not None:
                (ok, dt, reason), prepared[side.spec.name] = overlap.side_by_side(
                    spec, ctx, side, state, _execute
                )
            else:
                ok, dt, reason = _execute(spec, ctx)
            trim()  # what the stage freed goes back to the OS, not into the next one's peak
            if not ok:
                _remove(out, spec.outputs)
                unavailable.update(spec.outputs)
                log.error("stage %s failed: %s", spec.name, reason)
                emit(StageRecord(spec.name, "failed", dt, reason, ctx.warnings))
                continue
            rec = {
                "key": key,
                "seconds": dt,
                "warnings": ctx.warnings,
                "outputs": {o: _stamp(out / o) for o in spec.outputs},
            }
            with atomic_path(rec_path) as tmp:
                tmp.write_text(json.dumps(rec))
            emit(StageRecord(spec.name, "done", dt, warnings=ctx.warnings))
    finally:
        for st in prepared.values():
            st.drop()
    return RunResult(out, records)
