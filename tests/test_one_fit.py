"""One fit per door: the replan stage plans on the articulation stage's model."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from doorlog.articulation.models import model_from_params
from doorlog.outputs import ArticulationResult
from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.report.scores import articulation_scores
from doorlog.sim.truth import truth_paths

ROBOT_SCENARIOS = ["drawer", "cabinet-left", "cabinet-right", "refrigerator", "room-door"]


@pytest.mark.parametrize("scenario", ROBOT_SCENARIOS)
def test_replan_uses_the_articulation_model(sim_log, tmp_path, scenario):
    out = tmp_path / "out"
    res = run_pipeline(load_pipeline("default"), sim_log(scenario), out)
    assert res.ok, [(r.stage, r.reason) for r in res.records if r.status not in ("done", "cached")]
    art = json.loads((out / "articulation.json").read_text())
    rep = pd.read_parquet(out / "replan_summary.parquet").iloc[0]
    assert art["model"] in ("prismatic", "revolute")
    # a collision-free path: verified, or off the floor the camera saw (unverified, docs/manip.md)
    assert rep.status == "ok" or rep.status.startswith("unverified: "), rep.status
    assert rep.planner in ("projection", "ompl") and rep.collision_status == "ok"
    path = pd.read_parquet(out / "replan.parquet")
    assert (np.minimum(path.panel_clearance_m, path.scene_clearance_m) >= 0.03 - 1e-9).all()
    assert (path.clearance_m >= 0.03 - 1e-9).all() == (rep.status == "ok")
    assert path.ok.all()
    assert rep.model == art["model"]
    assert rep.posterior == pytest.approx(art["posterior"][art["model"]], abs=0)
    # the planned opening is the executed one measured with that very model
    traj = pd.read_parquet(out / "trajectory.parquet")
    open_ns = pd.read_parquet(out / "unlatch.parquet").open_ns.iloc[0]
    pts = traj[traj.stamp_ns >= open_ns][["x", "y", "z"]].to_numpy()
    q = model_from_params(art["model"], art["params"]).configuration(pts)
    assert abs(rep.amount) == pytest.approx(float(np.ptp(q)), rel=1e-9)
    assert rep.kind == art["model"]
    if art["model"] == "revolute":  # the hand's turn pins the hinge (docs/articulation.md)
        assert art["refined"]["by"] == "hand_orientation"
        doors = pd.read_parquet(truth_paths(sim_log(scenario))["doors"])
        s = articulation_scores(ArticulationResult.from_json(art), doors[doors.is_target].iloc[0])
        assert s["axis_error_deg"] < 1.0 and s["hinge_error_m"] < 0.015, s


def test_replan_follows_the_articulation_config(sim_log, tmp_path):
    """A user's articulation config changes the model, and replan follows it (not a refit)."""
    out = tmp_path / "out"
    log = sim_log("cabinet-left")
    run_pipeline(load_pipeline("default"), log, out)
    only_line = {"articulation": {"config": {"max_radius": 0.1}}}  # no hinge that close
    res = run_pipeline(load_pipeline("default", only_line), log, out)
    status = {r.stage: r.status for r in res.records}
    assert status["articulation"] == status["replan"] == "done"
    assert json.loads((out / "articulation.json").read_text())["model"] == "prismatic"
    assert pd.read_parquet(out / "replan_summary.parquet").model.iloc[0] == "prismatic"


def test_replan_without_camera_poses_is_unchecked_not_ok(sim_log, tmp_path):
    """No camera pose (no TF): no scene map, so the path is not presented as collision-free."""
    from doorlog.manip.stage import run_replan
    from doorlog.schemas import FRAMES, read_table, write_table

    out = tmp_path / "out"
    log = sim_log("drawer")
    run_pipeline(load_pipeline("default"), log, out)
    frames = read_table(out / "frames.parquet", FRAMES)
    frames["cam_x"] = np.nan
    write_table(frames, out / "frames.parquet", FRAMES)
    res = run_replan(out, log=log)
    rep = pd.read_parquet(out / "replan_summary.parquet").iloc[0]
    assert rep.collision_status.startswith("no camera poses")
    assert rep.status.startswith("unchecked for collisions: no camera poses"), rep.status
    assert res.summary["status"] == rep.status
