"""Camera ego-motion from depth alone (KISS-ICP, :mod:`doorlog.manip.egomotion`) against TF.

For each log that has TF, the camera poses from depth alone (what a recording without TF gets)
are compared with the log's own TF camera poses, both taken relative to the first frame: frames
per second of the ego-motion, the path length, the final position error and the drift (final
error over path length, %), and the largest position error over the session; then the median of
the weakest geometric constraint and the spans where the stage says ego-motion degenerated.

Run: ``.venv/bin/python bench/egomotion.py LOG.mcap [LOG.mcap ...]``
(e.g. ``doorlog simulate human-demo-moving --scene-seed 91000`` and a robot scenario).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from doorlog.config import LogConfig
from doorlog.io import iter_rgbd_frames, open_log
from doorlog.io.frame_table import frame_table
from doorlog.manip.config import EgoMotionConfig
from doorlog.manip.egomotion import camera_motion, drift
from doorlog.util.geometry import matrix_from_pose


def tf_poses(log: Path, cfg: LogConfig) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, (N, 4, 4) camera poses in odom) of the frames the log's TF places."""
    with open_log(log) as reader:
        f = frame_table(reader, cfg)
    f = f[f.cam_x.notna()]
    poses = [
        matrix_from_pose(
            np.array([r.cam_x, r.cam_y, r.cam_z]),
            np.array([r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw]),
        )
        for r in f.itertuples()
    ]
    return f.stamp_ns.to_numpy(np.int64), np.array(poses)


def one_log(log: Path, cfg: EgoMotionConfig, log_cfg: LogConfig) -> dict:
    """The figures of one log (see the module docstring)."""
    stamps, truth = tf_poses(log, log_cfg)
    if not len(stamps):
        return {"log": log.name, "error": "no TF camera poses"}
    t0 = time.perf_counter()
    with open_log(log) as reader:
        em = camera_motion(iter_rgbd_frames(reader, log_cfg.topics, log_cfg.frames), cfg)
    sec = time.perf_counter() - t0
    common, ie, it = np.intersect1d(em.t_ns, stamps, return_indices=True)
    rel = np.linalg.inv(truth[it[0]]) @ truth[it]  # camera k in camera 0, from TF
    est = em.poses[ie]
    err = np.linalg.norm(est[:, :3, 3] - rel[:, :3, 3], axis=1)
    final, length, ratio = drift(est[:, :3, 3], rel[:, :3, 3])
    return {
        "log": log.name,
        "frames": len(em.t_ns),
        "fps": len(em.t_ns) / sec,
        "path_m": length,
        "final_err_m": final,
        "drift_pct": 100 * ratio,
        "max_err_m": float(err.max()),
        "weakest": float(np.median(em.constraint)) if len(em.constraint) else np.nan,
        "degenerate": [str(d) for d in em.degenerate],
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("logs", nargs="+", type=Path)
    d = EgoMotionConfig()
    ap.add_argument("--stride", type=int, default=d.stride, help="every n-th pixel")
    ap.add_argument("--min-range", type=float, default=d.min_range_m, help="m")
    ap.add_argument("--max-range", type=float, default=d.max_range_m, help="m")
    ap.add_argument("--voxel", type=float, default=d.voxel_m, help="KISS-ICP map voxel, m")
    args = ap.parse_args(argv)
    cfg = EgoMotionConfig(
        stride=args.stride,
        min_range_m=args.min_range,
        max_range_m=args.max_range,
        voxel_m=args.voxel,
    )
    print(f"KISS-ICP: {cfg}")
    rows = [one_log(p, cfg, LogConfig()) for p in args.logs]
    keys = ["frames", "fps", "path_m", "final_err_m", "drift_pct", "max_err_m"]
    print(f"{'log':44s} " + " ".join(f"{k:>11s}" for k in keys))
    for r in rows:
        if "error" in r:
            print(f"{r['log']:44s} {r['error']}")
            continue
        print(f"{r['log']:44s} " + " ".join(f"{r[k]:11.3f}" for k in keys))
        print(f"  weakest constraint (median over frames) {r['weakest']:.3f}")
        for d in r["degenerate"]:
            print(f"  degenerate: {d}")
    ok = [r for r in rows if "error" not in r]
    if ok:
        d = np.array([r["drift_pct"] for r in ok])
        fps = np.array([r["fps"] for r in ok])
        print(
            f"drift % median {np.median(d):.1f} [{d.min():.1f}, {d.max():.1f}]; "
            f"frames/s median {np.median(fps):.1f} [{fps.min():.1f}, {fps.max():.1f}] "
            f"({len(ok)} logs)"
        )


if __name__ == "__main__":
    main()
