"""The default model shipped in the package: it loads weights-only and detects; on DoorDetect's
validation part (when ../shared is present) it finds objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from doorlog.detect.infer import Predictor, default_weights

SHARED = Path(__file__).resolve().parents[2] / "shared"
DOORDETECT = SHARED / "datasets" / "doordetect"


def test_default_model_is_small_and_weights_only():
    p = default_weights()
    if not p.is_file():
        pytest.skip("no default model shipped yet")
    assert p.stat().st_size < 5 * 2**20
    ck = torch.load(p, map_location="cpu", weights_only=True)
    assert ck["config"]["class_names"] == ["door", "handle", "cabinet_door", "refrigerator_door"]
    assert "val_mAP" in ck["metrics"]


def test_default_model_detects_on_doordetect_val(tmp_path, cli, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    if not default_weights().is_file():
        pytest.skip("no default model shipped yet")
    if not DOORDETECT.is_dir():
        pytest.skip("../shared is absent")
    from doorlog.detect.data import YoloDataset

    val = YoloDataset.load(DOORDETECT, 4, "val", 0.15).samples[:4]
    imgs = tmp_path / "imgs"
    imgs.mkdir()
    for s in val:
        (imgs / s.path.name).symlink_to(s.path)
    code, out, err = cli("detect", imgs, "--out", tmp_path / "pred", "--conf", "0.001")
    assert code == 0, err
    files = sorted((tmp_path / "pred").glob("*.txt"))
    assert [f.stem for f in files] == sorted(s.path.stem for s in val)
    scores = np.concatenate([np.loadtxt(f, ndmin=2)[:, 5] for f in files if f.stat().st_size])
    assert scores.max() > 0.05
    pred = Predictor.from_weights()
    assert (
        pred.img_size
        == torch.load(default_weights(), weights_only=True)["config"]["infer"]["img_size"]
    )
