"""Camera ego-motion from depth alone with KISS-ICP, for recordings without TF (hand-held).

Each RGB-D frame's depth becomes a point cloud in the camera's optical frame (pixel-strided);
KISS-ICP registers it against its local map. Poses are of the camera relative to its first frame;
with a known first pose (``T_odom_cam0``) they are expressed in odom.

Where the depth cannot carry the registration, the result says so (:class:`Degeneracy` spans)
instead of returning a confident path: too few valid points (not registered), surfaces that
leave a direction of translation unconstrained (one wall; a wall and the floor), a step faster
than a hand or a robot moves, and a camera that never moved. The geometric test is the weakest
eigenvalue of the mean ``n nᵀ`` of the registered keypoints' normals (the translation block of
the point-to-plane information matrix, per point): 1/3 for a box room seen into a corner, 0 along
a wall's plane.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

import numpy as np

from doorlog.geometry.cloud import organized_cloud
from doorlog.io.frames import RGBDFrame
from doorlog.manip.config import EgoMotionConfig
from doorlog.util.geometry import rotation_deg

FEW_POINTS = "too few valid depth points in range: not registered"
ONE_PLANE = "one plane fills the view: motion along it is unobservable"
ONE_FREE = "the surfaces leave one direction unconstrained (e.g. a wall and the floor)"
JUMP = "the registration jumped (faster than the camera can move)"
STILL = "the camera did not move"


@dataclass(frozen=True)
class Degeneracy:
    """Frames ``first..last`` (indices among the frames with intrinsics, both included) and
    their stamps, where ego-motion is not to be trusted for ``reason``."""

    first: int
    last: int
    t0_ns: int
    t1_ns: int
    reason: str

    def __str__(self) -> str:
        if self.first == self.last:
            return f"frame {self.first}: {self.reason}"
        return f"frames {self.first}-{self.last}: {self.reason}"


@dataclass(frozen=True)
class EgoMotion:
    t_ns: np.ndarray  # (N,) stamps of the registered frames
    poses: np.ndarray  # (N, 4, 4) camera k in camera 0 (or in odom when anchored)
    constraint: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (N,) weakest eigenvalue
    degenerate: tuple[Degeneracy, ...] = ()
    n_frames: int = 0  # frames with intrinsics, registered or not

    @property
    def trusted(self) -> bool:
        """No span other than a still camera (which is no error)."""
        return all(d.reason == STILL for d in self.degenerate)

    def summary(self) -> dict:
        """``trajectory_summary.json``'s ``egomotion``: frames, registered, trusted, spans."""
        return {
            "frames": self.n_frames,
            "registered": int(len(self.t_ns)),
            "trusted": self.trusted,
            "degenerate": [asdict(d) for d in self.degenerate],
        }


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


def constraint(points: np.ndarray, radius: float) -> np.ndarray:
    """Ascending eigenvalues (sum 1) of the mean ``n nᵀ`` of the surface normals of ``points``
    ``(N, 3)``, normals from the neighbours within ``radius`` (open3d); zeros when too few."""
    import open3d as o3d

    if len(points) < 10:
        return np.zeros(3)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    n = np.asarray(pc.normals)
    n = n[np.isfinite(n).all(axis=1)]
    if len(n) < 10:
        return np.zeros(3)
    return np.clip(np.linalg.eigvalsh(n.T @ n / len(n)), 0.0, 1.0)


