"""``doorlog trajectories``, ``doorlog unlatch`` and ``doorlog replan``."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    app.command("trajectories")(trajectories)
    app.command("unlatch")(unlatch)
    app.command("replan")(replan)


def _cfgs(config: Path | None):
    from doorlog.config import LogConfig, from_dict, load_yaml
    from doorlog.manip.config import ManipConfig

    data = load_yaml(config)
    log_cfg = from_dict(
        LogConfig, {k: data[k] for k in ("topics", "frames") if k in data}, str(config)
    )
    man = from_dict(
        ManipConfig, {k: v for k, v in data.items() if k not in ("topics", "frames")}, str(config)
    )
    return log_cfg, man


def _report(res) -> None:
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    for f in res.files:
        typer.echo(f"wrote {f}")


def trajectories(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    grasps: Path | None = typer.Option(
        None,
        "--grasps",
        help="grasps.parquet of the grasp stage (human demos; default OUT/grasps.parquet).",
    ),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML: topics, frames, phases, unlatch, trajectory, human."
    ),
) -> None:
    """Handle trajectory: the robot's hand by FK while it held the handle, or a human demo's moving handle."""
    from doorlog.manip.stage import run_trajectories

    log_cfg, cfg = _cfgs(config)
    _report(run_trajectories(log, out, grasps, log_cfg, cfg))


def unlatch(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML: topics, frames, phases, unlatch, trajectory."
    ),
) -> None:
    """Session phases and the unlatch analysis: turn attempts, mechanism, pull or push."""
    from doorlog.manip.stage import run_unlatch

    log_cfg, cfg = _cfgs(config)
    res = run_unlatch(log, out, log_cfg, cfg)
    s = res.summary
    typer.echo(
        f"mechanism {s['mechanism']}, {s['direction']}, {s['n_attempts']} attempt(s), {s['n_blocked']} blocked"
    )
    _report(res)


def replan(
    folder: Path = typer.Argument(
        ..., help="Output folder of `doorlog trajectories` and `doorlog unlatch`."
    ),
    urdf: Path | None = typer.Option(
        None, "--urdf", help="Robot URDF (default: the project's HSR model)."
    ),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="YAML: trajectory (grasp offset)."
    ),
) -> None:
    """Replan the opening under the door's TSR with whole-body IK; compare with what was executed."""
    from doorlog.manip.stage import run_replan

    _, cfg = _cfgs(config)
    res = run_replan(folder, urdf, cfg)
    typer.echo(f"replan: {res.summary.get('status')}")
    _report(res)
