"""Tiny synthetic detection datasets for the detector tests: drawn rectangles on noise."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

TINY_CONFIG = {
    "model": {"widths": [8, 8, 16, 16, 32], "depths": [1, 1, 1, 1], "head_width": 16},
    "train": {
        "img_size": 64,
        "batch_size": 4,
        "epochs": 1,
        "val_fraction": 0.3,
        "warmup_epochs": 0.5,
    },
    "infer": {"img_size": 64},
}


def make_dataset(root: Path, n: int = 12, w: int = 80, h: int = 64, seed: int = 0) -> Path:
    """``root/images/imgK.png`` + ``root/labels/imgK.txt``: a 'door' (tall grey box) and a
    'handle' (small dark box inside it) per image."""
    rng = np.random.default_rng(seed)
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "labels").mkdir(parents=True, exist_ok=True)
    for k in range(n):
        img = rng.integers(0, 80, (h, w, 3), dtype=np.uint8)
        dw, dh = int(rng.integers(20, 30)), int(rng.integers(40, 55))
        x1, y1 = int(rng.integers(0, w - dw)), int(rng.integers(0, h - dh))
        cv2.rectangle(img, (x1, y1), (x1 + dw - 1, y1 + dh - 1), (200, 200, 200), -1)
        hx, hy = x1 + dw - 9, y1 + dh // 2
        cv2.rectangle(img, (hx, hy), (hx + 5, hy + 3), (20, 20, 160), -1)
        cv2.imwrite(str(root / "images" / f"img{k}.png"), img)
        lines = [
            f"0 {(x1 + dw / 2) / w:.6f} {(y1 + dh / 2) / h:.6f} {dw / w:.6f} {dh / h:.6f}",
            f"1 {(hx + 3) / w:.6f} {(hy + 2) / h:.6f} {6 / w:.6f} {4 / h:.6f}",
        ]
        (root / "labels" / f"img{k}.txt").write_text("\n".join(lines) + "\n")
    return root


def write_config(path: Path, **train) -> Path:
    cfg = {k: dict(v) for k, v in TINY_CONFIG.items()}
    cfg["train"].update(train)
    path.write_text(yaml.safe_dump(cfg))
    return path
