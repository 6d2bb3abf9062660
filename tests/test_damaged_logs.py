"""A corpus of damaged logs through `doorlog batch`: partial results with warnings or a clean
failure in the summary; never an internal error; every Parquet written is readable."""

from __future__ import annotations

import logfactory as lf
import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from doorlog.io import msgs
from doorlog.io.writer import TYPESTORE

RGB = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
DEPTH = "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw"


def rewrite(src, dst, edit):
    lf.rewrite_mcap(src, dst, edit, chunk_size=200_000)


@pytest.fixture(scope="module")
def corpus(sim_log, tmp_path_factory):
    src = sim_log("cabinet-left", 1)
    d = tmp_path_factory.mktemp("damaged")
    data = src.read_bytes()
    (d / "truncated.mcap").write_bytes(data[: int(len(data) * 0.6)])
    (d / "zero.mcap").write_bytes(b"")
    rewrite(src, d / "no_depth.mcap", lambda tp, t, b: [] if tp == DEPTH else [(t, b)])
    rng = np.random.default_rng(0)

    def corrupt(tp, t, b):
        if tp == RGB and rng.random() < 0.4:
            return [(t, bytes(rng.integers(0, 255, 64, dtype=np.uint8)))]
        return [(t, b)]

    rewrite(src, d / "corrupt_images.mcap", corrupt)

    def nan_depth(tp, t, b):
        if tp != DEPTH:
            return [(t, b)]
        img = TYPESTORE.deserialize_cdr(b, "sensor_msgs/msg/Image")
        nan = np.full((img.height, img.width), np.nan, np.float32)
        msg = msgs.image(
            nan, img.header.stamp.sec * 10**9 + img.header.stamp.nanosec, img.header.frame_id
        )
        return [(t, bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/Image")))]

    rewrite(src, d / "nan_depth.mcap", nan_depth)
    with src.open("rb") as f:
        t_mid = make_reader(f).get_summary().statistics.message_start_time + 6_000_000_000
    rewrite(
        src,
        d / "tf_gap.mcap",
        lambda tp, t, b: [] if tp == "/tf" and t_mid <= t < t_mid + 2_000_000_000 else [(t, b)],
    )

    def dup_shuffle(tp, t, b):
        return [(t, b), (t, b)] if rng.random() < 0.2 else [(t, b)]

    def swap_neighbours(items):  # out of order in the file: every 7th pair swapped
        for i in range(0, len(items) - 1, 7):
            items[i], items[i + 1] = items[i + 1], items[i]
        return items

    lf.rewrite_mcap(src, d / "dup_out_of_order.mcap", dup_shuffle, permute=swap_neighbours)
    return d


def test_damaged_corpus(corpus, tmp_path):
    from doorlog.pipeline.batch import run_batch

    out = tmp_path / "out"
    summary = run_batch([corpus], out, workers=1)
    per_log = summary[summary.stage == "(log)"].set_index(
        summary[summary.stage == "(log)"].log_id.str.rsplit("-", n=1).str[0]
    )
    assert set(per_log.index) == {
        "truncated",
        "zero",
        "no_depth",
        "corrupt_images",
        "nan_depth",
        "tf_gap",
        "dup_out_of_order",
    }
    internal = summary[summary.reason.astype(str).str.contains("internal error")]
    assert not len(internal), internal[["log_id", "stage", "reason"]].to_string()
    # clean failures, with a reason
    assert per_log.loc["zero", "status"] == "failed" and "empty" in per_log.loc["zero", "reason"]
    assert (
        per_log.loc["no_depth", "status"] == "failed"
        and "0 depth images" in per_log.loc["no_depth", "reason"]
    )
    # partial results with warnings
    for name in ("truncated", "corrupt_images", "nan_depth", "tf_gap", "dup_out_of_order"):
        rows = summary[summary.log_id == per_log.loc[name, "log_id"]]
        ingest = rows[rows.stage == "ingest"].iloc[0]
        assert ingest.status == "done", (name, ingest.reason)
    for name in ("truncated", "corrupt_images", "tf_gap"):
        assert per_log.loc[name, "n_warnings"] > 0, name
    # no half-written Parquet anywhere, and no temporary files left behind
    for f in out.rglob("*.parquet"):
        pd.read_parquet(f)
    assert not list(out.rglob("*.tmp"))
    frames = pd.read_parquet(out / "logs" / per_log.loc["nan_depth", "log_id"] / "frames.parquet")
    assert (frames.depth_valid_ratio == 0).all()
    tfg = pd.read_parquet(out / "logs" / per_log.loc["tf_gap", "log_id"] / "frames.parquet")
    assert (tfg.tf_status != "ok").any() and (tfg.tf_status == "ok").any()
    dup = pd.read_parquet(
        out / "logs" / per_log.loc["dup_out_of_order", "log_id"] / "frames.parquet"
    )
    assert dup.stamp_ns.is_monotonic_increasing
