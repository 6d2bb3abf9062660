"""Knowledge across logs: door signatures and their association, the front size from door boxes,
session start stamps, and priors that a wrong kind does not mislead."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pandas as pd
import pytest

from doorlog.articulation import ArticulationConfig
from doorlog.articulation import simulate as asim
from doorlog.articulation.prior import PriorStore, incremental_with_prior
from doorlog.articulation.select import default_steps
from doorlog.articulation.semantic_map import SemanticMap
from doorlog.articulation.signature import DoorSignature, compare, front_kind
from doorlog.cli.simulate import parse_start
from doorlog.errors import ConfigError, DoorlogError
from doorlog.pipeline.knowledge import handle_quat, needed, series_config
from doorlog.pipeline.observed_door import front_size
from doorlog.sim.scene import build_scene
from doorlog.sim.simulate import session_start_ns
from doorlog.sim.truth import door_signature, door_table

CFG = ArticulationConfig()
TOL = CFG.match_tolerance()


def _truth_signatures(scene_seed: int) -> dict[str, DoorSignature]:
    """Every door of a simulated scene as perfect perception would see it."""
    table = door_table(build_scene(scene_seed), "", False)
    return {d.door_id: door_signature(d) for d in table.itertuples()}


def _noisy(sig: DoorSignature, rng: np.random.Generator, scale: float = 1.0) -> DoorSignature:
    """The same door observed again: the errors the robot sessions show (about 1 cm)."""
    from dataclasses import replace

    return replace(
        sig,
        handle=sig.handle + rng.normal(0, 0.008 * scale, 3),
        hinge=sig.hinge + rng.normal(0, 0.006 * scale, 3),
        radius=sig.radius + rng.normal(0, 0.004 * scale),
        width=sig.width + 0.02 + rng.normal(0, 0.01 * scale),
    )


def test_the_doors_of_one_scene_are_never_one_door():
    """The two leaves of a double cabinet (handles 10 cm apart) and the drawers of a column."""
    for seed in (3, 17, 123):
        sigs = list(_truth_signatures(seed).values())
        for i, a in enumerate(sigs):
            for b in sigs[i + 1 :]:
                dist, why = compare(a, b, TOL)
                assert dist == math.inf and why, (seed, a, b)


def test_a_door_observed_again_matches_itself_best():
    rng = np.random.default_rng(0)
    smap = SemanticMap()
    truth = _truth_signatures(41)
    for sig in truth.values():
        smap.add(np.vstack([sig.handle, sig.handle + 0.01]), sig.door_class, signature=sig)
    for door_id, sig in truth.items():
        found, dist, _ = smap.associate(_noisy(sig, rng))
        assert found is not None and found.signature is sig and dist <= 1.0, door_id


def test_the_map_table_agrees_with_compare():
    """The vectorised distances over many doors equal the one-pair comparison."""
    from doorlog.articulation.signature import SignatureTable

    rng = np.random.default_rng(5)
    sigs = [s for seed in range(60, 72) for s in _truth_signatures(seed).values()]
    sigs += [_noisy(s, rng, 2.0) for s in sigs[:30]]
    table = SignatureTable(sigs)
    for probe in sigs[::7] + [_noisy(s, rng) for s in sigs[:5]]:
        want = np.array([compare(probe, s, TOL)[0] for s in sigs])
        got = table.distances(probe, TOL)
        assert np.array_equal(np.isinf(want), np.isinf(got))
        assert np.allclose(want[np.isfinite(want)], got[np.isfinite(got)])
        assert np.isfinite(want).sum() >= 1  # the probe itself (or its source) at least


def test_why_a_door_is_not_a_revisit():
    sig = _truth_signatures(5)["cabinet_left"]
    from dataclasses import replace

    assert compare(sig, replace(sig, hinge_side="right"), TOL)[1].startswith("hinge_side differs")
    far = replace(sig, handle=sig.handle + [0.0, 0.2, 0.0], hinge=sig.hinge + [0.0, 0.2, 0.0])
    assert "differs" in compare(sig, far, TOL)[1]
    assert compare(sig, replace(sig, frame="map"), TOL)[1].startswith("frames differ")
    # what a run does not know does not veto a match
    assert compare(sig, replace(sig, width=math.nan, handle_orientation=""), TOL)[0] < 1e-9


def test_front_kind():
    assert front_kind("cabinet_door", 0.45, 0.25) == "drawer"
    assert front_kind("cabinet_door", 0.42, 0.80) == "cabinet_door"
    assert front_kind("cabinet_door", 0.42, math.nan) == "cabinet_door"
    assert front_kind("door", 0.9, 0.5) == "door"


def test_front_size_back_projects_the_box_onto_the_door_plane():
    """A 0.6 x 0.4 m door front 1.5 m away, turned 30 deg about the vertical: the box corners'
    rays meet the plane at the true width and height."""
    fx = fy = 500.0
    cx, cy, w, h = 319.5, 239.5, 640, 480
    yaw = math.radians(30)
    normal = np.array([math.sin(yaw), 0.0, math.cos(yaw)])  # optical frame, into the door
    right = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
    down = np.array([0.0, 1.0, 0.0])
    centre = np.array([0.1, -0.05, 1.5])
    corners = [centre + sx * 0.3 * right + sy * 0.2 * down for sx in (-1, 1) for sy in (-1, 1)]
    # the box through the midpoints of the front's sides (what the back-projection measures)
    mids = [centre - 0.3 * right, centre + 0.3 * right, centre - 0.2 * down, centre + 0.2 * down]
    u = [fx * p[0] / p[2] + cx for p in mids]
    v = [fy * p[1] / p[2] + cy for p in mids]
    assert all(0 < fx * p[0] / p[2] + cx < w for p in corners)
    doors = pd.DataFrame(
        {
            "stamp_ns": [1],
            "x1": [u[0]],
            "x2": [u[1]],
            "y1": [v[2]],
            "y2": [v[3]],
            "normal_cam_x": [normal[0]],
            "normal_cam_y": [normal[1]],
            "normal_cam_z": [normal[2]],
            "centroid_cam_x": [centre[0]],
            "centroid_cam_y": [centre[1]],
            "centroid_cam_z": [centre[2]],
        }
    )
    frames = pd.DataFrame(
        {
            "stamp_ns": [1],
            "fx": [fx],
            "fy": [fy],
            "cx": [cx],
            "cy": [cy],
            "width": [w],
            "height": [h],
        }  # fmt: skip
    )
    width, height = front_size(doors, frames)
    assert width == pytest.approx(0.6, abs=0.02)  # the box is axis-aligned, the front turned
    assert height == pytest.approx(0.4, abs=0.01)
    cut = doors.assign(y2=h - 1.0)  # the bottom at the image border: no height
    assert math.isnan(front_size(cut, frames)[1]) and not math.isnan(front_size(cut, frames)[0])


def test_session_start_stamps_follow_the_seeds():
    epoch = 1_700_000_000_000_000_000
    a = session_start_ns(epoch, 1, 5, "drawer")
    assert a == epoch + (86_400 + 5) * 10**9
    assert session_start_ns(epoch, 2, 5) > a > session_start_ns(epoch, 0, 3599, "room-door")
    assert session_start_ns(epoch, 1, 6, "drawer") != a
    assert session_start_ns(epoch, 1, 5, "cabinet-left") == a + 3600 * 10**9
    assert parse_start("1700000000000000000") == epoch
    assert parse_start("2023-11-14T22:13:20") == epoch
    assert parse_start("2023-11-15T00:13:20+02:00") == epoch
    when = dt.datetime(2026, 12, 18, 12, 0, tzinfo=dt.UTC)
    assert parse_start("2026-12-18T12:00:00Z") == int(when.timestamp()) * 10**9
    # every seed's session ends before ROS time (int32 seconds) runs out
    last = session_start_ns(epoch, 4_999, 3599, "human-demo-moving") + 600 * 10**9
    assert last < 2**31 * 10**9 and session_start_ns(epoch, 5_000, 0) == epoch
    for bad in ("yesterday", "-5", "99999999999999999999", "2040-01-01"):
        with pytest.raises(ConfigError, match="--start"):
            parse_start(bad)


def test_handle_quat_is_methods_handle_frame():
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(handle_quat(np.array([0.0, -1.0, 0.0]))).as_matrix()
    assert np.allclose(r[:, 2], [0, -1, 0]) and np.allclose(r[:, 0], [0, 0, 1])
    assert handle_quat(np.full(3, np.nan)) is None


def test_a_drawer_prior_for_a_hinged_door_is_overruled():
    """A hinged door evaluated against a store of drawers: the final model is the data's."""
    rng = np.random.default_rng(3)
    store = PriorStore(CFG)
    for _ in range(3):
        store.add(asim.drawer_in_handle_frame(60, 0.35, 0.003, rng).positions, "cabinet_door")
    assert len(store.entries["drawer"]) >= 1
    door = asim.door_in_handle_frame(90, 0.4, np.pi / 2, 0.003, True, rng).positions
    ns = default_steps(len(door), CFG.incremental_min_n)
    rcfg = series_config(CFG)
    helped = incremental_with_prior(door, "cabinet_door", store, ns, CFG, kind="drawer",
                                    report_cfg=rcfg)  # fmt: skip
    alone = incremental_with_prior(door, "cabinet_door", None, ns, CFG, report_cfg=rcfg)
    assert alone.best[-1] == helped.best[-1] == "revolute"
    assert needed(helped, "revolute") > 0


