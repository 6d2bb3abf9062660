"""A session without a robot grasp is a human demonstration only if a handle was seen moving.

A robot log cut before the hand closed sees only still handles: no trajectory, no model (it used
to come out as a human demo whose biggest, still, handle cluster was fitted as an opened door).
"""

from __future__ import annotations

import json

import logfactory as lf
import numpy as np
import pandas as pd
import pytest

from doorlog.manip.config import HumanDemoConfig, ManipConfig
from doorlog.manip.human import moving_handle, track_motion
from doorlog.manip.stage import NOTHING_MOVED, handle_observations, trajectory_from
from doorlog.schemas import GRASPS, TRAJECTORY, write_table

FRAME_NS = 100_000_000  # 10 Hz


def still(centre, n=200, noise=0.004, seed=0):
    """A handle that does not move: ``n`` frames of centroids with ``noise`` m jitter per axis."""
    rng = np.random.default_rng(seed)
    return np.asarray(centre, float) + rng.normal(0.0, noise, (n, 3))


def observations(*tracks) -> pd.DataFrame:
    """Per-frame handle observations of several handles seen in the same frames, shuffled."""
    rows = [
        pd.DataFrame(
            {"stamp_ns": np.arange(len(t)) * FRAME_NS, "x": t[:, 0], "y": t[:, 1], "z": t[:, 2]}
        )
        for t in tracks
    ]
    return pd.concat(rows, ignore_index=True).sample(frac=1.0, random_state=0)


