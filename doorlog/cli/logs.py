"""``doorlog info`` and ``doorlog frames``: what a log holds, and its assembled RGB-D frames."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from doorlog.util.progress import progress


def register(app: typer.Typer) -> None:
    app.command("info")(info)
    app.command("frames")(frames)


def info(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    as_json: bool = typer.Option(False, "--json", help="Print exactly one JSON object."),
) -> None:
    """Format, size, compression, time span, message total, and per topic the message type,
    count and rate of a log (what ``mcap info`` and ``ros2 bag info`` show)."""
    from doorlog.io import open_log

    with open_log(log) as reader:
        s = reader.summary()
    if as_json:
        typer.echo(json.dumps(s.to_json()))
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
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML config (topics, frames)."
    ),
) -> None:
    """One row per assembled RGB-D frame: stamps, sizes, depth validity, camera pose in odom."""
    from doorlog.config import LogConfig, load_config
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    cfg = load_config(LogConfig, config)
    with open_log(log) as reader:
        n = reader.summary().topics
        total = next((n[t].count for t in cfg.topics.rgb if t in n), None)
        with progress(total=total, desc="frames", unit="frame") as bar:
            df = frame_table(reader, cfg, on_frame=lambda: bar.update(1))
        warnings = list(reader.warnings)
    from doorlog.schemas import FRAMES, write_table

    write_table(df, out, FRAMES)
    if warnings:
        typer.echo(f"{len(warnings)} warning(s), see above", err=True)
    typer.echo(f"{len(df)} frames -> {out}")
