"""doorlog info and the reader on every format, written by rosbags / plain mcap (not doorlog)."""

from __future__ import annotations

import io
import json
import struct
from pathlib import Path

import logfactory as lf
import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.records import Message as McapMessage
from mcap.stream_reader import breakup_chunk
from rosbags.rosbag2 import StoragePlugin

from doorlog.io import open_log


def _info(cli, path):
    code, out, err = cli("info", path, "--json")
    assert code == 0, err
    return json.loads(out)


def _check(info, exp, fmt):
    assert info["format"] == fmt
    assert {t: v["count"] for t, v in info["topics"].items()} == exp.counts
    assert {t: v["type"] for t, v in info["topics"].items()} == exp.types
    assert info["start_ns"] == lf.T0
    assert info["end_ns"] == lf.T0 + 1_000_000_000
    assert info["duration_s"] == pytest.approx(1.0)
    # what mcap info / ros2 bag info show
    assert info["messages"] == sum(exp.counts.values())
    for t, v in info["topics"].items():
        assert v["rate_hz"] == pytest.approx(exp.counts[t] / 1.0)
    assert info["start_utc"].endswith("Z") and info["start_utc"] < info["end_utc"]
    path = Path(info["path"])
    files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
    assert info["size_bytes"] == sum(p.stat().st_size for p in files) > 0
    assert info["compression"] in ({"none", "zstd", "lz4", "zstd+none", "lz4+none"} if fmt == "mcap"
                                   else {"none"} if fmt == "rosbag2" else {"unknown"})  # fmt: skip


def test_info_ros2_mcap_written_by_rosbags(tmp_path, cli):
    exp = lf.write_ros2_bag(tmp_path / "bag")
    info = _info(cli, lf.mcap_in(tmp_path / "bag"))
    _check(info, exp, "mcap")
    assert info["warnings"] == []


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_info_ros2_bag_folder(tmp_path, cli, storage):
    exp = lf.write_ros2_bag(tmp_path / "bag", storage=storage)
    _check(_info(cli, tmp_path / "bag"), exp, "rosbag2")


def test_info_ros1_bag(tmp_path, cli):
    exp = lf.write_ros1_bag(tmp_path / "a.bag")
    info = _info(cli, tmp_path / "a.bag")
    _check(info, exp, "rosbag1")
    assert all("/msg/" in v["type"] for v in info["topics"].values())


def test_info_mcap_with_ros1_messages(tmp_path, cli):
    exp = lf.write_ros1_mcap(tmp_path / "r1.mcap")
    _check(_info(cli, tmp_path / "r1.mcap"), exp, "mcap")


@pytest.mark.parametrize("writer", ["ros2_mcap", "ros1_bag", "ros1_mcap", "ros2_sqlite"])
def test_same_decoded_content_in_every_format(tmp_path, writer):
    path = {
        "ros2_mcap": lambda: (lf.write_ros2_bag(tmp_path / "b"), lf.mcap_in(tmp_path / "b"))[1],
        "ros1_bag": lambda: (lf.write_ros1_bag(tmp_path / "a.bag"), tmp_path / "a.bag")[1],
        "ros1_mcap": lambda: (lf.write_ros1_mcap(tmp_path / "a.mcap"), tmp_path / "a.mcap")[1],
        "ros2_sqlite": lambda: (
            lf.write_ros2_bag(tmp_path / "s", storage=StoragePlugin.SQLITE3),
            tmp_path / "s",
        )[1],
    }[writer]()
    with open_log(path) as r:
        msgs = list(r.messages())
    stamps = [m.log_time_ns for m in msgs]
    assert stamps == sorted(stamps)
    rgb = [m for m in msgs if m.topic.endswith("image_rect_color")]
    assert len(rgb) == 10
    for i, m in enumerate(rgb):
        assert m.data.encoding == "rgb8"
        np.testing.assert_array_equal(m.data.data, lf.rgb_pixels(i))
        assert m.data.header.stamp_ns == lf.T0 + i * 100_000_000
        assert m.data.header.frame_id == "head_rgbd_sensor_rgb_frame"
    info = next(m for m in msgs if m.topic.endswith("camera_info")).data
    np.testing.assert_allclose(info.k.ravel(), lf.K)
    js = [m.data for m in msgs if m.topic == "/hsrb/joint_states"]
    assert js[3].name == ("arm_lift_joint", "wrist_roll_joint")
    np.testing.assert_allclose(js[3].position, [0.3, -0.03])
    wr = [m.data for m in msgs if m.topic == "/hsrb/wrist_wrench/raw"]
    np.testing.assert_allclose(wr[5].force, [1, 2, 5])
    tf = [m.data for m in msgs if m.topic == "/tf"]
    assert tf[2].transforms[0].child_frame_id == "base_footprint"
    np.testing.assert_allclose(tf[2].transforms[0].translation, [0.05, 0, 0])


