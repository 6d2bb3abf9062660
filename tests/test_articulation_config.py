"""configs/articulation.yaml and the ArticulationConfig defaults must agree."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from doorlog.articulation.config import DEFAULT_CONFIG_PATH, ArticulationConfig, load_config
from doorlog.errors import ConfigError

YAML = Path(__file__).resolve().parents[1] / "configs" / "articulation.yaml"


def test_yaml_equals_dataclass_defaults():
    assert DEFAULT_CONFIG_PATH.resolve() == YAML
    data = yaml.safe_load(YAML.read_text())
    defaults = dataclasses.asdict(ArticulationConfig())
    assert set(data) == set(defaults)
    for key, value in data.items():
        default = defaults[key]
        if isinstance(default, tuple):  # YAML has no tuples: a list of the same values
            value = tuple(value)
        assert value == default, key
        assert type(value) is type(default), key
    assert load_config(YAML) == ArticulationConfig()


def test_overrides_and_errors(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("sigma: 0.02\niterations: 50\n")
    cfg = load_config(p)
    assert cfg.sigma == 0.02 and cfg.iterations == 50 and cfg.e_max == ArticulationConfig().e_max
    p.write_text("sigmaa: 0.02\n")
    with pytest.raises(ConfigError, match="unknown"):
        load_config(p)
    p.write_text("sigma: -1\n")
    with pytest.raises(ConfigError, match="sigma"):
        load_config(p)
    p.write_text("use_orientation: maybe\n")
    with pytest.raises(ConfigError):
        load_config(p)
    with pytest.raises(ConfigError, match="no such"):
        load_config(tmp_path / "missing.yaml")
