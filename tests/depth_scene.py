"""A hand-built RGB-D scene with known geometry: a door plane at 2 m, turned 20 deg, in front of a
wall at 4 m, with two box-shaped handles (one horizontal, one vertical), noise, flying pixels
and dropouts. Shared by the feature and fallback tests."""

from __future__ import annotations

import math

import numpy as np

from doorlog.geometry.detections import Detection

W, H = 640, 480
K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
A = math.radians(20.0)
P0 = np.array([-0.1, 0.0, 2.0])  # door centre (camera frame)
U = np.array([math.cos(A), 0.0, math.sin(A)])  # door plane, horizontal axis
V = np.array([0.0, 1.0, 0.0])  # door plane, downwards
N_IN = np.cross(U, V)  # into the door, away from the camera
DOOR = (-0.4, 0.4, -0.6, 0.6)  # u0, u1, v0, v1 (m)
# handles: (u centre, v centre, half width u, half height v, height in front of the door)
HANDLES = {"h_bar": (0.25, 0.05, 0.06, 0.015, 0.05), "v_bar": (-0.25, 0.0, 0.015, 0.08, 0.04)}


def _rays() -> np.ndarray:
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)


def _project(p: np.ndarray) -> np.ndarray:
    q = p @ K.T
    return q[:, :2] / q[:, 2:] + 0.5  # pixel (x, y) covers [x, x + 1)


def _rect(uc, vc, hu, hv, h) -> np.ndarray:
    c = P0 + uc * U + vc * V - h * N_IN
    return np.array([c + su * hu * U + sv * hv * V for su in (-1, 1) for sv in (-1, 1)])


def scene(
    noise: float = 0.001, seed: int = 0, handles: dict | None = None
) -> tuple[np.ndarray, list[Detection], dict]:
    """Depth image (wall at 4 m, door plane, box-shaped handles), boxes and truth (handle
    centroids in the camera frame); ``handles`` replaces :data:`HANDLES`."""
    rng = np.random.default_rng(seed)
    r = _rays()
    depth = np.full((H, W), 4.0)
    t = (N_IN @ P0) / (r @ N_IN)
    hit = P0 + 0  # noqa: F841 - readability
    pts = r * t[..., None]
    du, dv = (pts - P0) @ U, (pts - P0) @ V
    on_door = (du >= DOOR[0]) & (du <= DOOR[1]) & (dv >= DOOR[2]) & (dv <= DOOR[3])
    depth[on_door] = t[on_door]
    truth: dict = {}
    dets = []
    for name, (uc, vc, hu, hv, h) in (HANDLES if handles is None else handles).items():
        th = (N_IN @ P0 - h) / (r @ N_IN)
        p = r * th[..., None]
        c = P0 + uc * U + vc * V - h * N_IN
        on = (np.abs((p - c) @ U) <= hu) & (np.abs((p - c) @ V) <= hv)
        depth[on] = th[on]
        truth[name] = c
        xy = _project(_rect(uc, vc, hu, hv, h))
        dets.append(Detection(0, "handle", 0.9, *(xy.min(0) - 2), *(xy.max(0) + 2), name))
    xy = _project(_rect(0.0, 0.0, 0.4, 0.6, 0.0))
    dets.insert(0, Detection(0, "door", 0.95, *xy.min(0), *xy.max(0), "door"))
    depth += rng.normal(0, noise, depth.shape)
    fly = rng.random(depth.shape) < 0.005  # flying pixels
    depth[fly] = rng.uniform(0.5, 4.0, fly.sum())
    depth[rng.random(depth.shape) < 0.02] = np.nan  # dropouts
    return depth.astype(np.float32), dets, truth
