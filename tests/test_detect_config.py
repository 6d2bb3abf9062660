"""Detector defaults: the dataclasses equal configs/detector.yaml; canonical class names."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from doorlog.detect.classes import CLASS_NAMES, canonical_name, read_names
from doorlog.detect.config import DetectorConfig, load_config
from doorlog.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def test_yaml_equals_dataclass_defaults():
    with open(REPO / "configs" / "detector.yaml") as f:
        data = yaml.safe_load(f)
    assert data == DetectorConfig().to_dict()
    assert load_config(REPO / "configs" / "detector.yaml") == DetectorConfig()


def test_unknown_key_is_a_config_error(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("train: {epochz: 3}\n")
    with pytest.raises(ConfigError, match="epochz"):
        load_config(p)


def test_canonical_names():
    assert canonical_name("cabinet door") == "cabinet_door"
    assert canonical_name(" Refrigerator-Door ") == "refrigerator_door"
    names = SHARED / "datasets" / "doordetect" / "obj.names"
    if not names.is_file():
        pytest.skip("../shared is absent")
    assert read_names(str(names)) == CLASS_NAMES
