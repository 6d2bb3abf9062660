"""Train a few steps, detect and evaluate on a tiny synthetic dataset, through the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from detect_synth import make_dataset, write_config

from doorlog.detect.data import is_val, list_images


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """ONNX exports cached by ``detect --engine auto`` go to a temporary folder."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A dataset and a checkpoint trained for a few steps (shared by the tests of this module)."""
    import sys

    from doorlog.cli.main import main

    root = tmp_path_factory.mktemp("det")
    data = make_dataset(root / "data")
    cfg = write_config(root / "tiny.yaml")
    argv = [
        "doorlog",
        "train",
        "--data",
        str(data),
        "--out",
        str(root / "w.pt"),
        "--config",
        str(cfg),
        "--work-dir",
        str(root / "work"),
        "--max-steps",
        "3",
        "--no-progress",
    ]
    old = sys.argv
    sys.argv = argv
    try:
        with pytest.raises(SystemExit) as exc:
            main()
            raise SystemExit(0)
    finally:
        sys.argv = old
    assert exc.value.code in (0, None)
    return root, data, cfg


def test_checkpoint_is_weights_only_with_names_and_config(trained):
    root, _, _ = trained
    ck = torch.load(root / "w.pt", map_location="cpu", weights_only=True)
    assert ck["config"]["class_names"] == ["door", "handle", "cabinet_door", "refrigerator_door"]
    assert ck["config"]["model"]["widths"] == [8, 8, 16, 16, 32]
    assert all(v.dtype in (torch.float16, torch.int64) for v in ck["model"].values())
    full = torch.load(root / "work" / "last.pt", map_location="cpu", weights_only=True)
    assert full["epoch"] == 1 and "optimizer" in full
    hist = (root / "work" / "history.csv").read_text().splitlines()
    assert hist[0].startswith("epoch,loss") and len(hist) == 2


def test_resume_continues_epochs(trained, tmp_path, cli):
    root, data, cfg = trained
    code, out, err = cli(
        "train",
        "--data",
        data,
        "--out",
        tmp_path / "w2.pt",
        "--config",
        cfg,
        "--work-dir",
        tmp_path / "work",
        "--resume",
        root / "work" / "last.pt",
        "--epochs",
        "2",
        "--no-progress",
        "--json",
    )
    assert code == 0, err
    ck = torch.load(tmp_path / "work" / "last.pt", weights_only=True)
    assert ck["epoch"] == 2 and [h["epoch"] for h in ck["history"]] == [1, 2]
    doc = json.loads(out)  # the per-epoch lines went to stderr
    assert doc["weights"] == str(tmp_path / "w2.pt") and [h["epoch"] for h in doc["history"]] == [
        1,
        2,
    ]
    # a compact (shipped) checkpoint resumes too: weights and epoch count, a fresh optimiser
    code, out, err = cli(
        "train",
        "--data",
        data,
        "--out",
        tmp_path / "w3.pt",
        "--config",
        cfg,
        "--work-dir",
        tmp_path / "work3",
        "--resume",
        root / "w.pt",
        "--epochs",
        "2",
        "--no-progress",
    )
    assert code == 0, err
    ck = torch.load(tmp_path / "work3" / "last.pt", weights_only=True)
    assert ck["epoch"] == 2 and len(ck["history"]) == 2


def test_init_fine_tunes_from_weights_with_fresh_schedule(trained, tmp_path, cli):
    root, data, cfg = trained
    parent = torch.load(root / "w.pt", weights_only=True)
    args = ["train", "--data", data, "--config", cfg, "--no-progress", "--max-steps", "1"]
    code, _, err = cli(
        *args,
        "--out",
        tmp_path / "ft.pt",
        "--work-dir",
        tmp_path / "ftwork",
        "--init",
        root / "w.pt",
        "--img-size",
        "96",
        "--lr",
        "1e-12",
    )
    assert code == 0, err
    ck = torch.load(tmp_path / "ft.pt", weights_only=True)
    # a fresh run: epoch 1 of its own schedule, the parent's curve kept beside it
    assert ck["epoch"] == 1 and len(ck["history"]) == 1
    assert ck["parent"]["file"] == "w.pt" and ck["parent"]["epochs"] == parent["epoch"]
    assert ck["parent"]["history"] == parent["history"]
    assert ck["config"]["train"]["img_size"] == 96 and ck["config"]["infer"]["img_size"] == 96
    # with a vanishing learning rate the conv weights are the parent's (BN statistics move)
    convs = [k for k, v in ck["model"].items() if k.endswith("weight") and v.ndim == 4]
    assert convs and all(torch.equal(ck["model"][k], parent["model"][k]) for k in convs)
    # the model card's curve: the parent's epochs, then this stage's, numbered on
    from doorlog.detect.report import curve_rows, plot_learning_curve, write_curve_csv

    rows = curve_rows(ck)
    n0 = len(parent["history"])
    assert [r["epoch"] for r in rows] == list(range(1, n0 + 2))
    assert [r["stage"] for r in rows] == [1] * n0 + [2]
    assert rows[-1]["img_size"] == 96 and rows[-1]["stage_epoch"] == 1
    assert rows[-1]["val_mAP"] == ck["history"][0]["val_mAP"]
    write_curve_csv(rows, tmp_path / "curve.csv")
    plot_learning_curve(rows, tmp_path / "curve.png")
    assert len((tmp_path / "curve.csv").read_text().splitlines()) == n0 + 2
    assert (tmp_path / "curve.png").read_bytes()[:4] == b"\x89PNG"

    # --init and --resume exclude each other; --lr must be positive
    code, _, err = cli(
        *args, "--out", tmp_path / "x.pt", "--init", root / "w.pt", "--resume", root / "w.pt"
    )
    assert code == 3 and "exclude each other" in err
    code, _, err = cli(*args, "--out", tmp_path / "x.pt", "--lr", "0")
    assert code == 3 and "--lr must be positive" in err


