"""The stages doorlog pipelines are built from. Each wraps one stage package.

Each stage declares its parameters as a dataclass (``params:`` of the stage in the pipeline YAML,
or a ``--config`` section named after it; unknown keys and bad values are rejected when the
pipeline is loaded). The log configuration (topics, frame assembly: ``configs/hsr.yaml``) is the
pipeline's, shared by every stage that reads the log: a top-level ``log:`` section, or
``ingest: {log: ...}``.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.articulation.config import ArticulationConfig
from doorlog.config import LogConfig, bounded
from doorlog.errors import ConfigError, DoorlogError
from doorlog.geometry.config import GraspConfig
from doorlog.manip.config import ManipConfig
from doorlog.outputs import ArticulationResult, LogInfo, TrajectorySummary, write_output
from doorlog.pipeline.registry import LOG, StageContext, stage
from doorlog.schemas import (
    ARTICULATION_SERIES,
    FRAMES,
    GRASPS,
    ROBOT_TRAJECTORY,
    TRAJECTORY,
    UNLATCH,
    read_table,
    write_table,
)


def _exists(path: str | None, where: str) -> None:
    if path is not None and not Path(path).is_file():
        raise ConfigError(f"{where}: {path}: no such file")


@dataclass(frozen=True)
class IngestParams:
    log: LogConfig = field(default_factory=LogConfig)  # the pipeline's log configuration


@dataclass(frozen=True)
class DetectParams:
    weights: str | None = None  # a .pt checkpoint or .onnx; None: the shipped default model
    stride: int = bounded(1, ge=1)  # every n-th RGB image
    conf: float = bounded(0.25, ge=0.0, le=1.0)  # minimum score kept

    def __post_init__(self) -> None:
        _exists(self.weights, "detect.weights")


@dataclass(frozen=True)
class GraspParams:
    # detections: the detector's boxes (default); truth: the simulator's, for ablations only
    boxes: str = bounded("detections", choices=("detections", "truth"))
    config: GraspConfig = field(default_factory=GraspConfig)
    urdf: str | None = (
        None  # robot model for IK (None: the log's /robot_description, else doorlog's)
    )

    def __post_init__(self) -> None:
        _exists(self.urdf, "grasp.urdf")


@dataclass(frozen=True)
class ManipParams:
    config: ManipConfig = field(default_factory=ManipConfig)


@dataclass(frozen=True)
class UnlatchParams:
    config: ManipConfig = field(default_factory=ManipConfig)
    urdf: str | None = None  # FK's robot (None: the log's /robot_description, else doorlog's)

    def __post_init__(self) -> None:
        _exists(self.urdf, "unlatch.urdf")


@dataclass(frozen=True)
class ReplanParams:
    config: ManipConfig = field(default_factory=ManipConfig)
    urdf: str | None = None

    def __post_init__(self) -> None:
        _exists(self.urdf, "replan.urdf")


@dataclass(frozen=True)
class ArticulationParams:
    config: ArticulationConfig = field(default_factory=ArticulationConfig)


@dataclass(frozen=True)
class ViewParams:
    every: int = bounded(1, ge=1)  # log every n-th camera image
    depth_every: int = bounded(8, ge=1)  # depth on every n-th frame (= report.view.DEPTH_EVERY)
    depth_scale: float = bounded(1.0, gt=0.0, le=1.0)  # depth resolution


def _default_weights() -> Path:
    from doorlog.detect.infer import default_weights

    return default_weights()


def _truth_files(log: Path | None) -> list[Path]:
    if log is None:
        return []
    from doorlog.sim.truth import truth_paths

    return sorted(truth_paths(log).values())


@stage("ingest", inputs=(LOG,), outputs=("info.json", "frames.parquet"), params=IngestParams)
def ingest(ctx: StageContext) -> None:
    """Log summary (``info.json``) and the RGB-D frames table (``frames.parquet``)."""
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    cfg = ctx.log_config
    with open_log(ctx.log) as reader:
        summary = reader.summary()
        stats: dict[str, int] = {}
        map_samples: list[list[float]] = []
        df = frame_table(reader, cfg, stats=stats, map_samples=map_samples)
        ctx.warnings.extend(reader.warnings)  # already logged by the reader
    if not len(df):
        raise DoorlogError(
            f"no RGB-D frames could be assembled: {stats.get('rgb', 0)} RGB and "
            f"{stats.get('depth', 0)} depth images in the log"
        )
    info = LogInfo.from_json(summary.to_json())
    info.path = str(Path(ctx.log).resolve())  # absolute: the folder is usable from anywhere
    info.log_config = asdict(cfg)  # the topics and frame settings every stage used
    info.map_from_odom = map_samples
    write_output(ctx.out, info)
    write_table(df, ctx.path(FRAMES.file), FRAMES)


@stage(
    "detect",
    inputs=(LOG, "frames.parquet"),
    outputs=("detections.parquet",),
    params=DetectParams,
    key_files=lambda p, log: [Path(p.weights) if p.weights else _default_weights()],
)
def detect(ctx: StageContext) -> None:
    """The CNN detector on the log's RGB frames (every ``stride``-th): ``detections.parquet``."""
    from doorlog.detect.logs import detect_log

    p: DetectParams = ctx.params
    detect_log(
        ctx.log,
        ctx.path("detections.parquet"),
        weights=p.weights,
        stride=p.stride,
        conf=p.conf,
        topics=ctx.log_config.topics,
        warn=ctx.warn,
        live=ctx.live,
    )


