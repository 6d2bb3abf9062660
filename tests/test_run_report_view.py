"""The whole pipeline on simulated sessions: report, rerun recording, batches on both executors."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.schemas import TIMING_COLUMNS

SCENARIOS = [
    "drawer",
    "cabinet-left",
    "cabinet-right",
    "refrigerator",
    "room-door",
    "human-demo",
    "human-demo-moving",
]


@pytest.fixture(scope="module")
def processed(sim_log, tmp_path_factory):
    log = sim_log("cabinet-left", 1)
    out = tmp_path_factory.mktemp("run")
    res = run_pipeline(load_pipeline("default"), log, out)
    return log, out, res


def test_default_pipeline_report_and_scores(processed):
    log, out, res = processed
    assert [r.stage for r in res.records] == load_pipeline("default").names
    assert all(r.status == "done" for r in res.records), [(r.stage, r.reason) for r in res.records]
    report = (out / "report.md").read_text()
    assert "## Doors" in report and "## Scores against ground truth" in report
    scores = json.loads((out / "scores.json").read_text())
    assert scores["articulation"]["model"] == "revolute" and scores["articulation"]["model_correct"]
    assert scores["unlatch"]["mechanism_correct"] and scores["unlatch"]["direction_correct"]
    assert scores["trajectory"]["rms_m"] < 0.01
    assert scores["replan"]["status"] == "ok" or scores["replan"]["status"].startswith("unverified")
    assert scores["replan"]["planned_min_clearance_m"] is not None
    assert "## Replanned opening" in report
    for png in ("trajectory", "posterior", "wrench", "replan"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 1000


def test_recording_reads_back_with_rerun(processed):
    from recording_checks import check_recording

    log, out, _ = processed
    rows = check_recording(out / "recording.rrd", out, log)
    for entity in (
        "/world/trajectory",
        "/world/model",
        "/world/model/axis",
        "/world/handles",
        "/world/roi",
        "/world/plane",
        "/world/grasp_frames/0",
    ):
        assert rows[entity] > 0, entity
    feats = pd.read_parquet(out / "features.parquet")
    props = feats[feats.source == "proposal"]
    assert rows.get("/world/camera/image/proposals", 0) == props.stamp_ns.nunique()


def test_view_command_writes_a_recording(processed, cli, tmp_path):
    _, out, _ = processed
    code, stdout, err = cli("view", out, "--save", tmp_path / "x.rrd", "--every", "3")
    assert code == 0, err
    assert (tmp_path / "x.rrd").stat().st_size > 0 and "rerun" in stdout
    code, stdout, err = cli("view", out, "--save", tmp_path / "y.rrd", "--every", "3", "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["recording"] == str(tmp_path / "y.rrd") and doc["entries"] == sum(
        doc["per_entity"].values()
    )


def test_depth_at_a_lower_resolution_has_its_own_pinhole(processed, tmp_path):
    import numpy as np
    from rerun.chunk import RrdReader

    from doorlog.report.view import ViewOptions, build_recording

    log, out, _ = processed
    counts = build_recording(out, tmp_path / "half.rrd", log,
                             options=ViewOptions(depth_every=1, depth_scale=0.5))  # fmt: skip
    frames = pd.read_parquet(out / "frames.parquet")
    assert (
        counts["world/camera/depth/image"] == len(frames)
        and "world/camera/image/depth" not in counts
    )
    got = {}
    for chunk in RrdReader(tmp_path / "half.rrd").stream():
        if chunk.entity_path in ("/world/camera/depth", "/world/camera/image"):
            b = chunk.to_record_batch()
            got[chunk.entity_path] = (
                np.array(b.column("Pinhole:image_from_camera").to_pylist()[0][0]).reshape(3, 3).T,
                b.column("Pinhole:resolution").to_pylist()[0][0],
            )
        if chunk.entity_path == "/world/camera/depth/image":
            fmt = chunk.to_record_batch().column("DepthImage:format").to_pylist()[0][0]
    (k, (w, h)), (ks, (ws, hs)) = got["/world/camera/image"], got["/world/camera/depth"]
    assert (ws, hs) == (round(w / 2), round(h / 2)) and (fmt["width"], fmt["height"]) == (ws, hs)
    # a scaled pixel's centre sees along the ray of the full-resolution point it covers
    for u, v in ((0, 0), (ws - 1, hs - 1), (ws // 3, hs // 2)):
        ray_s = np.linalg.solve(ks, [u, v, 1.0])
        ray = np.linalg.solve(k, [(u + 0.5) * 2 - 0.5, (v + 0.5) * 2 - 0.5, 1.0])
        np.testing.assert_allclose(ray_s / ray_s[2], ray / ray[2], atol=1e-9)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a streamed save has none
def test_view_streams_to_a_running_viewer(processed, cli, tmp_path):
    """--connect sends the same recording to a rerun gRPC server (here a headless one that saves
    what it receives) as --save writes."""
    import os
    import signal
    import socket
    import subprocess
    import sys
    import time
    from pathlib import Path

    from recording_checks import read_recording

    rerun_bin = Path(sys.executable).parent / "rerun"
    if not rerun_bin.exists():
        pytest.skip("no rerun executable")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    received = tmp_path / "received.rrd"
    proc = subprocess.Popen([str(rerun_bin), "--port", str(port), "--save", str(received)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    try:
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        _, out, _ = processed
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        code, _, err = cli("view", out, "--save", tmp_path / "x.rrd", "--connect", url)
        assert code == 0, err
        # the server writes what it received after the sender has gone: wait until its file
        # stops growing (on a loaded machine it lagged by seconds, and Ctrl-C cut the tail)
        size, still = -1, 0
        for _ in range(300):
            now = received.stat().st_size if received.exists() else -1
            still = still + 1 if now == size and now > 0 else 0
            if still >= 10:
                break
            size = now
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # the server finishes the file on Ctrl-C
        proc.wait(timeout=30)
    got, want = read_recording(received)[0], read_recording(tmp_path / "x.rrd")[0]
    for rows in (got, want):  # the stream's own recording properties, not the recording's data
        rows.pop("/__properties", None)
    assert got == want and len(got) > 20
    code, _, err = cli("view", out, "--spawn", "--connect", url)
    assert code == 3 and "choose one" in err
    # nothing listens any more: a one-line error, and the file is written all the same
    code, _, err = cli("view", out, "--save", tmp_path / "z.rrd", "--connect", url)
    assert code == 3 and "no rerun viewer at" in err and (tmp_path / "z.rrd").stat().st_size > 0


def test_view_spawn_opens_the_written_file(processed, cli, tmp_path, monkeypatch):
    """--spawn starts the viewer on the finished file; a viewer that cannot start (no display)
    is a warning, not a lost recording."""
    import subprocess

    started = []

    class Viewer:
        def __init__(self, args, **kw):
            started.append(args)
            assert kw.get("start_new_session")

        def wait(self, timeout=None):
            return 1  # as rerun exits on a machine without a display

    monkeypatch.setattr(subprocess, "Popen", Viewer)
    _, out, _ = processed
    code, _, err = cli("view", out, "--save", tmp_path / "s.rrd", "--spawn")
    assert code == 0, err
    assert started and started[0][-1] == str(tmp_path / "s.rrd") and started[0][0].endswith("rerun")
    assert "viewer exited with code 1" in err and (tmp_path / "s.rrd").stat().st_size > 0


def test_batch_over_all_scenarios_same_on_both_executors(sim_log, tmp_path):
    from doorlog.pipeline.batch import run_batch

    corpus = tmp_path / "logs"
    corpus.mkdir()
    for s in SCENARIOS:
        src = sim_log(s, 2)
        for f in src.parent.glob(src.name.replace(".mcap", "") + "*"):
            shutil.copy(f, corpus / f.name)
    from doorlog.detect.infer import default_weights

    weights = tmp_path / "weights.pt"  # pinned: the same model for both executors
    shutil.copy(default_weights(), weights)
    tables = {}
    for executor in ("local", "ray"):
        out = tmp_path / executor
        overrides = {"detect": {"weights": str(weights)}}
        summary = run_batch([corpus], out, overrides=overrides, executor=executor, workers=2)

        per_log = summary[summary.stage == "(log)"]
        assert len(per_log) == len(SCENARIOS)
        assert not summary.reason.astype(str).str.contains("internal error").any()
        tables[executor] = {
            d.name: pd.read_parquet(d) for d in sorted((out / "datasets").iterdir())
        }
        assert (out / "knowledge.parquet").is_file() and (out / "report.md").is_file()
    assert tables["local"].keys() == tables["ray"].keys()
    for name, a in tables["local"].items():
        b = tables["ray"][name]
        key = [
            c
            for c in ("log_id", "stamp_ns", "det_index", "phase", "waypoint", "n")
            if c in a.columns
        ]
        a = a.assign(log_id=a.log_id.astype(str)).sort_values(key).reset_index(drop=True)
        b = b.assign(log_id=b.log_id.astype(str)).sort_values(key).reset_index(drop=True)
        drop = [c for c in TIMING_COLUMNS if c in a.columns]
        assert len(a) == len(b), (name, len(a), len(b))
        pd.testing.assert_frame_equal(a.drop(columns=drop), b.drop(columns=drop), check_like=True)
