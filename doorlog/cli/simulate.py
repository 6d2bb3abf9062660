"""``doorlog simulate``: write a simulated HSR door-opening log (MCAP) and its ground truth."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer

from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.errors import ConfigError

log = logging.getLogger(__name__)

CompressionOpt = Annotated[
    str,
    typer.Option(
        "--compression",
        help="Chunk compression: lz4 (fast to write and read), zstd (about 30 % smaller, 2x "
        "slower to read), none.",
    ),
]


def parse_start(text: str) -> int:
    """``--start``: an integer (ns since the epoch) or an ISO 8601 time (UTC without a zone)."""
    import datetime as dt

    value = text.strip()
    if value.lstrip("-").isdigit():
        ns = int(value)
    else:
        try:
            when = dt.datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError:
            raise ConfigError(
                f"--start {text!r}: expected ns since the epoch or an ISO 8601 time"
            ) from None
        if when.tzinfo is None:
            when = when.replace(tzinfo=dt.UTC)
        delta = when - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
        ns = (delta.days * 86_400 + delta.seconds) * 10**9 + delta.microseconds * 1000
    if not 0 <= ns < (2**31 - 600) * 10**9:  # ROS time: int32 seconds, and a 10 min session
        raise ConfigError(f"--start {text!r}: must be between 1970 and 2038-01-19")
    return ns


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""

    @app.command("simulate")
    def simulate_cmd(
        scenario: str = typer.Option(
            ...,
            "--scenario",
            "-s",
            help=(
                "drawer, cabinet-left, cabinet-right, refrigerator, room-door, human-demo, "
                "human-demo-moving."
            ),
        ),
        out: Path = typer.Option(..., "--out", "-o", help="Output log, e.g. session.mcap."),
        seed: int = typer.Option(0, "--seed", help="Session seed (robot start, noise, choices)."),
        scene_seed: int | None = typer.Option(
            None, "--scene-seed", help="Scene seed (room, doors, handles); default: --seed."
        ),
        duration: float | None = typer.Option(None, "--duration", help="Seconds (default 30)."),
        fps: float | None = typer.Option(None, "--fps", help="RGB-D frame rate (default 15)."),
        width: int | None = typer.Option(None, "--width", help="Image width (scales intrinsics)."),
        height: int | None = typer.Option(None, "--height", help="Image height."),
        config: Path | None = typer.Option(
            None, "--config", "-c", help="Simulator YAML (default: configs/simulator.yaml values)."
        ),
        compressed: bool = typer.Option(
            False,
            "--compressed",
            help=("Also write JPEG .../compressed and PNG .../compressedDepth images."),
        ),
        pointcloud: bool = typer.Option(
            False,
            "--pointcloud",
            help=("Also write the organized cloud .../depth_registered/rectified_points."),
        ),
        no_tf: bool = typer.Option(
            False, "--no-tf", help=("Leave out /tf and /tf_static (a hand-held-like recording).")
        ),
        compression: CompressionOpt = "lz4",
        start: str | None = typer.Option(
            None,
            "--start",
            help=(
                "First stamp: ns since the epoch or an ISO 8601 time (UTC without a zone); "
                "default: `session.start_stamp_ns` + `--seed` days + `--scene-seed` seconds."
            ),
        ),
        as_json: JsonOpt = False,
    ) -> None:
        """Simulate an HSR session (or a human demonstration) and write an MCAP log.

        Beside OUT it writes the ground truth: OUT.truth.parquet (per-frame boxes),
        .truth.doors.parquet (articulations), .truth.trajectory.parquet (handle trajectory) and
        .truth.events.parquet; see docs/simulator.md.
        """
        from doorlog.sim.config import load_config
        from doorlog.sim.scene import SCENARIOS
        from doorlog.sim.simulate import SimOptions, simulate

        if scenario not in SCENARIOS:
            raise ConfigError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
        if out.suffix != ".mcap":
            raise ConfigError(f"--out must end in .mcap, got {out}")
        cfg = load_config(config)
        opts = SimOptions(
            scenario,
            seed=seed,
            scene_seed=scene_seed,
            duration=duration,
            fps=fps,
            width=width,
            height=height,
            compressed=compressed,
            pointcloud=pointcloud,
            tf=not no_tf,
            start_ns=None if start is None else parse_start(start),
            compression=compression,
        )
        import signal

        def _stop(signum, frame):  # a terminated run cleans up like an interrupted one
            raise KeyboardInterrupt

        previous = signal.signal(signal.SIGTERM, _stop)
        try:
            res = simulate(opts, cfg, out, progress=True)
        finally:
            signal.signal(signal.SIGTERM, previous)
        if as_json:
            emit({"log": res.path, "truth": res.truth, "frames": res.frames,
                  "messages": res.messages, "target": res.target, "seconds": res.seconds,
                  "frames_per_s": res.fps})  # fmt: skip
            return
        typer.echo(
            f"wrote {res.path} ({res.frames} frames, {res.messages} messages, target "
            f"{res.target}) in {res.seconds:.1f} s ({res.fps:.1f} frames/s); truth "
            f"{res.truth['boxes'].name} and siblings"
        )
