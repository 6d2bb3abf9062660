"""RANSAC plane fitting, vectorised: hypotheses are drawn and scored in batches.

The number of iterations follows ``k = log(1 - p) / log(1 - (1 - eps)^3)``; ``eps`` starts at the
configured outlier ratio and is lowered to the best hypothesis' outlier ratio as the search goes
(adaptive RANSAC). The best plane is refitted by least squares (PCA) on its inliers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from doorlog.geometry.config import PlaneConfig


@dataclass(frozen=True)
class PlaneFit:
    """Plane ``normal . x = d`` (unit normal, sign as fitted), inlier mask and inlier centroid."""

    normal: np.ndarray
    d: float
    inliers: np.ndarray
    centroid: np.ndarray
    iterations: int

    @property
    def inlier_ratio(self) -> float:
        return float(self.inliers.mean()) if self.inliers.size else 0.0

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distances of ``points`` along the normal."""
        return points @ self.normal - self.d


def iterations_needed(probability: float, outlier_ratio: float, sample_size: int = 3) -> float:
    """``log(1 - p) / log(1 - (1 - eps)^s)`` (``inf`` when eps = 1, 1 when eps = 0)."""
    good = (1.0 - outlier_ratio) ** sample_size
    if good >= 1.0:
        return 1.0
    if good <= 0.0:
        return math.inf
    return math.log(1.0 - probability) / math.log(1.0 - good)


def fit_plane_lsq(points: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares plane (normal, d, centroid) of ``points``: the smallest principal axis."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[-1]
    return n, float(n @ c), c


def ransac_plane(
    points: np.ndarray,
    threshold: float,
    probability: float = 0.99,
    outlier_ratio: float = 0.5,
    max_iterations: int = 500,
    refine: bool = True,
    rng: np.random.Generator | None = None,
    weights: np.ndarray | None = None,
) -> PlaneFit | None:
    """Best plane of ``points`` ``(N, 3)`` (N >= 3), or ``None`` when no hypothesis is valid.

    ``weights`` (optional, per point) make the consensus the weighted inlier sum instead of the
    inlier count (e.g. the surface area each point stands for)."""
    n = len(points)
    if n < 3:
        return None
    rng = rng or np.random.default_rng(0)
    p = np.asarray(points, dtype=np.float64)
    need = min(max_iterations, math.ceil(iterations_needed(probability, outlier_ratio)))
    total = float(n if weights is None else np.sum(weights))
    best_count, best = -1.0, None
    done = 0
    while done < need:
        b = max(need - done, 8)
        idx = rng.integers(0, n, size=(b, 3))
        a = p[idx[:, 0]]
        nrm = np.cross(p[idx[:, 1]] - a, p[idx[:, 2]] - a)
        length = np.linalg.norm(nrm, axis=1)
        ok = length > 1e-12
        done += b
        if not ok.any():
            continue
        nrm = nrm[ok] / length[ok, None]
        d = np.einsum("ij,ij->i", nrm, a[ok])
        close = np.abs(p @ nrm.T - d) <= threshold
        counts = close.sum(axis=0) if weights is None else weights @ close
        j = int(np.argmax(counts))
        if counts[j] > best_count:
            best_count, best = float(counts[j]), (nrm[j], float(d[j]))
            eps = 1.0 - best_count / total
            need = min(max_iterations, max(done, math.ceil(iterations_needed(probability, eps))))
    if best is None:
        return None
    normal, d = best
    inl = np.abs(p @ normal - d) <= threshold
    if refine:
        for _ in range(2):  # least squares on the consensus set, then its new consensus set
            if inl.sum() < 3:
                break
            normal, d, _ = fit_plane_lsq(p[inl])
            inl = np.abs(p @ normal - d) <= threshold
    centroid = p[inl].mean(axis=0) if inl.any() else p.mean(axis=0)
    return PlaneFit(np.asarray(normal, float), float(d), inl, centroid, done)


def plane_of(
    points: np.ndarray, stride: int, pc: PlaneConfig, rng: np.random.Generator
) -> PlaneFit | None:
    """The grasp stage's RANSAC plane (``pc``: its ``plane:`` settings) of filtered ROI points
    taken every ``stride`` pixels."""
    # strided ROIs sample the image evenly: weight points by the area they stand for (z^2), as
    # the literal order's voxel grid over the full ROI does
    w = points[:, 2] ** 2 if stride > 1 and pc.area_weighted else None
    return ransac_plane(
        points,
        pc.distance_threshold,
        pc.probability,
        pc.outlier_ratio,
        pc.max_iterations,
        pc.refine,
        rng,
        w,
    )