def test_split_is_deterministic_and_disjoint(trained):

    _, data, _ = trained
    from doorlog.detect.data import YoloDataset

    tr = YoloDataset.load(data, 4, "train", 0.3)
    va = YoloDataset.load(data, 4, "val", 0.3)
    names_tr = {s.path.stem for s in tr.samples}
    names_va = {s.path.stem for s in va.samples}
    assert names_tr.isdisjoint(names_va) and len(names_tr | names_va) == 12
    assert names_va == {p.stem for p in list_images(data / "images") if is_val(p.stem, 0.3)}


def test_detect_then_evaluate(trained, tmp_path, cli):
    root, data, _ = trained
    (tmp_path / "pred").mkdir()
    (tmp_path / "pred" / "stale.log").write_text("x")
    code, out, err = cli(
        "detect",
        data / "images",
        "--out",
        tmp_path / "pred",
        "--weights",
        root / "w.pt",
        "--conf",
        "0.001",
    )
    assert code == 0, err
    txts = sorted(p.name for p in (tmp_path / "pred").glob("*.txt"))
    assert txts == sorted(f"img{k}.txt" for k in range(12))
    rows = [
        line.split()
        for p in (tmp_path / "pred").glob("*.txt")
        for line in p.read_text().splitlines()
    ]
    assert rows and all(len(r) == 6 for r in rows)
    vals = np.array(rows, float)
    assert set(vals[:, 0].astype(int)) <= {0, 1, 2, 3}
    assert (vals[:, 1:5] >= 0).all() and (vals[:, 1:5] <= 1).all() and (vals[:, 5] >= 0.001).all()
    code, out, err = cli("evaluate", "--labels", data, "--pred", tmp_path / "pred", "--json")
    assert code == 0, err
    res = json.loads(out)
    assert set(res["classes"]) == {"door", "handle"}
    assert res["classes"]["door"]["n_gt"] == 12 and 0.0 <= res["mAP"] <= 1.0


def test_detect_single_image_and_unreadable(trained, tmp_path, cli):
    root, data, _ = trained
    code, out, err = cli(
        "detect", data / "images" / "img0.png", "--out", tmp_path / "o", "--weights", root / "w.pt"
    )
    assert code == 0, err
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["img0.txt"]
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "empty.jpg").write_bytes(b"")
    code, out, err = cli(
        "detect", bad / "empty.jpg", "--out", tmp_path / "o2", "--weights", root / "w.pt"
    )
    assert code == 3 and "empty.jpg" in err and "Traceback" not in err
    (bad / "ok.png").write_bytes((data / "images" / "img1.png").read_bytes())
    code, out, err = cli("detect", bad, "--out", tmp_path / "o3", "--weights", root / "w.pt")
    assert code == 0 and "empty.jpg" in err
    assert [p.name for p in (tmp_path / "o3").iterdir()] == ["ok.txt"]