def test_a_matching_prior_settles_the_model_sooner():
    """A revisit: the door's own earlier opening makes a short prefix enough."""
    rng = np.random.default_rng(4)
    first = asim.door_in_handle_frame(90, 0.45, np.pi / 2, 0.003, True, rng).positions
    again = asim.door_in_handle_frame(90, 0.45, np.pi / 2, 0.003, True, rng).positions
    own = PriorStore(CFG)
    own.add(first, "door")
    ns = default_steps(len(again), CFG.incremental_min_n)
    rcfg = series_config(CFG)
    alone = incremental_with_prior(again, "door", None, ns, CFG, report_cfg=rcfg)
    helped = incremental_with_prior(again, "door", own, ns, CFG, report_cfg=rcfg)
    assert 0 < needed(helped, "revolute") <= needed(alone, "revolute") / 2


def test_an_old_map_is_refused(tmp_path):
    smap = SemanticMap()
    smap.add(asim.drawer_in_handle_frame(60, 0.35, 0.003, np.random.default_rng(1)).positions,
             "cabinet_door")  # fmt: skip
    p = smap.save(tmp_path / "map.parquet")
    back = SemanticMap.load(p)
    (rec,) = back.doors.values()
    assert rec.kind == "drawer" and rec.signature.model == "prismatic"
    pd.read_parquet(p).drop(columns=["kind", "hinge_side"]).to_parquet(tmp_path / "old.parquet")
    with pytest.raises(DoorlogError, match="not a semantic map"):
        SemanticMap.load(tmp_path / "old.parquet")


