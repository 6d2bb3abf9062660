"""Synthetic handle trajectories with known truth (lines, arcs), for tests and evaluation.

Canonical frame (as in the prior store): the trajectory starts at the origin; hinged doors
turn about a vertical (z) axis; a drawer is pulled along -x (towards the robot).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class Truth:
    """The generating model of a synthetic trajectory."""

    model: str
    center: np.ndarray | None = None
    axis: np.ndarray | None = None
    radius: float | None = None
    origin: np.ndarray | None = None
    direction: np.ndarray | None = None


@dataclass
class Synthetic:
    """Noisy observations, their noise-free positions and the truth."""

    positions: np.ndarray
    clean: np.ndarray
    truth: Truth
    orientations: np.ndarray | None = None
    outliers: np.ndarray | None = None  # bool mask of replaced observations


def _add_noise(
    clean: np.ndarray, noise: float, outlier_ratio: float, outlier_range: float, rng
) -> tuple[np.ndarray, np.ndarray]:
    pts = clean + rng.normal(0.0, noise, clean.shape)
    mask = rng.random(len(clean)) < outlier_ratio
    if mask.any():
        pts[mask] = clean[mask] + rng.uniform(-outlier_range, outlier_range, (mask.sum(), 3))
    return pts, mask


def revolute(
    n: int = 100,
    radius: float = 0.6,
    angle: float = np.pi / 2,
    noise: float = 0.005,
    outlier_ratio: float = 0.0,
    outlier_range: float = 0.3,
    axis: np.ndarray | None = None,
    center: np.ndarray | None = None,
    start_angle: float = 0.0,
    orientation_noise: float | None = None,
    rng: np.random.Generator | None = None,
) -> Synthetic:
    """An arc of ``angle`` rad at ``radius`` about ``axis`` through ``center``.

    With ``orientation_noise`` (rad) the handle orientation is returned too: it turns with the
    door (identity at angle 0, composed with a random tilt of that standard deviation).
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    axis = np.array([0.0, 0.0, 1.0]) if axis is None else np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis)
    center = np.zeros(3) if center is None else np.asarray(center, float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    q = start_angle + np.linspace(0.0, angle, n)
    clean = center + radius * (np.cos(q)[:, None] * u + np.sin(q)[:, None] * v)
    pts, mask = _add_noise(clean, noise, outlier_ratio, outlier_range, rng)
    ori = None
    if orientation_noise is not None:
        turn = Rotation.from_rotvec((q - start_angle)[:, None] * axis)
        jitter = Rotation.from_rotvec(rng.normal(0.0, orientation_noise, (n, 3)) / np.sqrt(3))
        ori = (jitter * turn).as_quat()
    return Synthetic(pts, clean, Truth("revolute", center, axis, radius), ori, mask)


def prismatic(
    n: int = 100,
    length: float = 0.4,
    noise: float = 0.005,
    outlier_ratio: float = 0.0,
    outlier_range: float = 0.3,
    direction: np.ndarray | None = None,
    origin: np.ndarray | None = None,
    orientation_noise: float | None = None,
    rng: np.random.Generator | None = None,
) -> Synthetic:
    """A straight pull of ``length`` m along ``direction`` from ``origin``."""
    rng = rng if rng is not None else np.random.default_rng(0)
    d = np.array([-1.0, 0.0, 0.0]) if direction is None else np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    origin = np.zeros(3) if origin is None else np.asarray(origin, float)
    q = np.linspace(0.0, length, n)
    clean = origin + q[:, None] * d
    pts, mask = _add_noise(clean, noise, outlier_ratio, outlier_range, rng)
    ori = None
    if orientation_noise is not None:
        ori = Rotation.from_rotvec(
            rng.normal(0.0, orientation_noise, (n, 3)) / np.sqrt(3)
        ).as_quat()
    return Synthetic(pts, clean, Truth("prismatic", origin=origin, direction=d), ori, mask)


def door_in_handle_frame(
    n: int,
    radius: float,
    angle: float,
    noise: float,
    hinge_left: bool = True,
    rng: np.random.Generator | None = None,
    outlier_ratio: float = 0.0,
) -> Synthetic:
    """A hinged door as seen from its handle: the trajectory starts at the origin.

    The hinge is at ``(0, +radius, 0)`` (left) or ``(0, -radius, 0)`` (right), axis vertical;
    the door opens towards -x (towards the robot).
    """
    side = 1.0 if hinge_left else -1.0
    center = np.array([0.0, side * radius, 0.0])
    axis = np.array([0.0, 0.0, -side])  # opening pulls the handle towards -x
    # Start angle (in the basis revolute() builds) that puts the first point at the origin.
    helper = np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    start = float(np.arctan2(-center @ v, -center @ u))
    return revolute(
        n,
        radius,
        angle,
        noise,
        outlier_ratio=outlier_ratio,
        axis=axis,
        center=center,
        start_angle=start,
        rng=rng,
    )


def drawer_in_handle_frame(
    n: int,
    length: float,
    noise: float,
    rng: np.random.Generator | None = None,
    tilt_deg: float = 0.0,
    outlier_ratio: float = 0.0,
) -> Synthetic:
    """A drawer pulled along -x from the origin (optionally tilted by ``tilt_deg`` in yaw)."""
    t = np.deg2rad(tilt_deg)
    d = np.array([-np.cos(t), np.sin(t), 0.0])
    return prismatic(n, length, noise, outlier_ratio=outlier_ratio, direction=d, rng=rng)


def axis_angle_error(estimated: np.ndarray, true: np.ndarray) -> float:
    """Angle between two axes ignoring sign [rad]."""
    c = abs(float(np.dot(estimated, true)) / (np.linalg.norm(estimated) * np.linalg.norm(true)))
    return float(np.arccos(min(1.0, c)))
