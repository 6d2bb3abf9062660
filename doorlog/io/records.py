"""Typed records that every log format decodes to.

Field names follow ROS, arrays are numpy; quaternions are ``(x, y, z, w)``; stamps are int
nanoseconds. Images carry their pixels as ``(H, W)`` or ``(H, W, C)`` arrays; depth images keep their
original encoding (see :func:`doorlog.io.frames.depth_to_metres`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True)
class Header:
    stamp_ns: int
    frame_id: str


@dataclass(frozen=True, slots=True)
class Image:
    """A raw or decompressed image. ``encoding`` is the ROS encoding (``rgb8``, ``16UC1``, ...);
    compressed images are decoded to ``rgb8`` (colour) or their native depth encoding."""

    header: Header
    encoding: str
    data: np.ndarray

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])


@dataclass(frozen=True, slots=True)
class CameraInfo:
    header: Header
    width: int
    height: int
    k: np.ndarray  # (3, 3) intrinsics
    d: np.ndarray  # distortion coefficients
    distortion_model: str
    p: np.ndarray  # (3, 4) projection


@dataclass(frozen=True, slots=True)
class JointState:
    header: Header
    name: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.name, self.position.tolist(), strict=False))


@dataclass(frozen=True, slots=True)
class Wrench:
    header: Header
    force: np.ndarray  # (3,)
    torque: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class Transform:
    """Pose of ``child_frame_id`` in ``header.frame_id`` (ROS TransformStamped)."""

    header: Header
    child_frame_id: str
    translation: np.ndarray  # (3,)
    rotation: np.ndarray  # (4,) quaternion x, y, z, w


@dataclass(frozen=True, slots=True)
class TFMessage:
    transforms: tuple[Transform, ...]


@dataclass(frozen=True, slots=True)
class Odometry:
    header: Header
    child_frame_id: str
    position: np.ndarray  # (3,)
    orientation: np.ndarray  # (4,) x, y, z, w
    linear_velocity: np.ndarray  # (3,)
    angular_velocity: np.ndarray  # (3,)


@dataclass(frozen=True, slots=True)
class PointCloud:
    """An organized (``height > 1``) or unorganized cloud: ``points`` is ``(H, W, 3)`` float32,
    invalid points NaN; ``rgb`` is ``(H, W, 3)`` uint8 when the cloud has colour."""

    header: Header
    points: np.ndarray
    rgb: np.ndarray | None = None

    @property
    def height(self) -> int:
        return int(self.points.shape[0])

    @property
    def width(self) -> int:
        return int(self.points.shape[1])


@dataclass(frozen=True, slots=True)
class String:
    data: str


@dataclass(frozen=True, slots=True)
class Raw:
    """A message of a type doorlog has no record for: the deserialized ROS object as is."""

    msgtype: str
    value: Any = field(repr=False)


@dataclass(frozen=True, slots=True)
class Message:
    """One message of a log: topic, log (receive) time, ROS 2 type name and decoded record."""

    topic: str
    log_time_ns: int
    msgtype: str
    data: Any
