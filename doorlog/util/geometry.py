"""Small rigid-body helpers (quaternions are x, y, z, w)."""

from __future__ import annotations

import math

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    x, y, z, w = np.moveaxis(q, -1, 0)
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` with w >= 0 of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(np.asarray(r, dtype=float)).as_quat()
    return np.where(q[..., 3:4] < 0, -q, q)


def matrix_from_pose(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(np.asarray(q, dtype=float) / np.linalg.norm(q))
    m[:3, 3] = t
    return m


def slerp(q0: np.ndarray, q1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of quaternion arrays ``(N, 4)`` at fractions ``a`` ``(N,)``."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float).copy()
    dot = np.sum(q0 * q1, axis=-1)
    q1[dot < 0] *= -1  # shortest path
    dot = np.abs(dot)
    a = np.asarray(a, dtype=float)[..., None]
    theta = np.arccos(np.clip(dot, -1.0, 1.0))[..., None]
    sin = np.sin(theta)
    small = sin < 1e-8
    w0 = np.where(small, 1 - a, np.sin((1 - a) * theta) / np.where(small, 1, sin))
    w1 = np.where(small, a, np.sin(a * theta) / np.where(small, 1, sin))
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def rotation_deg(r: np.ndarray) -> float:
    """Angle of the rotation matrix ``r`` (3x3), degrees in [0, 180]."""
    cos = (np.trace(r) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))
