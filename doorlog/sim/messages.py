"""Messages the simulator adds beyond :mod:`doorlog.io.msgs`: a coloured organized cloud and a
``compressedDepth`` PNG image, both in the formats the ROS 2 image/cloud tools write."""

from __future__ import annotations

import struct
from typing import Any

import cv2
import numpy as np

from doorlog.io import msgs


def rgb_pointcloud(xyz: np.ndarray, rgb: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """Organized ``PointCloud2`` with ``x y z rgb`` (float32, rgb packed as in PCL), NaN = invalid."""
    h, w = xyz.shape[:2]
    buf = np.empty((h, w, 4), np.float32)
    buf[..., :3] = xyz
    c = rgb.astype(np.uint32)
    buf[..., 3] = ((c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]).view(np.float32)
    fields = [
        msgs.PointField(name=n, offset=4 * i, datatype=7, count=1)
        for i, n in enumerate(("x", "y", "z", "rgb"))
    ]
    return msgs.PointCloud2Msg(
        header=msgs.header(stamp_ns, frame_id),
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * w,
        data=buf.reshape(-1).view(np.uint8),
        is_dense=False,
    )


def compressed_depth(depth_mm: np.ndarray, stamp_ns: int, frame_id: str) -> Any:
    """``compressedDepth`` image (12-byte config header, then 16-bit PNG) of a 16UC1 depth."""
    ok, png = cv2.imencode(".png", depth_mm, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    head = np.frombuffer(struct.pack("<iff", 0, 0.0, 0.0), np.uint8)
    return msgs.CompressedImageMsg(
        header=msgs.header(stamp_ns, frame_id),
        format="16UC1; compressedDepth png",
        data=np.concatenate([head, png.reshape(-1)]),
    )
