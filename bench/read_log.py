"""Log reading speed: doorlog's decoding + RGB-D frame assembly vs the raw mcap reader.

Writes a synthetic 640x480 RGB-D MCAP (``--frames`` frames at 15 fps, zstd chunks, noisy images so
they compress like real ones), then times over the same bytes, in the same process:

* raw: ``mcap`` ``make_reader(...).iter_messages`` over the RGB, depth and camera-info topics, no
  decoding (the floor any reader pays: I/O, decompression, record parsing);
* doorlog: ``iter_rgbd_frames`` (CDR decoding to numpy, depth to metres, pairing, intrinsics).

Prints messages/s and MB/s of each and the ratio doorlog/raw (target >= 0.5).
Usage: ``.venv/bin/python bench/read_log.py [--frames 300] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from doorlog.io import iter_rgbd_frames, open_log
from doorlog.io import msgs as m
from doorlog.io.writer import McapLogWriter

RGB = "/hsrb/head_rgbd_sensor/rgb/image_rect_color"
DEPTH = "/hsrb/head_rgbd_sensor/depth_registered/image_rect_raw"
INFO = "/hsrb/head_rgbd_sensor/rgb/camera_info"
K = np.array([[554.0, 0, 320.0], [0, 554.0, 240.0], [0, 0, 1]])


def write_log(path: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:480, 0:640]
    base_rgb = np.stack([xx % 256, yy % 256, (xx + yy) % 256], -1).astype(np.uint8)
    with McapLogWriter(path) as w:
        for i in range(n):
            t = 1_700_000_000_000_000_000 + i * 66_666_667
            noise = rng.integers(0, 12, (480, 640, 3), dtype=np.uint8)
            rgb = base_rgb + noise
            depth = (1500 + 300 * np.sin(xx / 80 + i / 10) + rng.normal(0, 4, (480, 640))).astype(
                np.uint16
            )
            w.write(RGB, "sensor_msgs/msg/Image", m.image(rgb, t, "head_rgbd_sensor_rgb_frame"), t)
            w.write(
                DEPTH,
                "sensor_msgs/msg/Image",
                m.image(depth, t + 2_000_000, "head_rgbd_sensor_rgb_frame"),
                t + 2_000_000,
            )
            w.write(
                INFO,
                "sensor_msgs/msg/CameraInfo",
                m.camera_info(K, 640, 480, t, "head_rgbd_sensor_rgb_frame"),
                t,
            )


def raw_read(path: Path) -> tuple[int, int]:
    n = nbytes = 0
    with path.open("rb") as f:
        for _, _, msg in make_reader(f).iter_messages(
            topics=[RGB, DEPTH, INFO], log_time_order=True
        ):
            n += 1
            nbytes += len(msg.data)
    return n, nbytes


def doorlog_read(path: Path) -> tuple[int, int]:
    stats: dict[str, int] = {}
    frames = 0
    with open_log(path) as r:
        for fr in iter_rgbd_frames(r, stats=stats):
            frames += 1
            assert fr.depth.dtype == np.float32 and fr.rgb.shape == (480, 640, 3)
    return frames, stats["rgb"] + stats["depth"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.mcap"
        write_log(path, args.frames)
        size = path.stat().st_size
        print(f"log: {args.frames} RGB-D frames 640x480, {size / 1e6:.1f} MB on disk (zstd)")
        raw_t, dl_t = [], []
        for _ in range(args.repeat):  # interleaved so both see the same cache state
            t0 = time.perf_counter()
            n_raw, nbytes = raw_read(path)
            raw_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            n_frames, n_img = doorlog_read(path)
            dl_t.append(time.perf_counter() - t0)
        raw, dl = min(raw_t), min(dl_t)
        n_msgs = n_raw  # the same messages: RGB + depth + camera info
        print(
            f"raw mcap reader:      {n_msgs / raw:8.1f} msg/s  {nbytes / raw / 1e6:8.1f} MB/s  ({raw:.2f} s)"
        )
        print(
            f"doorlog frames:       {n_msgs / dl:8.1f} msg/s  {nbytes / dl / 1e6:8.1f} MB/s  ({dl:.2f} s, "
            f"{n_frames / dl:.1f} RGB-D frames/s)"
        )
        print(f"ratio doorlog / raw:  {raw / dl:.2f}  (target >= 0.5)")
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"peak RSS of this process: {peak:.0f} MB for a {size / 1e6:.0f} MB log (streaming)")


if __name__ == "__main__":
    main()
