"""The door panel as a box that moves with the fitted articulation model.

Its size comes from the door detections of the grasp stage (``features.parquet``): each door box's
corner rays are cut with its RANSAC plane, and the corners of the boxes whose rectangle holds the
grasped handle give the panel's lateral and vertical extent around the handle (10th and 90th
percentiles over the views). A hinged panel ends at its fitted hinge line (a box wider than the
door there is the detector's); room and refrigerator doors reach the floor (a camera close to a
door rarely sees its bottom). Without a detection the panel is the model's: from the hinge (or a
drawer front 60 cm wide) to 6 cm beyond the handle, 40 cm above and below it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from doorlog.detect.classes import DOOR_CLASSES
from doorlog.io.frame_table import frame_cameras
from doorlog.tsr import DoorTSR

THICKNESS_M = 0.03  # behind the detected plane; a single view does not show the thickness
EDGE_MARGIN_M = 0.06  # the panel's free edge beyond the handle when no detection shows it
FULL_HEIGHT = ("door", "refrigerator_door")  # doors that reach (nearly) to the floor


@dataclass(frozen=True)
class DoorPanel:
    """A box: ``pose`` (4x4, odom) at its centre with the door closed; x along the door normal
    (towards the robot), y lateral, z up; ``size`` its full extents (m) along those axes."""

    pose: np.ndarray
    size: np.ndarray
    source: str  # detections | model
    n_views: int = 0

    def at(self, door: DoorTSR, fraction: float) -> np.ndarray:
        """The panel's pose after ``fraction`` of the opening: it moves as the held handle does."""
        return door_motion(door, fraction) @ self.pose


def door_motion(door: DoorTSR, fraction: float) -> np.ndarray:
    """The rigid motion (4x4, odom) of the door from closed to ``fraction`` of the opening."""
    return door.pose_at(fraction) @ np.linalg.inv(door.pose_at(0.0))


def _frame(normal: np.ndarray) -> np.ndarray:
    """Rotation with x the horizontal part of ``normal``, z up."""
    x = np.array([normal[0], normal[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([x, np.cross(z, x), z])


def _corners(row, k: np.ndarray, cam: np.ndarray) -> np.ndarray | None:
    """The door box's four corners cut with its plane (odom), or None for a grazing view."""
    n = np.array([row.normal_odom_x, row.normal_odom_y, row.normal_odom_z])
    c = np.array([row.centroid_odom_x, row.centroid_odom_y, row.centroid_odom_z])
    px = np.array([[row.x1, row.y1], [row.x2, row.y1], [row.x2, row.y2], [row.x1, row.y2]])
    fx, fy, cx, cy = k
    rays = np.column_stack([(px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy, np.ones(4)]) @ cam[:3, :3].T
    denom = rays @ n
    if np.any(np.abs(denom) < 0.2 * np.linalg.norm(rays, axis=1)):
        return None
    t = ((c - cam[:3, 3]) @ n) / denom
    if np.any(t <= 0):
        return None
    return cam[:3, 3] + t[:, None] * rays


def panel_from_views(
    features: pd.DataFrame | None,
    frames: pd.DataFrame | None,
    door: DoorTSR,
    handle: np.ndarray,
    door_class: str,
    hinge: np.ndarray | None,
    before_ns: int | None = None,
) -> DoorPanel:
    """The closed panel around the grasped ``handle`` (odom) from the door detections seen
    before ``before_ns`` (the opening's start), else the model's panel."""
    normal = -door.pose_at(0.0)[:3, 2]  # the palm's z points into the door
    rot = _frame(normal)
    los, his, planes, n = [], [], [], 0
    if features is not None and frames is not None and len(features):
        cams = frame_cameras(frames)
        det = features[features["class"].isin(DOOR_CLASSES) & (features.status == "ok")]
        if before_ns is not None:
            det = det[det.stamp_ns < before_ns]
        for row in det.itertuples():
            kc = cams.get(int(row.stamp_ns))
            if kc is None or not np.isfinite(kc[0]).all() or not np.isfinite(row.normal_odom_x):
                continue
            cn = _corners(row, *kc)
            if cn is None:
                continue
            local = (cn - handle) @ rot
            plane_x = float(np.median(local[:, 0]))
            if abs(plane_x) > 0.15:  # not the handle's door
                continue
            lo, hi = local[:, 1:].min(0), local[:, 1:].max(0)
            if not (np.all(lo < -0.02) and np.all(hi > 0.02)):
                continue
            los.append(lo)
            his.append(hi)
            planes.append(plane_x)
            n += 1
    if n:
        lo, hi = np.percentile(los, 10, axis=0), np.percentile(his, 90, axis=0)
        front = float(np.median(planes))
        source = "detections"
    else:
        lo, hi = np.array([-0.3, -0.4]), np.array([0.3, 0.4])
        front = -0.06
        source = "model"
    if hinge is not None:  # a hinged panel ends at its hinge line, and just beyond the handle
        hy = float((np.asarray(hinge, float) - handle) @ rot[:, 1])
        if hy < 0:
            lo[0] = hy
            hi[0] = hi[0] if source == "detections" else EDGE_MARGIN_M
        else:
            hi[0] = hy
            lo[0] = lo[0] if source == "detections" else -EDGE_MARGIN_M
    if door_class in FULL_HEIGHT:
        lo[1] = min(lo[1], 0.01 - float(handle[2]))
    centre_local = np.array([front - THICKNESS_M / 2, (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2])
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = handle + rot @ centre_local
    size = np.array([THICKNESS_M, hi[0] - lo[0], hi[1] - lo[1]])
    return DoorPanel(pose, size, source, n)
