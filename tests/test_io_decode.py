"""Image, depth, compressed and point-cloud decoding."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.errors import DecodeError
from doorlog.io import msgs
from doorlog.io.decode import decode_compressed_image, decode_image, decode_pointcloud2, image_array
from doorlog.io.frames import depth_to_metres
from doorlog.io.writer import TYPESTORE


def roundtrip(msg, msgtype):
    return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, msgtype), msgtype)


def test_depth_16uc1_millimetres():
    d = np.array([[0, 1000], [1500, 65535]], np.uint16)
    img = decode_image(roundtrip(msgs.image(d, 5, "cam"), "sensor_msgs/msg/Image"))
    m = depth_to_metres(img)
    assert np.isnan(m[0, 0])
    np.testing.assert_allclose(m[0, 1], 1.0)
    np.testing.assert_allclose(m[1, 0], 1.5)
    np.testing.assert_allclose(depth_to_metres(img, max_m=10.0)[1, 1], np.nan)


def test_depth_32fc1_metres_with_nan():
    d = np.array([[np.nan, 1.25], [0.0, np.inf]], np.float32)
    img = decode_image(roundtrip(msgs.image(d, 5, "cam"), "sensor_msgs/msg/Image"))
    m = depth_to_metres(img)
    assert m.dtype == np.float32
    assert np.isnan(m[0, 0]) and np.isnan(m[1, 0]) and np.isnan(m[1, 1])
    assert m[0, 1] == pytest.approx(1.25)


def test_big_endian_and_row_padding():
    vals = np.array([[1, 2, 3], [4, 5, 6]], dtype=">u2")
    rows = np.zeros((2, 8), np.uint8)  # step 8 > 6 bytes of pixels
    rows[:, :6] = vals.view(np.uint8).reshape(2, 6)
    out = image_array(2, 3, "16UC1", 8, 1, rows.ravel())
    np.testing.assert_array_equal(out, vals.astype(np.uint16))


def test_bgr8_becomes_rgb():
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 0] = 10  # blue
    bgr[..., 2] = 200  # red
    img = decode_image(roundtrip(msgs.image(bgr, 1, "c", encoding="bgr8"), "sensor_msgs/msg/Image"))
    assert img.encoding == "rgb8"
    assert img.data[0, 0].tolist() == [200, 0, 10]


def test_unknown_encoding_and_short_data():
    with pytest.raises(DecodeError, match="unknown image encoding"):
        image_array(2, 2, "bayer_rggb8", 2, 0, np.zeros(4, np.uint8))
    with pytest.raises(DecodeError, match="too short"):
        image_array(4, 4, "rgb8", 12, 0, np.zeros(10, np.uint8))


def test_jpeg_compressed_image():
    rgb = np.zeros((32, 32, 3), np.uint8)
    rgb[:, :16] = (255, 0, 0)
    img = decode_compressed_image(
        roundtrip(msgs.compressed_image(rgb, 1, "c"), "sensor_msgs/msg/CompressedImage")
    )
    assert img.encoding == "rgb8"
    assert img.data[16, 4, 0] > 200 and img.data[16, 4, 2] < 60  # red stays red (RGB order)
    bad = msgs.CompressedImageMsg(
        header=msgs.header(1, "c"), format="jpeg", data=np.arange(50, dtype=np.uint8)
    )
    with pytest.raises(DecodeError, match="corrupt"):
        decode_compressed_image(bad)


def test_organized_pointcloud():
    pts = np.random.default_rng(0).normal(size=(3, 4, 3)).astype(np.float32)
    pts[1, 2] = np.nan
    pc = decode_pointcloud2(
        roundtrip(msgs.pointcloud(pts, 1, "cam"), "sensor_msgs/msg/PointCloud2")
    )
    assert pc.points.shape == (3, 4, 3)
    np.testing.assert_array_equal(pc.points, pts)
