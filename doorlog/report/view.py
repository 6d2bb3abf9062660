"""A rerun recording of a processed log: the log's timeline with every stage's results.

Entities: ``camera/rgb`` (images) with ``camera/rgb/boxes`` (detections), ``camera/depth``;
``world/camera`` (pose) and ``world/camera/image`` (pinhole), ``world/robot/palm`` (hand pose by FK);
``world/handles`` (centroids), ``world/normals`` (door normals), ``world/grasps`` (gripper goals)
and ``world/grasp_frames/<handle_id>`` (their frames) per frame; ``world/roi`` and ``world/plane``
(each door box's ROI points and plane inliers, every ``roi_every``-th frame);
 ``world/trajectory`` (the handle's path), ``world/model`` (the fitted line, or arc
and axis); ``plots/wrench/{fx,fy,fz,tx,ty,tz}``; ``plots/posterior/{rigid,prismatic,revolute}``
over the ``observations`` timeline.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import DoorlogError
from doorlog.outputs import ArticulationResult, LogInfo
from doorlog.report.tables import table_or_none
from doorlog.util.atomic import atomic_path

TIMELINE = "log_time"
_log = logging.getLogger(__name__)


def _log_config_of(folder: Path) -> LogConfig:
    """The log configuration the run used (``info.json``), else the defaults."""
    from doorlog.config import from_dict

    info = LogInfo.load_or_none(folder)
    saved = info.log_config if info is not None else None
    return (
        from_dict(LogConfig, saved, "info.json log_config")
        if isinstance(saved, dict)
        else LogConfig()
    )


def _time(rec, t_ns: int) -> None:
    rec.set_time(TIMELINE, timestamp=np.datetime64(int(t_ns), "ns"))


def model_polyline(model: str, params: dict, n: int = 64) -> tuple[np.ndarray, np.ndarray | None]:
    """Points of the fitted model's path, and (for revolute) the axis segment.

    The model is rebuilt from ``params`` with the articulation model registry and drawn by its
    own ``predict`` over ``q_range``; a model that cannot move (rigid) or an unknown name has
    no path.
    """
    from doorlog.articulation.models import REGISTRY, RevoluteModel

    cls = REGISTRY.get(model)
    if cls is None or cls.dof == 0:
        return np.zeros((0, 3)), None
    fitted = cls.from_params(params)
    lo, hi = params.get("q_range", (0.0, 1.0))
    pts = fitted.predict(np.linspace(lo, hi, n))
    if isinstance(fitted, RevoluteModel):
        c, ax = fitted.center, fitted.axis
        return pts, np.stack([c - 0.5 * ax, c + 0.5 * ax])
    return pts, None


def _log_roi(rec, fr, doors: pd.DataFrame, poses: dict[int, np.ndarray]) -> int:
    """The ROI points of the frame's door boxes (grey) and their plane inliers (green), in odom."""
    import rerun as rr

    from doorlog.geometry.cloud import organized_cloud

    rows = doors[doors.stamp_ns == fr.stamp_ns]
    pose = poses.get(fr.stamp_ns)
    if not len(rows) or pose is None:
        return 0
    cloud = organized_cloud(fr.depth, fr.info.k)
    roi, plane = [], []
    for r in rows.itertuples():
        y0, y1 = max(int(r.y1), 0), min(int(r.y2) + 1, cloud.shape[0])
        x0, x1 = max(int(r.x1), 0), min(int(r.x2) + 1, cloud.shape[1])
        p = cloud[y0:y1:4, x0:x1:4].reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        n = np.array([r.normal_cam_x, r.normal_cam_y, r.normal_cam_z])
        c = np.array([r.centroid_cam_x, r.centroid_cam_y, r.centroid_cam_z])
        on = np.abs((p - c) @ n) < 0.015
        roi.append(p[~on])
        plane.append(p[on])
    to_odom = lambda q: q @ pose[:3, :3].T + pose[:3, 3]  # noqa: E731
    rec.log(
        "world/roi", rr.Points3D(to_odom(np.concatenate(roi)), radii=0.004, colors=[150, 150, 150])
    )
    rec.log(
        "world/plane",
        rr.Points3D(to_odom(np.concatenate(plane)), radii=0.004, colors=[60, 200, 60]),
    )
    return sum(len(a) for a in roi) + sum(len(a) for a in plane)


def _count(counts: dict[str, int], entity: str, n: int = 1) -> None:
    counts[entity] = counts.get(entity, 0) + n


def _door_rows(feats: pd.DataFrame | None) -> pd.DataFrame | None:
    """The door boxes with a fitted plane (for the ROI points), if the features have them."""
    if feats is not None and len(feats) and "normal_cam_x" in feats.columns:
        return feats[(feats["class"] != "handle") & (feats.status == "ok")]
    return None


