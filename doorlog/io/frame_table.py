"""The ``frames`` table: one row per assembled RGB-D frame.

Columns (documented in ``docs/logs.md``): ``stamp_ns`` (RGB header stamp), ``depth_stamp_ns``,
``dt_ms`` (depth minus RGB stamp), ``frame_id``, ``width``, ``height``, ``depth_encoding``,
``depth_valid_ratio`` (finite depth pixels / all), ``depth_median_m`` (of every 2nd pixel),
``fx fy cx cy`` (NaN without camera info), ``cam_x cam_y cam_z cam_qx cam_qy cam_qz cam_qw``
(camera pose in odom, NaN when TF cannot say), ``tf_status`` (``ok`` or why the lookup failed).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import TFLookupError
from doorlog.io.frames import iter_rgbd_frames
from doorlog.io.message_cache import memo
from doorlog.io.prefetch import prefetch
from doorlog.io.reader import LogReader
from doorlog.io.tf import TFBuffer
from doorlog.schemas import FRAMES
from doorlog.util.geometry import matrix_from_pose, matrix_to_quat

DEPTH_VALID_MIN = 0.5  # below this mean fraction of valid depth pixels the table warns


def load_tf(reader: LogReader, cfg: LogConfig) -> TFBuffer | None:
    """A TF buffer of the whole log, or None (with a warning) when the log has no TF."""
    have = reader.topic_types()
    tf_topics = [t for t in (cfg.topics.tf, cfg.topics.tf_static) if t in have]
    if not tf_topics:
        reader.warn("no /tf or /tf_static in log: camera poses unknown")
        return None
    max_gap = int(cfg.frames.tf_max_gap_s * 1e9)

    def build() -> TFBuffer:
        tf = TFBuffer(max_gap_ns=max_gap)
        for m in reader.messages(tf_topics):
            tf.add_message(m)
        for w in tf.warnings:
            reader.warn(w)
        return tf

    # one buffer per log in a pipeline run, shared by the stages that need TF
    return memo(reader, ("tf", tuple(tf_topics), max_gap), build)


def camera_poses(
    tf: TFBuffer, target: str, frames: list[str], stamps: list[int]
) -> tuple[np.ndarray, list[str]]:
    """``(N, 7)`` poses (x y z qx qy qz qw, NaN if unknown) of ``frames[i]`` in ``target`` at
    ``stamps[i]`` and a status per row: one batched lookup per frame name, row by row only where
    the batch fails."""
    poses = np.full((len(stamps), 7), np.nan)
    status = ["ok"] * len(stamps)
    st = np.asarray(stamps, dtype=np.int64)
    for name in sorted(set(frames)):
        idx = np.array([i for i, f in enumerate(frames) if f == name])
        try:
            m = tf.lookup_many(target, name, st[idx])
            poses[idx] = np.column_stack([m[:, :3, 3], matrix_to_quat(m[:, :3, :3])])
            continue
        except TFLookupError:
            pass
        for i in idx:
            try:
                m = tf.lookup(target, name, int(st[i]))
                poses[i] = np.concatenate([m[:3, 3], matrix_to_quat(m[:3, :3])])
            except TFLookupError as exc:
                status[i] = str(exc)
    return poses, status


def frame_cameras(
    frames: pd.DataFrame, key: str = "stamp_ns"
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per row of ``frames.parquet`` with a camera pose, by ``key`` (``stamp_ns`` or
    ``depth_stamp_ns``): its intrinsics ``(fx, fy, cx, cy)`` (NaN without camera info) and the
    camera's pose (4x4, odom)."""
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for r in frames[frames.cam_x.notna()].itertuples():
        pose = matrix_from_pose(
            np.array([r.cam_x, r.cam_y, r.cam_z]),
            np.array([r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw]),
        )
        out[int(getattr(r, key))] = (np.array([r.fx, r.fy, r.cx, r.cy], float), pose)
    return out


