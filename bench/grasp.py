"""Speed of the geometry and grasp stage (detections given) and of the whole-body IK.

Frames: 640x480 RGB-D frames of simulated sessions (``doorlog.sim``; written to ``--cache`` on
first use) with their ground-truth boxes, cut to 3-6 boxes per frame (door/handle pairs), decoded
to memory first; then, timed: per-box features (ROI, outlier removal, voxel grid, RANSAC,
handle-door assignment, TF lookups, self-occlusion check) and the grasp poses in odom, as in
``doorlog grasp``. IK: solves of random
reachable gripper poses (forward kinematics of random joint values) and of the stage's grasp
poses. Also times the literal filter order on a few door boxes. The geometry is timed with the
fallbacks (``fallbacks.ring``, ``fallbacks.proposals``, ``handle.grow``) off (the baseline, same
process) and on,
with all boxes, door boxes only and handle boxes only. Targets: >= 50 frames/s, IK < 5 ms.

    .venv/bin/python bench/grasp.py [--cache /tmp/doorlog-bench] [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from doorlog.config import LogConfig
from doorlog.detect.classes import DOOR_CLASSES
from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import Detection, load_truth_boxes, truth_path
from doorlog.geometry.features import frame_features
from doorlog.geometry.ik import WholeBodyIK
from doorlog.geometry.stage import frame_rows, mark_self_occlusion, robot_points

SCENARIOS = ("drawer", "cabinet-left", "refrigerator", "room-door")


def logs(cache: Path) -> list[Path]:
    from doorlog.sim.simulate import SimOptions, simulate

    cache.mkdir(parents=True, exist_ok=True)
    out = []
    for sc in SCENARIOS:
        p = cache / f"bench_{sc}.mcap"
        if not p.exists():
            simulate(SimOptions(sc, seed=7, duration=4.0, fps=5.0), out=p)
        out.append(p)
    return out


def pick(dets: list[Detection], n_max: int) -> list[Detection]:
    """Door/handle pairs (largest doors first) up to ``n_max`` boxes, at least 3."""
    doors = sorted(
        (d for d in dets if d.cls in DOOR_CLASSES), key=lambda d: -(d.x2 - d.x1) * (d.y2 - d.y1)
    )
    handles = {d.object_id.split("/")[0]: d for d in dets if d.cls == "handle"}
    out: list[Detection] = []
    for d in doors:
        h = handles.get(d.object_id)
        add = [d] + ([h] if h is not None else [])
        if len(out) + len(add) > n_max:
            continue
        out += add
    return out if len(out) >= 3 else []


def load_frames(paths: list[Path]) -> list[tuple]:
    from doorlog.io import iter_rgbd_frames, open_log
    from doorlog.io.frame_table import load_tf

    lc = LogConfig()
    frames = []
    for p in paths:
        boxes = load_truth_boxes(truth_path(p))
        with open_log(p) as r:
            tf = load_tf(r, lc)
            for i, fr in enumerate(iter_rgbd_frames(r, lc.topics, lc.frames)):
                dets = pick(boxes.get(fr.stamp_ns, []), 3 + i % 4)
                if dets:
                    t = tf.lookup("odom", fr.frame_id, fr.stamp_ns)
                    frames.append((fr.stamp_ns, fr.depth, fr.info.k, dets, t, tf, fr.frame_id))
    return frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "doorlog-bench")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    frames = load_frames(logs(a.cache))
    cfg = GraspConfig()
    n_boxes = sum(len(f[3]) for f in frames)
    rng = np.random.default_rng(0)
    grasps: list[dict] = []
    h, w = frames[0][1].shape

    def timed(cfg: GraspConfig, keep, with_tf: bool) -> float:
        """Best frames/s over ``repeat`` passes, boxes filtered by ``keep``."""
        best = np.inf
        for _ in range(a.repeat):
            for tf in {id(f[5]): f[5] for f in frames}.values():
                tf.clear_cache()  # as in the stage: every frame's stamp is new to the TF cache
            t0 = time.perf_counter()
            for stamp, depth, k, dets, t, tf, cam in frames:
                if with_tf:  # as the stage does per frame: camera pose, arm for self-occlusion
                    t = tf.lookup("odom", cam, stamp)
                feats = frame_features([d for d in dets if keep(d)], depth, k, cfg, rng)
                if with_tf and (pts := robot_points(tf, cam, stamp, cfg)) is not None:
                    mark_self_occlusion(feats, pts, k, cfg)
                _, g = frame_rows(stamp, feats, t, "", cfg)
                grasps.extend(g)
            best = min(best, time.perf_counter() - t0)
        return len(frames) / best

    off = dataclasses.replace(
        cfg,
        fallbacks=dataclasses.replace(cfg.fallbacks, ring=False, proposals=False),
        handle=dataclasses.replace(cfg.handle, grow=False),
    )
    every = lambda d: True  # noqa: E731
    base = timed(off, every, True)
    print(f"{len(frames)} frames {w}x{h}, {n_boxes / len(frames):.1f} boxes/frame (3-6); "
          f"target >= 50 frames/s")  # fmt: skip
    runs = [
        ("fallbacks off (baseline)", off, every, False),
        ("fallbacks off (baseline), + TF lookups and self-occlusion", off, every, True),
        ("fallbacks on (ring + proposals + grown handles), all boxes", cfg, every, True),
        ("fallbacks on, door boxes only (proposals find the handles)", cfg,
         lambda d: d.cls in DOOR_CLASSES, True),
        ("fallbacks on, handle boxes only (ring planes)", cfg,
         lambda d: d.cls not in DOOR_CLASSES, True),
    ]  # fmt: skip
    for name, c, keep, with_tf in runs:
        fps = base if (c is off and with_tf) else timed(c, keep, with_tf)
        print(f"geometry+grasp, {name}: {fps:.1f} frames/s ({fps / base:.2f}x baseline with TF)")

    lit = dataclasses.replace(cfg, filters=dataclasses.replace(cfg.filters, order="literal"))
    door_frames = [
        (f[1], f[2], [d for d in f[3] if d.cls in DOOR_CLASSES][:1]) for f in frames[::10]
    ][:3]
    t0 = time.perf_counter()
    for depth, k, dets in door_frames:
        frame_features(dets, depth, k, lit, rng)
    lt = (time.perf_counter() - t0) / len(door_frames)
    t0 = time.perf_counter()
    for _ in range(20):
        for depth, k, dets in door_frames:
            frame_features(dets, depth, k, cfg, rng)
    st = (time.perf_counter() - t0) / len(door_frames) / 20
    print(f"one door box: literal order {lt * 1e3:.0f} ms, strided order {st * 1e3:.1f} ms")

    ik = WholeBodyIK(config=cfg.ik)
    goals = []
    for _ in range(200):
        x = np.concatenate(
            [
                rng.uniform(-1, 1, 2),
                rng.uniform(-np.pi, np.pi, 1),
                rng.uniform(ik.lower[3:], ik.upper[3:]),
            ]
        )
        goals.append(ik.fk(x))
    from doorlog.util.geometry import matrix_from_pose

    stage_goals = [matrix_from_pose(np.array([g["grasp_x"], g["grasp_y"], g["grasp_z"]]),
                                    np.array([g["grasp_qx"], g["grasp_qy"], g["grasp_qz"], g["grasp_qw"]]))
                   for g in grasps[: len(grasps) // (2 * a.repeat)] if g["status"] == "ok"][:200]  # fmt: skip
    for name, gs in (("random reachable poses", goals), ("stage grasp poses", stage_goals)):
        t0 = time.perf_counter()
        res = [ik.solve(g) for g in gs]
        dt = time.perf_counter() - t0
        ms = np.array([r.seconds for r in res]) * 1e3
        reach = np.mean([r.reachable for r in res])
        pe = max(r.position_error for r in res if r.reachable) * 1e3
        oe = max(r.orientation_error_deg for r in res if r.reachable)
        print(f"IK {name}: {len(gs)} solves, {len(gs) / dt:.0f} solves/s, median {np.median(ms):.2f} ms, "
              f"p95 {np.percentile(ms, 95):.2f} ms, reachable {reach:.1%}, worst reached residual "
              f"{pe:.3f} mm / {oe:.4f} deg (target < 5 ms)")  # fmt: skip
    far = []
    for z in (1.9, 2.2, -0.3, -0.5):
        g = np.eye(4)
        g[:3, :3] = [[0, 0, 1], [0, -1, 0], [1, 0, 0]]
        g[:3, 3] = (1.5, 0.0, z)
        far.append(ik.solve(g))
    print(f"IK out-of-reach poses (z = 1.9, 2.2, -0.3, -0.5 m): {sum(not r.reachable for r in far)}/4 "
          f"unreachable, {np.mean([r.seconds for r in far]) * 1e3:.1f} ms each")  # fmt: skip


if __name__ == "__main__":
    main()
