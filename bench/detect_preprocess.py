"""The detect stage's preprocessing on a log's RGB frames, against the path it replaced, in one
process: CPU seconds for every frame, and the ratio.

Baseline (before 4fbd62a): a BGR copy of every frame, letterboxed, flipped back to RGB and
divided by 255 in float64. Now (``preprocess(..., rgb=True)``): the RGB frame letterboxed as it
is and looked up in a float32 table of x / 255. The batches must be bit-identical.

Run: ``.venv/bin/python bench/detect_preprocess.py LOG [--repeats 3]`` (LOG: e.g. the README
main job's ``runs/demo/session.mcap``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from doorlog.detect.data import letterbox
from doorlog.detect.infer import preprocess
from doorlog.io import open_log, pick_topic
from doorlog.io.frames import rgb_of

SIZE, BATCH = 320, 8  # the shipped model's input size and the detect stage's batch


def baseline(images: list) -> np.ndarray:
    bgr = [np.ascontiguousarray(rgb_of(i)[..., ::-1]) for i in images]
    out = np.empty((len(bgr), 3, SIZE, SIZE), np.float32)
    for k, im in enumerate(bgr):
        out[k] = letterbox(im, SIZE)[0][:, :, ::-1].transpose(2, 0, 1) / 255.0
    return out


def now(images: list) -> np.ndarray:
    return preprocess([rgb_of(i) for i in images], SIZE, rgb=True)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with open_log(args.log) as reader:
        topic = pick_topic(reader, ["/hsrb/head_rgbd_sensor/rgb/image_rect_color"], "RGB image")
        images = [m.data for m in reader.messages([topic])]
    same = all(
        np.array_equal(baseline(images[s : s + BATCH]), now(images[s : s + BATCH]))
        for s in range(0, len(images), BATCH)
    )
    print(f"{len(images)} frames; batches bit-identical: {same}")
    cpu = {"baseline": [], "now": []}
    for _ in range(args.repeats):
        for name, f in (("baseline", baseline), ("now", now)):  # alternating
            t0 = time.process_time()
            for s in range(0, len(images), BATCH):
                f(images[s : s + BATCH])
            cpu[name].append(time.process_time() - t0)
    for name, v in cpu.items():
        print(f"{name}: CPU {np.median(v):.2f} s median [{min(v):.2f}, {max(v):.2f}]")
    print(f"ratio baseline / now: {np.median(cpu['baseline']) / np.median(cpu['now']):.1f}x")


if __name__ == "__main__":
    main()
