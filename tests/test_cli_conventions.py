"""CLI conventions across every command: ``--json`` prints one JSON document and nothing else on
stdout, a flag name (and its short form) means one thing everywhere, and help texts render
without raw reStructuredText markup."""

from __future__ import annotations

import json
import re

import pytest
import typer
from typer.testing import CliRunner

from doorlog.cli.main import app


def _leaves(cmd=None, path=()):
    """(path, click command) of every runnable command."""
    cmd = cmd or typer.main.get_command(app)
    subs = getattr(cmd, "commands", None)
    if not subs:
        yield path, cmd
        return
    for name, sub in subs.items():
        yield from _leaves(sub, (*path, name))


LEAVES = list(_leaves())


def _options(cmd):
    return {o: p for p in cmd.params if p.param_type_name == "option" for o in p.opts}


def test_every_command_has_json():
    assert len(LEAVES) >= 20  # the walk found the commands
    missing = [" ".join(path) for path, cmd in LEAVES if "--json" not in _options(cmd)]
    assert not missing, f"no --json: {missing}"


def test_one_meaning_per_flag_name():
    long_of_short: dict[str, set[str]] = {}
    for _, cmd in LEAVES:
        for p in cmd.params:
            if p.param_type_name != "option":
                continue
            longs = [o for o in p.opts if o.startswith("--")]
            for short in (o for o in p.opts if not o.startswith("--")):
                long_of_short.setdefault(short, set()).update(longs)
    assert all(len(v) == 1 for v in long_of_short.values()), long_of_short
    assert long_of_short["-o"] == {"--out"} and long_of_short["-c"] == {"--config"}
    for path, cmd in LEAVES:
        opts = _options(cmd)
        assert not {"--batch", "--min-score"} & set(opts), path
        if "--out" in opts:
            assert "-o" in opts, f"{' '.join(path)}: --out without -o"
        if "--config" in opts:
            assert "-c" in opts, f"{' '.join(path)}: --config without -c"


def test_detector_threshold_is_one_flag_with_the_pipelines_default():
    from doorlog.pipeline.stages import DetectParams

    by_name = {" ".join(p): c for p, c in LEAVES}
    for name in ("detect", "grasp"):
        assert _options(by_name[name])["--conf"].default == DetectParams().conf == 0.25


@pytest.mark.parametrize(
    "path", [p for p, _ in LEAVES] + [()], ids=lambda p: " ".join(p) or "doorlog"
)
def test_help_renders_without_raw_markup(path):
    res = CliRunner().invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    text = res.output
    assert "``" not in text
    assert not re.search(r":(mod|func|class|meth|data|attr):", text)
    assert "Usage:" in text
    # nothing of an option's help is eaten as markup (`<id>` as HTML, `[m]` as a rich style)
    words = set(re.findall(r"[A-Za-z0-9_]+", text))
    cmd = dict(LEAVES).get(path)
    texts = {"help": cmd.help} if cmd is not None else {}
    texts.update({p.name: getattr(p, "help", None) for p in cmd.params} if cmd is not None else {})
    for name, help_text in texts.items():
        lost = set(re.findall(r"[A-Za-z0-9_]+", help_text or "")) - words
        assert not lost, f"{name}: {lost} not shown"


def _one_document(out: str):
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, out
    return json.loads(lines[0])


def test_json_commands_print_one_document_on_a_session(sim_log, tmp_path, cli):
    log = sim_log("drawer", seed=4, duration=8.0)
    code, out, err = cli("info", log, "--json")
    assert code == 0, err
    assert _one_document(out)["messages"] > 0
    code, out, err = cli("frames", log, "--out", tmp_path / "f.parquet", "--json")
    assert code == 0, err
    doc = _one_document(out)
    assert doc["frames"] == doc["with_tf"] > 0
    code, out, err = cli("unlatch", log, "-o", tmp_path / "o", "--json")
    assert code == 0, err
    doc = _one_document(out)
    assert doc["summary"]["mechanism"] and any(f.endswith("unlatch.parquet") for f in doc["files"])
    code, out, err = cli("trajectories", log, "-o", tmp_path / "o", "--json")
    assert code == 0, err
    doc = _one_document(out)
    assert any(f.endswith("trajectory.parquet") for f in doc["files"])
    code, out, err = cli("export-tum", tmp_path / "o", "-o", tmp_path / "h.tum", "--json")
    assert code == 0, err
    assert _one_document(out)["poses"] == len((tmp_path / "h.tum").read_text().splitlines())


def test_json_of_simulate(tmp_path, cli):
    out_log = tmp_path / "s.mcap"
    code, out, err = cli("simulate", "-s", "drawer", "-o", out_log, "--duration", "2", "--fps",
                         "1", "--width", "80", "--height", "60", "--json")  # fmt: skip
    assert code == 0, err
    doc = _one_document(out)
    assert doc["log"] == str(out_log) and doc["messages"] > doc["frames"] > 0
    code, out, err = cli("info", out_log, "--json")
    info = _one_document(out)
    assert info["messages"] == doc["messages"]
    assert info["topics"]["/hsrb/head_rgbd_sensor/rgb/image_rect_color"]["count"] == doc["frames"]


def test_logs_layout_is_log_config_not_config(sim_log, tmp_path, cli):
    log = sim_log("drawer", seed=4, duration=8.0)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("topics:\n  wrench: [/no/wrench]\n")
    code, _, err = cli("unlatch", log, "-o", tmp_path / "o", "--config", cfg)
    assert code == 3 and "belong(s) in --log-config" in err
    code, out, err = cli("unlatch", log, "-o", tmp_path / "o", "--log-config", cfg, "--json")
    assert code == 0, err  # the layout is used: no wrench topic, a status and a warning
    doc = _one_document(out)
    assert doc["summary"]["status"] == "no wrench topic"
    assert any("wrist wrench" in w for w in doc["warnings"]) and "wrist wrench" in err


def test_view_depth_rate_has_one_default():
    from doorlog.pipeline.stages import ViewParams
    from doorlog.report.view import DEPTH_EVERY, ViewOptions

    view = dict(LEAVES)[("view",)]
    assert _options(view)["--depth-every"].default == ViewParams().depth_every == DEPTH_EVERY
    assert ViewOptions().depth_every == DEPTH_EVERY
