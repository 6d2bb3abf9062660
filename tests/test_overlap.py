"""The detect and grasp stages side by side (doorlog.pipeline.overlap): the tables of the stages run
one after the other, whatever happens."""

from __future__ import annotations

import pandas as pd
import pytest

from doorlog.geometry.detections import Detection, LiveDetections, table_source
from doorlog.pipeline import load_pipeline, overlap, run_pipeline

TABLES = ("detections.parquet", "features.parquet", "grasps.parquet", "ik.parquet")


@pytest.fixture
def three_stages(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text("name: three\nstages:\n  - name: ingest\n  - name: detect\n  - name: grasp\n")
    return p


def _tables(out):
    res = {}
    for t in TABLES:
        df = pd.read_parquet(out / t)
        res[t] = df.drop(columns=[c for c in ("ik_ms",) if c in df])
    return res


def _assert_same(a, b):
    ta, tb = _tables(a), _tables(b)
    for t in TABLES:
        pd.testing.assert_frame_equal(ta[t], tb[t], check_exact=True)


@pytest.fixture
def adoptions(monkeypatch):
    got = []
    orig = overlap.Staged.adopt

    def spy(self, out):
        got.append(orig(self, out))
        return got[-1]

    monkeypatch.setattr(overlap.Staged, "adopt", spy)
    return got


def test_side_by_side_gives_the_tables_of_one_after_the_other(
    sim_log, tmp_path, three_stages, monkeypatch, adoptions
):
    log = sim_log("cabinet-left", seed=2, width=320, height=240)
    pipe = load_pipeline(three_stages)
    res = run_pipeline(pipe, log, tmp_path / "side")
    assert [r.status for r in res.records] == ["done"] * 3 and adoptions == [True]
    assert len(pd.read_parquet(tmp_path / "side" / "detections.parquet"))  # boxes to grasp from
    assert not list((tmp_path / "side" / ".doorlog").glob("staging-*"))
    monkeypatch.setattr(overlap, "ENABLED", False)
    run_pipeline(pipe, log, tmp_path / "alone")
    assert adoptions == [True]
    _assert_same(tmp_path / "alone", tmp_path / "side")
    # run again: everything cached, nothing staged
    monkeypatch.setattr(overlap, "ENABLED", True)
    again = run_pipeline(pipe, log, tmp_path / "side")
    assert [r.status for r in again.records] == ["cached"] * 3 and adoptions == [True]


def test_a_lookup_the_finished_table_disagrees_with_reruns_grasp(
    sim_log, tmp_path, three_stages, monkeypatch, adoptions
):
    log = sim_log("cabinet-left", seed=2, width=320, height=240)
    monkeypatch.setattr(LiveDetections, "agrees", lambda self, boxes: False)
    res = run_pipeline(load_pipeline(three_stages), log, tmp_path / "side")
    assert [r.status for r in res.records] == ["done"] * 3 and adoptions == [False]
    monkeypatch.setattr(overlap, "ENABLED", False)
    run_pipeline(load_pipeline(three_stages), log, tmp_path / "alone")
    _assert_same(tmp_path / "alone", tmp_path / "side")


def test_a_failed_detect_stage_skips_grasp_and_leaves_nothing(
    sim_log, tmp_path, three_stages, adoptions
):
    log = sim_log("cabinet-left", seed=2)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    pipe = load_pipeline(three_stages, {"detect": {"weights": str(bad)}})
    res = run_pipeline(pipe, log, tmp_path / "out")
    assert [r.status for r in res.records] == ["done", "failed", "skipped"]
    assert "checkpoint" in res.records[1].reason or "weights" in res.records[1].reason
    assert not (tmp_path / "out" / "grasps.parquet").exists() and adoptions == []
    assert not list((tmp_path / "out" / ".doorlog").glob("staging-*"))


def _det(stamp, x):
    return Detection(stamp, "handle", 0.75, x, 0.0, x + 1, 1.0)


def test_live_lookups_match_the_table_and_out_of_order_stamps_are_caught():
    live = LiveDetections()
    get = live.source()
    row = ("handle", 0.75, 5.0, 0.0, 6.0, 1.0)  # scores are stored as float32
    live.publish([0, 66_000_000], [(0, *row)])
    assert get(500_000, None) == [_det(500_000, 5.0)]  # nearest within 1 ms, as the table gives
    live.publish([133_000_000], [(133_000_000, *row)])
    live.close()
    assert get(66_000_000, None) == [] and get(133_000_000, None) == [_det(133_000_000, 5.0)]
    final = {0: [_det(0, 5.0)], 133_000_000: [_det(133_000_000, 5.0)]}
    assert live.agrees(final)
    assert [table_source(final)(s, None) for s, _ in live.answers] == [a for _, a in live.answers]
    # an image stamped out of order: the answer given early is not the finished table's
    late = {**final, 500_000: [_det(500_000, 9.0)]}
    assert not live.agrees(late)


def test_a_failed_stream_raises_in_the_reader():
    from doorlog.errors import DoorlogError

    live = LiveDetections()
    live.close(ok=False)
    with pytest.raises(DoorlogError, match="detect stage failed"):
        live.source()(0, None)


def test_the_environment_switch_turns_side_by_side_off(monkeypatch):
    from doorlog.pipeline.engine import load_pipeline as lp

    stages = list(lp("default").stages)
    i = [s.spec.name for s in stages].index("detect")
    assert overlap.partner(stages, i, set()) is stages[i + 1]
    assert overlap.partner(stages, i, {"info.json"}) is stages[i + 1]
    monkeypatch.setenv("DOORLOG_SIDE_BY_SIDE", "0")
    assert overlap.partner(stages, i, set()) is None
    monkeypatch.delenv("DOORLOG_SIDE_BY_SIDE")
    strided = list(lp("default", {"detect": {"stride": 2}}).stages)
    truth = list(lp("default", {"grasp": {"boxes": "truth"}}).stages)
    assert overlap.partner(strided, i, set()) is None and overlap.partner(truth, i, set()) is None