def test_bad_inputs_give_one_line_errors(trained, tmp_path, cli):
    root, data, cfg = trained
    code, _, err = cli(
        "detect", data / "images", "--out", tmp_path / "o", "--weights", tmp_path / "none.pt"
    )
    assert code == 3 and "does not exist" in err
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    code, _, err = cli(
        "detect", data / "images", "--out", tmp_path / "o", "--weights", tmp_path / "junk.pt"
    )
    assert code == 3 and "cannot load weights" in err
    # a checkpoint for another class list cannot be resumed with this one
    other = tmp_path / "other.yaml"
    other.write_text(cfg.read_text() + "class_names: [door, window]\n")
    code, _, err = cli(
        "train",
        "--data",
        data,
        "--out",
        tmp_path / "w.pt",
        "--config",
        other,
        "--resume",
        root / "w.pt",
        "--no-progress",
    )
    assert code == 3 and "trained for classes" in err
    # a bad label line is reported with file and line
    bad = make_dataset(tmp_path / "badset", n=3)
    with open(bad / "labels" / "img1.txt", "a") as f:
        f.write("1 0.5 0.5 -0.1 0.2\n")
    code, _, err = cli(
        "train", "--data", bad, "--out", tmp_path / "w3.pt", "--config", cfg, "--no-progress"
    )
    assert code == 3 and "img1.txt:3" in err and "Traceback" not in err
    # an unreadable training image is skipped with a warning
    (bad / "labels" / "img1.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (bad / "images" / "img2.png").write_bytes(b"")
    code, _, err = cli(
        "train",
        "--data",
        bad,
        "--out",
        tmp_path / "w4.pt",
        "--config",
        cfg,
        "--no-progress",
        "--max-steps",
        "1",
    )
    assert code == 0 and "img2.png" in err
    code, _, err = cli("evaluate", "--labels", data, "--pred", tmp_path / "missing")
    assert code == 3 and "does not exist" in err


def test_boxes_outside_image_are_clipped_with_warning(tmp_path):
    from doorlog.detect.data import parse_label_file

    p = tmp_path / "a.txt"
    p.write_text("0 0.95 0.5 0.2 0.2\n")
    lab, warnings = parse_label_file(p, 4)
    assert warnings and "a.txt:1" in warnings[0]
    assert lab.boxes[0] == pytest.approx([0.925, 0.5, 0.15, 0.2])


def test_detect_on_log_writes_parquet(trained, tmp_path, cli):
    import pandas as pd
    from logfactory import write_ros1_bag

    root, _, _ = trained
    bag = tmp_path / "s.bag"
    write_ros1_bag(bag, n_frames=3)
    code, out, err = cli(
        "detect", bag, "--out", tmp_path / "o", "--weights", root / "w.pt", "--conf", "0.0",
        "--json",
    )  # fmt: skip
    assert code == 0, err
    df = pd.read_parquet(tmp_path / "o" / "detections.parquet")
    doc = json.loads(out)
    assert doc["detections"] == len(df) and doc["frames_with_boxes"] == df["stamp_ns"].nunique()
    assert list(df.columns) == ["stamp_ns", "class", "score", "x1", "y1", "x2", "y2"]
    assert df["stamp_ns"].nunique() == 3 and set(df["class"]) <= {
        "door",
        "handle",
        "cabinet_door",
        "refrigerator_door",
    }
    assert (df["x2"] <= 64).all() and (df["y2"] <= 48).all()
    assert not list((tmp_path / "o").glob("*.txt"))


def test_onnx_cache_is_safe_for_parallel_workers(trained, tmp_path):
    """Batch workers export the same checkpoint at once: one valid file, no temporaries left."""
    import os
    import subprocess
    import sys

    import onnx

    root, _, _ = trained
    code = (
        "import sys; from doorlog.detect.export import cached_onnx; "
        "print(cached_onnx(sys.argv[1], 64))"
    )
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "shared_cache"))
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(root / "w.pt")],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    paths = {o[0].strip() for o in outs}
    assert len(paths) == 1
    folder = tmp_path / "shared_cache" / "doorlog"
    assert [p.name for p in folder.iterdir()] == [os.path.basename(paths.pop())]
    onnx.checker.check_model(str(next(folder.iterdir())))


def test_onnx_export_matches_torch(trained, tmp_path, cli):

    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from doorlog.detect.export import OnnxBackend
    from doorlog.detect.infer import Predictor

    root, data, _ = trained
    code, out, err = cli("export", "--weights", root / "w.pt", "-o", tmp_path / "m.onnx", "--json")
    assert code == 0, err
    assert json.loads(out)["bytes"] == (tmp_path / "m.onnx").stat().st_size
    pt = Predictor.from_weights(root / "w.pt")
    ox = OnnxBackend(tmp_path / "m.onnx").predictor()
    batch = np.random.default_rng(0).random((2, 3, 64, 64), dtype=np.float32)
    assert np.allclose(pt.raw(batch), ox.raw(batch), atol=1e-3, rtol=1e-3)
    code, _, err = cli(
        "detect", data / "images", "--out", tmp_path / "o", "--weights", tmp_path / "m.onnx"
    )
    assert code == 0, err
    assert len(list((tmp_path / "o").glob("*.txt"))) == 12


