"""Scoring a recording without TF (``doorlog.report.scores``): its trajectory and fit are in the
first camera frame, so the truth is moved there at the true first camera pose before the
comparison. Checked against poses and points built here with scipy's rotations."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from doorlog.report.scores import first_camera, in_frame, trajectory_scores
from doorlog.schemas import FRAMES

CAM0 = np.eye(4)
CAM0[:3, :3] = Rotation.from_euler("xyz", [-95.0, 3.0, 40.0], degrees=True).as_matrix()
CAM0[:3, 3] = [1.4, -0.4, 0.96]


def _truth_traj(n: int = 50) -> pd.DataFrame:
    """A handle on an arc about a hinge at (2.9, -0.9), in odom, one row per 0.1 s."""
    a = np.linspace(0.0, 1.0, n)
    return pd.DataFrame(
        {
            "stamp_ns": (np.arange(n) * 100_000_000).astype(np.int64),
            "handle_x": 2.9 - 0.7 * np.sin(a),
            "handle_y": -0.9 - 0.7 * np.cos(a),
            "handle_z": np.full(n, 1.0),
        }
    )


def _door() -> pd.Series:
    return pd.Series(
        {
            "origin_x": 2.9,
            "origin_y": -0.9,
            "origin_z": 0.0,
            "axis_x": 0.0,
            "axis_y": 0.0,
            "axis_z": 1.0,
            "radius": 0.7,
            "joint": "revolute",
        }  # fmt: skip
    )


def test_the_truth_in_the_first_camera_frame_scores_a_perfect_no_tf_trajectory_zero():
    """The true handle path expressed in the first camera frame (what a perfect ego-motion
    gives) scores RMS 0 against the truth moved there, and metres off against the truth in odom
    (the mismatch the scorer had before)."""
    truth = _truth_traj()
    xyz = truth[["handle_x", "handle_y", "handle_z"]].to_numpy()
    inv = np.linalg.inv(CAM0)
    cam = xyz @ inv[:3, :3].T + inv[:3, 3]
    est = pd.DataFrame({"stamp_ns": truth.stamp_ns, "x": cam[:, 0], "y": cam[:, 1],
                        "z": cam[:, 2], "source": "human_demo_icp"})  # fmt: skip
    moved, door = in_frame(CAM0, truth, _door())
    assert trajectory_scores(est, moved)["rms_m"] < 1e-9
    assert trajectory_scores(est, truth)["rms_m"] > 0.5
    # the hinge and axis moved as points and directions, independently of in_frame's algebra
    rot = Rotation.from_matrix(CAM0[:3, :3])
    o = rot.inv().apply(np.array([2.9, -0.9, 0.0]) - CAM0[:3, 3])
    assert np.allclose(door[["origin_x", "origin_y", "origin_z"]].to_numpy(float), o)
    assert np.allclose(door[["axis_x", "axis_y", "axis_z"]].to_numpy(float),
                       rot.inv().apply([0.0, 0.0, 1.0]))  # fmt: skip
    assert door.radius == 0.7 and _door().origin_x == 2.9  # the truth row is not changed


def test_the_first_camera_pose_is_the_truths_at_the_first_frame_with_intrinsics(tmp_path):
    """``first_camera``: the truth row nearest the first frame that had intrinsics (an earlier
    frame without them is skipped, as the ego-motion skips it); None without frames."""
    assert first_camera(tmp_path, pd.DataFrame()) is None
    frames = FRAMES.empty().reindex(range(3))
    frames["stamp_ns"] = np.array([0, 100, 200], np.int64)
    frames["fx"] = [np.nan, 500.0, 500.0]
    frames.to_parquet(tmp_path / "frames.parquet")
    q = Rotation.from_matrix(CAM0[:3, :3]).as_quat()  # x, y, z, w
    rows = []
    for k, stamp in enumerate([0, 110, 200]):
        x = CAM0[0, 3] + (0.0 if k == 1 else 5.0)  # only the row nearest stamp 100 is CAM0
        rows.append({"stamp_ns": stamp, "cam_x": x, "cam_y": CAM0[1, 3], "cam_z": CAM0[2, 3],
                     "cam_qx": q[0], "cam_qy": q[1], "cam_qz": q[2], "cam_qw": q[3]})  # fmt: skip
    got = first_camera(tmp_path, pd.DataFrame(rows))
    assert got is not None and np.allclose(got, CAM0)
