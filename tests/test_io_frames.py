"""RGB-D pairing and the frames table."""

from __future__ import annotations

import logfactory as lf
import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from doorlog.config import FrameConfig, TopicConfig
from doorlog.io import iter_rgbd_frames
from doorlog.io.reader import LogReader
from doorlog.io.records import Header, Image, Message

MS = 1_000_000


class FakeLog(LogReader):
    """An in-memory log: messages already decoded."""

    format = "fake"

    def __init__(self, messages):
        super().__init__(__import__("pathlib").Path("fake"))
        self._m = messages

    def topic_types(self):
        return {m.topic: m.msgtype for m in self._m}

    def messages(self, topics=None, **_):
        for m in self._m:
            if topics is None or m.topic in topics:
                yield m


RGB = TopicConfig().rgb[0]
DEPTH = TopicConfig().depth[0]


def rgb_msg(t_ns, log_ns=None):
    img = Image(Header(t_ns, "cam"), "rgb8", np.full((2, 2, 3), t_ns // MS % 255, np.uint8))
    return Message(RGB, log_ns or t_ns, "sensor_msgs/msg/Image", img)


def depth_msg(t_ns, log_ns=None):
    img = Image(Header(t_ns, "cam"), "16UC1", np.full((2, 2), 1000 + t_ns // MS, np.uint16))
    return Message(DEPTH, log_ns or t_ns, "sensor_msgs/msg/Image", img)


def test_pairs_each_rgb_with_nearest_depth_within_tolerance():
    # depth at 0, 33, 66, 100 ms; RGB at 5, 30, 70, 200 ms (200 has no depth within 20 ms)
    msgs = sorted(
        [depth_msg(t * MS) for t in (1, 33, 66, 100)] + [rgb_msg(t * MS) for t in (5, 30, 70, 200)],
        key=lambda m: m.log_time_ns,
    )
    stats = {}
    frames = list(
        iter_rgbd_frames(FakeLog(msgs), config=FrameConfig(pair_tolerance_s=0.02), stats=stats)
    )
    assert [(f.stamp_ns // MS, f.depth_stamp_ns // MS) for f in frames] == [
        (5, 1),
        (30, 33),
        (70, 66),
    ]
    assert stats["unpaired_rgb"] == 1
    np.testing.assert_allclose(frames[1].depth, 1.033, rtol=1e-6)


def test_pairing_uses_header_stamps_not_arrival_order():
    # the depth for RGB at 50 ms arrives 300 ms late; the nearest is still chosen
    msgs = [rgb_msg(50 * MS, 50 * MS), depth_msg(10 * MS, 60 * MS), depth_msg(52 * MS, 350 * MS)]
    frames = list(iter_rgbd_frames(FakeLog(msgs), config=FrameConfig(pair_tolerance_s=0.045)))
    assert [f.depth_stamp_ns // MS for f in frames] == [52]


def test_frames_table_camera_pose_matches_hand_computation(tmp_path, cli):
    lf.write_ros1_bag(tmp_path / "a.bag")
    code, out, err = cli("frames", tmp_path / "a.bag", "--out", tmp_path / "f.parquet")
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "f.parquet")
    assert len(df) == 10
    assert (df.tf_status == "ok").all()
    np.testing.assert_allclose(df.dt_ms, 3.0)
    np.testing.assert_allclose(df.depth_valid_ratio, 1 - 4 / lf.H)
    np.testing.assert_allclose(df.depth_median_m, [1.0 + 0.01 * i for i in range(10)])
    assert (df.width == lf.W).all() and (df.fx == 50).all()
    for _i, row in df.iterrows():
        t = (row.stamp_ns - lf.T0) / 1e9
        p, q = lf.base_pose(t)
        r_base = Rotation.from_quat(q)
        cam_p = np.array(p) + r_base.apply(lf.CAM_T)
        np.testing.assert_allclose([row.cam_x, row.cam_y, row.cam_z], cam_p, atol=1e-9)
        r_cam = r_base * Rotation.from_quat(lf.CAM_Q)
        got = Rotation.from_quat([row.cam_qx, row.cam_qy, row.cam_qz, row.cam_qw])
        assert (got.inv() * r_cam).magnitude() < 1e-9


def test_frames_without_tf_report_status(tmp_path):
    from doorlog.config import LogConfig
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    lf.write_ros1_bag(tmp_path / "a.bag")
    cfg = LogConfig(topics=TopicConfig(tf="/none", tf_static="/none2"))
    with open_log(tmp_path / "a.bag") as r:
        df = frame_table(r, cfg)
        assert any("no /tf" in w for w in r.warnings)
    assert len(df) == 10 and (df.tf_status == "no tf").all() and df.cam_x.isna().all()