def _box_source(ctx: StageContext):
    from doorlog.geometry.detections import (
        load_detections,
        load_truth_boxes,
        table_source,
        truth_path,
    )

    if ctx.live is not None:  # the detect stage's boxes as it makes them (engine: side by side)
        return ctx.live.source(), "detections"
    truth = truth_path(ctx.log)
    if ctx.params.boxes == "truth":
        if not truth.is_file():
            raise DoorlogError(f"grasp.boxes: truth, but the log has no {truth.name}")
        return table_source(load_truth_boxes(truth)), "truth"
    return table_source(load_detections(ctx.path("detections.parquet"))), "detections"


def _grasp_files(p: GraspParams, log: Path | None) -> list[Path]:
    files = [Path(p.urdf)] if p.urdf else []
    return files + (_truth_files(log) if p.boxes == "truth" else [])


@stage(
    "grasp",
    inputs=(LOG, "detections.parquet"),
    outputs=("features.parquet", "grasps.parquet", "ik.parquet", "grasp_summary.json"),
    params=GraspParams,
    key_files=_grasp_files,
)
def grasp(ctx: StageContext) -> None:
    """3-D door and handle features, grasp poses in odom, handle tracks and whole-body IK."""
    from doorlog.geometry.stage import run_stage, write_outputs

    source, kind = _box_source(ctx)
    if kind == "truth":
        ctx.warn("grasp: boxes from the simulator's ground truth (LOG.truth.parquet)")
    p: GraspParams = ctx.params
    res = run_stage(ctx.log, source, p.config, ctx.log_config, p.urdf, warn=ctx.warn)
    write_outputs(res, ctx.out)
    summary = res.summary(kind)
    if summary.status != "ok":
        ctx.warn(f"grasp: {summary.status}: {summary.reason}")
    write_output(ctx.out, summary)


@stage(
    "unlatch",
    inputs=(LOG,),
    outputs=(
        "phases.parquet",
        "unlatch.parquet",
        "unlatch_attempts.parquet",
        "wrench.parquet",
        "robot_trajectory.parquet",
    ),
    params=UnlatchParams,
    key_files=lambda p, log: [Path(p.urdf)] if p.urdf else [],
)
def unlatch(ctx: StageContext) -> None:
    """Session phases, the unlatch analysis (mechanism, pull or push) and the robot's handle
    trajectory while held (one pass over the joint states and the wrench)."""
    from doorlog.manip.stage import run_unlatch

    res = run_unlatch(ctx.log, ctx.out, ctx.log_config, ctx.params.config, ctx.params.urdf)
    ctx.warnings.extend(res.warnings)


