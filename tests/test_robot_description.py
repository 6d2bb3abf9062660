"""FK and IK from the log's own ``/robot_description``: checked against the log's TF on every
simulated scenario, and a log that carries the published HSR URDF runs the grasp and unlatch
stages with it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from doorlog.config import LogConfig
from doorlog.io import open_log
from doorlog.io.frame_table import load_tf
from doorlog.io.msgs import string
from doorlog.io.writer import TYPESTORE
from doorlog.manip.signals import read_signals
from doorlog.robot import BasePose
from doorlog.robot.description import resolve
from doorlog.sim.scene import SCENARIOS

FRAMES = ("hand_palm_link", "wrist_ft_sensor_frame", "head_rgbd_sensor_rgb_frame")


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_fk_from_the_logs_urdf_matches_its_tf(sim_log, scenario):
    log = sim_log(scenario, seed=2, duration=6.0, fps=1.0, width=80, height=60)
    with open_log(log) as r:
        desc = resolve(r, "/robot_description")
        sig = read_signals(r)
        tf = load_tf(r, LogConfig())
    assert (desc.source, desc.where) == ("log", "/robot_description")
    model = desc.model()
    js = sig.joints
    worst_m = worst_rad = 0.0
    for i in np.linspace(0, len(js) - 1, 40).astype(int):
        t = int(js.t_ns[i])
        base = tf.lookup("odom", "base_footprint", t)
        yaw = float(np.arctan2(base[1, 0], base[0, 0]))
        fk = model.fk(js.at(i), FRAMES, BasePose(base[0, 3], base[1, 3], yaw))
        for frame, m in fk.items():
            ref = tf.lookup("odom", frame, t)
            worst_m = max(worst_m, float(np.linalg.norm(ref[:3, 3] - m[:3, 3])))
            rel = Rotation.from_matrix(ref[:3, :3].T @ m[:3, :3])
            worst_rad = max(worst_rad, float(rel.magnitude()))
    assert worst_m < 1e-3 and worst_rad < 1e-3, (worst_m, worst_rad)


def _with_description(src, dst, xml: str) -> None:
    """Copy the MCAP ``src`` to ``dst`` with ``xml`` as its /robot_description."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    payload = bytes(TYPESTORE.serialize_cdr(string(xml), "std_msgs/msg/String"))
    with open(src, "rb") as f, open(dst, "wb") as g:
        w = Writer(g)
        w.start(profile="ros2", library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, ch, msg in make_reader(f).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(
                    ch.topic, ch.message_encoding, schemas[schema.id], ch.metadata
                )
            data = payload if ch.topic == "/robot_description" else msg.data
            w.add_message(channels[ch.id], msg.log_time, data, msg.publish_time)
        w.finish()


@pytest.fixture(scope="module")
def hsr_urdf():
    from conftest import SHARED

    path = SHARED / "robots" / "hsrb4s.urdf"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    return path.read_text()


def test_a_log_with_the_published_hsr_urdf_runs_grasp_and_unlatch(sim_log, hsr_urdf, tmp_path):
    from doorlog.geometry.detections import load_truth_boxes, table_source, truth_path
    from doorlog.geometry.stage import run_stage
    from doorlog.manip.stage import run_unlatch

    orig = sim_log("drawer", 1)
    log = tmp_path / "hsrb4s.mcap"
    _with_description(orig, log, hsr_urdf)
    with open_log(log) as r:
        assert "hsrb4s" in resolve(r, "/robot_description").xml[:2000]
    boxes = load_truth_boxes(truth_path(orig))
    a = run_stage(log, table_source(boxes))
    b = run_stage(orig, table_source(boxes))
    assert a.robot == {"source": "log", "where": "/robot_description"}
    assert len(a.ik) and a.ik.reachable.any()
    # the published URDF and doorlog's model agree: the same IK solutions
    cols = [c for c in a.ik.columns if c.startswith(("base_", "arm_", "wrist_"))]
    np.testing.assert_allclose(a.ik[cols].to_numpy(float), b.ik[cols].to_numpy(float), atol=1e-6)
    ua = run_unlatch(log, tmp_path / "a")
    ub = run_unlatch(orig, tmp_path / "b")
    assert ua.summary["robot"]["source"] == "log" and ua.summary["status"] == "ok"
    assert (ua.summary["mechanism"], ua.summary["direction"]) == (
        ub.summary["mechanism"],
        ub.summary["direction"],
    )
    import pandas as pd

    ta = pd.read_parquet(tmp_path / "a" / "robot_trajectory.parquet")
    tb = pd.read_parquet(tmp_path / "b" / "robot_trajectory.parquet")
    assert len(ta) == len(tb) > 0
    np.testing.assert_allclose(
        ta[["palm_x", "palm_y", "palm_z"]], tb[["palm_x", "palm_y", "palm_z"]], atol=1e-6
    )
    # FK against the log's TF (odometry as the base, as the stage does): as with doorlog's model
    np.testing.assert_allclose(ta.fk_tf_error_m, tb.fk_tf_error_m, atol=1e-6)
    assert ta.fk_tf_error_m.median() < 1e-4


def test_an_unusable_description_falls_back_with_a_warning(sim_log, tmp_path):
    from doorlog.manip.stage import run_unlatch

    log = tmp_path / "bare.mcap"
    _with_description(sim_log("drawer", 1), log, '<robot name="bare"><link name="a"/></robot>')
    res = run_unlatch(log, tmp_path / "o")
    assert res.summary["robot"]["source"] == "doorlog"
    assert any("/robot_description is not used" in w and "lacks" in w for w in res.warnings)


def test_urdf_option_overrides_the_log(sim_log, tmp_path, cli):
    import json

    from doorlog.robot.hsr import urdf_string

    urdf = tmp_path / "mine.urdf"
    urdf.write_text(urdf_string())
    log = sim_log("drawer", 1)
    code, out, err = cli("unlatch", log, "-o", tmp_path / "o", "--urdf", urdf, "--json")
    assert code == 0, err
    assert json.loads(out)["summary"]["robot"] == {"source": "file", "where": str(urdf)}
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot")
    code, _, err = cli("unlatch", log, "-o", tmp_path / "o", "--urdf", bad)
    assert code == 3 and "not a usable URDF" in err
