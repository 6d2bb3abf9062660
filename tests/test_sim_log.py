"""Simulated logs read back with plain ``mcap`` and ``rosbags`` readers and with doorlog's own
reader; logged kinematics, trajectory, grasp and wrench checked against the scene's truth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from doorlog.robot import BasePose, HSRModel
from doorlog.sim.config import SimConfig
from doorlog.sim.simulate import (
    TOPIC_CLOUD,
    TOPIC_DEPTH,
    TOPIC_DEPTH_COMPRESSED,
    TOPIC_INFO,
    TOPIC_JOINTS,
    TOPIC_ODOM,
    TOPIC_RGB,
    TOPIC_RGB_COMPRESSED,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    TOPIC_WRENCH,
    SimOptions,
    simulate,
)  # fmt: skip
from doorlog.sim.truth import truth_paths

BASE_TOPICS = {TOPIC_RGB, TOPIC_DEPTH, TOPIC_INFO, TOPIC_JOINTS, TOPIC_WRENCH, TOPIC_ODOM, TOPIC_TF,
               TOPIC_TF_STATIC, "/robot_description"}  # fmt: skip
DURATION, FPS, W, H = 6.0, 4.0, 320, 240


@pytest.fixture(scope="module")
def robot_log(tmp_path_factory) -> Path:
    """A push room door with a lever; session seed 0 first turns the lever the wrong way."""
    cfg = SimConfig()
    cfg.scene.target_push = True
    cfg.scene.target_handle = "lever"
    out = tmp_path_factory.mktemp("sim") / "room.mcap"
    opts = SimOptions("room-door", seed=0, duration=DURATION, fps=FPS, width=W, height=H,
                      compressed=True, pointcloud=True)  # fmt: skip
    simulate(opts, cfg, out)
    return out


@pytest.fixture(scope="module")
def drawer_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "drawer.mcap"
    simulate(SimOptions("drawer", seed=2, duration=4.0, fps=1.0, width=160, height=120), None, out)
    return out


def _plain_mcap(path: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            yield schema.name, channel.topic, message.log_time, decoded


def _tf_tables(path: Path):
    static, dynamic = {}, {}
    for _, topic, t, msg in _plain_mcap(path):
        if topic not in (TOPIC_TF, TOPIC_TF_STATIC):
            continue
        for tr in msg.transforms:
            q = tr.transform.rotation
            m = np.eye(4)
            m[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            v = tr.transform.translation
            m[:3, 3] = (v.x, v.y, v.z)
            (static if topic == TOPIC_TF_STATIC else dynamic.setdefault(t, {}))[
                tr.child_frame_id
            ] = (tr.header.frame_id, m)
    return static, dynamic


def _chain(static, dyn, frame):
    t = np.eye(4)
    while frame != "odom":
        parent, m = dyn[frame] if frame in dyn else static[frame]
        t = m @ t
        frame = parent
    return t


def test_plain_mcap_reader(robot_log):
    counts, types = {}, {}
    for schema, topic, _, msg in _plain_mcap(robot_log):
        counts[topic] = counts.get(topic, 0) + 1
        types[topic] = schema
        if topic == TOPIC_RGB:
            assert (msg.encoding, msg.width, msg.height) == ("rgb8", W, H)
            assert msg.header.frame_id == "head_rgbd_sensor_rgb_frame"
        elif topic == TOPIC_DEPTH:
            assert msg.encoding == "16UC1" and len(msg.data) == W * H * 2
    assert set(counts) == BASE_TOPICS | {TOPIC_RGB_COMPRESSED, TOPIC_DEPTH_COMPRESSED, TOPIC_CLOUD}
    n_ticks = int(DURATION * 100) + 1
    assert counts[TOPIC_JOINTS] == n_ticks and counts[TOPIC_WRENCH] == n_ticks
    assert counts["/robot_description"] == 1 and counts[TOPIC_TF_STATIC] == 1
    assert counts[TOPIC_RGB] == counts[TOPIC_DEPTH] == counts[TOPIC_INFO] == int(DURATION * FPS) + 1
    assert types[TOPIC_JOINTS] == "sensor_msgs/msg/JointState"
    assert types[TOPIC_ODOM] == "nav_msgs/msg/Odometry"
    assert types[TOPIC_TF] == "tf2_msgs/msg/TFMessage"
    assert types[TOPIC_WRENCH] == "geometry_msgs/msg/WrenchStamped"
    assert types[TOPIC_INFO] == "sensor_msgs/msg/CameraInfo"


def test_rosbags_reader(robot_log):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    counts = {}
    with AnyReader([robot_log], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == TOPIC_INFO:
                assert msg.k[0] == pytest.approx(537.0 * W / 640)
    assert BASE_TOPICS <= set(counts)


def test_channels_offer_ros2_qos(robot_log):
    """rosbags parses each channel's offered_qos_profiles: /tf_static and /robot_description
    latch (transient_local, so a replay hands them to late subscribers), the rest are volatile."""
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosReliability

    with AnyReader([robot_log]) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert BASE_TOPICS <= set(qos)
    for topic, profiles in qos.items():
        assert len(profiles) == 1, topic
        latched = topic in {TOPIC_TF_STATIC, "/robot_description"}
        want = QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE
        assert profiles[0].durability == want, topic
        assert profiles[0].reliability == QosReliability.RELIABLE, topic


def test_doorlog_reader(robot_log):
    from doorlog.io import open_log

    reader = open_log(robot_log)
    summary = reader.summary()
    assert BASE_TOPICS <= set(summary.topics)
    imgs = list(reader.messages([TOPIC_RGB, TOPIC_DEPTH, TOPIC_DEPTH_COMPRESSED, TOPIC_CLOUD]))
    by = {}
    for m in imgs:
        by.setdefault(m.topic, []).append(m.data)
    assert by[TOPIC_RGB][0].data.shape == (H, W, 3)
    np.testing.assert_array_equal(by[TOPIC_DEPTH][3].data, by[TOPIC_DEPTH_COMPRESSED][3].data)
    cloud = by[TOPIC_CLOUD][3]
    d = by[TOPIC_DEPTH][3].data
    z = cloud.points[..., 2]
    np.testing.assert_array_equal(cloud.rgb, by[TOPIC_RGB][3].data)
    np.testing.assert_allclose(z[d > 0], d[d > 0] / 1000.0, atol=1e-6)
    assert np.isnan(z[d == 0]).all()


def test_fk_of_logged_joints_matches_logged_tf(robot_log):
    model = HSRModel()
    static, dynamic = _tf_tables(robot_log)
    joints = {t: dict(zip(m.name, m.position, strict=True))
              for _, topic, t, m in _plain_mcap(robot_log) if topic == TOPIC_JOINTS}  # fmt: skip
    stamps = sorted(joints)
    for t in stamps[:: len(stamps) // 12]:
        dyn = dynamic[t]
        base = dyn["base_footprint"][1]
        bp = BasePose(base[0, 3], base[1, 3], math.atan2(base[1, 0], base[0, 0]))
        fk = model.fk(joints[t], ("hand_palm_link", "head_rgbd_sensor_rgb_frame"), bp)
        for frame in fk:
            np.testing.assert_allclose(_chain(static, dyn, frame), fk[frame], atol=1e-6)


def test_trajectory_follows_the_true_revolute_articulation(robot_log):
    paths = truth_paths(robot_log)
    doors = pd.read_parquet(paths["doors"]).set_index("door_id")
    traj = pd.read_parquet(paths["trajectory"])
    d = doors.loc["room_door"]
    assert d.is_target and d.joint == "revolute" and d.push and d.unlatch == "lever"
    assert 0.3 <= d.radius <= 0.9
    p = traj[["handle_x", "handle_y", "handle_z"]].to_numpy()
    c = d[["origin_x", "origin_y", "origin_z"]].to_numpy(float)
    axis = d[["axis_x", "axis_y", "axis_z"]].to_numpy(float)
    moving = (traj.door_q.to_numpy() > 1e-6) & (traj.lever.to_numpy() == 0)
    assert moving.sum() > 50
    turned = traj.lever.to_numpy() != 0  # a turned lever lowers the grip, off the circle
    assert (traj.handle_z[turned] < traj.handle_z.iloc[0] - 0.01).any()
    rel = p[moving] - c
    along = rel @ axis
    radial = np.linalg.norm(rel - np.outer(along, axis), axis=1)
    np.testing.assert_allclose(radial, d.radius, atol=1e-6)
    np.testing.assert_allclose(along, 0.0, atol=1e-6)
    assert traj.door_q.iloc[-1] == pytest.approx(d.opening)
    # the opening angle equals the rotation of the handle about the hinge axis
    r0 = p[0] - c
    r1 = p[-1] - c
    ang = math.atan2(np.dot(np.cross(r0, r1), axis), np.dot(r0, r1))
    assert ang == pytest.approx(d.opening, abs=1e-6)
    # a push door moves away from the robot's start
    start = traj[["base_x", "base_y"]].iloc[0].to_numpy()
    assert np.linalg.norm(p[-1, :2] - start) > np.linalg.norm(p[0, :2] - start)


def test_trajectory_follows_the_true_prismatic_articulation(drawer_log):
    paths = truth_paths(drawer_log)
    doors = pd.read_parquet(paths["doors"])
    d = doors[doors.is_target].iloc[0]
    assert d.joint == "prismatic" and d.cls == "cabinet_door" and d.radius == 0
    traj = pd.read_parquet(paths["trajectory"])
    p = traj[["handle_x", "handle_y", "handle_z"]].to_numpy()
    e = d[["axis_x", "axis_y", "axis_z"]].to_numpy(float)
    disp = p - p[0]
    np.testing.assert_allclose(disp, np.outer(traj.door_q, e), atol=1e-9)
    assert traj.door_q.iloc[-1] == pytest.approx(d.opening)


def test_grasp_pose_is_7cm_before_the_handle(robot_log):
    traj = pd.read_parquet(truth_paths(robot_log)["trajectory"])
    close = traj[traj.phase == "close"]
    assert len(close) > 5
    for _, r in close.iloc[:: max(1, len(close) // 5)].iterrows():
        hr = Rotation.from_quat(
            r[["handle_qx", "handle_qy", "handle_qz", "handle_qw"]].to_numpy(float)
        ).as_matrix()
        pr = Rotation.from_quat(
            r[["palm_qx", "palm_qy", "palm_qz", "palm_qw"]].to_numpy(float)
        ).as_matrix()
        h = r[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
        palm = r[["palm_x", "palm_y", "palm_z"]].to_numpy(float)
        np.testing.assert_allclose(palm, h - 0.07 * hr[:, 2], atol=1e-6)
        np.testing.assert_allclose(pr[:, 2], hr[:, 2], atol=1e-6)  # approach along handle z
        np.testing.assert_allclose(abs(pr[:, 0] @ hr[:, 1]), 1.0, atol=1e-6)  # lever: rolled 90


def test_wrench_shows_blocked_unlatch_and_blocked_pull(robot_log):
    cfg = SimConfig().wrench
    events = pd.read_parquet(truth_paths(robot_log)["events"])
    assert {"unlatch_blocked", "unlatched", "pull_blocked"} <= set(events.event)
    traj = pd.read_parquet(truth_paths(robot_log)["trajectory"]).set_index("stamp_ns")
    w = {t: (np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]),
             np.array([m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z]))
         for _, topic, t, m in _plain_mcap(robot_log) if topic == TOPIC_WRENCH}  # fmt: skip
    stamps = np.array(sorted(w))
    phase = traj.loc[stamps, "phase"].to_numpy()
    f = np.stack([w[t][0] for t in stamps])
    tq = np.stack([w[t][1] for t in stamps])
    rest_f, rest_t = f[phase == "close"].mean(0), tq[phase == "close"].mean(0)
    un = phase == "unlatch"
    assert np.abs(tq[un, 2] - rest_t[2]).max() > cfg.torque_threshold
    probe = phase == "probe"
    assert np.linalg.norm(f[probe] - rest_f, axis=1).max() > 0.9 * cfg.force_threshold
    # the sensor sees the pull along its z (the approach axis)
    assert np.abs(f[probe, 2] - rest_f[2]).max() > 0.9 * cfg.force_threshold


def test_truth_boxes_table(robot_log):
    boxes = pd.read_parquet(truth_paths(robot_log)["boxes"])
    assert set(boxes.cls) <= {"door", "handle", "cabinet_door", "refrigerator_door"}
    assert boxes.frame.nunique() == int(DURATION * FPS) + 1
    vis = boxes[boxes.visible_px > 0]
    assert (vis.vx0 >= vis.x0 - 1).all() and (vis.vx1 <= vis.x1 + 1).all()
    assert ((vis.x1 <= W) & (vis.y1 <= H)).all()
    target = vis[(vis.door_id == "room_door") & (vis.cls == "handle")]
    assert len(target) >= 3
    doc = (Path(__file__).resolve().parents[1] / "docs" / "simulator.md").read_text()
    for name, path in truth_paths(robot_log).items():
        for col in pd.read_parquet(path).columns:
            assert f"`{col}`" in doc, f"column {col} of the {name} table is not documented"