@stage(
    "trajectories",
    inputs=(LOG, "features.parquet", "grasps.parquet", "robot_trajectory.parquet"),
    outputs=("trajectory.parquet", "trajectory_summary.json"),
    params=ManipParams,
)
def trajectories(ctx: StageContext) -> None:
    """The handle's trajectory: the robot's hand while held (from the unlatch stage), or a human
    demo's moving handle (from the grasp stage's per-frame handle centroids)."""
    from doorlog.manip.stage import trajectory_from, write_trajectory

    robot = read_table(ctx.path(ROBOT_TRAJECTORY.file), ROBOT_TRAJECTORY)
    traj, summary, warnings = trajectory_from(
        robot,
        ctx.path("grasps.parquet"),
        ctx.params.config,
        ctx.log,
        ctx.path("features.parquet"),
        ctx.log_config,
    )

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
    traj = read_table(out / TRAJECTORY.file, TRAJECTORY)
    if len(traj) and traj.source.iloc[0] == "robot_fk" and (out / "unlatch.parquet").is_file():
        open_ns = read_table(out / UNLATCH.file, UNLATCH).open_ns.iloc[0]
        if pd.notna(open_ns):
            traj = traj[traj.stamp_ns >= int(open_ns)]
    pts = traj[["x", "y", "z"]].to_numpy(float)
    if min_step > 0 and len(pts):
        idx = spaced(pts, min_step)
        traj, pts = traj.iloc[idx], pts[idx]
    return pts, traj


def hand_orientations(traj: pd.DataFrame) -> np.ndarray | None:
    """Quaternions (x, y, z, w) that turn with the leaf, one per row: a robot's palm, or a
    human demo's perceived handle frame (its door front); None when a row has none (a
    hand-held recording without TF)."""
    if not len(traj):
        return None
    pre = "palm_q" if traj.source.iloc[0] == "robot_fk" else "handle_q"
    q = traj[[f"{pre}{c}" for c in "xyzw"]].to_numpy(float)
    return q if np.isfinite(q).all() else None


def held_front(out: Path, pts: np.ndarray, traj: pd.DataFrame) -> tuple[np.ndarray | None, int]:
    """The perceived normal of the held handle's door before the opening (``grasps.parquet``),
    and from how many frames; ``(None, 0)`` without one."""
    from doorlog.articulation.front_normal import front_normal

    path = out / GRASPS.file
    if not len(pts) or not path.is_file():
        return None, 0
    found = front_normal(read_table(path, GRASPS), pts[0], int(traj.stamp_ns.iloc[0]))
    return (None, 0) if found is None else found


def _leaf(out: Path) -> dict:
    """The door leaf's hinge a human demonstration's trajectory came from
    (``trajectory_summary.json`` ``leaf``, :func:`doorlog.manip.leaf.leaf_trajectory`)."""
    path = out / TrajectorySummary.FILE
    if not path.is_file():
        return {}
    return dict(TrajectorySummary.load(out).extra.get("leaf") or {})


