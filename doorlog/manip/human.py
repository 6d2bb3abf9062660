"""Human demonstrations: which handle moved, from handle detections over time (METHOD.md).

All per-frame handle centroids (odom, or the first camera frame for a hand-held recording) are
reduced by a voxel grid to constant density, the occupied voxels are grouped by Euclidean
clustering (two voxels join when closer than ``cluster_m``), and the cluster that spreads over the
most voxels is the moving handle (counted as min(voxels, observations / 2), so a sparse scatter of
one-off outliers does not win): its observations in time order are the trajectory.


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


def moving_handle(
    obs: pd.DataFrame, cfg: HumanDemoConfig | None = None
) -> tuple[pd.DataFrame, dict]:
    """The moving handle's observations (rows of ``obs`` with ``stamp_ns, x, y, z``) in time order.

    Returns (trajectory, summary with the number of clusters and voxels of each).
    """
    cfg = cfg or HumanDemoConfig()
    obs = obs[np.isfinite(obs[["x", "y", "z"]].to_numpy(float)).all(axis=1)]

    if len(obs) < cfg.min_points:
        return obs.iloc[0:0], {"status": f"only {len(obs)} handle observations", "n_clusters": 0}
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
    best = int(np.argmax(score))

    keep = labels[inverse] == best
    traj = obs[keep].sort_values("stamp_ns").reset_index(drop=True)
    extent = (
        float(np.linalg.norm(np.ptp(traj[["x", "y", "z"]].to_numpy(), axis=0)))
        if len(traj)
        else 0.0
    )
    summary = {
        "status": "ok" if len(traj) >= cfg.min_points else "moving handle too short",
        "n_clusters": int(labels.max() + 1),
        "voxels": sorted(voxels_per_cluster.tolist(), reverse=True),
        "n_points": int(keep.sum()),
        "extent_m": extent,
    }
    return traj, summary
