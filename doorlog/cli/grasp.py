"""``doorlog grasp`` (3-D features, grasp poses and IK of a log) and ``doorlog ik`` (one pose)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.errors import DoorlogError
from doorlog.util.progress import progress


def register(app: typer.Typer) -> None:
    app.command("grasp")(grasp)
    # negative numbers are values, not options: doorlog ik 2.1 0.86 0.72 -0.707 0 0 0.707
    app.command("ik", context_settings={"ignore_unknown_options": True})(ik)


def grasp(
    log: Path = typer.Argument(..., help="MCAP file, ROS 1 .bag, or ROS 2 bag folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for features/grasps/ik.parquet."),
    detections: Path | None = typer.Option(
        None,
        "--detections",
        "-d",
        help="Parquet of boxes: stamp_ns, class, score, x1, y1, x2, y2 (pixels).",
    ),
    truth_boxes: Path | None = typer.Option(
        None,
        "--truth-boxes",
        help="Simulator truth Parquet (LOG.truth.parquet) whose boxes to use (an ablation).",
    ),
    weights: Path | None = typer.Option(
        None, "--weights", help="Detector checkpoint to run on each RGB image."
    ),
    conf: float = typer.Option(
        0.25, "--conf", help="Detector boxes scoring below are dropped (as `doorlog detect`'s)."
    ),
    urdf: Path | None = typer.Option(
        None,
        "--urdf",
        help="Robot URDF for the IK (default: the log's /robot_description, else doorlog's HSR model).",
    ),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="Stage parameters YAML (default: configs/grasp.yaml values)."
    ),
    log_config: Path | None = typer.Option(
        None, "--log-config", help="Log layout YAML (topics, frames; see configs/hsr.yaml)."
    ),
    no_ik: bool = typer.Option(False, "--no-ik", help="Skip the whole-body IK."),
    as_json: JsonOpt = False,
) -> None:
    """Door planes, handle positions, grasp poses in odom and whole-body IK per handle.

    Boxes come from --detections, else --truth-boxes (the simulator's, only when asked for),
    else the detector (--weights, or the default model). Writes OUT/features.parquet (per box),
    OUT/grasps.parquet (per handle per frame), OUT/ik.parquet (per handle track) and
    OUT/grasp_summary.json; columns in docs/grasp.md.
    """
    from doorlog.config import LogConfig, load_config
    from doorlog.geometry.config import load_grasp_config
    from doorlog.geometry.detections import (
        detector_source,
        load_detections,
        load_truth_boxes,
        table_source,
    )
    from doorlog.geometry.stage import run_stage, validate, write_outputs
    from doorlog.outputs import write_output

    if not 0.0 <= conf <= 1.0:
        raise DoorlogError("--conf must be in [0, 1]")
    cfg = load_grasp_config(config)
    validate(cfg)
    lcfg = load_config(LogConfig, log_config)
    if urdf is not None and not urdf.is_file():
        raise DoorlogError(f"{urdf}: URDF not found")
    kind = "truth" if truth_boxes is not None and detections is None else "detections"
    if detections is not None:
        source, what = table_source(load_detections(detections)), str(detections)
    elif truth_boxes is not None:
        source, what = table_source(load_truth_boxes(truth_boxes)), f"truth boxes {truth_boxes}"
    elif weights is not None:
        if not weights.is_file():
            raise DoorlogError(f"{weights}: weights file not found")
        source, what = detector_source(weights, conf), f"detector {weights}"
    else:
        source, what = detector_source(None, conf), "the default detector"
    typer.echo(f"detections from {what}", err=True)
    from doorlog.io import open_log

    with open_log(log) as reader:
        n = reader.summary().topics
        total = next((n[t].count for t in lcfg.topics.rgb if t in n), None)
    with progress(total=total, desc="grasp", unit="frame") as bar:
        res = run_stage(log, source, cfg, lcfg, urdf, not no_ik, on_frame=lambda: bar.update(1))
    write_outputs(res, out)
    summary = res.summary(kind)
    write_output(out, summary)
    if summary.status != "ok":
        typer.echo(f"warning: {summary.status}: {summary.reason}", err=True)
    g = res.grasps
    ok = int((g["status"] == "ok").sum()) if len(g) else 0
    reach = int(res.ik["reachable"].sum()) if len(res.ik) else 0
    fps = res.frames / res.geometry_seconds if res.geometry_seconds > 0 else float("nan")
    if as_json:
        emit({**summary.to_json(), "out": out, "boxes_total": len(res.features),
              "ik_tracks": len(res.ik), "reachable": reach, "geometry_frames_per_s": fps})  # fmt: skip
        return
    typer.echo(
        f"{res.frames} frames with boxes, {len(res.features)} boxes, {ok}/{len(g)} handle grasps "
        f"ok, {len(res.ik)} handle tracks ({reach} reachable); geometry {fps:.0f} frames/s -> {out}"
    )


def ik(
    pose: list[float] = typer.Argument(..., help="Goal x y z qx qy qz qw of the gripper in odom."),
    urdf: Path | None = typer.Option(None, "--urdf", help="Robot URDF (default: doorlog's HSR)."),
    config: Path | None = typer.Option(None, "--config", "-c", help="Stage parameters YAML."),
    as_json: JsonOpt = False,
) -> None:
    """Whole-body IK (base x, y, yaw and arm joints) for one gripper pose in odom."""
    import numpy as np

    from doorlog.geometry.config import load_grasp_config
    from doorlog.geometry.ik import WholeBodyIK
    from doorlog.util.geometry import matrix_from_pose

    if len(pose) != 7 or not all(math.isfinite(v) for v in pose):
        raise DoorlogError("give 7 finite numbers: x y z qx qy qz qw")
    if np.linalg.norm(pose[3:]) < 1e-9:
        raise DoorlogError("the quaternion must not be zero")
    if urdf is not None and not urdf.is_file():
        raise DoorlogError(f"{urdf}: URDF not found")
    solver = WholeBodyIK(urdf, load_grasp_config(config).ik)
    r = solver.solve(matrix_from_pose(np.array(pose[:3]), np.array(pose[3:])))
    out = {
        "reachable": r.reachable,
        "position_error_m": r.position_error,
        "orientation_error_deg": r.orientation_error_deg,
        "joints": r.joints,
        "iterations": r.iterations,
        "ms": r.seconds * 1e3,
    }
    if as_json:
        emit(out)
        return
    typer.echo("reachable" if r.reachable else "unreachable")
    typer.echo(f"position error    {r.position_error * 1e3:.3f} mm")
    typer.echo(f"orientation error {r.orientation_error_deg:.3f} deg")
    for k, v in r.joints.items():
        typer.echo(f"{k:<18}{v: .4f}")