def _camera_poses(frames: pd.DataFrame | None) -> dict[int, np.ndarray]:
    """Camera pose matrices (odom) by frame stamp."""
    poses: dict[int, np.ndarray] = {}
    if frames is not None:
        from doorlog.util.geometry import matrix_from_pose

        for r in frames[frames.cam_x.notna()].itertuples():
            poses[int(r.stamp_ns)] = matrix_from_pose(
                np.array([r.cam_x, r.cam_y, r.cam_z]),
                np.array([r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw]),
            )
    return poses


def _find_log(folder: Path, log: Path | None, warn: Callable[[str], None] | None) -> Path | None:
    """The log given, else the one the run read (``info.json``) if it is still there."""
    if log is None and (info := LogInfo.load_or_none(folder)) is not None:
        p = Path(info.path)
        if p.exists():
            log = p
        else:
            (warn or _log.warning)(
                f"view: the log {p} is not there: images and depth left out (give it with --log)"
            )
    return log


def _log_images(
    rec,
    log: Path,
    cfg: LogConfig,
    image_every: int,
    roi_every: int,
    doors: pd.DataFrame | None,
    poses: dict[int, np.ndarray],
    counts: dict[str, int],
) -> None:
    """RGB and depth images of the log, the ROI points and (once) the camera model."""
    import rerun as rr

    from doorlog.io import iter_rgbd_frames, open_log

    with open_log(log) as reader:
        pinhole = False
        for i, fr in enumerate(iter_rgbd_frames(reader, cfg.topics, cfg.frames)):
            if i % image_every:
                continue
            _time(rec, fr.stamp_ns)
            rec.log("camera/rgb", rr.Image(fr.rgb).compress(jpeg_quality=80))
            rec.log("camera/depth", rr.DepthImage(np.nan_to_num(fr.depth, nan=0.0), meter=1.0))
            _count(counts, "camera/rgb")
            _count(counts, "camera/depth")
            if doors is not None and i % roi_every == 0 and fr.info is not None:
                n_pts = _log_roi(rec, fr, doors, poses)
                if n_pts:
                    _count(counts, "world/roi")
            if fr.info is not None and not pinhole:
                # the camera model, once: the frustum under the moving camera pose
                rec.log(
                    "world/camera/image",
                    rr.Pinhole(
                        image_from_camera=fr.info.k,
                        resolution=[fr.rgb.shape[1], fr.rgb.shape[0]],
                    ),
                    static=True,
                )
                pinhole = True


