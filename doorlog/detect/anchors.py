"""The detector's grid points, in numpy: shared by the model (training, torch) and inference
(which runs in onnxruntime without torch)."""

from __future__ import annotations

import math

import numpy as np


def anchor_grid(h: int, w: int, strides: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres ``(A, 2)`` (x, y) and strides ``(A,)``, float32, of an ``h x w`` input, stride
    by stride, row by row (half-integer multiples of the strides: exact in float32)."""
    pts, strs = [], []
    for s in strides:
        ny, nx = math.ceil(h / s), math.ceil(w / s)
        ys, xs = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
        pts.append(np.stack(((xs.ravel() + 0.5) * s, (ys.ravel() + 0.5) * s), 1))
        strs.append(np.full(ny * nx, float(s)))
    return np.concatenate(pts).astype(np.float32), np.concatenate(strs).astype(np.float32)
