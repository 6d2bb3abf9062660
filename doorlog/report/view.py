"""A rerun recording of a processed log: the log's timeline with every stage's results.

Entities (all in ``world``, odom, z up):

- ``world/camera``: the camera pose per frame; ``world/camera/image``: its pinhole, with the
  RGB image (``rgb``, JPEG), the depth (``depth``, a ``DepthImage`` in mm, every
  ``depth_every``-th frame, which rerun back-projects into the 3-D view), the detections
  (``boxes``) and the grasp stage's handle proposals (``proposals``) under it;
- ``world/robot/links/<link>``: every link of the log's own URDF (``/robot_description``, else
  doorlog's HSR model) posed by FK of the logged joint states and odometry, with its axes, and
  ``world/robot/skeleton`` joining each link to its parent;
- ``world/handles`` (centroids), ``world/normals`` (door normals), ``world/grasps`` (gripper
  goals) and ``world/grasp_frames/<handle_id>`` per frame; ``world/roi`` and ``world/plane``
  (each door box's ROI points and plane inliers, every ``roi_every``-th frame);
  ``world/trajectory`` (the handle's path), ``world/model`` (the fitted line, or arc and axis);
- ``plots/wrench/{fx,fy,fz,tx,ty,tz}`` and ``plots/posterior/{rigid,prismatic,revolute}`` (over
  the ``observations`` timeline), sent as columns.

A default blueprint lays out the 3-D view, the camera view and the two plots.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import DoorlogError
from doorlog.outputs import ArticulationResult, LogInfo
from doorlog.report.tables import table_or_none
from doorlog.util.atomic import atomic_path

TIMELINE = "stamp"  # the log's header stamps (rerun keeps "log_time" for its own clock)
CAMERA = "world/camera"  # the camera pose in odom
IMAGE = f"{CAMERA}/image"  # its pinhole; the image plane's entities below
RGB, DEPTH = f"{IMAGE}/rgb", f"{IMAGE}/depth"
BOXES, PROPOSALS = f"{IMAGE}/boxes", f"{IMAGE}/proposals"
#: depth below full resolution gets a pinhole of its own (rerun back-projects a depth image
#: through its pinhole's intrinsics, which must be those of the depth image's pixels)
DEPTH_CAMERA = f"{CAMERA}/depth"
DEPTH_SCALED = f"{DEPTH_CAMERA}/image"
ROBOT = "world/robot"
#: depth on every 8th frame (1.9 Hz at 15 fps): 30 s sessions' recordings stay under 40 MB (a
#: depth frame is about 245 kB in the file, the rest of a session 15-25 MB; docs/pipeline.md)
DEPTH_EVERY = 8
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
    if frames is None:
        return {}
    from doorlog.io.frame_table import frame_cameras

    return {t: pose for t, (_, pose) in frame_cameras(frames).items()}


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


def _scaled_pinhole(k: np.ndarray, width: int, height: int, scale: float):
    """The pinhole of the image resized by ``scale`` (pixel centres kept)."""
    import rerun as rr

    ks = np.array(k, dtype=float).reshape(3, 3).copy()
    ks[0, 0] *= scale
    ks[1, 1] *= scale
    ks[0, 2] = (ks[0, 2] + 0.5) * scale - 0.5
    ks[1, 2] = (ks[1, 2] + 0.5) * scale - 0.5
    size = [max(1, round(width * scale)), max(1, round(height * scale))]
    return rr.Pinhole(image_from_camera=ks, resolution=size, image_plane_distance=0.3), size


def _log_depth(rec, fr, scale: float, counts: dict[str, int]) -> None:
    """The frame's depth in mm: under the RGB's pinhole, or (``scale`` < 1) resized under
    :data:`DEPTH_CAMERA`'s pinhole."""
    import cv2
    import rerun as rr

    mm = np.nan_to_num(fr.depth * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
    mm = np.clip(mm, 0, 65535).astype(np.uint16)
    entity = DEPTH
    if scale < 1.0 and fr.info is not None:
        pinhole, size = _scaled_pinhole(fr.info.k, mm.shape[1], mm.shape[0], scale)
        if DEPTH_CAMERA not in counts:
            rec.log(DEPTH_CAMERA, pinhole, static=True)
            counts[DEPTH_CAMERA] = 1
        mm, entity = cv2.resize(mm, tuple(size), interpolation=cv2.INTER_NEAREST), DEPTH_SCALED
    rec.log(entity, rr.DepthImage(mm, meter=1000.0))
    _count(counts, entity)


def _log_images(
    rec,
    log: Path,
    cfg: LogConfig,
    opts: ViewOptions,
    doors: pd.DataFrame | None,
    poses: dict[int, np.ndarray],
    counts: dict[str, int],
) -> None:
    """RGB and depth under the camera's pinhole, the ROI points, and (once) the pinhole."""
    import rerun as rr

    from doorlog.io import iter_rgbd_frames, open_log
    from doorlog.io.prefetch import prefetch

    image_every, depth_every, roi_every = opts.image_every, opts.depth_every, opts.roi_every
    with open_log(log) as reader:
        pinhole = False
        for i, fr in enumerate(prefetch(iter_rgbd_frames(reader, cfg.topics, cfg.frames))):
            if i % image_every:
                continue
            _time(rec, fr.stamp_ns)
            rec.log(RGB, rr.Image(fr.rgb).compress(jpeg_quality=80))
            _count(counts, RGB)
            if i % depth_every == 0:
                _log_depth(rec, fr, opts.depth_scale, counts)
            if doors is not None and i % roi_every == 0 and fr.info is not None:
                n_pts = _log_roi(rec, fr, doors, poses)
                if n_pts:
                    _count(counts, "world/roi")
            if fr.info is not None and not pinhole:
                # the camera model, once: RGB, depth and boxes live in its image plane
                rec.log(
                    IMAGE,
                    rr.Pinhole(
                        image_from_camera=fr.info.k,
                        resolution=[fr.rgb.shape[1], fr.rgb.shape[0]],
                        image_plane_distance=0.3,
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
                CAMERA,
                rr.Transform3D(
                    translation=[r.cam_x, r.cam_y, r.cam_z],
                    quaternion=[r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw],
                ),
            )
            _count(counts, CAMERA)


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
        _log_boxes(rec, BOXES, int(t), g, labels, counts)


def _log_proposals(rec, feats: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The grasp stage's geometric handle proposals of each frame, labelled with their status."""

    if feats is None or "source" not in feats:
        return
    props = feats[feats["source"] == "proposal"]
    for t, g in props.groupby("stamp_ns"):
        labels = [f"proposal: {s}" for s in g["status"]]
        _log_boxes(rec, PROPOSALS, int(t), g, labels, counts, [0, 200, 255])


def _log_grasps(rec, grasps: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """Handles, door normals and gripper goals per frame; each handle track's goal frame. Sent
    as columns (one call per entity, partitioned by frame), not frame by frame."""
    import rerun as rr

    if grasps is None or not len(grasps):
        return
    ok = grasps[grasps.status == "ok"].sort_values("stamp_ns", kind="stable")
    if not len(ok):
        return
    stamps, lengths = np.unique(ok.stamp_ns.to_numpy(np.int64), return_counts=True)
    index = [_time_column(stamps)]
    h = ok[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    labels = [str(i) for i in ok.handle_id]
    normals = 0.2 * ok[["normal_x", "normal_y", "normal_z"]].to_numpy(float)
    goals = ok[["grasp_x", "grasp_y", "grasp_z"]].to_numpy(float)
    f, one = len(stamps), np.ones(len(stamps), int)  # one radius and colour per frame
    for entity, cols, splat in (
        (
            "world/handles",
            rr.Points3D.columns(positions=h, labels=labels),
            rr.Points3D.columns(radii=np.full(f, 0.015)),
        ),
        ("world/normals", rr.Arrows3D.columns(origins=h, vectors=normals), None),
        (
            "world/grasps",
            rr.Points3D.columns(positions=goals),
            rr.Points3D.columns(radii=np.full(f, 0.01), colors=np.tile([255, 160, 0], (f, 1))),
        ),
    ):
        columns = [*cols.partition(lengths), *(splat.partition(one) if splat else [])]
        rec.send_columns(entity, indexes=index, columns=columns)
    _count(counts, "world/handles", len(stamps))
    for hid, g in ok.groupby("handle_id", sort=True):  # the gripper goal of each track, as a frame
        entity = f"world/grasp_frames/{int(hid)}"
        rec.log(entity, rr.TransformAxes3D(0.08), static=True)
        rec.send_columns(
            entity,
            indexes=[_time_column(g.stamp_ns.to_numpy())],
            columns=rr.Transform3D.columns(
                translation=g[["grasp_x", "grasp_y", "grasp_z"]].to_numpy(float),
                quaternion=g[["grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw"]].to_numpy(float),
            ),
        )
        _count(counts, entity, len(g))


def _log_trajectory(rec, traj: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The handle's path."""
    import rerun as rr

    if traj is None or not len(traj):
        return
    rec.log(
        "world/trajectory",
        rr.LineStrips3D([traj[["x", "y", "z"]].to_numpy()], colors=[0, 200, 255]),
        static=True,
    )
    _count(counts, "world/trajectory")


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
    """The model posteriors over the ``observations`` timeline (one column per model)."""
    import rerun as rr

    if series is None or not len(series):
        return
    index = [rr.TimeColumn("observations", sequence=series["n"].to_numpy(dtype=np.int64))]
    for m in ("rigid", "prismatic", "revolute"):
        values = series[f"p_{m}"].to_numpy(dtype=float)
        rec.send_columns(
            f"plots/posterior/{m}", indexes=index, columns=rr.Scalars.columns(scalars=values)
        )
        _count(counts, f"plots/posterior/{m}", len(values))


def _log_wrench(rec, wrench: pd.DataFrame | None, counts: dict[str, int]) -> None:
    """The six wrench components over the log timeline (one column each)."""
    import rerun as rr

    if wrench is None or not len(wrench):
        return
    index = [_time_column(wrench["stamp_ns"].to_numpy())]
    for c in ("fx", "fy", "fz", "tx", "ty", "tz"):
        values = wrench[c].to_numpy(dtype=float)
        rec.send_columns(
            f"plots/wrench/{c}", indexes=index, columns=rr.Scalars.columns(scalars=values)
        )
        _count(counts, f"plots/wrench/{c}", len(values))


def _time_column(stamps_ns: np.ndarray):
    import rerun as rr

    return rr.TimeColumn(
        TIMELINE, timestamp=np.asarray(stamps_ns, dtype=np.int64).astype("datetime64[ns]")
    )


def _log_robot(
    rec, log: Path, cfg: LogConfig, hz: float, counts: dict[str, int], warn: Callable[[str], None]
) -> None:
    """Every link of the log's URDF posed by FK of the logged joints and odometry, about ``hz``
    times a second: a transform column per link (with its axes) and the skeleton per sample."""
    import rerun as rr
    from scipy.spatial.transform import Rotation

    from doorlog.io import open_log
    from doorlog.manip.signals import read_signals
    from doorlog.robot import BasePose
    from doorlog.robot.description import resolve

    with open_log(log) as reader:
        desc = resolve(reader, cfg.topics.robot_description, warn=warn)
        # joints and odometry only: the wrench is not drawn
        sig = read_signals(reader, dataclasses.replace(cfg.topics, wrench=[]))
    js = sig.joints
    if js is None or not len(js):
        return
    model = desc.model()
    span = float(js.t_ns[-1] - js.t_ns[0]) / 1e9
    idx = np.unique(np.linspace(0, len(js) - 1, max(2, int(span * hz) + 1)).astype(int))
    t = js.t_ns[idx]
    base = sig.base.at(t) if sig.base is not None else np.zeros((len(t), 3))
    poses = [model.poses(js.at(i), BasePose(*b)) for i, b in zip(idx, base, strict=True)]
    index = [_time_column(t)]
    for link in poses[0]:
        m = np.stack([p[link] for p in poses])
        entity = f"{ROBOT}/links/{link}"
        rec.log(entity, rr.TransformAxes3D(0.04), static=True)
        quat = Rotation.from_matrix(m[:, :3, :3]).as_quat()
        rec.send_columns(
            entity,
            indexes=index,
            columns=rr.Transform3D.columns(translation=m[:, :3, 3], quaternion=quat),
        )
        _count(counts, entity, len(t))
    edges = [(a, b) for a, b in model.link_edges() if a in poses[0] and b in poses[0]]
    for k, p in enumerate(poses):
        _time(rec, int(t[k]))
        rec.log(
            f"{ROBOT}/skeleton",
            rr.LineStrips3D(
                [[p[a][:3, 3], p[b][:3, 3]] for a, b in edges], colors=[200, 200, 210], radii=0.01
            ),
        )
    _count(counts, f"{ROBOT}/skeleton", len(poses))
    rec.log(ROBOT, rr.TextDocument(f"robot model: {desc.source} ({desc.where})"), static=True)


def _log_replan(rec, folder: Path, counts: dict[str, int]) -> None:
    """The replanned path on the ``plan`` timeline (one step per waypoint): the robot's collision
    spheres (doorlog's HSR model) and the door panel where it is at that fraction."""
    import rerun as rr

    path = table_or_none(folder, "replan.parquet")
    rep = table_or_none(folder, "replan_summary.parquet")
    if path is None or not len(path) or rep is None or not len(rep):
        return
    from doorlog.geometry.ik import VARIABLES, WholeBodyIK
    from doorlog.robot.collision import RobotSpheres

    spheres = RobotSpheres(WholeBodyIK())
    r = rep.iloc[0]
    size = np.array([r.panel_thickness_m, r.panel_width_m, r.panel_height_m])
    has_panel = bool(np.isfinite(size).all() and path.panel_x.notna().all())
    colors = np.where(spheres.holding[:, None], [[90, 200, 120]], [[120, 160, 230]])
    for i, row in enumerate(path.itertuples()):
        rec.set_time("plan", sequence=i)
        values = np.array([getattr(row, v) for v in VARIABLES])
        rec.log(
            "world/replan/robot",
            rr.Points3D(spheres.centres(values), radii=spheres.radii, colors=colors),
        )
        if has_panel:
            rec.log(
                "world/replan/door_panel",
                rr.Boxes3D(
                    centers=[[row.panel_x, row.panel_y, row.panel_z]],
                    half_sizes=[size / 2],
                    quaternions=[[row.panel_qx, row.panel_qy, row.panel_qz, row.panel_qw]],
                    colors=[[230, 160, 60]],
                ),
            )
    rec.log(
        "world/replan",
        rr.TextDocument(f"planner: {r.planner}; status: {r.status}"),
        static=True,
    )
    _count(counts, "world/replan/robot", len(path))
    if has_panel:
        _count(counts, "world/replan/door_panel", len(path))


def blueprint():
    """The default layout: the 3-D scene beside the camera view, the wrench and the posteriors."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene (odom)", origin="world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="camera", origin=IMAGE),
                rrb.TimeSeriesView(name="wrench", origin="plots/wrench"),
                rrb.TimeSeriesView(name="posterior", origin="plots/posterior"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


@dataclass(frozen=True)
class ViewOptions:
    """What the recording holds: every ``image_every``-th camera image, depth on every
    ``depth_every``-th of those frames, ROI points every ``roi_every``-th, the robot ``robot_hz``
    times a second; ``connect``: also stream to a viewer at this gRPC URL."""

    image_every: int = 1
    depth_every: int = DEPTH_EVERY
    depth_scale: float = 1.0  # depth resolution (0, 1]: below 1 under a pinhole of its own
    roi_every: int = 10
    robot_hz: float = 15.0
    connect: str | None = None


def build_recording(
    folder: Path,
    save: Path,
    log: Path | None = None,
    image_every: int = 1,
    roi_every: int = 10,
    log_cfg: LogConfig | None = None,
    warn: Callable[[str], None] | None = None,
    options: ViewOptions | None = None,
) -> dict[str, int]:
    """Write ``save`` (.rrd) from the outputs in ``folder`` (and the log's images); entity counts.
    ``options`` (when given) overrides ``image_every`` and ``roi_every``."""
    import rerun as rr

    folder = Path(folder)
    if not folder.is_dir():
        raise DoorlogError(f"{folder}: no such output folder")
    opts = options or ViewOptions(image_every=image_every, roi_every=roi_every)
    warn = warn or _log.warning
    counts: dict[str, int] = {}
    rec = rr.RecordingStream("doorlog", recording_id=folder.resolve().name)
    with atomic_path(save) as tmp:
        rec.set_sinks(rr.FileSink(str(tmp)), default_blueprint=blueprint())
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        frames = table_or_none(folder, "frames.parquet")
        feats = table_or_none(folder, "features.parquet")
        log = _find_log(folder, log, warn)
        if log is not None:
            cfg = log_cfg or _log_config_of(folder)
            _log_images(rec, log, cfg, opts, _door_rows(feats), _camera_poses(frames), counts)
            _log_robot(rec, log, cfg, opts.robot_hz, counts, warn)
        _log_camera(rec, frames, counts)
        _log_detections(rec, table_or_none(folder, "detections.parquet"), counts)
        _log_proposals(rec, feats, counts)
        _log_grasps(rec, table_or_none(folder, "grasps.parquet"), counts)
        _log_trajectory(rec, table_or_none(folder, "trajectory.parquet"), counts)
        _log_model(rec, ArticulationResult.load_or_none(folder), counts)
        _log_posterior(rec, table_or_none(folder, "articulation_series.parquet"), counts)
        _log_wrench(rec, table_or_none(folder, "wrench.parquet"), counts)
        _log_replan(rec, folder, counts)
        rec.flush()
        rec.disconnect()
    if opts.connect:
        stream_recording(Path(save), opts.connect, folder.resolve().name)
    return counts


def stream_recording(path: Path, url: str, recording_id: str) -> None:
    """Send the finished recording ``path`` to the viewer or server at ``url`` (after the file is
    written, so a viewer that is not there never costs the file)."""
    from urllib.parse import urlparse

    import rerun as rr
    from rerun.chunk import RrdReader

    from doorlog.util.net import not_listening

    where = urlparse(url.replace("rerun+", "", 1))
    if (why := not_listening(where.hostname or "127.0.0.1", where.port or 9876)) is not None:
        raise DoorlogError(f"no rerun viewer at {url} ({why}); the recording is in {path}")
    rec = rr.RecordingStream("doorlog", recording_id=recording_id)
    try:
        rec.connect_grpc(url, default_blueprint=blueprint())
        rec.send_chunks(RrdReader(path).stream())
        rec.flush()
    except RuntimeError as exc:
        raise DoorlogError(
            f"streaming to {url} failed ({exc}); the recording is in {path}"
        ) from None
    finally:
        rec.disconnect()