def _log_camera(rec, frames: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The camera pose of every frame that has one."""
    import rerun as rr

    if frames is None:
        return
    for r in frames.itertuples():
        if np.isfinite(r.cam_x):
            _time(rec, r.stamp_ns)
            rec.log(
                "world/camera",
                rr.Transform3D(
                    translation=[r.cam_x, r.cam_y, r.cam_z],
                    quaternion=[r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw],
                ),
            )
            _count(counts, "world/camera")


def _log_boxes(rec, entity: str, t_ns: int, g: pd.DataFrame, labels: list[str],
               counts: dict[str, int], colors: list[int] | None = None) -> None:  # fmt: skip
    """The xyxy boxes ``x1 y1 x2 y2`` of ``g`` at time ``t_ns`` on ``entity``."""
    import rerun as rr

    _time(rec, t_ns)
    rec.log(
        entity,
        rr.Boxes2D(
            array=g[["x1", "y1", "x2", "y2"]].to_numpy(),
            array_format=rr.Box2DFormat.XYXY,
            labels=labels,
            colors=colors,
        ),
    )
    _count(counts, entity)


def _log_detections(rec, dets: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The detection boxes of each frame, labelled with class and score."""

    if dets is None or not len(dets):
        return
    for t, g in dets.groupby("stamp_ns"):
        labels = [f"{c} {s:.2f}" for c, s in zip(g["class"], g.score, strict=True)]
        _log_boxes(rec, "camera/rgb/boxes", int(t), g, labels, counts)


def _log_proposals(rec, feats: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The grasp stage's geometric handle proposals of each frame, labelled with their status."""

    if feats is None or "source" not in feats:
        return
    props = feats[feats["source"] == "proposal"]
    for t, g in props.groupby("stamp_ns"):
        labels = [f"proposal: {s}" for s in g["status"]]
        _log_boxes(rec, "camera/rgb/proposals", int(t), g, labels, counts, [0, 200, 255])


def _log_grasps(rec, grasps: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """Handles, door normals and gripper goals per frame; each handle track's goal frame."""
    import rerun as rr

    if grasps is None or not len(grasps):
        return
    ok = grasps[grasps.status == "ok"]
    for t, g in ok.groupby("stamp_ns"):
        _time(rec, int(t))
        h = g[["handle_x", "handle_y", "handle_z"]].to_numpy()
        rec.log(
            "world/handles",
            rr.Points3D(h, labels=[str(i) for i in g.handle_id], radii=0.015),
        )
        rec.log(
            "world/normals",
            rr.Arrows3D(
                origins=h, vectors=0.2 * g[["normal_x", "normal_y", "normal_z"]].to_numpy()
            ),
        )
        rec.log(
            "world/grasps",
            rr.Points3D(
                g[["grasp_x", "grasp_y", "grasp_z"]].to_numpy(),
                radii=0.01,
                colors=[255, 160, 0],
            ),
        )
        _count(counts, "world/handles")
        for r in g.itertuples():  # the gripper goal of each handle track, as a frame
            entity = f"world/grasp_frames/{int(r.handle_id)}"
            if entity not in counts:
                rec.log(entity, rr.TransformAxes3D(0.08), static=True)
            rec.log(
                entity,
                rr.Transform3D(
                    translation=[r.grasp_x, r.grasp_y, r.grasp_z],
                    quaternion=[r.grasp_qx, r.grasp_qy, r.grasp_qz, r.grasp_qw],
                ),
            )
            _count(counts, entity)


def _log_trajectory(rec, traj: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The handle's path, and the palm pose (at most about 200 of them) when known."""
    import rerun as rr

    if traj is None or not len(traj):
        return
    rec.log(
        "world/trajectory",
        rr.LineStrips3D([traj[["x", "y", "z"]].to_numpy()], colors=[0, 200, 255]),
        static=True,
    )
    _count(counts, "world/trajectory")
    held = traj[traj.palm_x.notna()]  # a human demonstration has no palm poses
    if len(held):
        for r in held.iloc[:: max(1, len(held) // 200)].itertuples():
            _time(rec, r.stamp_ns)
            rec.log(
                "world/robot/palm",
                rr.Transform3D(
                    translation=[r.palm_x, r.palm_y, r.palm_z],
                    quaternion=[r.palm_qx, r.palm_qy, r.palm_qz, r.palm_qw],
                ),
            )
            _count(counts, "world/robot/palm")


def _log_model(rec, art: ArticulationResult | None, counts: dict[str, int]) -> None:
    """The fitted model's path (line or arc) and, for revolute, its axis."""
    import rerun as rr

    if art is None:
        return
    pts, axis = model_polyline(art.model, art.params)
    if len(pts):
        rec.log(
            "world/model",
            rr.LineStrips3D([pts], colors=[255, 60, 60], labels=[art.model]),
            static=True,
        )
        _count(counts, "world/model")
    if axis is not None:
        rec.log(
            "world/model/axis",
            rr.Arrows3D(origins=[axis[0]], vectors=[axis[1] - axis[0]], colors=[255, 60, 60]),
            static=True,
        )
        _count(counts, "world/model/axis")


def _log_posterior(rec, series: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The model posteriors over the ``observations`` timeline."""
    import rerun as rr

    if series is None:
        return
    for r in series.itertuples():
        rec.set_time("observations", sequence=int(r.n))
        for m in ("rigid", "prismatic", "revolute"):
            rec.log(f"plots/posterior/{m}", rr.Scalars(float(getattr(r, f"p_{m}"))))
        _count(counts, "plots/posterior", 3)


def _log_wrench(rec, wrench: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The six wrench components over the log timeline."""
    import rerun as rr

    if wrench is None:
        return
    for r in wrench.itertuples():
        _time(rec, r.stamp_ns)
        for c in ("fx", "fy", "fz", "tx", "ty", "tz"):
            rec.log(f"plots/wrench/{c}", rr.Scalars(float(getattr(r, c))))
    _count(counts, "plots/wrench", 6 * len(wrench))


def build_recording(
    folder: Path,
    save: Path,
    log: Path | None = None,
    image_every: int = 1,
    roi_every: int = 10,
    log_cfg: LogConfig | None = None,
    warn: Callable[[str], None] | None = None,
) -> dict[str, int]:
    """Write ``save`` (.rrd) from the outputs in ``folder`` (and the log's images); entity counts."""
    import rerun as rr

    folder = Path(folder)
    if not folder.is_dir():
        raise DoorlogError(f"{folder}: no such output folder")
    counts: dict[str, int] = {}
    rec = rr.RecordingStream("doorlog", recording_id=folder.resolve().name)
    with atomic_path(save) as tmp:
        rec.save(str(tmp))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        frames = table_or_none(folder, "frames.parquet")
        feats = table_or_none(folder, "features.parquet")
        doors = _door_rows(feats)
        poses = _camera_poses(frames)
        dets = table_or_none(folder, "detections.parquet")
        log = _find_log(folder, log, warn)
        if log is not None:
            cfg = log_cfg or _log_config_of(folder)
            _log_images(rec, log, cfg, image_every, roi_every, doors, poses, counts)
        _log_camera(rec, frames, counts)
        _log_detections(rec, dets, counts)
        _log_proposals(rec, feats, counts)
        _log_grasps(rec, table_or_none(folder, "grasps.parquet"), counts)
        _log_trajectory(rec, table_or_none(folder, "trajectory.parquet"), counts)
        _log_model(rec, ArticulationResult.load_or_none(folder), counts)
        _log_posterior(rec, table_or_none(folder, "articulation_series.parquet"), counts)
        _log_wrench(rec, table_or_none(folder, "wrench.parquet"), counts)
        rec.flush()
        rec.disconnect()
    return counts
