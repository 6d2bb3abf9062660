"""One schema per Parquet table (doorlog.schemas): the docs' column tables are derived from it,
every stage output is written in it (names and Arrow types, also without rows), readers reject
a table that is not it, and the JSON outputs load as typed records (doorlog.outputs)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from doorlog.outputs import ArticulationResult, LogInfo, OutputError, TrajectorySummary
from doorlog.pipeline import load_pipeline, run_pipeline
from doorlog.pipeline.engine import Pipeline, _import_stages
from doorlog.pipeline.registry import STAGES
from doorlog.schemas import (
    DOCS,
    SCHEMAS,
    TRAJECTORY,
    UNLATCH_ATTEMPTS,
    SchemaError,
    doc_blocks,
    read_table,
    render_docs,
    schema_of,
    write_table,
)

ROW = re.compile(r"^\| (?P<names>`[^|]+`) \| (?P<dtype>[\w<>]+) \| ")


def _doc_columns(body: str) -> list[tuple[str, str]]:
    """(column, type) pairs read back from a rendered Markdown table, independently of render."""
    out = []
    for line in body.splitlines():
        if m := ROW.match(line):
            out += [(n.strip().strip("`"), m["dtype"]) for n in m["names"].split(",")]
    return out


def test_every_documented_column_table_is_derived_from_its_schema():
    seen: dict[str, list[str]] = {}
    for md in sorted(DOCS.glob("*.md")):
        text = md.read_text()
        assert render_docs(text) == text, f"{md.name}: stale; run python -m doorlog.schemas --docs"
        for name, body in doc_blocks(text).items():
            seen.setdefault(name, []).append(md.name)
            s = schema_of(name)
            assert _doc_columns(body) == [(c.name, c.dtype) for c in s.columns], name
    assert sorted(seen) == sorted(SCHEMAS), "every table documented"
    assert all(len(v) == 1 for v in seen.values()), seen


def test_every_parquet_stage_output_has_a_schema():
    _import_stages()
    outputs = {o for spec in STAGES.values() for o in spec.outputs if o.endswith(".parquet")}
    assert outputs, "the registry is loaded"
    assert outputs <= {s.file for s in SCHEMAS.values()}, outputs - {
        s.file for s in SCHEMAS.values()
    }


@pytest.fixture(scope="module")
def runs(sim_log, tmp_path_factory):
    """The default pipeline without the view on a robot session and on a human demonstration
    (no robot grasp: no palm poses, no unlatch attempts, no replan)."""
    pipe = load_pipeline("default")
    pipe = Pipeline(pipe.name, tuple(s for s in pipe.stages if s.spec.name != "view"))
    out = {}
    for scenario in ("cabinet-left", "human-demo"):
        folder = tmp_path_factory.mktemp(scenario)
        run = run_pipeline(pipe, sim_log(scenario, 3, fps=4.0, width=320, height=240), folder)
        assert all(r.status == "done" for r in run.records), run.records
        out[scenario] = folder
    return out


@pytest.mark.parametrize("scenario", ["cabinet-left", "human-demo"])
def test_every_output_table_is_written_in_its_schema(runs, scenario):
    folder = runs[scenario]
    files = sorted(f for f in folder.glob("*.parquet"))
    assert len(files) == 15, [f.name for f in files]
    for f in files:
        want = schema_of(f.stem).arrow()
        got = pq.read_schema(f)
        assert got.names == want.names, f.name
        assert [str(t) for t in got.types] == [str(t) for t in want.types], f.name
    if scenario == "human-demo":  # tables without rows still carry their types
        assert len(pd.read_parquet(folder / "unlatch_attempts.parquet")) == 0
        traj = pd.read_parquet(folder / "trajectory.parquet")
        assert traj.palm_x.isna().all() and set(traj.source) <= {"human_demo"}


@pytest.mark.parametrize("scenario", ["cabinet-left", "human-demo"])
def test_json_outputs_load_as_typed_records(runs, scenario):
    folder = runs[scenario]
    info = LogInfo.load(folder)
    assert info.end_ns > info.start_ns and info.topics and info.log_config is not None
    assert Path(info.path).is_file()
    raw = json.loads((folder / "articulation.json").read_text())
    art = ArticulationResult.load(folder)
    assert art.model == raw["model"] and art.n == raw["n"]
    if art.fitted:
        assert abs(sum(art.posterior.values()) - 1) < 1e-9
        assert art.to_json() == raw
    summ = TrajectorySummary.load(folder)
    traj = pd.read_parquet(folder / "trajectory.parquet")
    assert summ.n_points == len(traj) or summ.status != "ok"
    want = {"robot_fk"} if scenario == "cabinet-left" else {"human_demo", "human_demo_icp", "none"}
    assert summ.source in want, summ


def test_bad_json_outputs_are_one_line_errors(tmp_path):
    (tmp_path / "articulation.json").write_text('{"status": "ok", "n": 3}')
    with pytest.raises(OutputError, match="missing field.*model"):
        ArticulationResult.load(tmp_path)
    (tmp_path / "articulation.json").write_text('{"status": "ok", "n": 3, "model": "screw"}')
    with pytest.raises(OutputError, match="unknown model 'screw'"):
        ArticulationResult.load(tmp_path)
    (tmp_path / "articulation.json").write_text("{not json")
    with pytest.raises(OutputError, match="not readable JSON"):
        ArticulationResult.load(tmp_path)
    assert TrajectorySummary.load_or_none(tmp_path) is None
    with pytest.raises(OutputError, match="missing"):
        LogInfo.load(tmp_path)


def test_writer_checks_orders_and_casts(tmp_path):
    good = pd.DataFrame(
        {
            "blocked": [False, True],
            "attempt": [0.0, 1.0],  # whole floats become int64
            "sign": [1, -1],
            "start_ns": [1, 2],
            "end_ns": [3, 4],
            "turn_rad": [0.1, 0.2],
            "peak_abs_torque_nm": [0.5, np.nan],
            "crossed_ns": [-1, 3],
        }
    )
    p = write_table(good, tmp_path / "a.parquet", UNLATCH_ATTEMPTS)
    back = read_table(p, UNLATCH_ATTEMPTS)
    assert list(back.columns) == UNLATCH_ATTEMPTS.names
    assert back.attempt.dtype == np.int64 and back.blocked.dtype == bool
    assert np.isnan(back.peak_abs_torque_nm.iloc[1])
    with pytest.raises(SchemaError, match="missing column.*crossed_ns"):
        write_table(good.drop(columns="crossed_ns"), tmp_path / "b.parquet", UNLATCH_ATTEMPTS)
    with pytest.raises(SchemaError, match="unexpected column.*extra"):
        write_table(good.assign(extra=1), tmp_path / "b.parquet", UNLATCH_ATTEMPTS)
    with pytest.raises(SchemaError, match="column attempt is not int64"):
        write_table(good.assign(attempt=[0.5, 1.0]), tmp_path / "b.parquet", UNLATCH_ATTEMPTS)
    assert not list(tmp_path.glob("b.parquet*")) and not list(tmp_path.glob(".b.parquet*"))
    # a human demonstration's rows: the palm columns left null
    demo = pd.DataFrame(
        {"stamp_ns": [1], "x": [0.0], "y": [0.0], "z": [1.0], "source": ["human_demo"]}
    )
    full = TRAJECTORY.complete(demo)
    assert full.columns.tolist() == TRAJECTORY.names and full.palm_qw.isna().all()


def test_reader_rejects_another_table(tmp_path):
    p = write_table(UNLATCH_ATTEMPTS.empty(), tmp_path / "t.parquet", UNLATCH_ATTEMPTS)
    with pytest.raises(SchemaError, match="not a trajectory.parquet table: missing column"):
        read_table(p, TRAJECTORY)
    (tmp_path / "bad.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(SchemaError, match="not a readable Parquet file"):
        read_table(tmp_path / "bad.parquet", TRAJECTORY)
