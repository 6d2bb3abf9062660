"""The stages doorlog pipelines are built from. Each wraps one stage package.

Parameters (a stage's ``params`` in the pipeline YAML, or a ``--config`` section named after it):
``ingest.log`` (LogConfig), ``detect.weights|stride|conf``, ``grasp.boxes`` (``auto``: the
simulator's truth boxes when ``LOG.truth.parquet`` exists, else ``detections.parquet``;
``truth``; ``detections``), ``grasp.config`` (GraspConfig), ``grasp.urdf``, ``unlatch.config`` /
``trajectories.config`` / ``replan.config`` (ManipConfig), ``articulation.config``
(ArticulationConfig).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig, from_dict
from doorlog.errors import DoorlogError
from doorlog.pipeline.registry import LOG, StageContext, stage
from doorlog.util.atomic import atomic_path, write_parquet


def _log_config(ctx: StageContext) -> LogConfig:
    return from_dict(LogConfig, ctx.params.get("log", {}), "log")


def _manip_config(ctx: StageContext):
    from doorlog.manip.config import ManipConfig

    return from_dict(ManipConfig, ctx.params.get("config", {}), "config")


def _default_weights() -> Path:
    from doorlog.detect.infer import default_weights

    return default_weights()


def _write_json(path: Path, data: dict) -> None:

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, default=_json_default))


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


@stage(
    "ingest",
    inputs=(LOG,),
    outputs=("info.json", "frames.parquet"),
    modules=("doorlog.io.frame_table",),
)
def ingest(ctx: StageContext) -> None:
    """Log summary (``info.json``) and the RGB-D frames table (``frames.parquet``)."""
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    cfg = _log_config(ctx)
    with open_log(ctx.log) as reader:
        summary = reader.summary()
        stats: dict[str, int] = {}
        df = frame_table(reader, cfg, stats=stats)
        ctx.warnings.extend(reader.warnings)  # already logged by the reader
    if not len(df):
        raise DoorlogError(
            f"no RGB-D frames could be assembled: {stats.get('rgb', 0)} RGB and "
            f"{stats.get('depth', 0)} depth images in the log"
        )
    _write_json(ctx.path("info.json"), summary.to_json())
    write_parquet(df, ctx.path("frames.parquet"))


@stage(
    "detect",
    inputs=(LOG, "frames.parquet"),
    outputs=("detections.parquet",),
    modules=("doorlog.detect.infer", "doorlog.detect.logs", "doorlog.detect.export"),
    key_files=lambda p: [Path(p["weights"]) if p.get("weights") else _default_weights()],
)
def detect(ctx: StageContext) -> None:
    """The CNN detector on the log's RGB frames (every ``stride``-th): ``detections.parquet``."""
    from doorlog.detect.logs import detect_log

    detect_log(
        ctx.log, ctx.path("detections.parquet"), weights=ctx.params.get("weights"),
        stride=int(ctx.params.get("stride", 1)), conf=float(ctx.params.get("conf", 0.25)),
    )  # fmt: skip


def _box_source(ctx: StageContext):
    from doorlog.geometry.detections import (
        load_detections,
        load_truth_boxes,
        table_source,
        truth_path,
    )

    mode = ctx.params.get("boxes", "auto")
    truth = truth_path(ctx.log)
    if mode == "truth" or (mode == "auto" and truth.is_file()):
        return table_source(load_truth_boxes(truth)), "truth"
    if mode in ("auto", "detections"):
        return table_source(load_detections(ctx.path("detections.parquet"))), "detections"
    raise DoorlogError(f"grasp.boxes must be auto, truth or detections (got {mode!r})")


@stage("grasp", inputs=(LOG, "detections.parquet"), outputs=("features.parquet", "grasps.parquet", "ik.parquet"),
       modules=("doorlog.geometry.stage", "doorlog.geometry.features", "doorlog.geometry.ik"))  # fmt: skip
def grasp(ctx: StageContext) -> None:
    """3-D door and handle features, grasp poses in odom, handle tracks and whole-body IK."""
    from doorlog.geometry.config import GraspConfig
    from doorlog.geometry.stage import run_stage, write_outputs

    source, kind = _box_source(ctx)
    if kind == "truth":
        ctx.warn("grasp: boxes from the simulator's ground truth (LOG.truth.parquet)")
    cfg = from_dict(GraspConfig, ctx.params.get("config", {}), "grasp.config")
    res = run_stage(ctx.log, source, cfg, _log_config(ctx), ctx.params.get("urdf"))
    write_outputs(res, ctx.out)


@stage("unlatch", inputs=(LOG,),
       outputs=("phases.parquet", "unlatch.parquet", "unlatch_attempts.parquet", "wrench.parquet", "robot_trajectory.parquet"),
       modules=("doorlog.manip.session", "doorlog.manip.unlatch", "doorlog.manip.phases", "doorlog.manip.stage"))  # fmt: skip
def unlatch(ctx: StageContext) -> None:
    """Session phases, the unlatch analysis (mechanism, pull or push) and the robot's handle
    trajectory while held (one pass over the joint states and the wrench)."""
    from doorlog.manip.stage import run_unlatch

    res = run_unlatch(ctx.log, ctx.out, _log_config(ctx), _manip_config(ctx))
    ctx.warnings.extend(res.warnings)


@stage("trajectories", inputs=(LOG, "features.parquet", "grasps.parquet", "robot_trajectory.parquet"),
       outputs=("trajectory.parquet", "trajectory_summary.json"),
       modules=("doorlog.manip.human", "doorlog.manip.stage", "doorlog.manip.egomotion"))  # fmt: skip
