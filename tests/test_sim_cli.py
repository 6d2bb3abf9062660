"""``doorlog simulate`` for every scenario at a small size, bad input, atomic output, config
defaults and scene-seed reuse."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from doorlog.errors import ConfigError
from doorlog.sim.config import DEFAULT_CONFIG_PATH, SimConfig, config_from_dict, load_config
from doorlog.sim.scene import SCENARIOS, build_scene
from doorlog.sim.simulate import SimOptions, simulate
from doorlog.sim.truth import door_table, truth_paths

CLI = [sys.executable, "-c", "from doorlog.cli.main import main; main()"]
SMALL = ["--duration", "1.5", "--fps", "2", "--width", "160", "--height", "120"]


def _run(args, **kw):
    return subprocess.run(CLI + args, capture_output=True, text=True, timeout=120,
                          env={"DOORLOG_QUIET": "1", "PATH": ""}, **kw)  # fmt: skip


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_simulate_each_scenario(tmp_path, scenario):
    out = tmp_path / f"{scenario}.mcap"
    r = _run(["simulate", "--scenario", scenario, "--out", str(out), "--seed", "1"] + SMALL)
    assert r.returncode == 0, r.stderr
    assert out.is_file() and out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    paths = truth_paths(out)
    assert all(p.is_file() for p in paths.values())
    traj = pd.read_parquet(paths["trajectory"])
    doors = pd.read_parquet(paths["doors"])
    target = doors[doors.is_target].iloc[0]
    assert traj.door_id.iloc[0] == target.door_id
    assert traj.door_q.iloc[-1] == pytest.approx(target.opening)
    assert traj.actor.iloc[0] == ("human" if scenario.startswith("human") else "robot")
    base = traj[["base_x", "base_y", "base_yaw"]].to_numpy()
    if scenario == "human-demo":
        assert np.ptp(base, axis=0).max() == 0  # the robot stands still and watches
    if scenario == "human-demo-moving":
        assert np.ptp(base[:, :2], axis=0).max() > 0.05  # the base drives
    expect = {"drawer": "prismatic", "cabinet-left": "left", "cabinet-right": "right",
              "refrigerator": "refrigerator_door", "room-door": "door"}  # fmt: skip
    if scenario in expect:
        assert expect[scenario] in (target.joint, target.hinge_side, target.cls)
    assert list(tmp_path.glob(".*.tmp")) == []


def test_human_demo_moving_camera_moves_and_tf_can_be_dropped(tmp_path):
    from doorlog.io import open_log

    out = tmp_path / "hd.mcap"
    r = _run(["simulate", "--scenario", "human-demo-moving", "--out", str(out), "--no-tf"] + SMALL)
    assert r.returncode == 0, r.stderr
    topics = set(open_log(out).summary().topics)
    assert "/tf" not in topics and "/tf_static" not in topics
    assert "/hsrb/head_rgbd_sensor/rgb/image_rect_color" in topics
    boxes = pd.read_parquet(truth_paths(out)["boxes"])
    cams = boxes.groupby("frame")[["cam_x", "cam_y", "cam_qz"]].first().to_numpy()
    assert np.ptp(cams, axis=0).max() > 0.02


def test_unknown_scenario_is_one_line_exit_3(tmp_path):
    out = tmp_path / "x.mcap"
    r = _run(["simulate", "--scenario", "garage", "--out", str(out)])
    assert r.returncode == 3
    assert len(r.stderr.strip().splitlines()) == 1 and "unknown scenario" in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("text, words", [
    ("camera:\n  fpz: 3\n", "unknown key"),
    ("camera:\n  fps: fast\n", "expected a number"),
    ("scene:\n  revolute_radius: [0.9, 0.3]\n", "low > high"),
    ("session: [1, 2\n", "not valid YAML"),
])  # fmt: skip
def test_bad_config_is_one_line_exit_3(tmp_path, text, words):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    out = tmp_path / "x.mcap"
    r = _run(["simulate", "--scenario", "drawer", "--out", str(out), "--config", str(cfg)])
    assert r.returncode == 3, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr
    assert not out.exists()


def test_config_file_equals_dataclass_defaults():
    assert load_config(DEFAULT_CONFIG_PATH) == SimConfig()
    assert load_config(None) == SimConfig()
    with pytest.raises(ConfigError):
        config_from_dict({"scene": {"target_hinge": "middle"}})
    cfg = config_from_dict({"scene": {"target_hinge": "left"}, "camera": {"fps": 5}})
    assert cfg.scene.target_hinge == "left" and cfg.camera.fps == 5.0


def test_config_sets_the_target_door(tmp_path):
    cfg = config_from_dict({"scene": {"target_hinge": "left", "target_opening": 0.5,
                                      "target_push": True, "target_handle": "knob"}})  # fmt: skip
    scene = build_scene(3, cfg.scene, target="room_door")
    d = scene.door("room_door")
    assert (d.hinge, d.opening, d.push, d.handle.type) == ("left", 0.5, True, "knob")


def test_killed_run_leaves_no_valid_looking_log(tmp_path, monkeypatch):
    from doorlog.sim import render

    calls = {"n": 0}
    orig = render.Renderer.render

    def boom(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return orig(self, *a, **k)

    monkeypatch.setattr(render.Renderer, "render", boom)
    out = tmp_path / "killed.mcap"
    with pytest.raises(KeyboardInterrupt):
        simulate(SimOptions("drawer", duration=2.0, fps=3, width=64, height=48), None, out)
    assert list(tmp_path.iterdir()) == []


def test_scene_seed_reuses_the_room(tmp_path):
    a = door_table(build_scene(11), "room_door", False)
    b = door_table(build_scene(11), "drawer_1", False)
    c = door_table(build_scene(12), "room_door", False)
    geo = ["door_id", "cls", "joint", "hinge_side", "radius", "handle_x", "handle_y", "handle_z",
           "axis_x", "axis_y", "axis_z", "handle_type"]  # fmt: skip
    pd.testing.assert_frame_equal(a[geo], b[geo])
    assert not np.allclose(a.handle_x, c.handle_x)
    # two sessions with one scene seed and different session seeds: same doors
    outs = []
    for seed in (1, 2):
        out = tmp_path / f"s{seed}.mcap"
        simulate(SimOptions("human-demo", seed=seed, scene_seed=11, duration=1.0, fps=1, width=64,
                            height=48), None, out)  # fmt: skip
        outs.append(pd.read_parquet(truth_paths(out)["doors"]))
    pd.testing.assert_frame_equal(outs[0][geo], outs[1][geo])
    assert {d.id for d in build_scene(11).doors} >= {"room_door", "cabinet_left", "cabinet_right",
                                                      "drawer_0", "refrigerator"}  # fmt: skip


def test_every_scene_has_radii_in_range():
    for seed in range(20):
        for d in build_scene(seed).doors:
            if d.joint == "revolute":
                assert 0.3 - 1e-9 <= d.radius() <= 0.9 + 1e-9, (seed, d.id, d.radius())


def test_output_does_not_depend_on_worker_processes(tmp_path):
    from doorlog.io import open_log
    from doorlog.sim.simulate import TOPIC_DEPTH, TOPIC_RGB

    frames = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}.mcap"
        simulate(SimOptions("room-door", seed=3, duration=1.0, fps=3, width=96, height=72,
                            workers=workers), None, out)  # fmt: skip
        frames.append([m.data.data for m in open_log(out).messages([TOPIC_RGB, TOPIC_DEPTH])])
    assert len(frames[0]) == len(frames[1]) == 8
    for a, b in zip(*frames, strict=True):
        np.testing.assert_array_equal(a, b)
