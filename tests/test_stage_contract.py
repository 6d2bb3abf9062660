"""The stage contract and the engine's guarantees: no stale, mixed or half-written results.

Each test reproduces one way a fair but hostile user got wrong data on disk (issue "Outputs you
can trust"); the kill tests use a real ``doorlog run`` subprocess and a real signal, stopped at an
exact point by the ``DOORLOG_TEST_STALL`` hook of ``doorlog.util.atomic``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import logfactory as lf
import pandas as pd
import pytest

from doorlog.errors import ConfigError
from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.pipeline.batch import run_batch
from doorlog.schemas import TIMING_COLUMNS


def tables(out: Path) -> dict[str, pd.DataFrame]:
    res = {}
    for f in sorted(out.glob("*.parquet")):
        df = pd.read_parquet(f)
        res[f.name] = df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])
    return res


def assert_same_tables(got: Path, want: Path) -> None:
    a, b = tables(got), tables(want)
    assert a.keys() == b.keys()
    for name in b:
        pd.testing.assert_frame_equal(a[name], b[name], obj=name)


def temporaries(out: Path) -> list[Path]:
    return [p for p in out.rglob("*.tmp")]


@pytest.fixture
def session(sim_log):
    return sim_log("cabinet-left", duration=6.0)


def start_run(log: Path, out: Path, *args: str, stall: str | None = None) -> subprocess.Popen:
    """``doorlog run`` in a subprocess; with ``stall`` it stops at that point and says so."""
    env = dict(os.environ)
    if stall:
        env["DOORLOG_TEST_STALL"] = stall
    cmd = [sys.executable, "-m", "doorlog", "run", str(log), "--out", str(out), *map(str, args)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)  # fmt: skip


def wait_for_stall(proc: subprocess.Popen, timeout: float = 240.0) -> str:
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    seen = []
    while True:
        if not sel.select(timeout):
            raise AssertionError(f"no stall within {timeout} s: {''.join(seen)[-2000:]}")
        line = proc.stderr.readline()
        if not line:
            raise AssertionError(f"run ended before the stall: {''.join(seen)[-2000:]}")
        seen.append(line)
        if line.startswith("doorlog-test-stall"):
            return line


def kill(proc: subprocess.Popen, sig: int) -> None:
    os.killpg(proc.pid, sig)
    proc.wait(timeout=60)
    proc.stderr.close()


# 1. a stage killed after it wrote part of its outputs must not keep its old record
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_stage_killed_mid_write_is_redone(session, tmp_path, sig):
    clean, out = tmp_path / "clean", tmp_path / "out"
    run_pipeline(load_pipeline("default"), session, clean)
    run_pipeline(load_pipeline("default"), session, out)
    cfg = tmp_path / "detections.yaml"
    cfg.write_text("grasp: {boxes: truth}\n")
    proc = start_run(session, out, "--config", cfg, stall="after:features.parquet")
    wait_for_stall(proc)
    partial = pd.read_parquet(out / "features.parquet")  # the detections run's, already renamed
    kill(proc, sig)
    assert len(partial) != len(pd.read_parquet(clean / "features.parquet"))
    res = run_pipeline(load_pipeline("default"), session, out)
    status = {r.stage: r.status for r in res.records}
    assert status["grasp"] == "done" and status["ingest"] == "cached"
    assert_same_tables(out, clean)
    assert not temporaries(out)


# 2. every file a stage reads is a declared input; the code version is the import closure
def test_report_follows_detector_parameters(session, tmp_path):
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    run_pipeline(load_pipeline("default"), session, out)
    before = json.loads((out / "scores.json").read_text())["detection"]["mAP"]
    strict = {"detect": {"conf": 0.9}}
    res = run_pipeline(load_pipeline("default", strict), session, out)
    status = {r.stage: r.status for r in res.records}
    assert status["detect"] == status["report"] == status["view"] == "done"
    run_pipeline(load_pipeline("default", strict), session, fresh)
    after = json.loads((out / "scores.json").read_text())
    assert after["detection"] == json.loads((fresh / "scores.json").read_text())["detection"]
    assert after["detection"]["mAP"] != before


def test_report_follows_an_emptied_table(session, tmp_path):
    out = tmp_path / "out"
    run_pipeline(load_pipeline("default"), session, out)
    assert json.loads((out / "scores.json").read_text())["ik"]["tracks"] > 0
    ik = pd.read_parquet(out / "ik.parquet")
    ik.iloc[0:0].to_parquet(out / "ik.parquet", index=False)  # the user empties it by hand
    res = run_pipeline(load_pipeline("default"), session, out)
    status = {r.stage: r.status for r in res.records}
    assert status["grasp"] == "done"  # not its file any more: remade
    assert len(pd.read_parquet(out / "ik.parquet")) == len(ik)


def test_code_version_is_the_import_closure(monkeypatch):
    from doorlog.pipeline import codehash
    from doorlog.pipeline.engine import _import_stages
    from doorlog.pipeline.registry import STAGES

    _import_stages()
    mods = {n: set(codehash.code_digest(s.run)[1]) for n, s in STAGES.items()}
    geometry = {"plane", "filters", "cloud", "grasp", "tracks", "detections", "features", "ik"}
    assert {f"doorlog.geometry.{m}" for m in geometry} <= mods["grasp"]
    assert "doorlog.articulation.models" in mods["articulation"]
    assert {"doorlog.report.scores", "doorlog.report.view"} <= mods["report"]
    assert "doorlog.geometry.plane" not in mods["articulation"]
    before = {n: codehash.code_digest(s.run)[0] for n, s in STAGES.items()}
    real = codehash._source.__wrapped__

    def edited(name: str) -> bytes:
        src = real(name)
        return src + b"\n# edited\n" if name == "doorlog.geometry.plane" else src

    codehash._source.cache_clear()
    monkeypatch.setattr(codehash, "_source", edited)
    after = {n: codehash.code_digest(s.run)[0] for n, s in STAGES.items()}
    changed = {n for n in STAGES if before[n] != after[n]}
    assert "grasp" in changed and "articulation" not in changed and "detect" not in changed


# 3. a failed or re-targeted run leaves no earlier results behind
def no_images(path: Path) -> Path:
    lf.write_ros1_bag(path, rgb_topic="/somewhere/else")
    return path


def test_failed_run_removes_old_outputs(session, tmp_path, cli):
    out = tmp_path / "out"
    assert cli("run", session, "--out", out)[0] == 0
    assert (out / "report.md").is_file()
    code, stdout, err = cli("run", no_images(tmp_path / "x.bag"), "--out", out)
    assert code == 4  # doorlog.cli.exitcodes.FAILED
    assert "report" not in stdout and not (out / "report.md").exists()
    assert "ingest" in err and "failed" in err
    pipe = load_pipeline("default")
    printed = {ln.split()[0]: ln.split()[1] for ln in err.splitlines() if ln.startswith("  ")}
    assert printed == {**{n: "skipped" for n in pipe.names}, "ingest": "failed", "unlatch": "done"}
    # what is left is this log's: the unlatch stage needs only the log
    unlatch = next(s.spec for s in pipe.stages if s.spec.name == "unlatch")
    assert {p.name for p in out.iterdir() if p.name != ".doorlog"} == set(unlatch.outputs)


def test_retargeted_run_keeps_nothing_of_the_other_log(session, tmp_path):
    out = tmp_path / "out"
    run_pipeline(load_pipeline("default"), session, out)
    bag = tmp_path / "a.bag"
    lf.write_ros1_bag(bag)
    run_pipeline(load_pipeline("ingest"), bag, out)
    assert sorted(p.name for p in out.iterdir() if p.name != ".doorlog") == [
        "frames.parquet",
        "info.json",
    ]
    assert json.loads((out / "info.json").read_text())["path"] == str(bag.resolve())


def test_batch_forgets_a_log_that_became_empty(sim_log, tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for scenario in ("cabinet-left", "drawer"):
        (corpus / f"{scenario}.mcap").symlink_to(sim_log(scenario))
    out = tmp_path / "batch"
    run_batch([corpus], out)
    know = pd.read_parquet(out / "knowledge.parquet")
    assert {i.split("-")[0] for i in know.log_id} == {"cabinet", "drawer"}
    (corpus / "drawer.mcap").unlink()
    (corpus / "drawer.mcap").write_bytes(b"")  # the same log, now empty
    summary = run_batch([corpus], out)
    per_log = summary[summary.stage == "(log)"]
    assert sorted(per_log.status) == ["failed", "ok"]
    know = pd.read_parquet(out / "knowledge.parquet")
    assert {i.split("-")[0] for i in know.log_id} == {"cabinet"}
    assert len(pd.read_parquet(out / "map.parquet")) == len(know)
    for table in (out / "datasets").iterdir():
        assert not any(p.name.startswith("log_id=drawer") for p in table.iterdir()), table.name


# 4. one run at a time per output folder
def test_second_run_into_a_busy_folder_is_refused(session, tmp_path, cli):
    out = tmp_path / "out"
    proc = start_run(session, out, stall="before:frames.parquet")
    try:
        wait_for_stall(proc)
        code, _, err = cli("run", no_images(tmp_path / "x.bag"), "--out", out)
        assert code == 3
        assert f"pid {proc.pid}" in err and "in use" in err
        assert len(err.strip().splitlines()) == 1
        with pytest.raises(Exception, match="in use"):
            run_batch([session], out)
    finally:
        kill(proc, signal.SIGKILL)
    # the kernel released the killed holder's lock: the folder is usable at once
    assert run_pipeline(load_pipeline("ingest"), session, out).ok
    assert not temporaries(out)


# 6. parameters are validated, whole, before anything runs
@pytest.mark.parametrize(
    "config,message",
    [
        ({"detect": {"strid": 2}}, "detect: unknown key(s) strid (known: conf, stride, weights)"),
        ({"detect": {"conf": -1}}, "detect.conf: -1.0 is out of range (must be >= 0.0)"),
        ({"view": {"every": -3}}, "view.every: -3 is out of range (must be >= 1)"),
        ({"detect": {"stride": "two"}}, "detect.stride: expected an integer, got 'two'"),
        ({"grasp": {"boxes": "mine"}}, "grasp.boxes: 'mine' is not one of detections, truth"),
        ({"grasp": {"config": {"plane": {"nope": 1}}}}, "grasp.config.plane: unknown key(s) nope"),
        ({"log": {"topics": {"rgb": [3]}}}, "log.topics.rgb[0]: expected a string, got 3"),
        (
            {"ingest": {"log": {"frames": {"pair_tolerance": 1}}}},
            "log.frames: unknown key(s) pair_tolerance",
        ),
    ],
)
def test_bad_parameters_are_rejected_up_front(config, message, tmp_path, cli, session):
    with pytest.raises(ConfigError) as exc:
        load_pipeline("default", config)
    assert message in str(exc.value)
    import yaml

    c = tmp_path / "c.yaml"
    c.write_text(yaml.safe_dump(config))
    out = tmp_path / "out"
    code, _, err = cli("run", session, "--out", out, "--config", c)
    assert code == 3 and message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # nothing ran
    with pytest.raises(ConfigError):
        run_batch([session], tmp_path / "batch", overrides=config)
    assert not (tmp_path / "batch").exists()


# 7. the configured topics hold for every stage
def test_configured_topics_are_honoured_by_every_stage(tmp_path):
    std, moved = tmp_path / "std.bag", tmp_path / "moved.bag"
    lf.write_ros1_bag(std)
    lf.write_ros1_bag(moved, rgb_topic="/camera/rgb")
    want = run_pipeline(load_pipeline("default"), std, tmp_path / "a")
    assert want.ok
    cfg = {"ingest": {"log": {"topics": {"rgb": ["/camera/rgb"]}}}}
    got = run_pipeline(load_pipeline("default", cfg), moved, tmp_path / "b")
    assert got.ok, [(r.stage, r.reason) for r in got.records if r.status != "done"]
    for name in ("frames.parquet", "detections.parquet", "features.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "b" / name), pd.read_parquet(tmp_path / "a" / name)
        )
    # `doorlog view` on that folder later reads the images from the configured topic too
    from doorlog.report.view import build_recording

    assert (
        build_recording(tmp_path / "b", tmp_path / "b.rrd").get("world/camera/image/rgb", 0) == 10
    )
    # the same through the top-level `log` section
    top = run_pipeline(
        load_pipeline("default", {"log": cfg["ingest"]["log"]}), moved, tmp_path / "c"
    )
    assert top.ok


# 9. leftovers, paths, a file as --out
def test_leftover_temporaries_are_removed(session, tmp_path):
    out = tmp_path / "out"
    proc = start_run(session, out, stall="before:recording.rrd")
    wait_for_stall(proc)
    assert [p.name for p in out.glob(".recording.rrd.*.tmp")]
    kill(proc, signal.SIGKILL)
    res = run_pipeline(load_pipeline("default"), session, out)
    assert [r.status for r in res.records][-1] == "done"
    assert not temporaries(out)


def test_info_path_is_absolute_and_view_works_from_elsewhere(session, tmp_path, monkeypatch, cli):
    monkeypatch.chdir(session.parent)
    out = tmp_path / "out"
    assert run_pipeline(load_pipeline("ingest"), Path(session.name), out).ok
    info = json.loads((out / "info.json").read_text())
    assert Path(info["path"]).is_absolute() and Path(info["path"]) == session.resolve()
    monkeypatch.chdir(tmp_path)
    code, stdout, _ = cli("view", out, "--save", tmp_path / "v.rrd")
    assert code == 0
    from doorlog.report.view import build_recording

    counts = build_recording(out, tmp_path / "w.rrd")
    assert counts.get("world/camera/image/rgb", 0) > 0


def test_out_that_is_a_file(session, tmp_path, cli):
    f = tmp_path / "afile"
    f.write_text("x")
    code, _, err = cli("run", session, "--out", f)
    assert code == 3 and "not a folder" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_batch_with_a_failed_log_exits_failed_and_says_how_many(tmp_path, cli):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "empty.mcap").write_bytes(b"")
    code, out, err = cli("batch", logs, "--out", tmp_path / "b")
    assert code == 4  # doorlog.cli.exitcodes.FAILED
    assert "0 of 1 logs ok" in out and "1 of 1 logs failed" in err and "Traceback" not in err
