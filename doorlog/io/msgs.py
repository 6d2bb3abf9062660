"""Builders of ROS 2 messages (rosbags Humble typestore objects) from numpy data.

Used by the simulator and by tests that write logs. Quaternions are ``(x, y, z, w)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from doorlog.io.writer import TYPESTORE

T = TYPESTORE.types
Time = T["builtin_interfaces/msg/Time"]
HeaderMsg = T["std_msgs/msg/Header"]
ImageMsg = T["sensor_msgs/msg/Image"]
CompressedImageMsg = T["sensor_msgs/msg/CompressedImage"]
CameraInfoMsg = T["sensor_msgs/msg/CameraInfo"]
RegionOfInterest = T["sensor_msgs/msg/RegionOfInterest"]
JointStateMsg = T["sensor_msgs/msg/JointState"]
PointCloud2Msg = T["sensor_msgs/msg/PointCloud2"]
PointField = T["sensor_msgs/msg/PointField"]
Vector3 = T["geometry_msgs/msg/Vector3"]
Quaternion = T["geometry_msgs/msg/Quaternion"]
Point = T["geometry_msgs/msg/Point"]
Pose = T["geometry_msgs/msg/Pose"]
PoseWithCovariance = T["geometry_msgs/msg/PoseWithCovariance"]
Twist = T["geometry_msgs/msg/Twist"]
TwistWithCovariance = T["geometry_msgs/msg/TwistWithCovariance"]
TransformMsg = T["geometry_msgs/msg/Transform"]
TransformStampedMsg = T["geometry_msgs/msg/TransformStamped"]
WrenchMsg = T["geometry_msgs/msg/Wrench"]
WrenchStampedMsg = T["geometry_msgs/msg/WrenchStamped"]
OdometryMsg = T["nav_msgs/msg/Odometry"]
TFMessageMsg = T["tf2_msgs/msg/TFMessage"]
StringMsg = T["std_msgs/msg/String"]

_ENC = {
    ("u1", 3): "rgb8",
    ("u1", 1): "mono8",
    ("u2", 1): "16UC1",
    ("f4", 1): "32FC1",
}


def header(stamp_ns: int, frame_id: str) -> Any:
    return HeaderMsg(
        stamp=Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)),
        frame_id=frame_id,
    )


def image(pixels: np.ndarray, stamp_ns: int, frame_id: str, encoding: str | None = None) -> Any:
    """``sensor_msgs/msg/Image`` from an ``(H, W)`` or ``(H, W, 3)`` array (colour in RGB order)."""
    px = np.ascontiguousarray(pixels)
    ch = 1 if px.ndim == 2 else px.shape[2]
    enc = encoding or _ENC[(px.dtype.str[1:], ch)]
    h, w = px.shape[:2]
    return ImageMsg(
        header=header(stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=enc,
        is_bigendian=0,
        step=w * ch * px.dtype.itemsize,
        data=px.reshape(-1).view(np.uint8),
    )


def compressed_image(rgb: np.ndarray, stamp_ns: int, frame_id: str, quality: int = 90) -> Any:
    """JPEG ``sensor_msgs/msg/CompressedImage`` from an RGB array."""
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    assert ok
    return CompressedImageMsg(
        header=header(stamp_ns, frame_id), format="jpeg", data=buf.reshape(-1)
    )


def camera_info(k: np.ndarray, width: int, height: int, stamp_ns: int, frame_id: str) -> Any:
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    p = np.zeros((3, 4))
    p[:, :3] = k
    return CameraInfoMsg(
        header=header(stamp_ns, frame_id),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=k.reshape(-1),
        r=np.eye(3).reshape(-1),
        p=p.reshape(-1),
        binning_x=0,
        binning_y=0,
        roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def joint_state(
    names: Sequence[str],
    position: Sequence[float],
    stamp_ns: int,
    velocity: Sequence[float] | None = None,
    effort: Sequence[float] | None = None,
) -> Any:
    n = len(names)
    return JointStateMsg(
        header=header(stamp_ns, ""),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity if velocity is not None else np.zeros(n), dtype=np.float64),
        effort=np.asarray(effort if effort is not None else np.zeros(n), dtype=np.float64),
    )


def _v3(v: Sequence[float]) -> Any:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _q(q: Sequence[float]) -> Any:
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def wrench(force: Sequence[float], torque: Sequence[float], stamp_ns: int, frame_id: str) -> Any:
    return WrenchStampedMsg(
        header=header(stamp_ns, frame_id), wrench=WrenchMsg(force=_v3(force), torque=_v3(torque))
    )


def transform(
    parent: str, child: str, translation: Sequence[float], rotation: Sequence[float], stamp_ns: int
) -> Any:
    """``geometry_msgs/msg/TransformStamped``: pose of ``child`` in ``parent``."""
    return TransformStampedMsg(
        header=header(stamp_ns, parent),
        child_frame_id=child,
        transform=TransformMsg(translation=_v3(translation), rotation=_q(rotation)),
    )


def tf_message(transforms: Sequence[Any]) -> Any:
    return TFMessageMsg(transforms=list(transforms))


def odometry(
    position: Sequence[float],
    orientation: Sequence[float],
    stamp_ns: int,
    frame_id: str = "odom",
    child: str = "base_footprint",
    linear: Sequence[float] = (0, 0, 0),
    angular: Sequence[float] = (0, 0, 0),
) -> Any:
    pose = Pose(
        position=Point(x=float(position[0]), y=float(position[1]), z=float(position[2])),
        orientation=_q(orientation),
    )
    twist = Twist(linear=_v3(linear), angular=_v3(angular))
    return OdometryMsg(
        header=header(stamp_ns, frame_id),
        child_frame_id=child,
        pose=PoseWithCovariance(pose=pose, covariance=np.zeros(36)),
        twist=TwistWithCovariance(twist=twist, covariance=np.zeros(36)),
    )


def pointcloud(points: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """Organized ``sensor_msgs/msg/PointCloud2`` (x, y, z float32) from an ``(H, W, 3)`` array."""
    pts = np.ascontiguousarray(points, dtype=np.float32)
    h, w = pts.shape[:2]
    fields = [PointField(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    return PointCloud2Msg(
        header=header(stamp_ns, frame_id),
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * w,
        data=pts.reshape(-1).view(np.uint8),
        is_dense=False,
    )


def string(text: str) -> Any:
    return StringMsg(data=text)
