"""Batches: one pipeline run per log, on local processes or Ray tasks, then gathered tables.

Layout of ``DIR``: ``logs/<log_id>/`` (each log's stage outputs and cache), ``summary.parquet``
(status, reason and seconds per log and stage), and ``datasets/<table>/log_id=<id>/part-0.parquet``
(every Parquet output of the per-log runs, Hive-partitioned by log id: one call reads a table with
pandas ``read_parquet``, pyarrow ``dataset`` or DuckDB ``read_parquet(..., hive_partitioning=1)``).
A failed log never stops the others.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from doorlog.errors import DoorlogError
from doorlog.schemas import SUMMARY, write_table

log = logging.getLogger(__name__)

LOG_SUFFIXES = (".mcap", ".bag")  # lower case; file names are matched case-insensitively


def discover(inputs: Iterable[Path]) -> list[Path]:
    """Log files and ROS 2 bag folders among ``inputs`` (directories searched recursively).

    In a directory, files ending in one of :data:`LOG_SUFFIXES` in any case (``.mcap``, ``.MCAP``,
    ``.Bag``) are logs; files named explicitly are taken whatever their name."""
    found: list[Path] = []
    for inp in inputs:
        p = Path(inp)
        if not p.exists():
            raise DoorlogError(f"{p}: no such file or directory")
        if p.is_dir() and (p / "metadata.yaml").is_file():
            found.append(p)
        elif p.is_dir():
            bags = sorted(d.parent for d in p.rglob("metadata.yaml"))
            found.extend(bags)
            for f in sorted(p.rglob("*")):
                if (
                    f.is_file()
                    and f.suffix.lower() in LOG_SUFFIXES
                    and not any(b in f.parents for b in bags)
                ):
                    if not f.name.startswith("."):
                        found.append(f)
        else:
            found.append(p)
    unique: dict[str, Path] = {}
    for f in found:
        unique.setdefault(str(f.resolve()), f)
    return list(unique.values())


def log_id(path: Path) -> str:
    """A readable, stable id: the log's name and a short hash of its absolute path."""
    stem = path.name.split(".")[0] if path.is_file() else path.name
    digest = hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in stem)
    return f"{safe}-{digest}"


@dataclass(frozen=True)
class LogJob:
    log: str
    log_id: str
    out: str
    pipeline: str
    overrides: dict[str, Any]
    force: bool = False


def run_job(job: LogJob) -> list[dict[str, Any]]:
    """Run one log's pipeline; never raises: failures become summary rows."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ["DOORLOG_QUIET"] = "1"
    from doorlog.pipeline.engine import load_pipeline, run_pipeline

    t0 = time.perf_counter()
    base = {"log_id": job.log_id, "log": job.log}
    if "torch" in sys.modules:  # imported later, torch reads OMP_NUM_THREADS itself
        sys.modules["torch"].set_num_threads(1)
    try:
        pipe = load_pipeline(job.pipeline, job.overrides)
        res = run_pipeline(pipe, Path(job.log), Path(job.out), force=job.force)
    except DoorlogError as exc:
        return [
            {
                **base,
                "stage": "(log)",
                "status": "failed",
                "reason": str(exc),
                "seconds": time.perf_counter() - t0,
                "n_warnings": 0,
            }
        ]
    except Exception as exc:  # noqa: BLE001 - a crash in one log must not stop the batch
        tb = traceback.format_exc(limit=3).strip().splitlines()[-1]
        return [
            {
                **base,
                "stage": "(log)",
                "status": "failed",
                "reason": f"internal error: {exc!r} ({tb})",
                "seconds": time.perf_counter() - t0,
                "n_warnings": 0,
            }
        ]
    rows = [
        {
            **base,
            "stage": r.stage,
            "status": r.status,
            "reason": r.reason or "; ".join(r.warnings[:3]),
            "seconds": r.seconds,
            "n_warnings": len(r.warnings),
        }
        for r in res.records
    ]
    failed = [f"{r.stage}: {r.reason}" for r in res.unfinished]
    rows.append(
        {
            **base,
            "stage": "(log)",
            "status": "ok" if res.ok else "failed",
            "reason": "; ".join(failed),
            "seconds": time.perf_counter() - t0,
            "n_warnings": sum(r["n_warnings"] for r in rows),
        }
    )
    return rows


def _local(
    jobs: Sequence[LogJob], workers: int, on_done: Callable[[], None]
) -> list[list[dict[str, Any]]]:
    if workers <= 1:
        out = []
        for j in jobs:
            out.append(run_job(j))
            on_done()
        return out
    results: dict[int, list[dict[str, Any]]] = {}
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as ex:
        futs = {ex.submit(run_job, j): i for i, j in enumerate(jobs)}
        for f in as_completed(futs):
            results[futs[f]] = f.result()
            on_done()
    return [results[i] for i in range(len(jobs))]


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A clear error, instead of Ray's minutes of retries, when nothing listens at ``host:port``
    (``auto`` and ``ray://`` client addresses are left to Ray)."""
    from doorlog.util.net import not_listening

    if address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise DoorlogError(f"--address {address!r}: expected HOST:PORT of a Ray head (or auto)")
    if (why := not_listening(host, int(port), timeout_s)) is not None:
        raise DoorlogError(
            f"no Ray cluster at {address} ({why}); start one with `ray start --head` "
            "(docs/pipeline.md)"
        )


