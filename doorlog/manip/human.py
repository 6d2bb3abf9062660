"""Human demonstrations: which handle moved, from handle detections over time (METHOD.md).

All per-frame handle centroids (odom, or the first camera frame for a hand-held recording) are
reduced by a voxel grid to constant density, the occupied voxels are grouped by Euclidean
clustering (two voxels join when closer than ``cluster_m``), and the cluster that spreads over the
most voxels is the moving handle (counted as min(voxels, observations / 2), so a sparse scatter of
one-off outliers does not win): its observations in time order are the trajectory.

Only clusters seen moving compete (:func:`track_motion`): a cluster's track, one position per
frame smoothed by a running median over ``median_frames`` frames, must get ``min_displacement_m``
from where it was first seen, and ``noise_factor`` times its own noise (the upper quartile of its
frames' distances from the smoothed track). Without such a cluster nothing moved: a robot session that never
grasped, not a human demonstration (``summary["moved"]`` is False and the trajectory empty).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from doorlog.manip.config import HumanDemoConfig


def euclidean_clusters(points: np.ndarray, distance: float) -> np.ndarray:
    """Cluster label of each point: connected components of the ``distance`` neighbour graph."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return np.zeros(0, int)
    pairs = cKDTree(points).query_pairs(distance, output_type="ndarray")
    from scipy.sparse import coo_matrix

    n = len(points)
    graph = (
        coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        if len(pairs)
        else coo_matrix((n, n))
    )
    return connected_components(graph, directed=False)[1]


def track_motion(stamp_ns: np.ndarray, xyz: np.ndarray, window: int) -> tuple[float, float]:
    """(displacement, noise) of one handle's observations, in m.

    The observations are averaged per frame, in time order, and smoothed by a running median over
    ``window`` frames (which rejects up to ``(window - 1) // 2`` consecutive outliers). The
    displacement is the largest distance of the smoothed track from its start (how far the handle
    got from where it was first seen); the noise the upper quartile of the frames' distances from
    the smoothed track around them (~1.9 sigma for Gaussian jitter of sigma per axis; a detection
    that flickers between two spots in a quarter of the frames or more has a noise as large as
    the flicker). (0, 0) with fewer than ``window`` frames.
    """
    frames, inverse = np.unique(np.asarray(stamp_ns), return_inverse=True)
    inverse = inverse.reshape(-1)
    window = max(int(window), 1)
    if len(frames) < window:
        return 0.0, 0.0
    per_frame = np.zeros((len(frames), 3))
    np.add.at(per_frame, inverse, np.asarray(xyz, float))
    per_frame /= np.bincount(inverse, minlength=len(frames))[:, None]
    smooth = np.median(np.lib.stride_tricks.sliding_window_view(per_frame, window, axis=0), axis=-1)
    around = np.clip(np.arange(len(frames)) - window // 2, 0, len(smooth) - 1)
    noise = float(np.percentile(np.linalg.norm(per_frame - smooth[around], axis=1), 75))
    return float(np.linalg.norm(smooth - smooth[0], axis=1).max()), noise


def moving_handle(
    obs: pd.DataFrame, cfg: HumanDemoConfig | None = None
) -> tuple[pd.DataFrame, dict]:
    """The moving handle's observations (rows of ``obs`` with ``stamp_ns, x, y, z``) in time order.

    Returns (trajectory, summary): the summary has ``moved`` (a handle was seen moving: a human
    demonstration), the number of clusters and voxels of each, and the chosen cluster's
    ``displacement_m``, ``noise_m`` (:func:`track_motion`; when none moved: of the cluster that
    came closest) and ``extent_m``. The trajectory is empty when nothing moved.
    """
    cfg = cfg or HumanDemoConfig()
    obs = obs[np.isfinite(obs[["x", "y", "z"]].to_numpy(float)).all(axis=1)]
    base = {
        "min_displacement_m": float(cfg.min_displacement_m),
        "noise_factor": float(cfg.noise_factor),
    }

    if len(obs) < cfg.min_points:
        return obs.iloc[0:0], {
            "status": f"only {len(obs)} handle observations",
            "moved": False,
            "n_clusters": 0,
            "n_points": 0,
            **base,
        }
    xyz = obs[["x", "y", "z"]].to_numpy()
    keys = np.floor(xyz / cfg.voxel_m).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    centres = np.zeros((len(uniq), 3))
    np.add.at(centres, inverse, xyz)
    centres /= np.bincount(inverse, minlength=len(uniq))[:, None]
    labels = euclidean_clusters(centres, cfg.cluster_m)
    voxels_per_cluster = np.bincount(labels)
    # the moving handle spreads over the most voxels, counted as min(voxels, observations / 2) so
    # that a sparse scatter of one-off outliers (a hand in front of a handle) does not win
    per_voxel = np.bincount(inverse, minlength=len(uniq))
    points = np.bincount(labels, weights=per_voxel.astype(float), minlength=len(voxels_per_cluster))
    score = np.minimum(voxels_per_cluster, points / 2.0)
    # ... among the clusters seen moving: a still handle is no demonstration, however big
    obs_label = labels[inverse]
    stamps = obs.stamp_ns.to_numpy()
    motion = np.array(
        [
            track_motion(stamps[obs_label == k], xyz[obs_label == k], cfg.median_frames)
            if points[k] >= cfg.min_points
            else (0.0, 0.0)
            for k in range(len(voxels_per_cluster))
        ]
    ).reshape(-1, 2)
    moved_m, noise_m = motion[:, 0], motion[:, 1]
    needed_m = np.maximum(cfg.min_displacement_m, cfg.noise_factor * noise_m)
    moving = (points >= cfg.min_points) & (moved_m >= needed_m)
    summary = {
        "status": "ok",
        "moved": True,
        "n_clusters": int(labels.max() + 1),
        "voxels": sorted(voxels_per_cluster.tolist(), reverse=True),
        "n_moving_clusters": int(moving.sum()),
        **base,
    }
    if not moving.any():
        # the cluster that came closest to moving: the largest displacement over what it needed
        k = int(np.argmax(moved_m / np.maximum(needed_m, 1e-9)))
        summary.update(
            status=f"no handle moved {cfg.min_displacement_m:g} m and {cfg.noise_factor:g} x its "
            f"noise (closest: {moved_m[k]:.3f} m, noise {noise_m[k]:.3f} m)",
            moved=False,
            n_points=0,
            displacement_m=float(moved_m[k]),
            noise_m=float(noise_m[k]),
        )
        return obs.iloc[0:0], summary
    best = int(np.argmax(np.where(moving, score, -np.inf)))

    keep = obs_label == best
    traj = obs[keep].sort_values("stamp_ns").reset_index(drop=True)
    extent = float(np.linalg.norm(np.ptp(traj[["x", "y", "z"]].to_numpy(), axis=0)))
    summary.update(
        n_points=int(keep.sum()),
        displacement_m=float(moved_m[best]),
        noise_m=float(noise_m[best]),
        extent_m=extent,
    )
    return traj, summary
