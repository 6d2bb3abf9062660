"""Point cloud filters: statistical outlier removal and voxel grid (vectorised numpy/scipy).

Both follow the definitions in ``METHOD.md`` and agree with open3d (checked by the tests):
``statistical_outlier_mask(p, k)`` keeps the points open3d's ``remove_statistical_outlier(k + 1,
std)`` keeps (open3d counts the point itself among its neighbours, PCL and METHOD do not), and
``voxel_grid(p, s)`` returns the centroids open3d's ``voxel_down_sample(s)`` returns.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def mean_knn_distance(points: np.ndarray, k: int) -> np.ndarray:
    """Mean distance of each point to its ``k`` nearest other points (fewer if the cloud is
    smaller)."""
    n = len(points)
    kk = min(k, n - 1)
    if kk < 1:
        return np.zeros(n)
    d, _ = cKDTree(points).query(points, k=kk + 1)
    return d[:, 1:].mean(axis=1)


def statistical_outlier_mask(points: np.ndarray, k: int = 50, std_ratio: float = 1.0) -> np.ndarray:
    """Boolean mask of the inliers: mean neighbour distance ``d_i <= mu + std_ratio * sigma``
    (``mu``, ``sigma`` of all ``d_i``, sample standard deviation)."""
    n = len(points)
    if n < 3:
        return np.ones(n, bool)
    d = mean_knn_distance(points, k)
    thr = d.mean() + std_ratio * d.std(ddof=1)
    return d <= thr


def voxel_grid(points: np.ndarray, size: float, origin: np.ndarray | None = None) -> np.ndarray:
    """Centroid of the points of each occupied voxel (edge ``size``), in voxel order.

    The grid starts at ``origin`` (default: the cloud's minimum corner minus ``size / 2``, as
    open3d does).
    """
    if len(points) == 0 or size <= 0:
        return points.copy()
    o = points.min(axis=0) - 0.5 * size if origin is None else np.asarray(origin, float)
    idx = np.floor((points - o) / size).astype(np.int64)
    idx -= idx.min(axis=0)
    dims = idx.max(axis=0) + 1
    key = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = np.empty((len(counts), 3))
    for c in range(3):
        out[:, c] = np.bincount(inv, weights=points[:, c], minlength=len(counts)) / counts
    return out


def sor_k(k: int, min_k: int, stride: int) -> int:
    """Neighbours for outlier removal on an ``stride``-strided organized cloud: ``k / stride^2``
    (the same neighbourhood radius as ``k`` at full resolution), at least ``min_k``."""
    return k if stride <= 1 else max(min_k, round(k / stride**2))