def depth_validity_warning(
    reader: LogReader, valid_ratios: list[float], stats: dict[str, int] | None = None
) -> None:
    """Warn (once, through ``reader.warn``) when over half of the frames have no valid depth
    pixel at all (all NaN, zero or outside the configured range), or else when over half of all
    depth pixels are invalid. ``stats["depth_empty"]`` receives the number of frames without
    valid depth."""
    n = len(valid_ratios)
    if not n:
        return
    v = np.asarray(valid_ratios, dtype=float)
    empty = int((v == 0).sum())
    if stats is not None:
        stats["depth_empty"] = empty
    if empty > n / 2:
        reader.warn(
            f"depth has no valid pixels in {empty} of {n} frames (all NaN, zero or out of range)"
        )
    elif v.mean() < DEPTH_VALID_MIN:
        reader.warn(
            f"depth is mostly invalid: {v.mean():.0%} of depth pixels valid over {n} frames"
            " (NaN, zero or out of range)"
        )


MAP_SAMPLE_NS = 1_000_000_000


def map_from_odom(tf: TFBuffer, cfg: LogConfig, stamps: list[int]) -> list[list[float]]:
    """``[stamp_ns, x, y, z, qx, qy, qz, qw]`` of odom in the map frame, once a second over
    ``stamps`` where TF connects them; empty without a map frame."""
    mp, od = cfg.frames.map_frame, cfg.frames.odom_frame
    if not mp or mp not in tf.frames or not stamps:
        return []
    out = []
    for t in range(int(stamps[0]), int(stamps[-1]) + 1, MAP_SAMPLE_NS):
        try:
            m = tf.lookup(mp, od, t)
        except TFLookupError:
            continue
        out.append([float(t), *m[:3, 3].tolist(), *matrix_to_quat(m[:3, :3]).tolist()])
    return out


def frame_table(
    reader: LogReader,
    cfg: LogConfig,
    on_frame: Callable[[], None] | None = None,
    stats: dict[str, int] | None = None,
    map_samples: list[list[float]] | None = None,
) -> pd.DataFrame:
    """One row per assembled RGB-D frame (:data:`doorlog.schemas.FRAMES`); ``map_samples``
    receives :func:`map_from_odom`."""
    rows, cams = [], []
    for fr in prefetch(iter_rgbd_frames(reader, cfg.topics, cfg.frames, stats)):
        d = fr.depth[::2, ::2]  # the median of every 2nd pixel: a summary, 4x cheaper
        finite = d[np.isfinite(d)]
        k = fr.info.k if fr.info is not None else np.full((3, 3), np.nan)
        rows.append(
            {
                "stamp_ns": fr.stamp_ns,
                "depth_stamp_ns": fr.depth_stamp_ns,
                "dt_ms": (fr.depth_stamp_ns - fr.stamp_ns) / 1e6,
                "frame_id": fr.frame_id,
                "width": fr.rgb.shape[1],
                "height": fr.rgb.shape[0],
                "depth_encoding": fr.depth_encoding,
                "depth_valid_ratio": fr.valid_ratio,
                "depth_median_m": float(np.median(finite)) if finite.size else np.nan,
                "fx": k[0, 0],
                "fy": k[1, 1],
                "cx": k[0, 2],
                "cy": k[1, 2],
            }
        )
        cams.append(cfg.frames.camera_frame or fr.frame_id)
        if on_frame:
            on_frame()
    depth_validity_warning(reader, [r["depth_valid_ratio"] for r in rows], stats)
    df = pd.DataFrame(rows, columns=FRAMES.names)
    tf = load_tf(reader, cfg)  # after the frames: in a pipeline run, their pass brought TF along
    if tf is not None and len(rows):
        poses, status = camera_poses(tf, cfg.frames.odom_frame, cams, [r["stamp_ns"] for r in rows])
    else:
        poses, status = np.full((len(rows), 7), np.nan), ["no tf"] * len(rows)
    df[FRAMES.names[13:20]] = poses
    df["tf_status"] = status
    if tf is not None and map_samples is not None:
        map_samples.extend(map_from_odom(tf, cfg, [r["stamp_ns"] for r in rows]))
    return df.astype(
        {"stamp_ns": "int64", "depth_stamp_ns": "int64", "width": "int64", "height": "int64"}
    )
