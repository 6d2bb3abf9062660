"""CLI basics and configuration defaults."""

from __future__ import annotations

import dataclasses

import pytest
import yaml
from conftest import REPO

from doorlog import __version__
from doorlog.cli.main import app
from doorlog.config import LogConfig, load_config, to_dict


def test_version(cli):
    code, out, _ = cli("--version")
    assert code == 0 and out.strip() == f"doorlog {__version__}"


def _commands(typer_app):
    import typer.main

    group = typer.main.get_command(typer_app)
    out = []

    def walk(cmd, prefix):
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, [*prefix, name])
        else:
            out.append(prefix)

    walk(group, [])
    return out


@pytest.mark.parametrize("path", _commands(app), ids=lambda p: " ".join(p))
def test_every_command_has_help(cli, path):
    code, out, err = cli(*path, "--help")
    assert code == 0, err
    assert "Usage" in out
    # a one-line description from the docstring
    assert len(out.strip().splitlines()) > 3


def test_configs_yaml_mirrors_dataclass_defaults():
    data = yaml.safe_load((REPO / "configs" / "hsr.yaml").read_text())
    assert data == to_dict(LogConfig())


def test_config_override(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("frames:\n  pair_tolerance_s: 0.05\ntopics:\n  rgb: /my/rgb\n")
    cfg = load_config(LogConfig, p)
    assert cfg.frames.pair_tolerance_s == 0.05
    assert cfg.topics.rgb == ["/my/rgb"]
    assert cfg.topics.depth == LogConfig().topics.depth
    assert dataclasses.is_dataclass(cfg)
