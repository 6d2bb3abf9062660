"""The pipeline engine: cache, --force, --from, resume after a kill; batches on both executors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import logfactory as lf
import pandas as pd
import pytest

from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.pipeline.batch import discover, run_batch


@pytest.fixture
def bag(tmp_path):
    lf.write_ros1_bag(tmp_path / "a.bag")
    return tmp_path / "a.bag"


def test_rerun_skips_finished_stages_and_force_reruns(bag, tmp_path):
    pipe = load_pipeline("default")
    out = tmp_path / "out"
    first = run_pipeline(pipe, bag, out)
    assert [r.status for r in first.records] == ["done"] * len(pipe.stages)
    mtime = (out / "frames.parquet").stat().st_mtime_ns
    second = run_pipeline(pipe, bag, out)
    assert [r.status for r in second.records] == ["cached"] * len(pipe.stages)
    assert (out / "frames.parquet").stat().st_mtime_ns == mtime
    third = run_pipeline(pipe, bag, out, force=True)
    assert [r.status for r in third.records] == ["done"] * len(pipe.stages)
    fourth = run_pipeline(pipe, bag, out, from_stage=pipe.names[0])
    assert fourth.records[0].status == "done"


def test_cache_key_follows_config_and_outputs(bag, tmp_path):
    out = tmp_path / "out"
    run_pipeline(load_pipeline("default"), bag, out)
    # a changed parameter invalidates the stage
    pipe2 = load_pipeline("default", {"ingest": {"log": {"frames": {"pair_tolerance_s": 0.05}}}})
    assert run_pipeline(pipe2, bag, out).records[0].status == "done"
    # a deleted output is rebuilt
    (out / "frames.parquet").unlink()
    assert run_pipeline(pipe2, bag, out).records[0].status == "done"
    assert (out / "frames.parquet").exists()


def test_bad_pipeline_and_config(tmp_path, cli, bag):
    p = tmp_path / "p.yaml"
    p.write_text("stages:\n  - name: nosuchstage\n")
    code, _, err = cli("run", bag, "--out", tmp_path / "o", "--pipeline", p)
    assert code == 3 and "unknown stage" in err
    c = tmp_path / "c.yaml"
    c.write_text("notastage: {}\n")
    code, _, err = cli("run", bag, "--out", tmp_path / "o", "--config", c)
    assert code == 3 and "notastage" in err
    code, _, err = cli("run", bag, "--out", tmp_path / "o", "--from", "nope")
    assert code == 3


def test_run_json_names_every_stage(tmp_path, cli, bag):
    code, out, err = cli("run", bag, "-o", tmp_path / "o", "--json")
    doc = json.loads(out)  # stdout is the one document; stage lines went to stderr
    assert [s["stage"] for s in doc["stages"]] == list(load_pipeline("default").names)
    assert doc["ok"] == (code == 0) and code in (0, 4), err
    assert all(s["status"] in ("done", "cached", "failed", "skipped") for s in doc["stages"])
    assert doc["report"] == str(tmp_path / "o" / "report.md")


def _tables(out):
    return {f.name: pd.read_parquet(f) for f in sorted(out.glob("*.parquet"))}


def test_kill_and_resume_completes_correctly(bag, tmp_path):
    """Kill `doorlog run` mid-way (SIGKILL), run again: the outputs equal a clean run's."""
    clean = tmp_path / "clean"
    run_pipeline(load_pipeline("default"), bag, clean)
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "doorlog", "run", str(bag), "--out", str(out)]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    time.sleep(1.5)  # inside the import or the first stage
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    # no half-written Parquet: every Parquet present is readable
    for f in out.glob("*.parquet") if out.exists() else []:
        pd.read_parquet(f)
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    got, want = _tables(out), _tables(clean)
    assert got.keys() == want.keys()
    for name in want:
        pd.testing.assert_frame_equal(got[name], want[name])


def test_discover_finds_files_and_bag_folders(tmp_path):
    (tmp_path / "x").mkdir()
    lf.write_ros1_bag(tmp_path / "x" / "a.bag")
    lf.write_ros2_bag(tmp_path / "x" / "y" / "bag2")
    (tmp_path / "x" / "notes.txt").write_text("not a log")
    found = discover([tmp_path / "x"])
    assert sorted(p.name for p in found) == ["a.bag", "bag2"]


@pytest.mark.parametrize("executor,workers", [("local", 1), ("local", 2), ("ray", 2)])
def test_batch_isolates_failures_and_matches_across_executors(tmp_path, executor, workers):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    lf.write_ros1_bag(corpus / "a.bag")
    lf.write_ros2_bag(corpus / "b")
    (corpus / "broken.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 5)
    (corpus / "empty.bag").write_bytes(b"")
    out = tmp_path / f"out-{executor}-{workers}"
    summary = run_batch([corpus], out, executor=executor, workers=workers)
    per_log = summary[summary.stage == "(log)"].set_index("log_id")
    assert len(per_log) == 4
    status = {i.split("-")[0]: s for i, s in per_log.status.items()}
    assert status == {"a": "ok", "b": "ok", "broken": "failed", "empty": "failed"}
    assert "not a log" in per_log.reason[[i for i in per_log.index if i.startswith("empty")][0]]
    assert "ingest" in per_log.reason[[i for i in per_log.index if i.startswith("broken")][0]]
    frames = pd.read_parquet(out / "datasets" / "frames")
    assert set(frames.log_id.astype(str)) >= {
        i for i in per_log.index if i.startswith(("a-", "b-"))
    }
    counts = frames.groupby(frames.log_id.astype(str)).size()
    assert all(counts[i] == 10 for i in counts.index if i.startswith(("a-", "b-")))
    ref = tmp_path / "ref"
    if not ref.exists():
        run_batch([corpus], ref, executor="local", workers=1)
    a = (
        pd.read_parquet(ref / "datasets" / "frames")
        .sort_values(["log_id", "stamp_ns"])
        .reset_index(drop=True)
    )
    b = frames.sort_values(["log_id", "stamp_ns"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)
    ok_id = next(i for i in per_log.index if i.startswith("a-"))
    info = json.loads((out / "logs" / ok_id / "info.json").read_text())
    assert info["format"] == "rosbag1"
