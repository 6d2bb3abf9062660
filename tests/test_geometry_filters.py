"""Filters, ROI indexing and RANSAC against open3d and hand-computed results."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from doorlog.geometry.cloud import (
    organized_cloud,
    pixel_box,
    roi_indices,
    roi_points,
    stride_for,
)  # fmt: skip
from doorlog.geometry.filters import mean_knn_distance, sor_k, statistical_outlier_mask, voxel_grid
from doorlog.geometry.plane import iterations_needed, ransac_plane

K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])


def _pcd(p: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))


def _plane_cloud(rng, n=600, noise=0.002, outliers=60):
    xy = rng.uniform(-0.5, 0.5, (n, 2))
    p = np.column_stack([xy, 2.0 + 0.3 * xy[:, 0] + rng.normal(0, noise, n)])
    out = rng.uniform([-0.5, -0.5, 1.5], [0.5, 0.5, 2.5], (outliers, 3))
    return np.vstack([p, out])


def test_organized_cloud_and_roi_index():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 3.0, (48, 64)).astype(np.float32)
    depth[5, 7] = np.nan
    k = np.array([[50.0, 0, 31.5], [0, 55.0, 23.5], [0, 0, 1]])
    cloud = organized_cloud(depth, k)
    # hand-computed point of pixel (x=10, y=20)
    z = depth[20, 10]
    assert np.allclose(
        cloud[20, 10], [(10 - 31.5) * z / 50.0, (20 - 23.5) * z / 55.0, z], atol=1e-5
    )
    assert np.isnan(cloud[5, 7]).all()
    box = pixel_box(3.0, 2.0, 20.0, 30.0, 64, 48)
    assert (box.x0, box.y0, box.x1, box.y1) == (3, 2, 19, 29)  # pixel centres inside the box
    for stride in (1, 3):
        idx = roi_indices(box, 64, stride)
        flat = cloud.reshape(-1, 3)[idx]  # index = y * width + x
        flat = flat[np.isfinite(flat).all(axis=1)]
        pts, n = roi_points(depth, k, box, stride)
        assert n == len(idx)
        assert np.allclose(pts, flat, atol=1e-5)
    assert pixel_box(-50, -50, -10, -10, 64, 48) is None
    assert pixel_box(0, 0, 1e9, 1e9, 64, 48) == pixel_box(0, 0, 64, 48, 64, 48)
    assert pixel_box(math.nan, 0, 5, 5, 64, 48) is None
    assert stride_for(box, 10_000) == 1 and stride_for(box, box.n_pixels // 4) == 2


def test_statistical_outlier_removal_matches_open3d():
    rng = np.random.default_rng(1)
    p = _plane_cloud(rng)
    for k, ratio in ((50, 1.0), (20, 2.0)):
        ours = statistical_outlier_mask(p, k, ratio)
        # open3d counts the point itself among its nb_neighbors (distance 0): k + 1 there
        _, idx = _pcd(p).remove_statistical_outlier(nb_neighbors=k + 1, std_ratio=ratio)
        ref = np.zeros(len(p), bool)
        ref[idx] = True
        assert np.array_equal(ours, ref)
    assert statistical_outlier_mask(p, 50, 1.0)[-60:].mean() < 0.5  # most outliers go
    assert statistical_outlier_mask(p, 50, 1.0)[:600].mean() > 0.8


def test_mean_knn_distance_hand_computed():
    p = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0]])
    assert np.allclose(mean_knn_distance(p, 1), [1.0, 1.0, 2.0])
    assert np.allclose(mean_knn_distance(p, 5), [2.0, 1.5, 2.5])  # k > n - 1: all others


def test_voxel_grid_matches_open3d():
    rng = np.random.default_rng(2)
    p = rng.uniform(0, 0.3, (2000, 3))
    ours = voxel_grid(p, 0.015)
    ref = np.asarray(_pcd(p).voxel_down_sample(0.015).points)
    assert len(ours) == len(ref)
    srt = lambda a: a[np.lexsort(a.T[::-1])]  # noqa: E731
    assert np.allclose(srt(ours), srt(ref), atol=1e-9)


def test_voxel_grid_hand_computed():
    p = np.array([[0.001, 0.001, 0.001], [0.003, 0.002, 0.001], [0.05, 0.0, 0.0]])
    out = voxel_grid(p, 0.015, origin=np.zeros(3))
    assert np.allclose(out, [[0.002, 0.0015, 0.001], [0.05, 0.0, 0.0]])


def test_iterations_formula():
    # k = log(1 - p) / log(1 - (1 - eps)^3): p = 0.99, eps = 0.5 -> 34.5
    assert iterations_needed(0.99, 0.5) == pytest.approx(math.log(0.01) / math.log(0.875))
    assert iterations_needed(0.99, 0.0) == 1.0
    assert iterations_needed(0.99, 1.0) == math.inf


def test_ransac_plane_matches_open3d():
    rng = np.random.default_rng(3)
    p = _plane_cloud(rng, noise=0.001, outliers=300)
    fit = ransac_plane(p, 0.01, rng=np.random.default_rng(0))
    true_n = np.array([-0.3, 0.0, 1.0]) / math.hypot(0.3, 1.0)
    assert abs(abs(fit.normal @ true_n) - 1) < 1e-4
    model, inl = _pcd(p).segment_plane(distance_threshold=0.01, ransac_n=3, num_iterations=1000)
    n3 = np.asarray(model[:3]) / np.linalg.norm(model[:3])
    angle = lambda a, b: math.degrees(math.acos(min(1.0, abs(a @ b))))  # noqa: E731
    assert angle(n3, true_n) < 1.5  # open3d keeps its best 3-point model
    assert angle(fit.normal, true_n) < 0.1  # ours is refitted by least squares on the inliers
    ref = np.zeros(len(p), bool)
    ref[inl] = True
    assert (fit.inliers != ref).mean() < 0.01  # same consensus set up to boundary points
    assert fit.inliers[:600].all()
    assert np.allclose(fit.centroid, p[fit.inliers].mean(axis=0))
    assert fit.iterations < 100  # adaptive: eps drops to ~1/3 quickly
    assert ransac_plane(p[:2], 0.01) is None


def test_sor_k_keeps_the_neighbourhood_radius():
    assert sor_k(50, 8, 1) == 50
    assert sor_k(50, 8, 2) == 12
    assert sor_k(50, 8, 5) == 8
