"""The door a processed log opened, as a :class:`~doorlog.articulation.signature.DoorSignature`.

From the run folder's tables: the handle track nearest the opening's first observation
(``grasps.parquet``, the rows before the door moved, or the track's first half second when none
came before), its door boxes (``features.parquet``) back-projected onto their door plane for the
front's width and height (a side cut by the image border is left out), and the articulation
stage's model (``articulation.json``) for the hinge or the opening direction.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.articulation import models as m
from doorlog.articulation.signature import DoorSignature, model_fields
from doorlog.detect.classes import DOOR_CLASSES
from doorlog.outputs import ArticulationResult
from doorlog.schemas import FEATURES, FRAMES, GRASPS, read_table

TRACK_RADIUS = 0.2  # m: the opened handle's track starts this close to the opening
BORDER_PX = 2.0  # a box side this close to the image border is cut
SIZE_PERCENTILE = 90.0
EARLY_NS = 500_000_000  # without rows before the opening: the track's first half second


def _mode(values: pd.Series) -> str:
    v = values[values.astype(str) != ""]
    return str(v.mode().iloc[0]) if len(v) else ""


def _track_rows(grasps: pd.DataFrame, start: np.ndarray, start_ns: int) -> pd.DataFrame:
    """The ok rows of the handle track nearest ``start``, before ``start_ns`` when it has any."""
    ok = grasps[(grasps.status == "ok") & (grasps.handle_id >= 0)]
    if not len(ok):
        return ok
    pos = ok[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    med = pd.DataFrame(pos, index=ok.index).groupby(ok.handle_id.to_numpy()).median()
    d = np.linalg.norm(med.to_numpy() - start, axis=1)
    if d.min() > TRACK_RADIUS:
        return ok.iloc[:0]
    rows = ok[ok.handle_id == med.index[int(np.argmin(d))]]
    before = rows[rows.stamp_ns < start_ns]
    if len(before):
        return before
    # the track starts with the motion (a person's demonstration): its first half second
    return rows[rows.stamp_ns <= rows.stamp_ns.min() + EARLY_NS]


def front_size(doors: pd.DataFrame, frames: pd.DataFrame) -> tuple[float, float]:
    """Width and height (m, the ``SIZE_PERCENTILE`` over frames) of door boxes back-projected
    onto their plane (optical frame normal and centroid); a side within ``BORDER_PX`` of the
    image border is not measured."""
    if not len(doors):
        return math.nan, math.nan
    f = frames.drop_duplicates("stamp_ns").set_index("stamp_ns")
    f = f.reindex(doors.stamp_ns.to_numpy())
    fx, fy, cx, cy = (f[c].to_numpy(float) for c in ("fx", "fy", "cx", "cy"))
    w, h = f.width.to_numpy(float), f.height.to_numpy(float)
    n = doors[["normal_cam_x", "normal_cam_y", "normal_cam_z"]].to_numpy(float)
    p = doors[["centroid_cam_x", "centroid_cam_y", "centroid_cam_z"]].to_numpy(float)
    x1, x2, y1, y2 = (doors[c].to_numpy(float) for c in ("x1", "x2", "y1", "y2"))
    xm, ym = (x1 + x2) / 2, (y1 + y2) / 2

    def on_plane(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        ray = np.column_stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)])
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.sum(n * p, axis=1) / np.sum(n * ray, axis=1)
        return ray * s[:, None]

    width = np.linalg.norm(on_plane(x2, ym) - on_plane(x1, ym), axis=1)
    height = np.linalg.norm(on_plane(xm, y2) - on_plane(xm, y1), axis=1)
    width[(x1 <= BORDER_PX) | (x2 >= w - 1 - BORDER_PX)] = np.nan
    height[(y1 <= BORDER_PX) | (y2 >= h - 1 - BORDER_PX)] = np.nan

    def upper(v: np.ndarray) -> float:  # a hand or an arm in front only ever shrinks a box
        v = v[np.isfinite(v)]
        return float(np.percentile(v, SIZE_PERCENTILE)) if v.size else math.nan

    return upper(width), upper(height)


def _door_boxes(folder: Path, rows: pd.DataFrame) -> pd.DataFrame:
    """The feature rows of the door boxes ``rows`` (grasp rows) were assigned to."""
    path = folder / FEATURES.file
    rows = rows[rows.door_index >= 0]
    if not path.is_file() or not len(rows):
        return pd.DataFrame(columns=FEATURES.names)
    feats = read_table(path, FEATURES)
    keys = pd.DataFrame({"stamp_ns": rows.stamp_ns.to_numpy(), "det_index": rows.door_index})
    doors = feats.merge(keys, on=["stamp_ns", "det_index"], how="inner")
    return doors[doors.status == "ok"]


def observe_door(
    folder: Path, points: np.ndarray, start_ns: int, art: ArticulationResult
) -> DoorSignature:
    """The signature of the door opened in run ``folder`` (opening ``points`` from ``start_ns``);
    its ``door_class`` is empty when no door box was assigned to the opened handle's track."""
    start = np.asarray(points[0], float)
    path = folder / GRASPS.file
    rows = _track_rows(read_table(path, GRASPS), start, start_ns) if path.is_file() else None
    fields: dict = {}
    handle, normal = start, np.full(3, np.nan)
    door_class = ""  # unknown: no door box on the opened handle's track
    if rows is not None and len(rows):
        handle = np.median(rows[["handle_x", "handle_y", "handle_z"]].to_numpy(float), axis=0)
        nrm = np.median(rows[["normal_x", "normal_y", "normal_z"]].to_numpy(float), axis=0)
        nrm[2] = 0.0  # doors stand upright: the front normal is horizontal
        if np.linalg.norm(nrm) > 1e-6:
            normal = nrm / np.linalg.norm(nrm)
        door_class = _mode(rows.door_class)
        door_class = door_class if door_class in DOOR_CLASSES else ""
        length = rows.handle_length_m.to_numpy(float)
        length = length[np.isfinite(length)]
        fields["handle_orientation"] = _mode(rows.orientation)
        fields["handle_length"] = float(np.median(length)) if length.size else math.nan
        frames_path = folder / FRAMES.file
        if frames_path.is_file():
            width, height = front_size(_door_boxes(folder, rows), read_table(frames_path, FRAMES))
            fields.update(width=width, height=height)
    model = m.model_from_params(art.model, art.params) if art.model in m.MODEL_NAMES else None
    if model is not None:
        fields.update(model_fields(model, handle, normal))
        if isinstance(model, m.PrismaticModel) and len(points) > 1:
            e = fields["direction"]
            fields["direction"] = e if float(e @ (points[-1] - points[0])) >= 0 else -e
    return DoorSignature(door_class, art.model, handle, normal, **fields)
