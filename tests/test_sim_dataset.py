"""The simulated detection dataset: images and YOLO labels agree with the truth table."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from doorlog.sim.simulate import SimOptions, simulate
from doorlog.sim.truth import truth_paths

SCRIPT = Path(__file__).resolve().parents[1] / "datasets" / "make_sim_dataset.py"


def _load():
    spec = importlib.util.spec_from_file_location("make_sim_dataset", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_convert_log_writes_yolo_labels(tmp_path):
    mod = _load()
    log = tmp_path / "s.mcap"
    simulate(
        SimOptions("cabinet-left", seed=4, duration=2.0, fps=2, width=320, height=240), None, log
    )
    n = mod.convert_log(log, tmp_path / "ds", "s", min_px=40)
    assert n == 5
    boxes = pd.read_parquet(truth_paths(log)["boxes"])
    labels = sorted((tmp_path / "ds" / "labels").glob("*.txt"))
    images = sorted((tmp_path / "ds" / "images").glob("*.jpg"))
    assert len(labels) == len(images) == n
    rows = [line.split() for p in labels for line in p.read_text().splitlines()]
    arr = np.array([[float(x) for x in r] for r in rows])
    assert set(arr[:, 0].astype(int)) <= {0, 1, 2, 3} and 1 in set(arr[:, 0].astype(int))
    assert ((arr[:, 1:] >= 0) & (arr[:, 1:] <= 1)).all()
    kept = boxes[
        (boxes.visible_px >= 40) & (boxes.vx1 - boxes.vx0 >= 3) & (boxes.vy1 - boxes.vy0 >= 3)
    ]
    assert len(rows) == len(kept)
    img = cv2.imread(str(images[0]))
    assert img.shape == (240, 320, 3)
    # first frame: label boxes back in pixels equal the truth's visible boxes
    first = kept[kept.frame == 0].sort_values(["vx0", "vy0"])
    lab = np.array(
        [[float(x) for x in line.split()] for line in labels[0].read_text().splitlines()]
    )
    px = np.column_stack([(lab[:, 1] - lab[:, 3] / 2) * 320, (lab[:, 2] - lab[:, 4] / 2) * 240])
    px = px[np.lexsort((px[:, 1], px[:, 0]))]
    np.testing.assert_allclose(px, first[["vx0", "vy0"]].to_numpy(float), atol=1e-3)
