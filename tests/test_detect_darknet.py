"""The thesis's darknet YOLOv3 path: the real cfg parses to the right shape; a tiny cfg with
random weights of the right shape runs through ``doorlog detect --darknet-*``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from doorlog.detect.darknet import DarknetDetector, DarknetNet, parse_cfg, write_random_weights
from doorlog.errors import DoorlogError

SHARED = Path(__file__).resolve().parents[2] / "shared"

TINY_CFG = """[net]
width=64
height=64
channels=3

[convolutional]
batch_normalize=1
filters=8
size=3
stride=2
pad=1
activation=leaky

[convolutional]
batch_normalize=1
filters=8
size=3
stride=1
pad=1
activation=leaky

[shortcut]
from=-2
activation=linear

[maxpool]
size=2
stride=2

[convolutional]
filters=27
size=1
stride=1
pad=1
activation=linear

[yolo]
mask = 3,4,5
anchors = 10,13,  16,30,  33,23,  30,61,  62,45,  59,119
classes=4
num=6

[route]
layers = -3

[upsample]
stride=2

[route]
layers = -1, 0

[convolutional]
filters=27
size=1
stride=1
pad=1
activation=linear

[yolo]
mask = 0,1,2
anchors = 10,13,  16,30,  33,23,  30,61,  62,45,  59,119
classes=4
num=6
"""


def test_thesis_cfg_has_yolov3_shape():
    cfg = SHARED / "datasets" / "doordetect" / "yolo-obj.cfg"
    if not cfg.is_file():
        pytest.skip("../shared is absent")
    net = DarknetNet(parse_cfg(cfg))
    # YOLOv3 with 80 classes holds 62,001,757 values; 4 classes: 3 heads of 27 instead of 255
    # filters over 1024 + 512 + 256 input channels, plus their biases
    assert net.num_weights() == 62_001_757 - (255 - 27) * (1024 + 512 + 256 + 3)
    assert net.num_classes == 4 and (net.width, net.height) == (608, 608)
    net.width = net.height = 64
    out = net.eval()(torch.zeros(1, 3, 64, 64))
    # three scales (strides 32, 16, 8) x 3 anchors, 9 values each
    assert out.shape == (1, 3 * (2 * 2 + 4 * 4 + 8 * 8), 9)


def test_tiny_darknet_detects_through_cli(tmp_path, cli):
    import cv2

    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    net = DarknetNet(parse_cfg(cfg))
    weights = tmp_path / "tiny.weights"
    write_random_weights(net, weights)
    assert weights.stat().st_size == 20 + 4 * net.num_weights()
    (tmp_path / "imgs").mkdir()
    rng = np.random.default_rng(0)
    for k in range(2):
        cv2.imwrite(
            str(tmp_path / "imgs" / f"f{k}.png"), rng.integers(0, 255, (48, 80, 3), dtype=np.uint8)
        )
    code, out, err = cli(
        "detect",
        tmp_path / "imgs",
        "--out",
        tmp_path / "o",
        "--darknet-cfg",
        cfg,
        "--darknet-weights",
        weights,
        "--conf",
        "0.0",
        "--max-det",
        "5",
    )
    assert code == 0, err
    for k in range(2):
        lines = (tmp_path / "o" / f"f{k}.txt").read_text().splitlines()
        assert 0 < len(lines) <= 5
        v = np.array([line.split() for line in lines], float)
        assert v.shape[1] == 6 and (v[:, 1:5] >= 0).all() and (v[:, 1:5] <= 1).all()
    # the loaded weights are the file's: the first conv's BatchNorm bias is its first values
    det = DarknetDetector(cfg, weights, backend="torch")
    raw = np.fromfile(weights, np.float32, offset=20)
    assert np.allclose(det.net_t.layers[0].bn.bias.detach().numpy(), raw[:8])
    assert np.allclose(
        det.net_t.layers[0].conv.weight.detach().numpy().ravel(), raw[32 : 32 + 8 * 27]
    )


def test_darknet_bad_inputs(tmp_path, cli):
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    short = tmp_path / "short.weights"
    short.write_bytes(np.zeros(40, np.float32).tobytes())
    with pytest.raises(DoorlogError, match="the cfg needs"):
        DarknetDetector(cfg, short, backend="torch")
    bad = tmp_path / "bad.cfg"
    bad.write_text("[net]\nwidth=64\n[convolutional]\nfilters=8\n[dropout]\n")
    with pytest.raises(DoorlogError, match="not supported"):
        DarknetNet(parse_cfg(bad))
    code, _, err = cli("detect", tmp_path, "--out", tmp_path / "o", "--darknet-cfg", cfg)
    assert code == 3 and "go together" in err


def test_torch_darknet_matches_opencv_when_available(tmp_path):
    import cv2

    if not hasattr(cv2.dnn, "readNetFromDarknet"):
        pytest.skip("this OpenCV has no darknet importer (OpenCV 5)")
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    write_random_weights(DarknetNet(parse_cfg(cfg)), tmp_path / "w.weights")
    x = np.random.default_rng(0).random((2, 3, 64, 64), dtype=np.float32)
    net = DarknetNet(parse_cfg(cfg))
    net.load_weights(tmp_path / "w.weights")
    with torch.no_grad():
        ours = net.eval()(torch.from_numpy(x)).numpy()
    cv = cv2.dnn.readNetFromDarknet(str(cfg), str(tmp_path / "w.weights"))
    cv.setInput(x)
    outs = cv.forward(cv.getUnconnectedOutLayersNames())
    ref = np.concatenate([o.reshape(2, -1, o.shape[-1]) for o in outs], 1)
    assert np.allclose(ours[..., :5], ref[..., :5], atol=1e-3)
    # OpenCV gives objectness x class probability, zeroed below its threshold
    prod = ours[..., 4:5] * ours[..., 5:]
    kept = ref[..., 5:] > 0
    assert np.allclose(prod[kept], ref[..., 5:][kept], atol=1e-3)
