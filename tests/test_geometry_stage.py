"""The grasp stage on logs: tables, statuses, CLI, config, and one short simulated session."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from logfactory import T0, write_ros2_bag

from doorlog.config import FrameConfig, LogConfig
from doorlog.detect.classes import DOOR_CLASSES
from doorlog.errors import ConfigError
from doorlog.geometry.config import GraspConfig, load_grasp_config
from doorlog.geometry.detections import load_detections, load_truth_boxes, table_source, truth_path
from doorlog.geometry.stage import run_stage
from doorlog.schemas import FEATURES, GRASPS, IK

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> Path:
    """The test-log factory's 10-frame session: 64x48 depth, a plane 1 m ahead, TF."""
    folder = tmp_path_factory.mktemp("glog") / "bag"
    write_ros2_bag(folder)
    return folder


def _dets(path: Path, n: int = 10) -> Path:
    rows = []
    for i in range(n):
        s = T0 + i * 100_000_000
        rows += [
            {"stamp_ns": s, "class": "door", "score": 0.9, "x1": 0, "y1": 4, "x2": 64, "y2": 48},
            {
                "stamp_ns": s,
                "class": "handle",
                "score": 0.8,
                "x1": 20,
                "y1": 20,
                "x2": 40,
                "y2": 26,
            },
            {"stamp_ns": s, "class": "door", "score": 0.3, "x1": 100, "y1": 0, "x2": 120, "y2": 9},
        ]
    df = pd.DataFrame(rows).astype({"stamp_ns": "int64"})
    df.to_parquet(path)
    return path


def test_config_yaml_equals_defaults(tmp_path):
    assert load_grasp_config(REPO / "configs" / "grasp.yaml") == GraspConfig()
    p = tmp_path / "c.yaml"
    p.write_text("filters:\n  voxel_size: 0.02\n")
    assert load_grasp_config(p).filters.voxel_size == 0.02
    p.write_text("filters:\n  voxel: 0.02\n")
    with pytest.raises(ConfigError):
        load_grasp_config(p)


def test_stage_tables_and_statuses(small_log, tmp_path):
    src = table_source(load_detections(_dets(tmp_path / "d.parquet")))
    res = run_stage(small_log, src, GraspConfig())
    f, g, ik = res.features, res.grasps, res.ik
    assert list(f.columns) == FEATURES.names and list(g.columns) == GRASPS.names
    assert list(ik.columns) == IK.names
    assert len(f) == 30 and len(g) == 10 and res.frames == 10
    doors = f[f["class"] == "door"]
    ok = doors[doors.status == "ok"]
    assert len(ok) == 10 and set(doors[doors.status != "ok"].status) == {"box outside image"}
    # the plane is 1 m ahead of the camera (depth 1000 + 10 i mm): normal along the optical axis
    assert np.allclose(ok[["normal_cam_x", "normal_cam_y", "normal_cam_z"]], [0, 0, 1], atol=1e-3)
    assert np.allclose(ok.centroid_cam_z, 1.0 + 0.01 * np.arange(10), atol=2e-3)
    assert ok.normal_odom_x.notna().all() and (ok.inlier_ratio > 0.99).all()
    # a flat plane has no handle in front of it
    assert g.status.str.startswith("no handle points").all() and (g.handle_id == -1).all()
    assert len(ik) == 0


def test_missing_tf_is_a_status(small_log, tmp_path):
    src = table_source(load_detections(_dets(tmp_path / "d.parquet")))
    lcfg = LogConfig(frames=FrameConfig(camera_frame="no_such_frame"))
    res = run_stage(small_log, src, GraspConfig(), lcfg)
    ok_geom = res.features[res.features["class"] == "door"].head(1)
    assert ok_geom.status.iloc[0] == "no tf"
    assert ok_geom.detail.iloc[0].startswith("unknown frame 'no_such_frame'")
    assert np.isfinite(ok_geom.normal_cam_z.iloc[0]) and np.isnan(ok_geom.normal_odom_z.iloc[0])


def test_cli_grasp_and_ik(cli, small_log, tmp_path):
    d = _dets(tmp_path / "d.parquet")
    code, out, err = cli("grasp", small_log, "--out", tmp_path / "o", "--detections", d, "--json")
    assert code == 0, err
    for name in ("features", "grasps", "ik"):
        assert (tmp_path / "o" / f"{name}.parquet").is_file()
    doc = json.loads(out)  # one document: the summary json plus the counts
    grasps = pd.read_parquet(tmp_path / "o" / "grasps.parquet")
    assert doc["ok_grasps"] == int((grasps.status == "ok").sum()) and doc["boxes"] == "detections"
    assert doc["ik_tracks"] == len(pd.read_parquet(tmp_path / "o" / "ik.parquet"))
    code, out, err = cli("ik", "--json", "--", "1.2", "0.0", "0.8", "0.5", "0.5", "0.5", "0.5")
    assert code == 0, err
    r = json.loads(out)
    assert r["reachable"] and r["position_error_m"] < 1e-3 and "arm_lift_joint" in r["joints"]
    code, out, err = cli("ik", "--", "1.2", "0.0", "3.0", "0.5", "0.5", "0.5", "0.5")
    assert code == 0 and out.startswith("unreachable")
    # negative numbers are values without "--"; the same pose either way
    pose = ("2.1", "0.86", "0.72", "-0.707", "0", "0", "0.707")
    code, out, err = cli("ik", "--json", *pose)
    assert code == 0, err
    assert json.loads(out)["joints"] == json.loads(cli("ik", "--json", "--", *pose)[1])["joints"]


