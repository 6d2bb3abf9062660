"""``doorlog export-tum``: trajectory and frames tables as TUM files, read back with evo."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from doorlog.schemas import FRAMES, TRAJECTORY, write_table

evo_io = pytest.importorskip("evo.tools.file_interface")

T0 = 1_700_000_000_123_456_789


def _arc(n: int = 40, seed: int = 3):
    """A handle on a 0.8 m arc about a vertical hinge, its frame turning with the leaf."""
    rng = np.random.default_rng(seed)
    angle = np.linspace(0.0, 1.2, n)
    xyz = np.c_[1.5 + 0.8 * np.cos(angle), 0.3 + 0.8 * np.sin(angle), np.full(n, 0.95)]
    rot = Rotation.from_euler("z", (angle + rng.normal(0, 0.01, n))[:, None]) * Rotation.from_euler(
        "y", 90, degrees=True
    )
    stamps = T0 + np.arange(n, dtype=np.int64) * 66_666_667
    return stamps, xyz, rot.as_quat()


def _check(path, stamps, xyz, quat):
    traj = evo_io.read_tum_trajectory_file(str(path))
    assert traj.num_poses == len(stamps)
    np.testing.assert_allclose(traj.timestamps, stamps / 1e9, rtol=0, atol=1e-6)
    np.testing.assert_allclose(traj.positions_xyz, xyz, atol=1e-6)
    wxyz = traj.orientations_quat_wxyz
    # the same rotation (q and -q are one), evo's w-first against our w-last
    dots = np.abs(np.sum(wxyz * np.c_[quat[:, 3], quat[:, :3]], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-7)


def test_human_handle_trajectory_round_trips_through_evo(tmp_path, cli):
    stamps, xyz, quat = _arc()
    order = np.random.default_rng(0).permutation(len(stamps))  # rows out of order
    df = TRAJECTORY.complete(
        [
            {
                "stamp_ns": stamps[i],
                "x": xyz[i, 0],
                "y": xyz[i, 1],
                "z": xyz[i, 2],
                **{f"handle_q{k}": quat[i, j] for j, k in enumerate("xyzw")},
                "source": "human_demo",
            }
            for i in order
        ]  # fmt: skip
    )
    write_table(df, tmp_path / "trajectory.parquet", TRAJECTORY)
    code, out, err = cli("export-tum", tmp_path, "--out", tmp_path / "h.tum", "--json")
    assert code == 0, err
    res = json.loads(out)
    assert (
        res["poses"] == len(stamps) and res["orientation"] == "handle_q" and res["pose"] == "handle"
    )
    _check(tmp_path / "h.tum", stamps, xyz, quat)


def test_robot_trajectory_takes_the_palm_orientation(tmp_path, cli):
    stamps, xyz, quat = _arc(seed=5)
    df = TRAJECTORY.complete(
        [
            {
                "stamp_ns": t,
                "x": p[0],
                "y": p[1],
                "z": p[2],
                "palm_x": p[0] - 0.07,
                "palm_y": p[1],
                "palm_z": p[2],
                "palm_qx": q[0],
                "palm_qy": q[1],
                "palm_qz": q[2],
                "palm_qw": q[3],
                "source": "robot_fk",
            }
            for t, p, q in zip(stamps, xyz, quat, strict=True)
        ]  # fmt: skip
    )
    write_table(df, tmp_path / "t.parquet", TRAJECTORY)
    code, out, err = cli("export-tum", tmp_path / "t.parquet", "-o", tmp_path / "h.tum", "--json")
    assert code == 0, err
    assert json.loads(out)["orientation"] == "palm_q"
    _check(tmp_path / "h.tum", stamps, xyz, quat)
    code, out, err = cli("export-tum", tmp_path / "t.parquet", "-o", tmp_path / "p.tum",
                         "--pose", "palm")  # fmt: skip
    assert code == 0, err
    _check(tmp_path / "p.tum", stamps, xyz - [0.07, 0, 0], quat)


def test_camera_track_leaves_out_frames_without_tf(tmp_path, cli):
    stamps, xyz, quat = _arc(n=12, seed=7)
    rows = []
    for i, (t, p, q) in enumerate(zip(stamps, xyz, quat, strict=True)):
        known = i not in (2, 9)
        rows.append({"stamp_ns": t, "depth_stamp_ns": t, "dt_ms": 0.0, "frame_id": "cam",
                     "width": 640, "height": 480, "depth_encoding": "16UC1",
                     "depth_valid_ratio": 1.0, "depth_median_m": 1.0,
                     "fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0,
                     **{f"cam_{k}": (v if known else np.nan) for k, v in zip("xyz", p, strict=True)},
                     **{f"cam_q{k}": (v if known else np.nan) for k, v in zip("xyzw", q, strict=True)},
                     "tf_status": "ok" if known else "no tf"})  # fmt: skip
    write_table(FRAMES.complete(rows), tmp_path / "frames.parquet", FRAMES)
    code, out, err = cli("export-tum", tmp_path, "-o", tmp_path / "c.tum", "--pose", "camera",
                         "--json")  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["dropped"] == 2
    keep = np.ones(len(stamps), bool)
    keep[[2, 9]] = False
    _check(tmp_path / "c.tum", stamps[keep], xyz[keep], quat[keep])


def test_bad_sources_are_one_line_errors(tmp_path, cli):
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    code, _, err = cli("export-tum", tmp_path / "junk.parquet", "-o", tmp_path / "x.tum")
    assert code == 3 and "not a readable Parquet file" in err and "Traceback" not in err
    code, _, err = cli("export-tum", tmp_path / "none", "-o", tmp_path / "x.tum")
    assert code == 3 and "no such file" in err
    write_table(TRAJECTORY.complete([]), tmp_path / "empty.parquet", TRAJECTORY)
    code, _, err = cli("export-tum", tmp_path / "empty.parquet", "-o", tmp_path / "x.tum")
    assert code == 3 and "no row with a position" in err
    assert not (tmp_path / "x.tum").exists()