def _full_and_truncated(tmp_path):
    """A ROS 2 MCAP with small chunks, and a copy cut in the middle of one of its chunks."""
    exp = lf.write_ros2_bag(tmp_path / "bag")
    src = lf.mcap_in(tmp_path / "bag")
    full = tmp_path / "full.mcap"
    lf.rewrite_mcap(src, full, chunk_size=20_000)
    with full.open("rb") as f:
        reader = make_reader(f)
        chunks = sorted(reader.get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
        order = [(ch.topic, m.log_time) for _, ch, m in reader.iter_messages(log_time_order=False)]
    mid = chunks[len(chunks) // 2]
    trunc = tmp_path / "trunc.mcap"
    trunc.write_bytes(full.read_bytes()[: mid.chunk_start_offset + mid.chunk_length // 2])
    return exp, full, trunc, chunks, mid, order


def _messages_in_chunks(path, chunks) -> int:
    """Messages inside ``chunks``, decoded independently with mcap's own chunk code."""
    n = 0
    with path.open("rb") as f:
        for c in chunks:
            f.seek(c.chunk_start_offset)
            _, length = struct.unpack("<BQ", f.read(9))
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
            n += sum(isinstance(r, McapMessage) for r in breakup_chunk(chunk))
    return n


def test_truncated_mcap_reads_what_is_intact(tmp_path, cli):
    exp, full, trunc, chunks, mid, order = _full_and_truncated(tmp_path)
    code, out, err = cli("info", trunc, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert any("truncated" in w for w in info["warnings"])
    n = sum(v["count"] for v in info["topics"].values())
    assert set(info["topics"]) == set(exp.counts)
    # all messages of the chunks before the cut are recovered ...
    assert n >= _messages_in_chunks(
        full, [c for c in chunks if c.chunk_start_offset < mid.chunk_start_offset]
    )
    assert n < len(order)
    # ... and they are exactly the first n messages of the file, decodable, in time order
    with open_log(trunc) as r:
        got = [(m.topic, m.log_time_ns) for m in r.messages()]
    assert len(got) == n
    assert [t for _, t in got] == sorted(t for _, t in got)
    assert sorted(got) == sorted(order[:n])


def test_truncated_mcap_frames_still_assemble(tmp_path, cli):
    _, _, trunc, *_ = _full_and_truncated(tmp_path)
    code, out, err = cli("frames", trunc, "--out", tmp_path / "f.parquet")
    assert code == 0, err
    import pandas as pd

    df = pd.read_parquet(tmp_path / "f.parquet")
    assert 0 < len(df) < 10


def test_reorder_restores_order_within_bounds():
    from doorlog.io.reader import reorder

    rng = np.random.default_rng(0)
    keys = np.arange(500) + rng.integers(-5, 6, 500)  # each at most 10 out of place
    items = [(int(k), ("t", int(k), "x", b"z" * 10)) for k in keys]
    out = [k for k, _ in reorder(iter(items), window=20)]
    assert out == sorted(keys.tolist())
    # a byte budget smaller than the disorder still yields everything, in bounded memory
    out = [k for k, _ in reorder(iter(items), window=1000, max_bytes=50)]
    assert sorted(out) == sorted(keys.tolist())
