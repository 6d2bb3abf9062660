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
