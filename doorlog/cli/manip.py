"""``doorlog trajectories``, ``doorlog unlatch`` and ``doorlog replan``."""

from __future__ import annotations

from pathlib import Path

import typer

from doorlog.cli.jsonout import JsonOpt, emit


def register(app: typer.Typer) -> None:
    app.command("trajectories")(trajectories)
    app.command("unlatch")(unlatch)
    app.command("replan")(replan)


LOG_CONFIG_HELP = "Log layout YAML (topics, frames; see configs/hsr.yaml)."
CONFIG_HELP = (
    "Stage parameters YAML (phases, unlatch, trajectory, human, replan; see configs/manip.yaml)."
)
URDF_HELP = "Robot URDF for FK (default: the log's /robot_description, else doorlog's HSR model)."


def _cfgs(config: Path | None, log_config: Path | None = None):
    """The log layout (``--log-config``) and the manipulation settings (``--config``)."""
    from doorlog.config import LogConfig, load_config, load_yaml
    from doorlog.errors import ConfigError
    from doorlog.manip.config import ManipConfig

    data = load_yaml(config)
    misplaced = sorted(k for k in ("topics", "frames") if k in data)
    if misplaced:
        raise ConfigError(
            f"{config}: {', '.join(misplaced)} belong(s) in --log-config (configs/hsr.yaml), "
            "not --config"
        )
    return load_config(LogConfig, log_config), load_config(ManipConfig, config)


def _report(res, as_json: bool, **figures) -> None:
    """Warnings on stderr; the files written, or under ``--json`` one object with
    ``figures``, the stage summary, the files and the warnings."""
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    if as_json:
        emit({**figures, "summary": res.summary, "files": [str(f) for f in res.files],
              "warnings": list(res.warnings)})  # fmt: skip
        return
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
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    log_config: Path | None = typer.Option(None, "--log-config", help=LOG_CONFIG_HELP),
    urdf: Path | None = typer.Option(None, "--urdf", help=URDF_HELP),
    as_json: JsonOpt = False,
) -> None:
    """Handle trajectory: the robot's hand by FK while it held the handle, or a human demo's moving handle."""
    from doorlog.manip.stage import run_trajectories

    log_cfg, cfg = _cfgs(config, log_config)
    _report(run_trajectories(log, out, grasps, log_cfg, cfg, urdf), as_json)


def unlatch(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder."),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    log_config: Path | None = typer.Option(None, "--log-config", help=LOG_CONFIG_HELP),
    urdf: Path | None = typer.Option(None, "--urdf", help=URDF_HELP),
    as_json: JsonOpt = False,
) -> None:
    """Session phases and the unlatch analysis: turn attempts, mechanism, pull or push."""
    from doorlog.manip.stage import run_unlatch

    log_cfg, cfg = _cfgs(config, log_config)
    res = run_unlatch(log, out, log_cfg, cfg, urdf)
    s = res.summary
    if not as_json:
        typer.echo(
            f"mechanism {s['mechanism']}, {s['direction']}, {s['n_attempts']} attempt(s), "
            f"{s['n_blocked']} blocked"
        )
    _report(res, as_json)


def replan(
    folder: Path = typer.Argument(
        ..., help="Output folder of `doorlog trajectories` and `doorlog unlatch`."
    ),
    urdf: Path | None = typer.Option(
        None,
        "--urdf",
        help="Robot URDF for IK (default: the /robot_description of the log info.json names, "
        "else doorlog's HSR model).",
    ),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    as_json: JsonOpt = False,
) -> None:
    """Replan the opening under the door's TSR with whole-body IK, checked for collisions with the
    door panel and the scene mapped from the log's depth (OMPL's constrained planner when the IK
    path collides); compare with what was executed."""
    from doorlog.manip.stage import run_replan

    _, cfg = _cfgs(config)
    res = run_replan(folder, urdf, cfg)
    if not as_json:
        s = res.summary
        typer.echo(f"replan: {s.get('status')} (planner: {s.get('planner', 'none')})")
        if s.get("planned_min_clearance_m") is not None:
            typer.echo(
                f"clearance: planned {s['planned_min_clearance_m']:.3f} m, executed "
                f"{s.get('executed_min_clearance_m', float('nan')):.3f} m"
            )
    _report(res, as_json)
