"""Convert deserialized ROS messages (rosbags objects, ROS 1 or ROS 2) into :mod:`records`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from doorlog.errors import DecodeError
from doorlog.io import records as r

# encoding -> (numpy dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "8UC3": ("u1", 3),
    "mono16": ("u2", 1),
    "16UC1": ("u2", 1),
    "32FC1": ("f4", 1),
}


def ros2_type_name(name: str) -> str:
    """``sensor_msgs/Image`` (ROS 1) -> ``sensor_msgs/msg/Image``; ROS 2 names pass through."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def stamp_ns(stamp: Any) -> int:
    nsec = getattr(stamp, "nanosec", None)
    if nsec is None:
        nsec = stamp.nsec
    return int(stamp.sec) * 1_000_000_000 + int(nsec)


def header(msg_header: Any) -> r.Header:
    return r.Header(stamp_ns(msg_header.stamp), str(msg_header.frame_id))


def image_array(
    height: int, width: int, encoding: str, step: int, bigendian: int, data: Any
) -> np.ndarray:
    """Pixels of a raw ``sensor_msgs/Image`` as an ``(H, W[, C])`` array (RGB order for colour)."""
    if encoding not in IMAGE_ENCODINGS:
        raise DecodeError(
            f"unknown image encoding {encoding!r} (known: {', '.join(IMAGE_ENCODINGS)})"
        )
    kind, channels = IMAGE_ENCODINGS[encoding]
    dtype = np.dtype(kind).newbyteorder(">" if bigendian else "<")
    buf = np.asarray(data, dtype=np.uint8)
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes or buf.size < step * (height - 1) + row_bytes:
        raise DecodeError(
            f"image data too short: {buf.size} bytes for {width}x{height} {encoding} (step {step})"
        )
    if buf.size < step * height:  # last row without padding
        buf = np.concatenate([buf, np.zeros(step * height - buf.size, np.uint8)])
    rows = buf[: step * height].reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    if dtype.byteorder == ">":
        pixels = pixels.astype(dtype.newbyteorder("="))
    if encoding.startswith("bgr"):
        pixels = pixels[..., [2, 1, 0, *range(3, channels)]]
    return pixels[..., 0] if channels == 1 else pixels


def decode_image(msg: Any) -> r.Image:
    pixels = image_array(
        int(msg.height),
        int(msg.width),
        str(msg.encoding),
        int(msg.step),
        int(msg.is_bigendian),
        msg.data,
    )
    enc = str(msg.encoding)
    if enc.startswith("bgr"):
        enc = "rgb" + enc[3:]
    return r.Image(header(msg.header), enc, pixels)


def decode_compressed_image(msg: Any) -> r.Image:
    fmt = str(msg.format).lower()
    buf = np.asarray(msg.data, dtype=np.uint8)
    if "compresseddepth" in fmt:
        # compressed_depth_image_transport: 12-byte config header, then PNG (16UC1) data
        png = buf[12:]
        depth = cv2.imdecode(png, cv2.IMREAD_UNCHANGED)
        if depth is None or depth.ndim != 2:
            raise DecodeError(f"corrupt compressedDepth image ({buf.size} bytes)")
        enc = "16UC1" if depth.dtype == np.uint16 else "32FC1"
        return r.Image(header(msg.header), enc, depth)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DecodeError(f"corrupt compressed image ({fmt or 'unknown format'}, {buf.size} bytes)")
    if img.ndim == 2:
        enc = "mono8" if img.dtype == np.uint8 else "16UC1"
        return r.Image(header(msg.header), enc, img)
    img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB)
    return r.Image(header(msg.header), "rgb8", img)


def _field(msg: Any, ros2: str, ros1: str) -> Any:
    return getattr(msg, ros2) if hasattr(msg, ros2) else getattr(msg, ros1)


def decode_camera_info(msg: Any) -> r.CameraInfo:
    # ROS 2 spells the matrices k, d, p; ROS 1 K, D, P
    k = np.asarray(_field(msg, "k", "K"), dtype=float).reshape(3, 3)
    d = np.asarray(_field(msg, "d", "D"), dtype=float)
    p = np.asarray(_field(msg, "p", "P"), dtype=float).reshape(3, 4)
    return r.CameraInfo(
        header(msg.header), int(msg.width), int(msg.height), k, d, str(msg.distortion_model), p
    )