def test_ingest_records_odom_in_the_map_frame(sim_log, tmp_path):
    """A log whose TF has map -> odom: info.json holds it once a second, and a signature moved
    into the map frame lands where the map frame says."""
    import json

    import logfactory as lf

    from doorlog.io import msgs
    from doorlog.io.writer import TYPESTORE
    from doorlog.outputs import LogInfo
    from doorlog.pipeline import load_pipeline, run_pipeline
    from doorlog.pipeline.knowledge import to_map_frame

    src = sim_log("cabinet-left", 1, duration=3.0)
    yaw, off = 0.3, np.array([4.0, -2.0, 0.0])
    q = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])

    def add_map(topic, t, data):
        if topic != "/tf_static":
            return [(t, data)]
        m = TYPESTORE.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
        stamp = m.transforms[0].header.stamp.sec * 10**9 + m.transforms[0].header.stamp.nanosec
        extra = msgs.transform("map", "odom", off, q, stamp)
        msg = msgs.tf_message([*m.transforms, extra])
        return [(t, bytes(TYPESTORE.serialize_cdr(msg, "tf2_msgs/msg/TFMessage")))]

    log = tmp_path / "with_map.mcap"
    lf.rewrite_mcap(src, log, add_map)
    run_pipeline(load_pipeline("ingest"), log, tmp_path / "out")
    info = LogInfo.from_json(json.loads((tmp_path / "out" / "info.json").read_text()))
    assert 3 <= len(info.map_from_odom) <= 4  # one sample a second over 3 s
    t = to_map_frame(info, info.start_ns)
    assert np.allclose(t[:3, 3], off) and np.isclose(math.atan2(t[1, 0], t[0, 0]), yaw)
    sig = _truth_signatures(1)["cabinet_left"]
    moved = sig.transformed(t, "map")
    assert moved.frame == "map" and np.allclose(moved.handle, t[:3, :3] @ sig.handle + off)
    assert compare(moved, sig, TOL)[1].startswith("frames differ")
    # without a map frame nothing is recorded
    run_pipeline(load_pipeline("ingest"), src, tmp_path / "plain")
    plain = json.loads((tmp_path / "plain" / "info.json").read_text())
    assert plain["map_from_odom"] == []


def test_a_copied_log_is_learned_once(sim_log, tmp_path):
    """Two logs with the same start stamp (a file copied): one door, the copy's row says why."""
    import shutil

    from doorlog.pipeline.batch import run_batch

    corpus = tmp_path / "corpus"
    corpus.mkdir()
    shutil.copy(sim_log("cabinet-left"), corpus / "a.mcap")
    shutil.copy(sim_log("cabinet-left"), corpus / "b.mcap")
    run_batch([corpus], tmp_path / "batch")
    know = pd.read_parquet(tmp_path / "batch" / "knowledge.parquet")
    assert len(know) == 2 and know.start_ns.nunique() == 1
    first, copy = know.iloc[0], know.iloc[1]
    assert first.door_id and not first.revisit and first.prior == "none"
    assert first.model_without == first.model_with != ""  # no prior: the same series
    assert copy.door_id == "" and copy.status == f"same start stamp as {first.log_id}: not learned"
    assert len(pd.read_parquet(tmp_path / "batch" / "map.parquet")) == 1
    assert len(pd.read_parquet(tmp_path / "batch" / "priors.parquet")) == 1
    report = (tmp_path / "batch" / "report.md").read_text()
    assert "same start stamp as" in report and "| revisit |" in report
    # a log whose opened handle had no door box: not learned, and it says so
    from doorlog.pipeline.knowledge import update_knowledge

    folder = tmp_path / "batch" / "logs" / first.log_id
    grasps = pd.read_parquet(folder / "grasps.parquet")
    grasps.assign(door_class="").to_parquet(folder / "grasps.parquet")
    again = update_knowledge(tmp_path / "batch", list(know.log_id))
    assert again.status.iloc[0].startswith("door class unknown") and again.door_id.iloc[0] == ""
    assert len(pd.read_parquet(tmp_path / "batch" / "map.parquet")) == 0