def camera_motion(
    frames: Iterable[RGBDFrame],
    cfg: EgoMotionConfig | None = None,
    t_odom_cam0: np.ndarray | None = None,
) -> EgoMotion:
    """Camera poses of every frame that has intrinsics and enough depth, by KISS-ICP on its
    depth, with the spans where that ego-motion degenerated (see the module docstring)."""
    cfg = cfg or EgoMotionConfig()
    icp = _kiss(cfg)
    stamps, poses, weakest = [], [], []
    flags: list[tuple[int, int, str]] = []  # (frame index, stamp, reason)
    index = []  # frame index of each registered frame
    i = -1
    for fr in frames:
        if fr.info is None:
            continue
        i += 1
        pts = organized_cloud(fr.depth, fr.info.k)[:: cfg.stride, :: cfg.stride].reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)].astype(np.float64)
        r = np.linalg.norm(pts, axis=1)
        n_in = int(np.count_nonzero((r >= cfg.min_range_m) & (r <= cfg.max_range_m)))
        if n_in < cfg.min_points:
            flags.append((i, fr.stamp_ns, FEW_POINTS))
            continue
        _, keypoints = icp.register_frame(pts, np.zeros(len(pts)))
        pose = icp.last_pose.copy()
        ev = constraint(keypoints, 4.0 * cfg.voxel_m)
        if ev[1] < cfg.min_constraint:
            flags.append((i, fr.stamp_ns, ONE_PLANE))
        elif ev[0] < cfg.min_constraint:
            flags.append((i, fr.stamp_ns, ONE_FREE))
        if poses:
            dt = max((fr.stamp_ns - stamps[-1]) * 1e-9, 1e-6)
            step = np.linalg.inv(poses[-1]) @ pose
            if (
                np.linalg.norm(step[:3, 3]) / dt > cfg.max_speed_m_s
                or rotation_deg(step[:3, :3]) / dt > cfg.max_turn_deg_s
            ):
                flags.append((i, fr.stamp_ns, JUMP))
        stamps.append(fr.stamp_ns)
        poses.append(pose)
        weakest.append(float(ev[0]))
        index.append(i)
    p = np.array(poses) if poses else np.zeros((0, 4, 4))
    # a path that did not move is a still camera only where the depth could have seen it move
    still = len(p) > 1 and _still(p, cfg)
    still = still and not any(f[2] in (ONE_PLANE, ONE_FREE) for f in flags)
    if still:
        flags = [f for f in flags if f[2] == FEW_POINTS]
    found = spans(flags, cfg.merge_gap)
    if still:
        found.append(Degeneracy(index[0], index[-1], stamps[0], stamps[-1], STILL))
        found.sort(key=lambda d: (d.first, d.last))
    if t_odom_cam0 is not None and len(p):
        p = t_odom_cam0 @ p
    return EgoMotion(np.array(stamps, np.int64), p, np.array(weakest), tuple(found), i + 1)


def _still(poses: np.ndarray, cfg: EgoMotionConfig) -> bool:
    moved = np.linalg.norm(poses[:, :3, 3] - poses[0, :3, 3], axis=1).max()
    turned = max(rotation_deg(poses[0, :3, :3].T @ q[:3, :3]) for q in poses)
    return bool(moved < cfg.still_m and turned < cfg.still_deg)


def spans(flags: list[tuple[int, int, str]], gap: int = 1) -> list[Degeneracy]:
    """Runs of flagged ``(frame index, stamp, reason)`` with one reason, in frame order; flags at
    most ``gap`` frames apart join one run."""
    out: list[Degeneracy] = []
    for reason in dict.fromkeys(f[2] for f in flags):
        mine = sorted((f[0], f[1]) for f in flags if f[2] == reason)
        start = prev = mine[0]
        for cur in mine[1:]:
            if cur[0] - prev[0] > gap:
                out.append(Degeneracy(start[0], prev[0], start[1], prev[1], reason))
                start = cur
            prev = cur
        out.append(Degeneracy(start[0], prev[0], start[1], prev[1], reason))
    return sorted(out, key=lambda d: (d.first, d.last))


def drift(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float, float]:
    """(final position error m, path length m, error / length) of camera positions ``(N, 3)``."""
    length = float(np.linalg.norm(np.diff(truth, axis=0), axis=1).sum())
    err = float(np.linalg.norm(estimate[-1] - truth[-1]))
    return err, length, err / length if length > 0 else np.nan