def decode_joint_state(msg: Any) -> r.JointState:
    return r.JointState(
        header(msg.header),
        tuple(str(n) for n in msg.name),
        np.asarray(msg.position, dtype=float),
        np.asarray(msg.velocity, dtype=float),
        np.asarray(msg.effort, dtype=float),
    )


def _vec3(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def _quat(q: Any) -> np.ndarray:
    return np.array([q.x, q.y, q.z, q.w], dtype=float)


def decode_wrench(msg: Any) -> r.Wrench:
    return r.Wrench(header(msg.header), _vec3(msg.wrench.force), _vec3(msg.wrench.torque))


def decode_transform(t: Any) -> r.Transform:
    return r.Transform(
        header(t.header),
        str(t.child_frame_id),
        _vec3(t.transform.translation),
        _quat(t.transform.rotation),
    )


def decode_tf(msg: Any) -> r.TFMessage:
    return r.TFMessage(tuple(decode_transform(t) for t in msg.transforms))


def decode_odometry(msg: Any) -> r.Odometry:
    return r.Odometry(
        header(msg.header),
        str(msg.child_frame_id),
        _vec3(msg.pose.pose.position),
        _quat(msg.pose.pose.orientation),
        _vec3(msg.twist.twist.linear),
        _vec3(msg.twist.twist.angular),
    )


_PC2_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def decode_pointcloud2(msg: Any) -> r.PointCloud:
    fields = {str(f.name): f for f in msg.fields}
    if not {"x", "y", "z"} <= fields.keys():
        raise DecodeError(f"PointCloud2 without x, y, z fields (has {sorted(fields)})")
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in ("x", "y", "z", "rgb"):
        if name in fields:
            f = fields[name]
            names.append(name)
            formats.append(order + _PC2_DTYPES[int(f.datatype)])
            offsets.append(int(f.offset))
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(msg.point_step)}
    )
    height, width = int(msg.height), int(msg.width)
    buf = np.asarray(msg.data, dtype=np.uint8)
    row_step = int(msg.row_step)
    if buf.size < row_step * height:
        raise DecodeError(f"PointCloud2 data too short: {buf.size} < {row_step * height} bytes")
    rows = buf[: row_step * height].reshape(height, row_step)[:, : width * int(msg.point_step)]
    pts = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], axis=-1).astype(np.float32)
    rgb = None
    if "rgb" in names:
        packed = np.ascontiguousarray(pts["rgb"]).astype("<f4").view("<u4")
        rgb = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=-1).astype(
            np.uint8
        )
    return r.PointCloud(header(msg.header), xyz, rgb)


DECODERS: dict[str, Callable[[Any], Any]] = {
    "sensor_msgs/msg/Image": decode_image,
    "sensor_msgs/msg/CompressedImage": decode_compressed_image,
    "sensor_msgs/msg/CameraInfo": decode_camera_info,
    "sensor_msgs/msg/JointState": decode_joint_state,
    "sensor_msgs/msg/PointCloud2": decode_pointcloud2,
    "geometry_msgs/msg/WrenchStamped": decode_wrench,
    "geometry_msgs/msg/TransformStamped": decode_transform,
    "tf2_msgs/msg/TFMessage": decode_tf,
    "nav_msgs/msg/Odometry": decode_odometry,
    "std_msgs/msg/String": lambda m: r.String(str(m.data)),
}


def to_record(msgtype: str, obj: Any) -> Any:
    """The typed record for ``obj`` of ROS 2 type ``msgtype`` (``Raw`` for other types)."""
    fn = DECODERS.get(msgtype)
    if fn is None:
        return r.Raw(msgtype, obj)
    try:
        return fn(obj)
    except DecodeError:
        raise
    except (AttributeError, ValueError, TypeError, IndexError) as exc:
        raise DecodeError(f"cannot decode {msgtype}: {exc}") from exc
