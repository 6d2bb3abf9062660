"""Camera ego-motion from depth alone with KISS-ICP, for recordings without TF (hand-held).

Each RGB-D frame's depth becomes a point cloud in the camera's optical frame (pixel-strided);
KISS-ICP registers it against its local map. Poses are of the camera relative to its first frame;
with a known first pose (``T_odom_cam0``) they are expressed in odom.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from doorlog.geometry.cloud import organized_cloud
from doorlog.io.frames import RGBDFrame
from doorlog.manip.config import EgoMotionConfig


@dataclass(frozen=True)
class EgoMotion:
    t_ns: np.ndarray
    poses: np.ndarray  # (N, 4, 4) camera k in camera 0 (or in odom when anchored)


def _kiss(cfg: EgoMotionConfig):
    from kiss_icp.config import KISSConfig
    from kiss_icp.kiss_icp import KissICP

    kc = KISSConfig()
    kc.data.max_range = cfg.max_range_m
    kc.data.min_range = cfg.min_range_m
    kc.data.deskew = False
    kc.mapping.voxel_size = cfg.voxel_m
    kc.adaptive_threshold.initial_threshold = cfg.initial_threshold_m
    kc.adaptive_threshold.min_motion_th = cfg.min_motion_m
    kc.registration.max_num_threads = 1
    return KissICP(kc)


def camera_motion(
    frames: Iterable[RGBDFrame],
    cfg: EgoMotionConfig | None = None,
    t_odom_cam0: np.ndarray | None = None,
) -> EgoMotion:
    """Camera poses of every frame that has intrinsics, by KISS-ICP on its depth."""
    cfg = cfg or EgoMotionConfig()
    icp = _kiss(cfg)
    stamps, poses = [], []
    for fr in frames:
        if fr.info is None:
            continue
        pts = organized_cloud(fr.depth, fr.info.k)[:: cfg.stride, :: cfg.stride].reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)].astype(np.float64)
        if len(pts) < 100:
            continue
        icp.register_frame(pts, np.zeros(len(pts)))
        stamps.append(fr.stamp_ns)
        poses.append(icp.last_pose.copy())
    p = np.array(poses) if poses else np.zeros((0, 4, 4))
    if t_odom_cam0 is not None and len(p):
        p = t_odom_cam0 @ p
    return EgoMotion(np.array(stamps, np.int64), p)


def drift(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    """(final position error m, path length m, error / length) of camera positions ``(N, 3)``."""
    length = float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum())
    err = float(np.linalg.norm(estimate[-1] - truth[-1]))
    return err, length, err / length if length > 0 else np.nan
