"""Ground truth written beside a simulated log (documented column by column in docs/simulator.md).

- ``PATH.truth.parquet``: per rendered frame and per door/handle in front of the camera, its 2-D
  boxes (projected and visible), class, 3-D centroid and door normal in odom, camera pose.
- ``PATH.truth.doors.parquet``: per door of the scene, its true articulation and handle.
- ``PATH.truth.trajectory.parquet``: per control tick, the target handle's pose and door state.
- ``PATH.truth.events.parquet``: what happened when (unlatch tries, pull/push, release, ...).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from doorlog.articulation.signature import DoorSignature
from doorlog.schemas import TRUTH_BOXES, read_table
from doorlog.sim.render import Box2D
from doorlog.sim.scene import Scene

TRUTH_SUFFIXES = {
    "boxes": ".truth.parquet",
    "doors": ".truth.doors.parquet",
    "trajectory": ".truth.trajectory.parquet",
    "events": ".truth.events.parquet",
}


def truth_paths(log_path: str | Path) -> dict[str, Path]:
    """Paths of the truth tables of a log ``X.mcap``: ``X.truth.parquet`` and siblings."""
    p = Path(log_path)
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return {k: p.with_name(stem + s) for k, s in TRUTH_SUFFIXES.items()}


def quat(rot: np.ndarray) -> np.ndarray:
    """Quaternion ``(x, y, z, w)`` of rotation matrices ``(..., 3, 3)``."""
    return Rotation.from_matrix(rot).as_quat()


def door_table(scene: Scene, target: str, session_push: bool) -> pd.DataFrame:
    rows = []
    for d in scene.doors:
        hf = d.handle_frame()
        panel = d.panel_tf(0.0)
        centre = (panel @ np.array([-d.thickness / 2, 0.0, d.height / 2, 1.0]))[:3]
        axis = d.axis_world()
        hinge = d.hinge_world() if d.joint == "revolute" else hf[:3, 3]
        rows.append({
            "door_id": d.id, "cls": d.cls, "handle_id": d.handle.id, "is_target": d.id == target,
            "joint": d.joint, "hinge_side": d.hinge or "", "push": bool(d.push),
            "axis_x": axis[0], "axis_y": axis[1], "axis_z": axis[2],
            "origin_x": hinge[0], "origin_y": hinge[1], "origin_z": hinge[2],
            "radius": d.radius(), "opening": d.opening,
            "width": d.width, "height": d.height, "thickness": d.thickness,
            "panel_x": centre[0], "panel_y": centre[1], "panel_z": centre[2],
            "handle_type": d.handle.type, "handle_orientation": d.handle.orientation,
            "handle_x": hf[0, 3], "handle_y": hf[1, 3], "handle_z": hf[2, 3],
            "normal_x": hf[0, 2], "normal_y": hf[1, 2], "normal_z": hf[2, 2],
            "handle_dark": bool(d.handle.dark),
            "unlatch": d.latch, "unlatch_dir": int(d.unlatch_dir),
        })  # fmt: skip
    df = pd.DataFrame(rows)
    df.loc[df.is_target, "push"] = bool(session_push)
    return df


def box_rows(
    frame: int,
    stamp_ns: int,
    boxes: list[Box2D],
    scene: Scene,
    door_q: dict,
    lever: dict,
    cam_pose: np.ndarray,
) -> list[dict]:
    cq = quat(cam_pose[:3, :3])
    out = []
    for b in boxes:
        d = scene.door(b.door_id)
        q, lv = door_q.get(d.id, 0.0), lever.get(d.id, 0.0)
        hf = d.handle_frame(q, lv)
        if b.cls == "handle":
            c = hf[:3, 3]
        else:
            c = (d.panel_tf(q) @ np.array([-d.thickness / 2, 0.0, d.height / 2, 1.0]))[:3]
        n = -d.panel_tf(q)[:3, 0]
        out.append({
            "frame": frame, "stamp_ns": stamp_ns, "object_id": b.object_id, "door_id": b.door_id,
            "cls": b.cls, "x0": b.x0, "y0": b.y0, "x1": b.x1, "y1": b.y1,
            "vx0": b.vx0, "vy0": b.vy0, "vx1": b.vx1, "vy1": b.vy1,
            "visible_px": b.visible_px, "visible_fraction": b.visible_fraction,
            "truncated": b.truncated,
            "cx": c[0], "cy": c[1], "cz": c[2], "nx": n[0], "ny": n[1], "nz": n[2],
            "cam_x": cam_pose[0, 3], "cam_y": cam_pose[1, 3], "cam_z": cam_pose[2, 3],
            "cam_qx": cq[0], "cam_qy": cq[1], "cam_qz": cq[2], "cam_qw": cq[3],
        })  # fmt: skip
    return out


def read_truth_boxes(path: str | Path) -> pd.DataFrame:
    """The ``X.truth.parquet`` table (schema-checked); one written before ``visible_fraction``
    existed gets 1.0 there (``attrs["had"]`` lists the columns the file had)."""
    import pyarrow.parquet as pq

    names = pq.read_schema(path).names
    if "visible_fraction" in names:
        df = read_table(path, TRUTH_BOXES)
    else:
        df = pd.read_parquet(path).assign(visible_fraction=1.0)
        TRUTH_BOXES.check_columns(list(df.columns), str(path))
        df = df[TRUTH_BOXES.names]
    df.attrs["had"] = tuple(names)
    return df


def door_signature(door) -> DoorSignature:
    """A door of the truth doors table (a row: :data:`doorlog.schemas.TRUTH_DOORS`) as the
    semantic map's signature perfect perception would give; no handle length (the truth has
    the handle's type, not its visible length). For scoring and tests only."""
    rev = door.joint == "revolute"
    nan3 = np.full(3, np.nan)
    normal = np.array([door.normal_x, door.normal_y, 0.0], float)
    return DoorSignature(
        str(door.cls),
        str(door.joint),
        np.array([door.handle_x, door.handle_y, door.handle_z], float),
        normal / np.linalg.norm(normal),
        str(door.hinge_side),
        np.array([door.origin_x, door.origin_y, door.origin_z], float) if rev else nan3,
        float(door.radius) if rev else math.nan,
        nan3 if rev else np.array([door.axis_x, door.axis_y, door.axis_z], float),
        float(door.width),
        float(door.height),
        str(door.handle_orientation),
    )