@stage(
    "articulation",
    inputs=("trajectory.parquet", "unlatch.parquet"),
    optional=("grasps.parquet", "trajectory_summary.json"),
    outputs=("articulation.json", "articulation_series.parquet"),
    params=ArticulationParams,
)
def articulation(ctx: StageContext) -> None:
    """Model selection on the opening (MLESAC + BIC), the selected model's parameters refined
    on the hand's turn (hinged doors) or the front's normal (slides), and the posterior as
    observations grow."""
    from doorlog.articulation import fit_all, incremental
    from doorlog.articulation.front_normal import refine_slide
    from doorlog.articulation.hand_turn import use_hand
    from doorlog.articulation.select import default_steps

    cfg = ctx.params.config
    pts, traj = opening_points(ctx.out)
    if len(pts) < 3:
        write_output(
            ctx.out,
            ArticulationResult(f"only {len(pts)} observations of the handle", "none", len(pts)),
        )
        write_table(
            ARTICULATION_SERIES.empty(), ctx.path(ARTICULATION_SERIES.file), ARTICULATION_SERIES
        )
        ctx.warn("articulation: too few handle observations to fit a model")
        return
    human = bool(len(traj)) and traj.source.iloc[0] != "robot_fk"  # a perceived front turns
    sel = use_hand(fit_all(pts, cfg), pts, hand_orientations(traj), cfg, since_turn=human)
    normal, frames = held_front(ctx.out, pts, traj)
    sel = refine_slide(sel, pts, normal, cfg, frames)
    result = {"status": "ok", **sel.to_dict(), "warnings": sel.warnings}
    leaf = _leaf(ctx.out) if human and cfg.leaf_hinge else {}
    if leaf.get("status") == "ok" and leaf.get("kind", "hinge") == "hinge":  # a hand hides
        # the handle, not the leaf (a drawer's trajectory from its front is the track's fit)
        from doorlog.manip.leaf import leaf_agrees, leaf_result

        if not leaf_agrees(leaf, result, cfg.leaf_agree_m):
            result = leaf_result(leaf, np.asarray(leaf["closed"], float), result)
    write_output(ctx.out, ArticulationResult.from_json(result))
    inc = incremental(pts, default_steps(len(pts), cfg.incremental_min_n), cfg)
    series = pd.DataFrame(
        {
            "n": inc.ns,
            "best": inc.best,
            "p_rigid": inc.posterior["rigid"],
            "p_prismatic": inc.posterior["prismatic"],
            "p_revolute": inc.posterior["revolute"],
            "radius": inc.param_series("revolute", "radius"),
        }
    )
    write_table(series, ctx.path(ARTICULATION_SERIES.file), ARTICULATION_SERIES)


@stage(
    "replan",
    inputs=(LOG, "trajectory.parquet", "unlatch.parquet", "articulation.json"),
    optional=("frames.parquet", "features.parquet", "ik.parquet"),  # camera poses, door panel
    outputs=("replan.parquet", "replan_summary.parquet", "compliance.parquet"),
    params=ReplanParams,
    key_files=lambda p, log: [Path(p.urdf)] if p.urdf else [],
)
def replan(ctx: StageContext) -> None:
    """TSR-constrained whole-body replanning of the opening on the articulation stage's model,
    collision-checked against the door panel and the scene mapped from the log's depth (OMPL when
    the IK path collides); planned vs executed; compliance."""
    from doorlog.manip.stage import run_replan

    res = run_replan(ctx.out, ctx.params.urdf, ctx.params.config, ctx.log, ctx.log_config)
    ctx.warnings.extend(res.warnings)
    if res.summary.get("status") != "ok":
        ctx.warn(f"replan: {res.summary.get('status')}")


@stage(
    "report",
    inputs=("info.json", "frames.parquet"),
    optional=(
        "detections.parquet",
        "grasps.parquet",
        "ik.parquet",
        "unlatch.parquet",
        "phases.parquet",
        "wrench.parquet",
        "trajectory.parquet",
        "trajectory_summary.json",
        "articulation.json",
        "articulation_series.parquet",
        "replan_summary.parquet",
    ),
    outputs=("report.md", "scores.json"),
    key_files=lambda p, log: _truth_files(log),
)
def report(ctx: StageContext) -> None:
    """``report.md`` with plots, and ``scores.json`` (every stage against ground truth if any)."""
    from doorlog.report.report import write_report

    shutil.rmtree(ctx.path("plots"), ignore_errors=True)  # only this run's plots
    write_report(ctx.out, ctx.log)


@stage(
    "view",
    inputs=(LOG, "info.json", "frames.parquet"),
    optional=(
        "features.parquet",
        "detections.parquet",
        "grasps.parquet",
        "trajectory.parquet",
        "articulation.json",
        "articulation_series.parquet",
        "wrench.parquet",
    ),
    outputs=("recording.rrd",),
    params=ViewParams,
)
def view(ctx: StageContext) -> None:
    """The rerun recording of the processed log (``recording.rrd``; open with ``rerun``)."""
    from doorlog.report.view import ViewOptions, build_recording

    p = ctx.params
    opts = ViewOptions(image_every=p.every, depth_every=p.depth_every, depth_scale=p.depth_scale)
    build_recording(
        ctx.out,
        ctx.path("recording.rrd"),
        ctx.log,
        log_cfg=ctx.log_config,
        warn=ctx.warn,
        options=opts,
    )
