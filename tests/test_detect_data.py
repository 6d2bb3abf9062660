"""Augmentation keeps boxes on their objects; split by name hash; letterbox geometry."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from doorlog.detect.config import TrainConfig
from doorlog.detect.data import (
    Labels,
    Sample,
    TrainAugmenter,
    YoloDataset,
    is_val,
    letterbox,
    split_fraction,
)


def _one_box_dataset(tmp_path, n=3):
    ds = YoloDataset()
    for k in range(n):
        img = np.zeros((60, 90, 3), np.uint8)
        x1, y1, x2, y2 = 10 + 5 * k, 12, 40 + 5 * k, 50
        img[y1:y2, x1:x2] = (0, 0, 255)
        p = tmp_path / f"i{k}.png"
        cv2.imwrite(str(p), img)
        box = [[(x1 + x2) / 2 / 90, (y1 + y2) / 2 / 60, (x2 - x1) / 90, (y2 - y1) / 60]]
        ds.samples.append(Sample(p, Labels(np.array([0]), np.array(box, np.float32), np.ones(1))))
    return ds


@pytest.mark.parametrize("mosaic", [True, False])
def test_augmented_boxes_cover_their_objects(tmp_path, mosaic):
    cfg = TrainConfig(hsv=[0.0, 0.0, 0.0], scale=[0.6, 1.4], translate=0.2)
    aug = TrainAugmenter(_one_box_dataset(tmp_path), 64, cfg, np.random.default_rng(0))
    n_boxes = 0
    for k in range(30):
        img, boxes = aug.sample(k % 3, mosaic)
        assert img.shape == (64, 64, 3)
        red = (img[..., 2] > 128) & (img[..., 1] < 60)
        for _, x1, y1, x2, y2 in boxes:
            assert 0 <= x1 < x2 <= 64 and 0 <= y1 < y2 <= 64
            inner = red[int(np.ceil(y1)) + 1 : int(y2) - 1, int(np.ceil(x1)) + 1 : int(x2) - 1]
            if inner.size:
                assert inner.mean() > 0.9
            n_boxes += 1
        # red pixels outside every box belong to objects cut by the image border (their boxes
        # are dropped when less than 20 % is left)
        covered = np.zeros_like(red)
        for _, x1, y1, x2, y2 in boxes:
            covered[int(y1) : int(np.ceil(y2)), int(x1) : int(np.ceil(x2))] = True
        n, lab, stats, _ = cv2.connectedComponentsWithStats((red & ~covered).astype(np.uint8))
        for c in range(1, n):
            x, y, w, h = stats[c, :4]
            assert x == 0 or y == 0 or x + w == 64 or y + h == 64 or stats[c, 4] < 8
    assert n_boxes > 10


def test_split_by_name_hash_is_stable():
    names = [f"img{k}" for k in range(2000)]
    frac = np.mean([is_val(n, 0.15) for n in names])
    assert 0.12 < frac < 0.18
    assert split_fraction("abc") == split_fraction("abc") != split_fraction("abd")
    assert all(is_val(n, 0.2) for n in names if is_val(n, 0.1))


def test_letterbox_centres_and_scales():
    img = np.full((50, 100, 3), 7, np.uint8)
    out, r, (px, py) = letterbox(img, 64)
    assert out.shape == (64, 64, 3) and r == pytest.approx(0.64)
    assert (px, py) == (0, 16)
    assert (out[py : py + 32] == 7).all() and (out[:py] == 114).all()
