"""Poses as TUM RGB-D trajectory files, the text format of kiss-icp and evo.

One pose per line, ``timestamp tx ty tz qx qy qz qw``: the stamp in seconds, the position in
metres, the orientation a unit quaternion with w last. doorlog writes the handle trajectory of
``trajectory.parquet`` / ``robot_trajectory.parquet`` and the camera track of ``frames.parquet``,
all in ``odom``, so ``evo_ape tum truth.tum est.tum`` compares them as they are.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path

#: which pose of a table: its columns (position, orientation candidates in order of preference)
POSES: dict[str, tuple[tuple[str, str, str], tuple[tuple[str, str, str, str], ...]]] = {
    "handle": (
        ("x", "y", "z"),
        (
            ("handle_qx", "handle_qy", "handle_qz", "handle_qw"),
            ("palm_qx", "palm_qy", "palm_qz", "palm_qw"),
        ),
    ),  # fmt: skip
    "palm": (("palm_x", "palm_y", "palm_z"), (("palm_qx", "palm_qy", "palm_qz", "palm_qw"),)),
    "camera": (("cam_x", "cam_y", "cam_z"), (("cam_qx", "cam_qy", "cam_qz", "cam_qw"),)),
}


@dataclass(frozen=True)
class TumPoses:
    """Poses to write: stamps (ns), positions (N, 3) and quaternions (N, 4, x y z w)."""

    stamp_ns: np.ndarray
    xyz: np.ndarray
    quat: np.ndarray
    orientation: str  # the columns the orientations came from, or ``identity``
    dropped: int  # rows without a finite position (e.g. frames without TF)


def default_pose(df: pd.DataFrame) -> str:
    """``camera`` for a frames table, else ``handle``."""
    return "camera" if "cam_x" in df.columns and "x" not in df.columns else "handle"


def poses_of(df: pd.DataFrame, pose: str) -> TumPoses:
    """The ``pose`` (a :data:`POSES` key) of each row of ``df`` with a finite position.

    Orientations come from the first quaternion columns of that pose that are finite on every
    kept row (a human demo's handle frame, else the palm's, which holds the handle); without any,
    the identity (``orientation`` says which).
    """
    if pose not in POSES:
        raise DoorlogError(f"unknown pose {pose!r} (one of {', '.join(POSES)})")
    pos_cols, quat_options = POSES[pose]
    missing = [c for c in ("stamp_ns", *pos_cols) if c not in df.columns]
    if missing:
        raise DoorlogError(f"the table has no {', '.join(missing)} column(s) for pose {pose!r}")
    xyz = df[list(pos_cols)].to_numpy(dtype=float)
    keep = np.isfinite(xyz).all(axis=1)
    rows = df[keep]
    quat, used = np.tile([0.0, 0.0, 0.0, 1.0], (len(rows), 1)), "identity"
    for cols in quat_options:
        if all(c in rows.columns for c in cols):
            q = rows[list(cols)].to_numpy(dtype=float)
            norm = np.linalg.norm(q, axis=1)
            if len(q) and np.isfinite(q).all() and (norm > 0.5).all():
                quat, used = q / norm[:, None], cols[0][:-1]
                break
    stamps = rows["stamp_ns"].to_numpy(dtype=np.int64)
    order = np.argsort(stamps, kind="stable")
    return TumPoses(stamps[order], xyz[keep][order], quat[order], used,
                    int((~keep).sum()))  # fmt: skip


def _stamp(ns: int) -> str:
    """Nanoseconds as exact decimal seconds."""
    sec, rem = divmod(int(ns), 1_000_000_000)
    return f"{sec}.{rem:09d}"


def write_tum(path: str | os.PathLike[str], poses: TumPoses) -> Path:
    """Write ``poses`` to ``path`` as a TUM file, atomically; returns the path."""
    lines = [
        f"{_stamp(t)} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n"
        for t, p, q in zip(poses.stamp_ns, poses.xyz, poses.quat, strict=True)
    ]
    with atomic_path(path) as tmp:
        Path(tmp).write_text("".join(lines))
    return Path(path)
