"""The default pipeline runs on its own detections: the simulator's truth is never an input (only a
score), the report says which boxes were used, and a log without any detection says so."""

from __future__ import annotations

import json
import shutil

import pandas as pd

from doorlog.outputs import GraspSummary
from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.pipeline.engine import Pipeline

UP_TO_GRASP = {"ingest", "detect", "grasp", "report"}


def _cut(p: Pipeline, keep: set[str]) -> Pipeline:
    return Pipeline(p.name, tuple(s for s in p.stages if s.spec.name in keep), p.log_config)


def test_truth_beside_the_log_changes_nothing(sim_log, tmp_path):
    log = sim_log("cabinet-left", seed=3, duration=6.0, fps=1.0)
    bare = tmp_path / "bare" / "session.mcap"
    bare.parent.mkdir()
    shutil.copy(log, bare)  # the same log, no truth beside it
    pipe = _cut(load_pipeline("default"), UP_TO_GRASP)
    a, b = tmp_path / "with_truth", tmp_path / "without"
    for out, lg in ((a, log), (b, bare)):
        res = run_pipeline(pipe, lg, out)
        assert all(r.status == "done" for r in res.records), res.records
    for t in ("detections", "features", "grasps", "ik"):
        da, db = pd.read_parquet(a / f"{t}.parquet"), pd.read_parquet(b / f"{t}.parquet")
        timing = ["ik_ms"] if t == "ik" else []  # wall time of each solve
        pd.testing.assert_frame_equal(da.drop(columns=timing), db.drop(columns=timing))
    g = pd.read_parquet(a / "grasps.parquet")
    assert set(g["source"]) <= {"detector", "proposal"}
    assert GraspSummary.load(a).boxes == "detections"
    assert "`boxes: detections`" in (a / "report.md").read_text()
    assert "grasp" in json.loads((a / "scores.json").read_text())  # truth only scores
    # the ablation, asked for: the simulator's boxes
    res = run_pipeline(_cut(load_pipeline("default", {"grasp": {"boxes": "truth"}}), UP_TO_GRASP),
                       log, tmp_path / "truth")  # fmt: skip
    assert all(r.status == "done" for r in res.records)
    assert set(pd.read_parquet(tmp_path / "truth" / "grasps.parquet")["source"]) <= {"truth"}
    assert "`boxes: truth`" in (tmp_path / "truth" / "report.md").read_text()


def test_a_log_without_detections_says_so(sim_log, tmp_path):
    log = sim_log("drawer", seed=3, duration=6.0, fps=1.0)
    pipe = load_pipeline("default", {"detect": {"conf": 1.0}})  # no box scores 1
    res = run_pipeline(pipe, log, tmp_path / "out")
    status = {r.stage: r.status for r in res.records}
    assert status["grasp"] == "done" and "failed" not in status.values(), res.records
    grasp = next(r for r in res.records if r.stage == "grasp")
    assert any("no detections" in w for w in grasp.warnings)
    s = GraspSummary.load(tmp_path / "out")
    assert s.status == "no detections" and s.frames > 0 and s.ok_grasps == 0
    assert "no detections" in (tmp_path / "out" / "report.md").read_text()


def test_a_detector_for_another_class_list(sim_log, tmp_path):
    import numpy as np
    import pytest

    from doorlog.detect.logs import detect_log
    from doorlog.errors import DoorlogError

    log = sim_log("drawer", seed=3, duration=6.0, fps=1.0)

    class Boxes:  # one box of each of the model's classes in every image
        def __init__(self, n):
            self.boxes = np.tile([10.0, 10.0, 50.0, 60.0], (n, 1))
            self.scores = np.full(n, 0.9)
            self.classes = np.arange(n)

    def detector(names):
        return lambda imgs: [Boxes(len(names)) for _ in imgs]

    other = ["person", "car"]
    with pytest.raises(DoorlogError, match="none of door, handle"):
        detect_log(log, tmp_path / "a.parquet", detector=detector(other), class_names=other)
    warned: list[str] = []
    mixed = ["Cabinet Door", "person"]
    df = detect_log(log, tmp_path / "b.parquet", detector=detector(mixed), class_names=mixed,
                    warn=warned.append)  # fmt: skip
    assert set(df["class"]) == {"cabinet_door"}  # canonical names; the unknown class dropped
    assert any("person" in w and "dropped" in w for w in warned)
    assert any("no class door, handle" in w for w in warned)


def test_six_frames_of_doors_and_drawers_from_the_default_detector(tmp_path):
    """A 6-frame log (cabinet doors and drawers, a scene no training data came from): every
    handle in view gets ok grasps from the default detector and the geometry alone; with the
    door boxes taken away, the handles still get them (door planes from depth rings)."""
    from doorlog.geometry.detections import load_detections, table_source
    from doorlog.geometry.stage import run_stage
    from doorlog.report.scores import grasp_scores, match_handles
    from doorlog.schemas import DETECTIONS, TRUTH_DOORS, read_table, write_table
    from doorlog.sim.simulate import SimOptions, simulate
    from doorlog.sim.truth import read_truth_boxes, truth_paths

    log = tmp_path / "six.mcap"
    simulate(SimOptions("drawer", seed=40001, duration=5.0, fps=1.0), out=log)
    tp = truth_paths(log)
    boxes, doors = read_truth_boxes(tp["boxes"]), read_table(tp["doors"], TRUTH_DOORS)
    assert boxes.stamp_ns.nunique() == 6
    res = run_pipeline(_cut(load_pipeline("default"), {"ingest", "detect", "grasp"}), log,
                       tmp_path / "out")  # fmt: skip
    assert all(r.status == "done" for r in res.records), res.records
    g = pd.read_parquet(tmp_path / "out" / "grasps.parquet")
    s = grasp_scores(g, boxes, doors)
    assert s["handles_in_view"] >= 2 and s["missed"] == 0, s
    assert s["median_position_error_m"] < 0.02, s
    # the same detections without any door box: the handles are segmented on depth rings
    det = pd.read_parquet(tmp_path / "out" / "detections.parquet")
    no_doors = write_table(det[det["class"] == "handle"], tmp_path / "handles.parquet", DETECTIONS)
    r = run_stage(log, table_source(load_detections(no_doors)), solve_ik=False)
    ok = r.grasps[r.grasps.status == "ok"].copy()
    ok["truth"] = match_handles(ok, boxes)
    feats = r.features.set_index(["stamp_ns", "det_index"])
    keys = zip(ok.stamp_ns, ok.det_index, strict=True)
    planes = {feats.loc[k, "handle_plane"] for k in keys}
    assert planes == {"ring"}
    found = set(ok.truth) - {""}
    assert len(found) >= 2 and not ok.door_class.astype(bool).any()