def sliding(start, direction, length, n=200, noise=0.004, seed=1):
    """A handle translated by ``length`` m along ``direction`` over ``n`` frames (a drawer)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    path = np.asarray(start, float) + np.linspace(0.0, length, n)[:, None] * d
    return path + np.random.default_rng(seed).normal(0.0, noise, (n, 3))


STILL = [[1.5, 0.4, 0.9], [1.5, -0.5, 1.0], [1.6, 0.0, 0.45]]


def as_grasps(obs: pd.DataFrame, path):
    """A grasp-stage ``grasps.parquet`` holding these handle centroids."""
    rows = pd.DataFrame(
        {"stamp_ns": obs.stamp_ns, "handle_x": obs.x, "handle_y": obs.y, "handle_z": obs.z}
    ).assign(status="ok")
    return write_table(GRASPS.complete(rows), path, GRASPS)


def test_still_handles_are_no_human_demo(tmp_path):
    # still handles, a 2 cm viewpoint-dependent drift on one (the robot drives up), and two
    # consecutive outlier frames on another (a hand in front of it)
    tracks = [still(c, seed=i) for i, c in enumerate(STILL)]
    tracks[0] += np.linspace(0.0, 0.02, len(tracks[0]))[:, None] * [1, 0, 0]
    tracks[1][100:102] += [0.0, 0.0, 0.2]
    obs = observations(*tracks)
    traj, summ = moving_handle(obs)
    assert not summ["moved"] and len(traj) == 0
    assert summ["n_tracks"] >= 3 and summ["displacement_m"] < 0.03
    assert summ["status"].startswith("no handle moved")

    traj, summ, warnings = trajectory_from(
        pd.DataFrame(), as_grasps(obs, tmp_path / "grasps.parquet"), ManipConfig()
    )
    assert summ["status"] == NOTHING_MOVED and summ["source"] == "none"
    assert len(traj) == 0 and list(traj.columns) == TRAJECTORY.names
    assert any("no handle seen moving" in w for w in warnings)


def test_one_handle_translating_is_a_human_demo(tmp_path):
    moving = sliding([1.4, 0.0, 0.7], [-1.0, 0.0, 0.0], 0.3)
    obs = observations(*[still(c, seed=i) for i, c in enumerate(STILL)], moving)
    traj, summ = moving_handle(obs)
    assert summ["moved"] and summ["status"] == "ok" and summ["n_moving_tracks"] == 1
    assert summ["displacement_m"] == pytest.approx(0.3, abs=0.02)
    assert len(traj) == len(moving) and (np.diff(traj.stamp_ns) > 0).all()
    np.testing.assert_allclose(traj[["x", "y", "z"]].to_numpy(), moving)

    traj, summ, warnings = trajectory_from(
        pd.DataFrame(), as_grasps(obs, tmp_path / "grasps.parquet"), ManipConfig()
    )
    assert summ["source"] == "human_demo" and summ["status"] == "ok" and not warnings
    assert len(traj) == len(moving) and (traj.source == "human_demo").all()
    # the threshold is a parameter: a 0.3 m translation is not enough at 0.5 m
    _, summ = moving_handle(obs, HumanDemoConfig(min_displacement_m=0.5))
    assert not summ["moved"]


def test_a_moving_handle_beats_a_bigger_still_cluster():
    # a noisy still handle (1.5 cm jitter) spreads over more voxels than a drawer opened by 12 cm
    big_still = still([1.5, 0.6, 0.9], noise=0.015, seed=3)
    moving = sliding([1.4, -0.6, 0.7], [-1.0, 0.2, 0.0], 0.12, n=40)
    obs = observations(big_still, moving)
    traj, summ = moving_handle(obs)
    assert summ["moved"] and summ["n_moving_tracks"] == 1
    assert len(traj) == len(moving)
    frames = {c["track"]: c["frames"] for c in summ["candidates"]}
    assert frames[summ["track"]] < max(frames.values())  # the still one was seen longer


def test_displacement_and_noise_of_a_track():
    t = np.arange(10)
    xyz = np.zeros((10, 3))
    xyz[:, 0] = np.linspace(0.0, 0.09, 10)
    # the running median over 5 frames runs from frame 2 to frame 7 of a 1 cm/frame slide; only
    # the first and last two frames are off it (by 1 and 2 cm)
    assert track_motion(t, xyz, 5) == pytest.approx((0.05, 0.01))
    xyz[4:6, 2] = 1.0  # two outlier frames in a row are rejected
    assert track_motion(t, xyz, 5)[0] == pytest.approx(0.05)
    assert track_motion(t[:4], xyz[:4], 5) == (0.0, 0.0)  # fewer frames than the window
    # a still handle whose detection flickers between two spots 6 cm apart: the smoothed track
    # jumps by 6 cm too, but so does its noise, and that is no motion
    flicker = np.zeros((20, 3))
    flicker[[1, 4, 5, 8, 9, 10, 13, 16, 17, 19], 1] = 0.06
    moved, noise = track_motion(np.arange(20), flicker, 5)
    assert moved == pytest.approx(0.06) and noise > 0.02
    obs = pd.DataFrame({"stamp_ns": np.arange(20), "x": flicker[:, 0], "y": flicker[:, 1],
                        "z": flicker[:, 2]})  # fmt: skip
    assert not moving_handle(obs)[1]["moved"]


@pytest.fixture(scope="module")
def cut_robot_log(sim_log, tmp_path_factory):
    """A simulated drawer session cut to its first 5 % (the robot never closed its hand)."""
    from mcap.reader import make_reader

    src = sim_log("drawer", 1, duration=6.0, fps=30.0)
    with open(src, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    end = stats.message_start_time + 0.05 * (stats.message_end_time - stats.message_start_time)
    dst = tmp_path_factory.mktemp("cut") / "drawer_cut.mcap"  # no truth beside it: detections
    lf.rewrite_mcap(src, dst, lambda topic, t, data: [(t, data)] if t <= end else [])
    return dst


def test_cut_robot_log_nothing_moved_no_model(cut_robot_log, tmp_path):
    from doorlog.pipeline import load_pipeline, run_pipeline

    res = run_pipeline(load_pipeline("default"), cut_robot_log, tmp_path)
    assert all(r.status == "done" for r in res.records), [(r.stage, r.reason) for r in res.records]
    assert len(pd.read_parquet(tmp_path / "robot_trajectory.parquet")) == 0  # no grasp
    # still handles were seen, enough to cluster: the decision is the handles', not the count's
    assert len(handle_observations(tmp_path / "grasps.parquet")) >= HumanDemoConfig().min_points

    summary = json.loads((tmp_path / "trajectory_summary.json").read_text())
    assert summary["status"] == NOTHING_MOVED and summary["source"] == "none", summary
    assert summary["displacement_m"] < HumanDemoConfig().min_displacement_m
    traj = pd.read_parquet(tmp_path / "trajectory.parquet")
    assert len(traj) == 0 and list(traj.columns) == TRAJECTORY.names
    trajectories = next(r for r in res.records if r.stage == "trajectories")
    assert any("no handle seen moving" in w for w in trajectories.warnings)

    art = json.loads((tmp_path / "articulation.json").read_text())
    assert art["model"] == "none" and art["n"] == 0
    # and the report says so
    assert f"Handle trajectory: none: {NOTHING_MOVED}" in (tmp_path / "report.md").read_text()


def test_a_human_demo_keeps_the_perceived_handle_frames(tmp_path):
    """The trajectory rows carry the grasp stage's handle frame of the same observation (it
    turns with the leaf), written and read back; a still handle's rows are not in it."""
    from scipy.spatial.transform import Rotation

    from doorlog.manip.stage import write_trajectory
    from doorlog.schemas import read_table

    moving = sliding([1.4, 0.0, 0.7], [-1.0, 0.0, 0.0], 0.3)
    obs = observations(still(STILL[0]), moving)
    turn = np.linspace(0.0, 0.5, len(moving))  # the moving handle's frame turns, the still one not
    yaw = np.zeros(len(obs))
    is_moving = np.isin(obs.x.to_numpy(), moving[:, 0])
    yaw[is_moving] = turn[obs.stamp_ns.to_numpy()[is_moving] // FRAME_NS]
    quat = Rotation.from_euler("z", yaw[:, None]).as_quat()
    quat[quat[:, 3] < 0] *= -1
    rows = pd.DataFrame(
        {"stamp_ns": obs.stamp_ns, "handle_x": obs.x, "handle_y": obs.y, "handle_z": obs.z}
    ).assign(status="ok", **{f"handle_q{a}": quat[:, i] for i, a in enumerate("xyzw")})
    path = write_table(GRASPS.complete(rows), tmp_path / "grasps.parquet", GRASPS)
    traj, summ, _ = trajectory_from(pd.DataFrame(), path, ManipConfig())
    assert summ["source"] == "human_demo" and len(traj) == len(moving)
    write_trajectory(tmp_path, traj, summ)
    back = read_table(tmp_path / TRAJECTORY.file, TRAJECTORY)
    q = back[["handle_qx", "handle_qy", "handle_qz", "handle_qw"]].to_numpy()
    got = Rotation.from_quat(q).as_euler("xyz")[:, 2]
    np.testing.assert_allclose(got, turn[back.stamp_ns.to_numpy() // FRAME_NS], atol=1e-9)
    assert back.palm_qw.isna().all()
