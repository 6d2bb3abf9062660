"""Replanning under door TSRs, compliance decomposition, human demos."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.geometry.ik import VARIABLES
from doorlog.manip.compliance import decompose
from doorlog.manip.config import HumanDemoConfig
from doorlog.manip.human import moving_handle
from doorlog.manip.replan import door_tsr_from_model, plan_opening, tsr_excess


@pytest.fixture(scope="module")
def ik():
    from doorlog.geometry.ik import WholeBodyIK

    return WholeBodyIK()


def palm_at(handle, normal, horizontal=False):
    """The grasp pose 7 cm before a handle whose door faces -normal (METHOD.md)."""
    a = np.asarray(normal, float)
    t = np.eye(4)
    t[:3, :3] = np.array([[0, a[1], a[0]], [0, -a[0], a[1]], [1, 0, 0]])
    t[:3, 3] = handle
    if horizontal:
        r = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
        t[:3, :3] = t[:3, :3] @ r
    g = t.copy()
    g[:3, 3] -= 0.07 * t[:3, 2]
    return g


@pytest.mark.parametrize(
    "kind,params,amount,push",
    [
        ("revolute", {"center": [2.0, 0.6, 0.9], "axis": [0, 0, 1]}, np.pi / 2, False),
        ("revolute", {"center": [2.0, -0.8, 0.9], "axis": [0, 0, 1]}, np.pi / 3, False),
        ("revolute", {"center": [2.0, 0.7, 0.9], "axis": [0, 0, 1]}, np.pi / 3, True),
        ("prismatic", {"direction": [-1, 0, 0]}, 0.4, False),
    ],
)
def test_every_waypoint_on_the_tsr_and_in_limits(ik, kind, params, amount, push):
    palm0 = palm_at([2.0, 0.0, 0.9], [1, 0, 0], horizontal=kind == "revolute")
    door = door_tsr_from_model(kind, params, palm0, 0.07, amount, push)
    path, summ = plan_opening(door, ik)
    assert summ["status"] == "ok"
    assert (path.tsr_position_m <= 0.01).all() and (path.tsr_rotation_deg <= 2.0).all()
    assert (path.limit_margin >= 0).all()
    # the goal is reached: the last waypoint is at the full opening
    assert door.goal.distance(ik.fk(path.iloc[-1][list(VARIABLES)].to_numpy(float))) < 0.01
    # the handle moves the right way: towards the robot (-x) for a pull, away (+x) for a push
    end = door.pose_at(1.0)[:3, 3]
    assert (end[0] > palm0[0, 3]) if push else (end[0] < palm0[0, 3] - 0.05)
    # consecutive waypoints are close in joint space (a continuous path)
    steps = np.abs(np.diff(path[list(VARIABLES)].to_numpy(), axis=0))
    assert steps.max() < 0.3


def test_unreachable_opening_is_reported(ik):
    palm0 = palm_at([2.0, 0.0, 2.6], [1, 0, 0])  # a handle 2.6 m up: beyond the arm lift
    door = door_tsr_from_model("prismatic", {"direction": [-1, 0, 0]}, palm0, 0.07, 0.3)
    path, summ = plan_opening(door, ik)
    assert summ["status"].startswith("unreachable")
    assert not path.ok.iloc[-1]


def test_tsr_excess_off_the_arc(ik):
    palm0 = palm_at([2.0, 0.0, 0.9], [1, 0, 0])
    door = door_tsr_from_model(
        "revolute", {"center": [2.0, 0.6, 0.9], "axis": [0, 0, 1]}, palm0, 0.07, 1.0
    )
    p = door.pose_at(0.5).copy()
    p[2, 3] += 0.02  # 2 cm above the arc
    dp, dr = tsr_excess(door, p)
    assert dp == pytest.approx(0.02, abs=1e-9) and dr == pytest.approx(0.0, abs=1e-9)


def test_compliance_decomposition_hand_computed():
    params = {"center": [0, 0, 0], "axis": [0, 0, 1]}
    pts = np.array([[1.0, 0, 0], [0, 2.0, 0.5]])
    f = np.array([[3.0, 4.0, 0], [0.0, -2.0, 1.0]])
    d = decompose(pts, f, "revolute", params)
    np.testing.assert_allclose(d.radial_n, [3.0, -2.0])
    np.testing.assert_allclose(d.tangential_n, [4.0, 0.0])
    d = decompose(pts, f, "prismatic", {"direction": [1, 0, 0]})
    np.testing.assert_allclose(d.tangential_n, [3.0, 0.0])
    np.testing.assert_allclose(d.radial_n, [4.0, np.sqrt(5)])


def test_moving_handle_is_the_biggest_cluster():
    rng = np.random.default_rng(0)
    t = np.arange(100)
    still_a = np.array([1.0, 0.5, 0.9]) + rng.normal(0, 0.003, (100, 3))
    still_b = np.array([1.0, -0.6, 1.0]) + rng.normal(0, 0.003, (100, 3))
    ang = np.linspace(0, 1.2, 100)
    moving = np.stack(
        [1.0 - 0.5 * np.sin(ang), 0.0 + 0.5 * (1 - np.cos(ang)) - 0.4, np.full(100, 0.9)], 1
    )
    moving[:, 1] += 0.4
    obs = pd.DataFrame({
        "stamp_ns": np.concatenate([t, t, t]) * 1_000_000,
        "x": np.concatenate([still_a[:, 0], still_b[:, 0], moving[:, 0]]),
        "y": np.concatenate([still_a[:, 1] + 2.0, still_b[:, 1], moving[:, 1]]),
        "z": np.concatenate([still_a[:, 2], still_b[:, 2], moving[:, 2]]),
    })  # fmt: skip
    traj, summ = moving_handle(obs.sample(frac=1.0, random_state=1), HumanDemoConfig())
    assert summ["status"] == "ok"
    assert len(traj) == 100
    np.testing.assert_allclose(traj[["x", "y", "z"]].to_numpy(), moving)
    assert (np.diff(traj.stamp_ns) > 0).all()


def test_kiss_icp_camera_motion_while_the_robot_drives(sim_log):
    """KISS-ICP on depth alone follows the head camera during the approach (no moving person)."""
    from doorlog.config import LogConfig
    from doorlog.io import iter_rgbd_frames, open_log
    from doorlog.io.frame_table import load_tf
    from doorlog.manip.config import EgoMotionConfig
    from doorlog.manip.egomotion import camera_motion, drift

    log = sim_log("drawer", 1, duration=12.0, fps=5.0, width=320, height=240)
    with open_log(log) as r:
        tf = load_tf(r, LogConfig())
        frames = list(iter_rgbd_frames(r))
        frames = [f for f in frames if f.stamp_ns - frames[0].stamp_ns < 5.0e9]
    cam = frames[0].frame_id
    t0 = tf.lookup("odom", cam, frames[0].stamp_ns)
    em = camera_motion(frames, EgoMotionConfig(), t_odom_cam0=t0)
    truth = tf.lookup_many("odom", cam, em.t_ns)[:, :3, 3]
    err, length, ratio = drift(em.poses[:, :3, 3], truth)
    assert length > 0.3  # the robot did drive
    assert ratio < 0.03


@pytest.mark.parametrize("scenario", ["human-demo", "human-demo-moving"])
def test_human_demo_moving_handle_found(sim_log, tmp_path, scenario):
    """Grasp stage on truth boxes, then the human-demo clustering: the target handle's path."""
    from doorlog.geometry.detections import load_truth_boxes, table_source, truth_path
    from doorlog.geometry.stage import run_stage, write_outputs
    from doorlog.manip.stage import run_trajectories
    from doorlog.sim.truth import truth_paths

    log = sim_log(scenario, 1, fps=10.0, width=640, height=480)
    write_outputs(
        run_stage(log, table_source(load_truth_boxes(truth_path(log))), solve_ik=False), tmp_path
    )
    res = run_trajectories(log, tmp_path)
    assert res.summary["source"] == "human_demo" and res.summary["status"] == "ok"
    traj = pd.read_parquet(tmp_path / "trajectory.parquet")
    truth = pd.read_parquet(truth_paths(log)["trajectory"]).set_index("stamp_ns")
    i = np.clip(
        np.searchsorted(truth.index.to_numpy(), traj.stamp_ns.to_numpy()), 0, len(truth) - 1
    )
    err = np.linalg.norm(
        traj[["x", "y", "z"]].to_numpy()
        - truth[["handle_x", "handle_y", "handle_z"]].to_numpy()[i],
        axis=1,
    )
    assert np.median(err) < 0.05  # it is the target handle ...
    # ... and it moved (still handles spread over 2-3 cm; the door turns the handle out of view
    # before the end of the opening, so not all of the true path is seen)
    assert res.summary["extent_m"] > 0.1


