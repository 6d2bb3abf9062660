"""Detector speed on CPU: ``detect`` images/s (batch 1 and batched; torch and onnxruntime) at the
default image size, and training images/s (augmentation + forward + backward + step).

    python bench/detector.py [--weights W.pt] [--threads N] [--n 64] [--json]

Uses DoorDetect images from ../shared when present, else random images of 640x480.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DOORDETECT = REPO.parent / "shared" / "datasets" / "doordetect"


def _images(n: int) -> list[np.ndarray]:
    from doorlog.detect.data import list_images, read_image

    if (DOORDETECT / "images").is_dir():
        paths = list_images(DOORDETECT / "images")[:n]
        return [read_image(p) for p in paths]
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (480, 640, 3), dtype=np.uint8) for _ in range(n)]


def _rate(fn, images: list[np.ndarray], batch: int, repeat: int = 3) -> float:
    fn(images[:batch])  # warm-up
    best = 0.0
    for _ in range(repeat):
        t = time.perf_counter()
        for i in range(0, len(images), batch):
            fn(images[i : i + batch])
        best = max(best, len(images) / (time.perf_counter() - t))
    return best


def bench_detect(weights: Path | None, images: list[np.ndarray], batch: int) -> dict[str, float]:
    import torch

    from doorlog.detect.infer import Predictor

    pred = Predictor.from_weights(weights)
    out = {"img_size": pred.img_size, "conf": pred.conf, "threads": torch.get_num_threads()}
    out["torch_b1"] = _rate(pred, images, 1)
    out[f"torch_b{batch}"] = _rate(pred, images, batch)
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        return out
    from doorlog.detect.export import OnnxBackend, export_onnx
    from doorlog.detect.infer import default_weights

    with tempfile.TemporaryDirectory() as d:
        p = export_onnx(weights or default_weights(), Path(d) / "m.onnx")
        ox = OnnxBackend(p, threads=torch.get_num_threads()).predictor()
        out["onnxruntime_b1"] = _rate(ox, images, 1)
        out[f"onnxruntime_b{batch}"] = _rate(ox, images, batch)
    return out


def bench_train(steps: int, batch: int, img_size: int) -> dict[str, float]:
    import torch

    from doorlog.detect.config import DetectorConfig
    from doorlog.detect.data import Labels, Sample, TrainAugmenter, YoloDataset
    from doorlog.detect.loss import DetectionLoss
    from doorlog.detect.model import Detector
    from doorlog.detect.train import collate, make_optimizer

    cfg = DetectorConfig()
    tc = cfg.train
    if (DOORDETECT / "images").is_dir():
        ds = YoloDataset.load(DOORDETECT, 4, "train", tc.val_fraction)
        ds.samples = ds.samples[: batch * 4]
    else:
        import cv2

        tmp = Path(tempfile.mkdtemp())
        rng = np.random.default_rng(0)
        ds = YoloDataset()
        for k in range(batch * 4):
            p = tmp / f"{k}.png"
            cv2.imwrite(str(p), rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
            lab = Labels(
                np.array([0, 1]),
                np.array([[0.5, 0.5, 0.3, 0.6], [0.6, 0.5, 0.05, 0.05]], np.float32),
                np.ones(2, np.float32),
            )
            ds.samples.append(Sample(p, lab))
    aug = TrainAugmenter(ds, img_size, tc, np.random.default_rng(0))
    model = Detector(4, cfg.model).train()
    opt = make_optimizer(model, tc)
    crit = DetectionLoss(4, model.strides, tc)

    def step(k: int) -> None:
        imgs, t = collate([aug.sample((k * batch + j) % len(aug)) for j in range(batch)])
        loss, _ = crit(model(imgs), t, (img_size, img_size))
        opt.zero_grad()
        loss.backward()
        opt.step()

    step(0)
    t0 = time.perf_counter()
    for k in range(steps):
        step(k + 1)
    return {
        "train_img_s": steps * batch / (time.perf_counter() - t0),
        "batch": batch,
        "img_size": img_size,
        "threads": torch.get_num_threads(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--weights", type=Path, default=None, help="checkpoint (default: shipped model)"
    )
    ap.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=sorted({1, os.cpu_count() or 1}),
        help="thread counts to measure detect with",
    )
    ap.add_argument("--train-threads", type=int, default=1, help="torch threads for training")
    ap.add_argument("--n", type=int, default=64, help="images for the detect benchmark")
    ap.add_argument("--batch", type=int, default=8, help="batch size of the batched figures")
    ap.add_argument("--train-steps", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    import cv2
    import torch

    cv2.setNumThreads(1)
    images = _images(a.n)
    dets = []
    for th in a.threads:
        torch.set_num_threads(th)
        dets.append(bench_detect(a.weights, images, a.batch))
    torch.set_num_threads(a.train_threads)
    tr = bench_train(a.train_steps, 16, dets[0]["img_size"])
    src = "doordetect" if (DOORDETECT / "images").is_dir() else "random"
    res = {
        "detect": dets,
        "train": tr,
        "images": src,
        "cpus": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
    }
    if a.json:
        print(json.dumps(res))
        return
    print(f"{a.n} {src} images, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    for det in dets:
        print(f"detect at {det['img_size']}px, conf {det['conf']}, {det['threads']} thread(s):")
        for k, v in det.items():
            if k.startswith(("torch", "onnx")):
                print(f"  {k:<18} {v:7.1f} images/s")
    print(
        f"train at {tr['img_size']}px, batch {tr['batch']}, {tr['threads']} thread(s): "
        f"{tr['train_img_s']:.1f} images/s"
    )


if __name__ == "__main__":
    sys.exit(main())
