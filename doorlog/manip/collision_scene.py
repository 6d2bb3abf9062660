"""The perceived scene of a replanned opening: robot spheres, door panel and occupancy map."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import DecodeError
from doorlog.geometry.ik import ARM_JOINTS, WholeBodyIK
from doorlog.io.frames import pick_topic
from doorlog.manip.clearance import CollisionChecker
from doorlog.manip.config import ReplanConfig
from doorlog.manip.panel import DoorPanel, panel_from_views
from doorlog.manip.scene_map import SceneMap, build_scene_map
from doorlog.manip.signals import Signals
from doorlog.robot.collision import RobotSpheres, sphere_box_distance
from doorlog.schemas import FEATURES, FRAMES, read_table
from doorlog.tsr import DoorTSR

SWEEP_STEP_RAD = math.radians(5.0)
SWEEP_STEP_M = 0.02
SWEEP_MARGIN_M = np.array([0.1, 0.04, 0.04])  # the handle stands out of the panel


@dataclass
class PerceivedScene:
    checker: CollisionChecker | None
    panel: DoorPanel | None
    scene: SceneMap | None
    status: str  # ok, or why collisions are not checked


def configurations(sig: Signals, t_ns: np.ndarray) -> np.ndarray:
    """``(N, 8)`` configurations (``VARIABLES`` order) at ``t_ns``: the base from odometry, the
    arm from the nearest joint sample."""
    t_ns = np.asarray(t_ns, np.int64)
    out = np.zeros((len(t_ns), 8))
    if sig.base is not None:
        out[:, :3] = sig.base.at(t_ns)
    js = sig.joints
    idx = np.clip(np.searchsorted(js.t_ns, t_ns), 0, len(js) - 1)
    prev = np.clip(idx - 1, 0, len(js) - 1)
    idx = np.where(np.abs(js.t_ns[prev] - t_ns) < np.abs(js.t_ns[idx] - t_ns), prev, idx)
    for k, name in enumerate(ARM_JOINTS):
        if name in js.names:
            out[:, 3 + k] = np.nan_to_num(js.col(name)[idx])
    return out


def sweep_fractions(door: DoorTSR) -> np.ndarray:
    step = SWEEP_STEP_RAD if door.kind == "revolute" else SWEEP_STEP_M
    return np.linspace(0.0, 1.0, max(2, int(math.ceil(abs(door.amount) / step)) + 1))


def on_swept_panel(panel: DoorPanel, door: DoorTSR) -> Callable[[np.ndarray], np.ndarray]:
    """A predicate: points (odom) within the panel (inflated) anywhere along the opening."""
    poses = np.stack([panel.at(door, float(f)) for f in sweep_fractions(door)])
    size = panel.size + 2 * SWEEP_MARGIN_M
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) / 2
    corners = np.concatenate([(signs * size) @ m[:3, :3].T + m[:3, 3] for m in poses])
    lo, hi = corners.min(0), corners.max(0)  # the sweep's bounding box: most points are outside

    def inside(points: np.ndarray) -> np.ndarray:
        hit = np.zeros(len(points), bool)
        near = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
        sizes = np.broadcast_to(size, (len(poses), 3))
        d = sphere_box_distance(points[near], np.zeros(len(near)), poses, sizes)
        hit[near] = (d <= 0).any(axis=0)
        return hit

    return inside


def _depth_images(reader, log_cfg: LogConfig, stride: int) -> Iterator:
    """Every ``stride``-th depth image of the log, decoded (the others are skipped undecoded)."""
    from doorlog.io.decode import to_record

    topic = pick_topic(reader, log_cfg.topics.depth, "depth image", required=False)
    if topic is None:
        return
    for i, (t, _, msgtype, raw) in enumerate(reader.raw_messages([topic])):
        if i % stride:
            continue
        try:
            yield to_record(msgtype, reader.decode(t, msgtype, raw))
        except DecodeError:  # a corrupt image: the map is built from the others
            continue


def _door_class(folder: Path, handle: np.ndarray) -> str:
    p = folder / "ik.parquet"
    if p.is_file():
        ik = pd.read_parquet(p, columns=["door_class", "handle_x", "handle_y", "handle_z"])
        if len(ik):
            d = np.linalg.norm(ik[["handle_x", "handle_y", "handle_z"]].to_numpy() - handle, axis=1)
            if np.nanmin(d) < 0.2:
                return str(ik.door_class.iloc[int(np.nanargmin(d))])
    return "door"


def visited_floor(base_xy: np.ndarray, spheres: RobotSpheres, cfg: ReplanConfig):
    """The floor the base drove over, the opening included (nothing stood there then): every
    10th odometry position and the reach around it that counts as seen, the footprint plus the
    margin plus one voxel (the cells' quantisation), so that a base retracing its own path keeps
    the margin to unseen floor."""
    return base_xy[::10], spheres.footprint_radius + cfg.clearance_m + cfg.map_voxel_m


def perceived_scene(
    folder: Path,
    reader,
    log_cfg: LogConfig,
    sig: Signals,
    door: DoorTSR,
    ik: WholeBodyIK,
    handle: np.ndarray,
    open_ns: int | None,
    cfg: ReplanConfig,
) -> PerceivedScene:
    """Panel from the door detections before ``open_ns``, map from the log's depth frames."""
    try:
        spheres = RobotSpheres(ik)
    except ValueError as exc:  # a user URDF without the HSR's link names
        return PerceivedScene(None, None, None, str(exc))
    if sig.joints is None:
        return PerceivedScene(None, None, None, "no joint states: the robot cannot be placed")
    fpath, ftab = folder / "features.parquet", folder / FRAMES.file
    frames = read_table(ftab, FRAMES) if ftab.is_file() else None
    feats = read_table(fpath, FEATURES) if fpath.is_file() else None
    hinge = door.constraint.T0_w[:3, 3] if door.kind == "revolute" else None
    panel = panel_from_views(
        feats, frames, door, handle, _door_class(folder, handle), hinge, open_ns
    )
    if frames is None or not np.isfinite(frames.cam_x).any():
        return PerceivedScene(None, panel, None, "no camera poses (frames.parquet): no scene map")

    def robot_at(t_ns: int):
        return spheres.centres(configurations(sig, np.array([t_ns]))[0]), spheres.radii

    images = _depth_images(reader, log_cfg, cfg.map_frame_stride)
    visited = visited_floor(sig.base.xy_yaw[:, :2], spheres, cfg) if sig.base is not None else None
    scene = build_scene_map(images, frames, cfg, robot_at, on_swept_panel(panel, door), visited)
    if scene.n_frames == 0:
        return PerceivedScene(
            None, panel, scene, "no depth frames with a camera pose: no scene map"
        )
    checker = CollisionChecker(spheres, door, panel, scene, cfg.clearance_m)
    return PerceivedScene(checker, panel, scene, "ok")