def test_a_log_without_tf_says_where_its_ego_motion_degenerated(sim_log, tmp_path):
    """No TF: the trajectory is in the first camera frame, and trajectory_summary.json says how
    many frames the ego-motion registered and its degenerate spans, each one a warning too."""
    import json

    from doorlog.geometry.detections import load_truth_boxes, table_source, truth_path
    from doorlog.geometry.stage import run_stage, write_outputs
    from doorlog.io import iter_rgbd_frames, open_log
    from doorlog.manip.egomotion import FEW_POINTS, JUMP, ONE_FREE, ONE_PLANE, STILL
    from doorlog.manip.stage import run_trajectories

    log = sim_log("human-demo", 1, fps=5.0, width=320, height=240, tf=False)
    write_outputs(
        run_stage(log, table_source(load_truth_boxes(truth_path(log))), solve_ik=False), tmp_path
    )
    res = run_trajectories(log, tmp_path)
    with open_log(log) as r:
        n = sum(f.info is not None for f in iter_rgbd_frames(r))
    saved = json.loads((tmp_path / "trajectory_summary.json").read_text())
    em = saved["egomotion"]
    assert saved["source"] in ("human_demo_icp", "none") and em["frames"] == n
    assert 0 < em["registered"] <= n
    reasons = {FEW_POINTS, JUMP, ONE_FREE, ONE_PLANE, STILL}
    for d in em["degenerate"]:
        assert d["reason"] in reasons and 0 <= d["first"] <= d["last"] < n
        if d["reason"] != STILL:
            assert any(f"frames {d['first']}-{d['last']}" in w or f"frame {d['first']}:" in w
                       for w in res.warnings)  # fmt: skip
    # a room with furniture, the head turning to follow the handle: nothing degenerate
    assert em["trusted"] and em["degenerate"] == []