def trajectories(ctx: StageContext) -> None:
    """The handle's trajectory: the robot's hand while held (from the unlatch stage), or a human
    demo's moving handle (from the grasp stage's per-frame handle centroids)."""
    from doorlog.manip.stage import trajectory_from, write_trajectory

    robot = pd.read_parquet(ctx.path("robot_trajectory.parquet"))
    traj, summary, warnings = trajectory_from(robot, ctx.path("grasps.parquet"), _manip_config(ctx), ctx.log,
                                              ctx.path("features.parquet"), _log_config(ctx))  # fmt: skip

    for w in warnings:
        ctx.warn(w)
    write_trajectory(ctx.out, traj, summary)


def spaced(points: np.ndarray, min_step: float) -> np.ndarray:
    """Indices of observations at least ``min_step`` from the previously kept one."""
    keep, last = [], None
    for i, p in enumerate(points):
        if last is None or np.linalg.norm(p - last) >= min_step:
            keep.append(i)
            last = p
    return np.asarray(keep, int)


def opening_points(out: Path, min_step: float = 0.005) -> tuple[np.ndarray, pd.DataFrame]:
    """Handle observations while the door moved (robot: from the opening on; human: all), one
    every ``min_step`` metres of motion, so a hand held still does not pile up observations."""
    traj = pd.read_parquet(out / "trajectory.parquet")
    if len(traj) and traj.source.iloc[0] == "robot_fk" and (out / "unlatch.parquet").is_file():
        open_ns = pd.read_parquet(out / "unlatch.parquet").open_ns.iloc[0]
        if pd.notna(open_ns):
            traj = traj[traj.stamp_ns >= int(open_ns)]
    pts = traj[["x", "y", "z"]].to_numpy(float)
    if min_step > 0 and len(pts):
        idx = spaced(pts, min_step)
        traj, pts = traj.iloc[idx], pts[idx]
    return pts, traj


@stage("articulation", inputs=("trajectory.parquet", "unlatch.parquet"), outputs=("articulation.json", "articulation_series.parquet"),
       modules=("doorlog.articulation.select", "doorlog.articulation.mlesac"))  # fmt: skip
def articulation(ctx: StageContext) -> None:
    """Model selection on the opening (MLESAC + BIC), and the posterior as observations grow."""
    from doorlog.articulation import ArticulationConfig, fit_all, incremental
    from doorlog.articulation.select import default_steps

    cfg = from_dict(ArticulationConfig, ctx.params.get("config", {}), "articulation.config")
    pts, _ = opening_points(ctx.out)
    cols = ["n", "best", "p_rigid", "p_prismatic", "p_revolute", "radius"]
    if len(pts) < 3:
        _write_json(
            ctx.path("articulation.json"),
            {
                "status": f"only {len(pts)} observations of the handle",
                "model": "none",
                "n": len(pts),
            },
        )
        write_parquet(pd.DataFrame(columns=cols), ctx.path("articulation_series.parquet"))
        ctx.warn("articulation: too few handle observations to fit a model")
        return
    sel = fit_all(pts, cfg)
    out = {"status": "ok", **sel.to_dict()}
    out["warnings"] = sel.warnings
    _write_json(ctx.path("articulation.json"), out)
    inc = incremental(pts, default_steps(len(pts), cfg.incremental_min_n), cfg)
    series = pd.DataFrame({
        "n": inc.ns, "best": inc.best, "p_rigid": inc.posterior["rigid"],
        "p_prismatic": inc.posterior["prismatic"], "p_revolute": inc.posterior["revolute"],
        "radius": inc.param_series("revolute", "radius"),
    })  # fmt: skip
    write_parquet(series, ctx.path("articulation_series.parquet"))


@stage("replan", inputs=("trajectory.parquet", "unlatch.parquet"), outputs=("replan.parquet", "replan_summary.parquet", "compliance.parquet"),
       modules=("doorlog.manip.replan", "doorlog.manip.stage", "doorlog.tsr.doors", "doorlog.tsr.tsr"))  # fmt: skip
def replan(ctx: StageContext) -> None:
    """TSR-constrained whole-body replanning of the opening; planned vs executed; compliance."""
    from doorlog.manip.stage import run_replan

    res = run_replan(ctx.out, ctx.params.get("urdf"), _manip_config(ctx))
    ctx.warnings.extend(res.warnings)
    if res.summary.get("status") != "ok":
        ctx.warn(f"replan: {res.summary.get('status')}")


@stage("report", inputs=("info.json", "frames.parquet", "articulation.json", "unlatch.parquet", "replan_summary.parquet"),
       outputs=("report.md", "scores.json"), modules=("doorlog.report.report",))  # fmt: skip
def report(ctx: StageContext) -> None:
    """``report.md`` with plots, and ``scores.json`` (every stage against ground truth if any)."""
    from doorlog.report.report import write_report

    write_report(ctx.out, ctx.log)


@stage(
    "view",
    inputs=("info.json", "frames.parquet", "report.md"),
    outputs=("recording.rrd",),
    modules=("doorlog.report.view",),
)
def view(ctx: StageContext) -> None:
    """The rerun recording of the processed log (``recording.rrd``; open with ``rerun``)."""
    from doorlog.report.view import build_recording

    build_recording(ctx.out, ctx.path("recording.rrd"), ctx.log, int(ctx.params.get("every", 1)))