def _ray(
    jobs: Sequence[LogJob], workers: int, address: str | None, on_done: Callable[[], None]
) -> list[list[dict[str, Any]]]:
    try:
        import ray
    except ImportError:
        raise DoorlogError("the ray executor needs the 'ray' package (pip install ray)") from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "logging_level": logging.ERROR,
        }
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = max(1, workers)
        kwargs["runtime_env"] = {"env_vars": {"OMP_NUM_THREADS": "1", "DOORLOG_QUIET": "1"}}
        ray.init(**kwargs)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        refs = [task.remote(j) for j in jobs]
        index = {r: i for i, r in enumerate(refs)}
        results: dict[int, list[dict[str, Any]]] = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                results[index[r]] = ray.get(r)
                on_done()
        return [results[i] for i in range(len(jobs))]
    finally:
        if started:
            ray.shutdown()


def gather(out: Path, ids: Sequence[str]) -> list[str]:
    """Every per-log Parquet output as ``datasets/<table>/log_id=<id>/part-0.parquet``, each in
    its table's schema (:mod:`doorlog.schemas`; empty tables are left out), so a table reads in
    one call with pandas, pyarrow or DuckDB. The folder is rebuilt from these logs' current outputs
    only (written beside, then swapped in), so a log that failed or left the batch keeps no rows."""
    import pyarrow.parquet as pq

    from doorlog.schemas import SCHEMAS

    per_table: dict[str, list[tuple[str, object]]] = {}
    for lid in ids:
        for f in sorted((out / "logs" / lid).glob("*.parquet")):
            if f.stem not in SCHEMAS:
                continue  # not a stage output (e.g. a simulated log's truth beside it)
            t = pq.read_table(f)
            if t.num_rows:
                per_table.setdefault(f.stem, []).append((lid, t))
    final = out / "datasets"
    ds = out / ".datasets.new"
    shutil.rmtree(ds, ignore_errors=True)
    ds.mkdir(parents=True)
    for table, parts in per_table.items():
        schema = SCHEMAS[table].arrow()
        for lid, t in parts:
            dest = ds / table / f"log_id={lid}" / "part-0.parquet"
            dest.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(t.select(schema.names).cast(schema), dest)
    old = out / ".datasets.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        os.replace(final, old)
    os.replace(ds, final)
    shutil.rmtree(old, ignore_errors=True)
    return sorted(per_table)


def run_batch(
    inputs: Sequence[Path],
    out: Path,
    pipeline: str = "default",
    overrides: dict[str, Any] | None = None,
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    force: bool = False,
    on_done: Callable[[], None] | None = None,
) -> pd.DataFrame:
    """Run the pipeline on every log of ``inputs``; write and return the summary table."""
    from doorlog.pipeline.engine import load_pipeline
    from doorlog.pipeline.lock import folder_lock

    pipe = load_pipeline(pipeline, overrides)  # a bad pipeline or config fails once, before any log
    art = next((s.params.config for s in pipe.stages if s.spec.name == "articulation"), None)
    logs = discover(inputs)
    if not logs:
        raise DoorlogError("no logs found in the inputs (*.mcap, *.bag, ROS 2 bag folders)")
    if executor not in ("local", "ray"):
        raise DoorlogError(f"unknown executor {executor!r} (local or ray)")
    if executor == "ray" and address:
        _check_reachable(address)  # before the output folder is touched
    with folder_lock(out, f"doorlog batch ({len(logs)} logs)"):
        return _run_batch_locked(
            logs, out, pipeline, overrides, executor, workers, address, force, on_done, art
        )


