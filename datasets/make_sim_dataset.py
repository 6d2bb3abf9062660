"""Build a detection dataset (images + YOLO labels) from simulated frames.

Either simulates sessions (scenarios in turn, scene seed = session seed, so every session is a new
room) or converts existing simulated logs (``--logs a.mcap b.mcap``; their ``.truth.parquet`` must
sit beside them). Output, in DoorDetect's layout::

    OUT/images/NAME.jpg   OUT/labels/NAME.txt  (class cx cy w h, relative)   OUT/obj.names

Classes: 0 door, 1 handle, 2 cabinet door, 3 refrigerator door. Boxes are the *visible* boxes of
the truth table (``vx0..vy1``); objects with fewer than ``--min-px`` visible pixels are left out.

    .venv/bin/python datasets/make_sim_dataset.py --out data/sim_det --sessions 20 --per-session 15
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import cv2
import pandas as pd

CLASS_IDS = {"door": 0, "handle": 1, "cabinet_door": 2, "refrigerator_door": 3}
NAMES = ["door", "handle", "cabinet door", "refrigerator door"]


def yolo_lines(boxes: pd.DataFrame, width: int, height: int, min_px: int) -> list[str]:
    """YOLO label lines of one frame's truth rows (visible boxes)."""
    out = []
    for b in boxes.itertuples():
        if b.visible_px < min_px or b.vx1 - b.vx0 < 3 or b.vy1 - b.vy0 < 3:
            continue
        cx, cy = (b.vx0 + b.vx1) / 2 / width, (b.vy0 + b.vy1) / 2 / height
        w, h = (b.vx1 - b.vx0) / width, (b.vy1 - b.vy0) / height
        out.append(f"{CLASS_IDS[b.cls]} {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}")
    return out


def convert_log(log: Path, out: Path, prefix: str, min_px: int, every: int = 1) -> int:
    """Write the frames of a simulated log and their labels; returns the number of images."""
    from doorlog.io import open_log
    from doorlog.sim.simulate import TOPIC_RGB
    from doorlog.sim.truth import truth_paths
    from doorlog.util.atomic import atomic_path

    boxes = pd.read_parquet(truth_paths(log)["boxes"])
    by_stamp = {s: g for s, g in boxes.groupby("stamp_ns")}
    n = 0
    for i, m in enumerate(open_log(log).messages([TOPIC_RGB])):
        if i % every:
            continue
        img = m.data.data
        rows = by_stamp.get(m.data.header.stamp_ns, boxes.iloc[:0])
        name = f"{prefix}_{i:05d}"
        with atomic_path(out / "images" / f"{name}.jpg") as tmp:
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 92])  # fmt: skip
            tmp.write_bytes(buf.tobytes())
        with atomic_path(out / "labels" / f"{name}.txt") as tmp:
            lines = yolo_lines(rows, img.shape[1], img.shape[0], min_px)
            tmp.write_text("".join(line + "\n" for line in lines))
        n += 1
    return n


def main() -> None:
    ap = argparse.ArgumentParser(description="Simulated frames -> images + YOLO labels.")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--logs", type=Path, nargs="*", default=[], help="existing simulated logs")
    ap.add_argument("--sessions", type=int, default=10, help="sessions to simulate")
    ap.add_argument("--per-session", type=int, default=15, help="frames per simulated session")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0, help="first session/scene seed")
    ap.add_argument("--min-px", type=int, default=40, help="least visible pixels of a box")
    args = ap.parse_args()
    os.environ.setdefault("DOORLOG_QUIET", "1")
    from doorlog.sim.scene import SCENARIOS
    from doorlog.sim.simulate import SimOptions, simulate
    from doorlog.util.atomic import atomic_path

    args.out.mkdir(parents=True, exist_ok=True)
    total = 0
    for log in args.logs:
        total += convert_log(log, args.out, log.stem, args.min_px)
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.sessions):
            seed = args.seed + k
            scenario = SCENARIOS[k % len(SCENARIOS)]
            log = Path(tmp) / f"sim_{seed}.mcap"
            fps = max(args.per_session / args.duration, 0.05)
            simulate(SimOptions(scenario, seed=seed, duration=args.duration, fps=fps), None, log)
            total += convert_log(log, args.out, f"sim{seed:04d}_{scenario}", args.min_px)
            for p in Path(tmp).iterdir():
                p.unlink()
    with atomic_path(args.out / "obj.names") as tmp:
        tmp.write_text("".join(n + "\n" for n in NAMES))
    print(f"wrote {total} images with YOLO labels to {args.out}")


if __name__ == "__main__":
    main()
