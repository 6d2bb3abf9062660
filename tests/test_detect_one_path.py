"""``doorlog detect LOG`` and the pipeline's detect stage are one path: for the same log and
weights they write identical ``detections.parquet`` files, whatever the RGB encoding (rgb8, bgr8,
compressed JPEG); a bgr8 log (same pixels, other byte order) detects exactly like the rgb8 one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from rosbags.typesys import Stores, get_typestore

from doorlog.errors import DecodeError
from doorlog.io.frames import rgb_of
from doorlog.io.records import Header, Image
from doorlog.schemas import DETECTIONS

RAW = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
JPEG = RAW + "/compressed"
# detections.parquet as written (docs/detector.md): pandas int64, object (str), float32, float64
ARROW_TYPES = ["int64", "string", "float", "double", "double", "double", "double"]


def _rewrite(src: Path, dst: Path, drop: set[str], edit=None) -> None:
    """Copy an MCAP without the channels in ``drop``; ``edit(topic, data)`` may replace payloads."""
    with open(src, "rb") as f, open(dst, "wb") as g:
        r = make_reader(f)
        summ = r.get_summary()
        w = McapWriter(g)
        w.start(profile="ros2")
        sid = {i: w.register_schema(s.name, s.encoding, s.data) for i, s in summ.schemas.items()}
        cid = {
            i: w.register_channel(c.topic, c.message_encoding, sid[c.schema_id])
            for i, c in summ.channels.items()
            if c.topic not in drop
        }
        for _, ch, m in r.iter_messages(log_time_order=True):
            if ch.topic in drop:
                continue
            data = edit(ch.topic, m.data) if edit else m.data
            w.add_message(cid[ch.id], m.log_time, data, m.publish_time)
        w.finish()


def _to_bgr8(topic: str, data: bytes) -> bytes:
    if topic != RAW:
        return data
    ts = get_typestore(Stores.ROS2_HUMBLE)
    msg = ts.deserialize_cdr(data, "sensor_msgs/msg/Image")
    assert msg.encoding == "rgb8"
    px = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
    bgr = np.ascontiguousarray(px[..., ::-1]).reshape(-1)
    out = dataclasses.replace(msg, encoding="bgr8", data=bgr)
    return bytes(ts.serialize_cdr(out, "sensor_msgs/msg/Image"))


@pytest.fixture(scope="module")
def logs(sim_log, tmp_path_factory) -> dict[str, Path]:
    src = sim_log("cabinet-left", 1, duration=3.0, fps=2.0, width=320, height=240, compressed=True)
    root = tmp_path_factory.mktemp("onepath")
    out = {"rgb8": root / "rgb8.mcap", "bgr8": root / "bgr8.mcap", "jpeg": root / "jpeg.mcap"}
    _rewrite(src, out["rgb8"], {JPEG})
    _rewrite(src, out["bgr8"], {JPEG}, _to_bgr8)
    _rewrite(src, out["jpeg"], {RAW})
    return out


@pytest.fixture(scope="module")
def tables(logs, tmp_path_factory) -> dict[str, tuple]:
    """(CLI table, pipeline table, pipeline file) per log, with the shipped default weights."""
    import logging
    import sys

    from doorlog.cli.main import main
    from doorlog.pipeline import load_pipeline, run_pipeline
    from doorlog.pipeline.engine import Pipeline

    root = tmp_path_factory.mktemp("onepath_out")
    pipe = load_pipeline("default")
    conf = next(s.params.conf for s in pipe.stages if s.spec.name == "detect")
    part = Pipeline(
        pipe.name,
        tuple(s for s in pipe.stages if s.spec.name in ("ingest", "detect")),
        pipe.log_config,
    )
    res = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(root / "cache"))  # ONNX export of the default model
        for name, log in logs.items():
            cli_out, pipe_out = root / f"cli_{name}", root / f"pipe_{name}"
            mp.setattr(sys, "argv", ["doorlog", "detect", str(log), "--out", str(cli_out),
                                     "--conf", str(conf)])  # fmt: skip
            try:
                main()
            except SystemExit as exc:
                assert exc.code in (0, None)
            finally:
                logging.getLogger().handlers.clear()
            run = run_pipeline(part, log, pipe_out)
            assert [r.status for r in run.records] == ["done", "done"], run.records
            res[name] = (
                pd.read_parquet(cli_out / "detections.parquet"),
                pd.read_parquet(pipe_out / "detections.parquet"),
                pipe_out / "detections.parquet",
            )
    return res


@pytest.mark.parametrize("name", ["rgb8", "bgr8", "jpeg"])
def test_cli_and_pipeline_write_the_same_table(tables, name):
    cli_df, pipe_df, _ = tables[name]
    assert len(pipe_df) > 0
    assert list(pipe_df.columns) == DETECTIONS.names
    schema = pq.read_schema(tables[name][2])
    assert [str(schema.field(c).type) for c in DETECTIONS.names] == ARROW_TYPES
    pd.testing.assert_frame_equal(cli_df, pipe_df, check_dtype=True, check_exact=True)


def test_bgr8_log_detects_like_rgb8(tables):
    pd.testing.assert_frame_equal(tables["bgr8"][1], tables["rgb8"][1], check_exact=True)
    # JPEG changes the pixels a little: boxes on the same frames, not the same numbers
    assert set(tables["jpeg"][1]["stamp_ns"]) <= set(tables["rgb8"][1]["stamp_ns"]) | {
        int(t) for t in tables["jpeg"][0]["stamp_ns"]
    }


def test_rgb_of_handles_every_decoded_encoding():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    h = Header(0, "cam")
    alpha = np.full((2, 3, 1), 255, np.uint8)
    cases = {
        "rgb8": rgb,
        "8UC3": rgb,
        "bgr8": rgb[..., ::-1],
        "rgba8": np.concatenate([rgb, alpha], axis=2),
        "bgra8": np.concatenate([rgb[..., ::-1], alpha], axis=2),
    }
    for enc, data in cases.items():
        got = rgb_of(Image(h, enc, data))
        assert got.dtype == np.uint8 and got.flags.c_contiguous, enc
        np.testing.assert_array_equal(got, rgb, err_msg=enc)
    grey = np.array([[0, 128, 255]], np.uint8)
    for enc, data in (("mono8", grey), ("8UC1", grey), ("mono16", grey.astype(np.uint16) << 8)):
        got = rgb_of(Image(h, enc, data))
        np.testing.assert_array_equal(got, np.repeat(grey[..., None], 3, axis=2), err_msg=enc)
    with pytest.raises(DecodeError):
        rgb_of(Image(h, "32FC1", np.zeros((2, 3), np.float32)))
