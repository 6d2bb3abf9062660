"""``doorlog run``: the main job, a staged pipeline from one log to reports."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer

from doorlog.cli import exitcodes
from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.errors import DoorlogError

DEFAULT_SCENARIO = "cabinet-left"


def register(app: typer.Typer) -> None:
    app.command("run")(run)
    app.command("batch")(batch)
    app.command("view")(view)


def _simulate_default(out: Path) -> Path:
    """The embedded default: a simulated HSR session (with ground truth) written into ``out``."""
    from doorlog.sim.simulate import SimOptions, simulate

    path = out / "session.mcap"
    if not path.exists():
        typer.echo(f"simulating the default HSR session ({DEFAULT_SCENARIO}) -> {path}", err=True)
        simulate(SimOptions(DEFAULT_SCENARIO, seed=0), out=path, progress=True)
    return path


def run(
    log: Path | None = typer.Argument(
        None, help="Log to process; without one a default HSR session is simulated."
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Output folder (stage outputs, cache, report)."
    ),
    pipeline: str = typer.Option(
        "default", "--pipeline", "-p", help="Pipeline name in pipelines/ or a YAML path."
    ),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML of per-stage parameters, keyed by stage."
    ),
    force: bool = typer.Option(False, "--force", help="Re-run every stage, ignoring the cache."),
    from_stage: str | None = typer.Option(None, "--from", help="Re-run from this stage on."),
    as_json: JsonOpt = False,
) -> None:
    """Run a pipeline over LOG: every stage cached and resumable, results as Parquet in OUT."""
    from doorlog.config import load_yaml
    from doorlog.pipeline import load_pipeline, run_pipeline
    from doorlog.pipeline.lock import folder_lock

    pipe = load_pipeline(pipeline, load_yaml(config))  # the whole config is checked first
    if log is not None and not log.exists():
        raise DoorlogError(f"{log}: no such file or directory")

    def show(rec) -> None:
        extra = f" ({rec.reason})" if rec.reason else ""
        typer.echo(f"  {rec.stage:<14} {rec.status:<7} {rec.seconds:6.2f} s{extra}", err=True)

    with folder_lock(out):
        log_path = log if log is not None else _simulate_default(out)
        typer.echo(f"pipeline {pipe.name}: {' -> '.join(pipe.names)}", err=True)
        result = run_pipeline(
            pipe, log_path, out, force=force, from_stage=from_stage, on_stage=show
        )
    files = {n: out / f for n, f in (("report", "report.md"), ("recording", "recording.rrd"))}
    files = {n: f for n, f in files.items() if f.exists()}
    if as_json:
        emit({"out": out, "log": log_path, "pipeline": pipe.name, "ok": result.ok,
              "stages": [dataclasses.asdict(r) for r in result.records], **files})  # fmt: skip
    else:
        typer.echo(f"outputs in {out}")
        for name, f in files.items():
            what = "recording (open with: rerun FILE)" if name == "recording" else name
            typer.echo(f"{what}: {f}")
    if not result.ok:
        failed = [r.stage for r in result.unfinished]
        typer.echo(f"doorlog: {len(failed)} stage(s) did not finish: {', '.join(failed)}", err=True)
        raise typer.Exit(exitcodes.FAILED)


def batch(
    inputs: list[Path] = typer.Argument(
        ..., help="Logs, ROS 2 bag folders, or directories searched recursively."
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Output folder: `logs/ID/`, summary.parquet, datasets/."
    ),
    pipeline: str = typer.Option(
        "default", "--pipeline", "-p", help="Pipeline name in pipelines/ or a YAML path."
    ),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML of per-stage parameters, keyed by stage."
    ),
    executor: str = typer.Option("local", "--executor", "-e", help="local (processes) or ray."),
    workers: int = typer.Option(
        1, "--workers", "-w", min=1, help="Parallel per-log jobs (one thread each)."
    ),
    address: str | None = typer.Option(
        None, "--address", help="Ray cluster address (default: a local Ray)."
    ),
    force: bool = typer.Option(False, "--force", help="Re-run every stage, ignoring caches."),
    as_json: JsonOpt = False,
) -> None:
    """Run a pipeline over many logs; a failed log never stops the others."""
    from doorlog.config import load_yaml
    from doorlog.pipeline.batch import discover, run_batch
    from doorlog.util.progress import progress

    n = len(discover(inputs))
    with progress(total=n, desc="logs", unit="log") as bar:
        summary = run_batch(
            inputs,
            out,
            pipeline,
            load_yaml(config),
            executor,
            workers,
            address,
            force,
            on_done=lambda: bar.update(1),
        )
    per_log = summary[summary.stage == "(log)"]
    ok = int((per_log.status == "ok").sum())
    failed = per_log[per_log.status != "ok"]
    if as_json:
        emit({"out": out, "summary": out / "summary.parquet", "logs": len(per_log), "ok": ok,
              "failed": [{"log": r.log, "reason": r.reason} for _, r in failed.iterrows()]})  # fmt: skip
    else:
        typer.echo(f"{ok} of {len(per_log)} logs ok; summary: {out / 'summary.parquet'}")
    for _, r in failed.iterrows():
        typer.echo(f"  failed: {r.log}: {r.reason}", err=True)
    if len(failed):
        typer.echo(f"doorlog: {len(failed)} of {len(per_log)} logs failed", err=True)
        raise typer.Exit(exitcodes.FAILED)


def view(
    folder: Path = typer.Argument(..., help="Output folder of `doorlog run`."),
    save: Path | None = typer.Option(
        None, "--save", help="Write the recording here (default: FOLDER/recording.rrd)."
    ),
    log: Path | None = typer.Option(
        None, "--log", help="The log (default: the one info.json names)."
    ),
    every: int = typer.Option(1, "--every", min=1, help="Log every n-th camera image."),
    depth_every: int = typer.Option(
        8, "--depth-every", min=1, help="Depth on every n-th frame (the bulk of the file)."
    ),
    depth_scale: float = typer.Option(
        1.0,
        "--depth-scale",
        min=0.05,
        max=1.0,
        help="Depth resolution, a fraction of the image's (below 1: under a pinhole of its own).",
    ),
    spawn: bool = typer.Option(False, "--spawn", help="Also show it in a new rerun viewer."),
    connect: str | None = typer.Option(
        None,
        "--connect",
        help="Also stream it to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.",
    ),
    as_json: JsonOpt = False,
) -> None:
    """A rerun recording of a processed log: camera with images, depth and boxes, the robot from
    its URDF, grasps, trajectory, model, wrench, with a default layout (blueprint)."""
    from doorlog.report.view import ViewOptions, build_recording

    if spawn and connect:
        raise DoorlogError("--spawn and --connect: choose one")
    path = save or folder / "recording.rrd"
    opts = ViewOptions(
        image_every=every, depth_every=depth_every, depth_scale=depth_scale, connect=connect
    )
    counts = build_recording(folder, path, log, options=opts)
    if spawn:
        _spawn_viewer(path)
    if as_json:
        emit({"recording": path, "entities": len(counts), "entries": sum(counts.values()),
              "per_entity": counts})  # fmt: skip
        return
    typer.echo(
        f"recording: {path} ({sum(counts.values())} entries in {len(counts)} entities); open it with: rerun {path}"
    )


def _spawn_viewer(path: Path) -> None:
    """Open the written recording in a new rerun viewer (rerun-sdk's ``rerun`` executable)."""
    import shutil
    import subprocess
    import sys

    exe = Path(sys.executable).parent / "rerun"
    exe = exe if exe.exists() else shutil.which("rerun")
    if exe is None:
        raise DoorlogError(f"no rerun viewer executable; open {path} with rerun yourself")
    proc = subprocess.Popen([str(exe), str(path)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        code = proc.wait(timeout=2.0)
    except subprocess.TimeoutExpired:
        return  # the viewer is up
    if code:
        typer.echo(f"warning: the rerun viewer exited with code {code} (no display?); "
                   f"the recording is in {path}", err=True)  # fmt: skip
