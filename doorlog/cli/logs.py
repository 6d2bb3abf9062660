"""``doorlog info``, ``doorlog frames`` and ``doorlog export-tum``: what a log holds, its
assembled RGB-D frames, and poses for evo and kiss-icp."""

from __future__ import annotations

from pathlib import Path

import typer

from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.util.progress import progress


def register(app: typer.Typer) -> None:
    app.command("info")(info)
    app.command("frames")(frames)
    app.command("export-tum")(export_tum)


def info(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    as_json: JsonOpt = False,
) -> None:
    """Format, size, compression, time span, message total, and per topic the message type,
    count and rate of a log (what ``mcap info`` and ``ros2 bag info`` show)."""
    from doorlog.io import open_log

    with open_log(log) as reader:
        s = reader.summary()
    if as_json:
        emit(s.to_json())
        return
    from doorlog.io.base import utc

    typer.echo(f"path:        {s.path}")
    typer.echo(f"format:      {s.format}")
    typer.echo(f"size:        {_size(s.size_bytes)}")
    typer.echo(f"compression: {s.compression}")
    typer.echo(f"start:       {utc(s.start_ns)} ({s.start_ns} ns)")
    typer.echo(f"end:         {utc(s.end_ns)} ({s.end_ns} ns)")
    typer.echo(f"duration:    {s.duration_s:.3f} s")
    typer.echo(f"messages:    {s.messages}")
    width = max((len(t) for t in s.topics), default=5)
    typer.echo(f"{'topic':<{width}}  {'type':<34} {'count':>7} {'rate':>9}")
    for topic, t in sorted(s.topics.items()):
        typer.echo(f"{topic:<{width}}  {t.type:<34} {t.count:7d} {s.rate_hz(topic):6.2f} Hz")


def _size(n: int) -> str:
    """Bytes in B, KiB, MiB or GiB."""
    for unit in ("B", "KiB", "MiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"


def frames(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output Parquet file."),
    log_config: Path | None = typer.Option(
        None, "--log-config", help="Log layout YAML (topics, frames; see configs/hsr.yaml)."
    ),
    as_json: JsonOpt = False,
) -> None:
    """One row per assembled RGB-D frame: stamps, sizes, depth validity, camera pose in odom."""
    from doorlog.config import LogConfig, load_config
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    cfg = load_config(LogConfig, log_config)
    with open_log(log) as reader:
        n = reader.summary().topics
        total = next((n[t].count for t in cfg.topics.rgb if t in n), None)
        with progress(total=total, desc="frames", unit="frame") as bar:
            df = frame_table(reader, cfg, on_frame=lambda: bar.update(1))
        warnings = list(reader.warnings)
    from doorlog.schemas import FRAMES, write_table

    write_table(df, out, FRAMES)
    if as_json:
        with_tf = int((df["tf_status"] == "ok").sum()) if len(df) else 0
        emit({"out": out, "frames": len(df), "with_tf": with_tf, "warnings": warnings})
        return
    if warnings:
        typer.echo(f"{len(warnings)} warning(s), see above", err=True)
    typer.echo(f"{len(df)} frames -> {out}")


def export_tum(
    source: Path = typer.Argument(
        ...,
        help="A trajectory.parquet, robot_trajectory.parquet or frames.parquet, or the output "
        "folder of `doorlog run` (its trajectory.parquet; frames.parquet for --pose camera).",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output TUM file (e.g. handle.tum)."),
    pose: str | None = typer.Option(
        None,
        "--pose",
        help="handle (trajectory tables: the handle position), palm (the robot hand by FK) or "
        "camera (frames tables); default: camera for frames, else handle.",
    ),
    as_json: JsonOpt = False,
) -> None:
    """Write poses in odom as a TUM trajectory (`stamp x y z qx qy qz qw`), for evo and kiss-icp.

    Rows without a position (frames without TF) are left out. Handle orientations are a human
    demo's perceived handle frame, else the palm's (the hand holds the handle), else the identity;
    the JSON's `orientation` says which.
    """
    import pandas as pd

    from doorlog.errors import DoorlogError
    from doorlog.io.tum import default_pose, poses_of, write_tum

    if source.is_dir():
        source = source / ("frames.parquet" if pose == "camera" else "trajectory.parquet")
    if not source.is_file():
        raise DoorlogError(f"{source}: no such file")
    try:
        df = pd.read_parquet(source)
    except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
        raise DoorlogError(f"{source}: not a readable Parquet file ({exc})") from None
    poses = poses_of(df, pose or default_pose(df))
    if not len(poses.stamp_ns):
        raise DoorlogError(f"{source}: no row with a position to export")
    write_tum(out, poses)
    result = {
        "out": str(out),
        "source": str(source),
        "pose": pose or default_pose(df),
        "poses": int(len(poses.stamp_ns)),
        "dropped": poses.dropped,
        "orientation": poses.orientation,
    }
    if as_json:
        emit(result)
        return
    more = f", {poses.dropped} without a position left out" if poses.dropped else ""
    typer.echo(f"{result['poses']} {result['pose']} poses ({poses.orientation}) -> {out}{more}")
