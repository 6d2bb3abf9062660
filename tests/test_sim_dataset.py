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


def test_dataset_job_mixed_with_real_images_trains_and_evaluates(tmp_path, cli, monkeypatch):
    """The dataset job on a tiny mix, as for the default model: simulated frames rendered by the
    job and a (synthetic stand-in for a) DoorDetect folder, a short training run on both, the
    evaluation of the result on the simulated frames."""
    import json
    import subprocess
    import sys

    from detect_synth import make_dataset, write_config

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    sim = tmp_path / "sim"
    cmd = [sys.executable, str(SCRIPT), "--out", str(sim), "--sessions", "1",
           "--per-session", "3", "--duration", "3", "--seed", "5"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (sim / "obj.names").read_text().split("\n")[:2] == ["door", "handle"]
    n_sim = len(list((sim / "images").glob("*.jpg")))
    assert n_sim >= 3 and len(list((sim / "labels").glob("*.txt"))) == n_sim
    real = make_dataset(tmp_path / "real")
    code, _, err = cli("train", "--data", sim, "--data", real, "--out", tmp_path / "w.pt",
                       "--config", write_config(tmp_path / "tiny.yaml"), "--work-dir",
                       tmp_path / "work", "--max-steps", "2", "--no-progress")  # fmt: skip
    assert code == 0, err
    code, _, err = cli("detect", sim / "images", "--out", tmp_path / "pred", "--weights",
                       tmp_path / "w.pt", "--conf", "0.001")  # fmt: skip
    assert code == 0, err
    code, out, err = cli("evaluate", "--labels", sim, "--pred", tmp_path / "pred", "--json",
                         "--no-coco")  # fmt: skip
    assert code == 0, err
    res = json.loads(out)
    assert 0.0 <= res["mAP"] <= 1.0 and sum(c["n_gt"] for c in res["classes"].values()) > 0