def test_engines_agree(trained, tmp_path, cli):
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    root, data, _ = trained
    outs = {}
    for engine in ("torch", "onnxruntime", "opencv"):
        code, _, err = cli(
            "detect",
            data / "images",
            "--out",
            tmp_path / engine,
            "--weights",
            root / "w.pt",
            "--engine",
            engine,
            "--conf",
            "0.01",
        )
        assert code == 0, err
        outs[engine] = {p.name: np.loadtxt(p, ndmin=2) for p in (tmp_path / engine).glob("*.txt")}
    assert list((tmp_path / "cache" / "doorlog").glob("*.onnx"))
    for engine in ("onnxruntime", "opencv"):
        for name, ref in outs["torch"].items():
            got = outs[engine][name]
            assert abs(len(got) - len(ref)) <= 1  # a score right at --conf may flip
            assert np.allclose(got[0], ref[0], atol=2e-3)  # the best detection
            n = min(len(got), len(ref))
            assert np.allclose(np.sort(got[:n, 5]), np.sort(ref[:n, 5]), atol=2e-3)


def test_tta_adds_flipped_candidates(trained):
    from doorlog.detect.infer import Predictor

    root, data, _ = trained
    import cv2

    img = cv2.imread(str(data / "images" / "img0.png"))
    pred = Predictor.from_weights(root / "w.pt", conf=0.0, max_det=1000)
    plain = pred([img])[0]
    pred.tta = True
    both = pred([img])[0]
    # the flipped pass of the mirrored image gives the plain detections, mirrored
    pred.tta = False
    mirrored = pred([np.ascontiguousarray(img[:, ::-1])])[0]
    assert len(both) >= len(plain)
    best = max(plain.scores.max(), mirrored.scores.max())
    assert both.scores.max() == pytest.approx(best, abs=1e-5)
    # the best box overall (NMS always keeps it) is the plain best or the mirrored best flipped back
    x1, y1, x2, y2 = mirrored.boxes[int(np.argmax(mirrored.scores))]
    back = np.array([img.shape[1] - x2, y1, img.shape[1] - x1, y2])
    front = plain.boxes[int(np.argmax(plain.scores))]
    assert min(np.abs(both.boxes[0] - back).max(), np.abs(both.boxes[0] - front).max()) < 1e-3


def test_boxes_in_the_letterbox_padding_are_dropped():
    """A 64x32 image letterboxed to 64 has 16 px of padding above: a box there is no detection."""
    from doorlog.detect.infer import postprocess
    from doorlog.detect.model import make_anchors

    pts = make_anchors(64, 64, [8, 16, 32])[0].numpy()
    raw = np.zeros((1, len(pts), 4 + 4), np.float32)
    raw[..., 4:] = -20.0  # every score ~0
    top = int(np.argmin(np.abs(pts[:, 0] - 20) + np.abs(pts[:, 1] - 4)))  # (20, 4): padding
    mid = int(np.argmin(np.abs(pts[:, 0] - 36) + np.abs(pts[:, 1] - 28)))  # (36, 28): image
    raw[0, [top, mid], :4] = 3.0
    raw[0, [top, mid], 5] = 5.0  # class 1, score 0.993
    (det,) = postprocess(raw, 64, [8, 16, 32], [(1.0, 0, 16)], [(32, 64)])
    assert det.classes.tolist() == [1]
    x0, y0 = pts[mid] - [0, 16]
    np.testing.assert_allclose(det.boxes[0], [x0 - 3, y0 - 3, x0 + 3, y0 + 3], atol=1e-5)


def test_rgb_input_gives_the_detections_of_its_bgr_copy(trained):
    """``predict_rgb`` (a log's frames as they are) is the detector on their BGR copies, and the
    batch holds exactly x / 255 of every letterboxed pixel."""
    import cv2

    from doorlog.detect.data import letterbox
    from doorlog.detect.infer import Predictor, preprocess

    root, data, _ = trained
    bgr = [cv2.imread(str(data / "images" / f"img{i}.png")) for i in range(3)]
    rgb = [np.ascontiguousarray(im[..., ::-1]) for im in bgr]
    batch, meta = preprocess(rgb, 64, rgb=True)
    for i, im in enumerate(bgr):
        lb, r, pad = letterbox(im, 64)
        want = (lb[:, :, ::-1].transpose(2, 0, 1) / 255.0).astype(np.float32)
        np.testing.assert_array_equal(batch[i], want)
        assert meta[i] == (r, *pad)
    assert np.array_equal(preprocess(bgr, 64)[0], batch)
    pred = Predictor.from_weights(root / "w.pt", conf=0.0, max_det=1000)
    for a, b in zip(pred(bgr), pred.predict_rgb(rgb), strict=True):
        assert np.array_equal(a.boxes, b.boxes) and np.array_equal(a.scores, b.scores)
        assert np.array_equal(a.classes, b.classes)
