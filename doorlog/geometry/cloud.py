"""Organized point clouds from depth images, and ROIs of them by detection box.

Pixel ``(x, y)`` (column, row) of a ``W``-wide image is point ``index = y * W + x`` of the organized
cloud; its 3-D point in the camera optical frame (x right, y down, z forward) is
``((x - cx) z / fx, (y - cy) z / fy, z)``. Invalid depth (NaN) gives NaN points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class PixelBox:
    """Integer pixel range of a box, inclusive: columns ``x0..x1``, rows ``y0..y1``."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def n_pixels(self) -> int:
        return max(0, self.x1 - self.x0 + 1) * max(0, self.y1 - self.y0 + 1)


def pixel_box(
    x1: float, y1: float, x2: float, y2: float, width: int, height: int
) -> PixelBox | None:
    """Pixels whose centre ``(x + 0.5, y + 0.5)`` lies in the box ``[x1, x2] x [y1, y2]``, clipped
    to the image; ``None`` when the box is not finite or holds no pixel of the image."""
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        return None
    bx0 = max(math.ceil(min(x1, x2) - 0.5), 0)
    by0 = max(math.ceil(min(y1, y2) - 0.5), 0)
    bx1 = min(math.floor(max(x1, x2) - 0.5), width - 1)
    by1 = min(math.floor(max(y1, y2) - 0.5), height - 1)
    if bx1 < bx0 or by1 < by0:
        return None
    return PixelBox(bx0, by0, bx1, by1)


def organized_cloud(depth: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` float32 points of a depth image (metres, NaN invalid) with intrinsics ``k``."""
    h, w = depth.shape
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    z = depth.astype(np.float32, copy=False)
    xs = ((np.arange(w, dtype=np.float32) - cx) / fx)[None, :]
    ys = ((np.arange(h, dtype=np.float32) - cy) / fy)[:, None]
    return np.stack([xs * z, ys * z, z], axis=-1)


def roi_indices(box: PixelBox, width: int, stride: int = 1) -> np.ndarray:
    """Organized-cloud indices ``y * width + x`` of the box's pixels (every ``stride``-th)."""
    xs = np.arange(box.x0, box.x1 + 1, stride)
    ys = np.arange(box.y0, box.y1 + 1, stride)
    return (ys[:, None] * width + xs[None, :]).ravel()


def stride_for(box: PixelBox, max_points: int) -> int:
    """Smallest pixel stride that keeps at most about ``max_points`` pixels of the box."""
    if max_points <= 0:
        return 1
    return max(1, math.ceil(math.sqrt(box.n_pixels / max_points)))


def roi_points(
    depth: np.ndarray, k: np.ndarray, box: PixelBox, stride: int = 1
) -> tuple[np.ndarray, int]:
    """Finite 3-D points ``(N, 3)`` of the box's pixels taken every ``stride`` pixels, straight
    from the depth slice (same points as the organized cloud at :func:`roi_indices`), and the
    number of pixels looked at."""
    sl = depth[box.y0 : box.y1 + 1 : stride, box.x0 : box.x1 + 1 : stride]
    fx, fy, cx, cy = float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
    rows, cols = np.nonzero(np.isfinite(sl))
    z = sl[rows, cols].astype(np.float64)
    x = (cols * stride + box.x0 - cx) / fx * z
    y = (rows * stride + box.y0 - cy) / fy * z
    return np.column_stack([x, y, z]), sl.size