def _run_batch_locked(
    logs: list[Path],
    out: Path,
    pipeline: str,
    overrides: dict[str, Any] | None,
    executor: str,
    workers: int,
    address: str | None,
    force: bool,
    on_done: Callable[[], None] | None,
    art_cfg: Any = None,
) -> pd.DataFrame:
    from doorlog.pipeline.engine import clean_temporaries

    clean_temporaries(out)
    jobs = [
        LogJob(str(p), log_id(p), str(out / "logs" / log_id(p)), pipeline, overrides or {}, force)
        for p in logs
    ]
    done = on_done or (lambda: None)
    if executor == "local":
        results = _local(jobs, workers, done)
    elif executor == "ray":
        results = _ray(jobs, workers, address, done)
    else:
        raise DoorlogError(f"unknown executor {executor!r} (local or ray)")
    rows = [r for rs in results for r in rs]
    summary = SUMMARY.conform(pd.DataFrame(rows, columns=SUMMARY.names))
    write_table(summary, out / SUMMARY.file, SUMMARY)
    gather(out, [j.log_id for j in jobs])
    from doorlog.pipeline.knowledge import update_knowledge

    knowledge = update_knowledge(out, [j.log_id for j in jobs], art_cfg)
    write_batch_report(out, summary, knowledge)
    return summary


KNOWLEDGE_COLUMNS = ["log_id", "start", "door_id", "kind", "revisit", "prior", "prior_kind",
                     "model", "model_without", "model_with", "n_observations",
                     "n_needed_without", "n_needed_with", "status"]  # fmt: skip


def knowledge_lines(knowledge: pd.DataFrame) -> list[str]:
    """The report's knowledge section: medians per prior, then one row per log."""
    from doorlog.report.report import markdown_table

    if not len(knowledge):
        return ["(no opened doors)", ""]
    lines = []
    for prior, what in (("map", "revisits"), ("class", "with class priors")):
        sub = knowledge[knowledge.prior == prior]
        if len(sub):  # never settled counts as every observation
            wo = np.where(sub.n_needed_without > 0, sub.n_needed_without, sub.n_observations)
            wi = np.where(sub.n_needed_with > 0, sub.n_needed_with, sub.n_observations)
            lines.append(f"- {len(sub)} {what}: median {np.median(wo):.0f} observations needed "
                         f"without, {np.median(wi):.0f} with")  # fmt: skip
    table = knowledge.assign(
        start=pd.to_datetime(knowledge.start_ns, unit="ns", utc=True).dt.strftime(
            "%Y-%m-%d %H:%M:%S"
        )
    )
    return [*lines, "", markdown_table(table[KNOWLEDGE_COLUMNS]), ""]


def write_batch_report(out: Path, summary: pd.DataFrame, knowledge: pd.DataFrame) -> Path:
    """``DIR/report.md``: per log status and time, and what earlier logs taught later ones."""
    from doorlog.report.report import markdown_table
    from doorlog.util.atomic import atomic_path

    per_log = summary[summary.stage == "(log)"][
        ["log_id", "status", "seconds", "n_warnings", "reason"]
    ]
    lines = [
        "# doorlog batch report",
        "",
        f"{int((per_log.status == 'ok').sum())} of {len(per_log)} logs ok.",
        "",
        "## Logs",
        "",
        markdown_table(per_log),
        "",
        "## Knowledge across logs (in time order)",
        "",
        "Observations the model selection needed (the final model kept with posterior >= 0.9; "
        "-1: never) without and with a prior: the semantic map's door (a revisit) or the class "
        "priors of the kind the door's front suggests.",
        "",
        *knowledge_lines(knowledge),
    ]
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text("\n".join(lines))
    return out / "report.md"


__all__ = ["LogJob", "discover", "gather", "log_id", "run_batch", "run_job"]