def test_cli_bad_inputs(cli, small_log, tmp_path):
    o = tmp_path / "o"
    code, _, err = cli("grasp", small_log, "--out", o, "--detections", tmp_path / "none.parquet")
    assert code == 3 and "not found" in err
    pd.DataFrame({"stamp_ns": [1], "class": ["door"]}).to_parquet(tmp_path / "bad.parquet")
    code, _, err = cli("grasp", small_log, "--out", o, "--detections", tmp_path / "bad.parquet")
    assert code == 3 and "missing column" in err
    code, _, err = cli("grasp", small_log, "--out", o, "--weights", tmp_path / "w.pt")
    assert code == 3 and "not found" in err
    code, _, err = cli("ik", "--", "1", "2", "3")
    assert code == 3


def test_table_source_matches_nearby_stamps(tmp_path):
    boxes = load_detections(_dets(tmp_path / "d.parquet", n=2))
    src = table_source(boxes, tolerance_ns=1000)
    assert len(src(T0, None)) == 3 and len(src(T0 + 500, None)) == 3
    assert src(T0 + 50_000_000, None) == []


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    sim = pytest.importorskip("doorlog.sim.simulate")
    path = tmp_path_factory.mktemp("gsim") / "cabinet-left_1.mcap"
    sim.simulate(sim.SimOptions("cabinet-left", seed=1, duration=1.0, fps=4.0), out=path)
    return path


def test_simulated_session_accuracy(sim_log):
    truth = pd.read_parquet(truth_path(sim_log))
    boxes = load_truth_boxes(truth_path(sim_log))
    cfg = GraspConfig()  # per-frame geometry: no track confirmation in this few-frame session
    cfg = dataclasses.replace(cfg, tracks=dataclasses.replace(cfg.tracks, min_frames=1))
    res = run_stage(sim_log, table_source(boxes), cfg)
    t = truth.set_index(["stamp_ns", "object_id"])
    g = res.grasps.join(t[["cx", "cy", "cz"]], on=["stamp_ns", "object_id"])
    # every handle box of every frame has a grasp row, and most are ok
    n_handles = {s: sum(d.cls == "handle" for d in b) for s, b in boxes.items()}
    per_frame = g.groupby("stamp_ns").size().to_dict()
    assert per_frame == {s: n for s, n in n_handles.items() if n} and max(n_handles.values()) > 1
    ok = g[g.status == "ok"]
    seen = g[~g.status.isin(["handle cut by the image border", "occluded by the robot"])]
    assert len(ok) >= 0.8 * len(seen) and len(ok) >= 5
    err = np.linalg.norm(ok[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
                         - ok[["cx", "cy", "cz"]].to_numpy(float), axis=1)  # fmt: skip
    assert np.median(err) < 0.015
    f = res.features[res.features["class"].isin(DOOR_CLASSES) & (res.features.status == "ok")]
    f = f.join(t[["nx", "ny", "nz"]], on=["stamp_ns", "object_id"])
    cos = np.sum(f[["normal_odom_x", "normal_odom_y", "normal_odom_z"]].to_numpy(float)
                 * f[["nx", "ny", "nz"]].to_numpy(float), axis=1)  # fmt: skip
    assert np.median(np.degrees(np.arccos(np.clip(cos, -1, 1)))) < 3.0
    # one track per still handle (the opened one moves fast in this 1 s session), never two
    # handles in one track; every track's average grasp is reachable
    per = ok[ok.object_id != "cabinet_left/handle"].groupby("object_id").handle_id.nunique()
    assert (per == 1).all(), per
    assert (ok.groupby("handle_id").object_id.nunique() == 1).all()
    assert res.ik.reachable.all() and (res.ik.position_error_m < 1e-3).all()
    grasp_q = ok[["grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw"]].to_numpy(float)
    assert np.allclose(np.linalg.norm(grasp_q, axis=1), 1.0)


def test_literal_thesis_options_run(small_log, tmp_path):
    src = table_source(load_detections(_dets(tmp_path / "d.parquet", n=2)))
    cfg = GraspConfig()
    cfg = dataclasses.replace(
        cfg, filters=dataclasses.replace(cfg.filters, order="literal"),
        handle=dataclasses.replace(cfg.handle, segmentation="roi", depth_offset=0.0),
    )  # fmt: skip
    res = run_stage(small_log, src, cfg, solve_ik=False)
    assert (res.features[res.features["class"] == "door"].stride == 1).all()
    with pytest.raises(ConfigError):
        run_stage(small_log, src, dataclasses.replace(
            cfg, filters=dataclasses.replace(cfg.filters, order="fast")))  # fmt: skip


def test_statuses_are_short_phrases_with_the_figures_apart():
    from doorlog.geometry.stage import split_status

    assert split_status("ok") == ("ok", "")
    assert split_status("too few points in box (12 < 30)") == ("too few points in box", "12 < 30")
    assert split_status("no tf: unknown frame 'cam' (known: odom)") == (
        "no tf",
        "unknown frame 'cam' (known: odom)",
    )
    assert split_status("door normal is vertical: no horizontal approach direction") == (
        "door normal is vertical",
        "no horizontal approach direction",
    )
