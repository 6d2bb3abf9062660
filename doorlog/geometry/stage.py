"""The geometry and grasp stage over a log: features, grasps and IK tables.

``run_stage`` streams the log's RGB-D frames, asks a detection source for each image's boxes,
computes the features of every box (:mod:`doorlog.geometry.features`), the grasp pose of every
handle in odom with the log's TF at the RGB stamp (:mod:`doorlog.geometry.grasp`), associates
handles across frames (:mod:`doorlog.geometry.tracks`) and solves the whole-body IK of each track's
average grasp (:mod:`doorlog.geometry.ik`). Columns are documented in ``docs/grasp.md``.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import LogConfig
from doorlog.errors import ConfigError, TFLookupError
from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import DetectionSource
from doorlog.geometry.features import OK, Feature, frame_features
from doorlog.geometry.grasp import grasp_from_camera, gripper_pose, handle_frame
from doorlog.geometry.tracks import (
    HiddenEnds,
    associate_completing,
    duplicates,
    robust_average,
    stitch,
)
from doorlog.outputs import GraspSummary
from doorlog.robot import description as robot_description
from doorlog.schemas import FEATURES, GRASPS, IK, write_table
from doorlog.util.geometry import matrix_to_quat

_log = logging.getLogger(__name__)

_XYZ = ("x", "y", "z")
_Q = ("qx", "qy", "qz", "qw")
IK_VALUE_COLUMNS = [
    "base_x",
    "base_y",
    "base_yaw",
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
    "torso_lift_joint",
]


@dataclass
class StageResult:
    features: pd.DataFrame
    grasps: pd.DataFrame
    ik: pd.DataFrame
    frames: int  # frames with at least one detection
    geometry_seconds: float  # features + grasps, without decoding or detection
    frames_seen: int = 0  # RGB-D frames of the log
    robot: dict | None = None  # the robot model of the IK (RobotDescription.to_json)

    def summary(self, boxes: str) -> GraspSummary:
        """The stage's :class:`~doorlog.outputs.GraspSummary` (``boxes``: where boxes came from)."""
        f, g = self.features, self.grasps
        ok = int((g["status"] == OK).sum())
        status, reason = OK, None
        if not len(f):
            status = "no detections"
            reason = f"no door or handle box in any of the {self.frames_seen} RGB-D frames"
        elif not ok:
            status = "no handle grasps"
            top = g["status"].value_counts()
            reason = (
                "no handle box or proposal in any frame"
                if not len(g)
                else "; ".join(f"{n} x {s}" for s, n in top.head(3).items())
            )
        return GraspSummary(
            boxes=boxes,
            status=status,
            frames=self.frames_seen,
            frames_with_boxes=self.frames,
            boxes_by_source={str(k): int(v) for k, v in f["source"].value_counts().items()},
            handle_rows=int(len(g)),
            ok_grasps=ok,
            handle_tracks=int(g.loc[g["handle_id"] >= 0, "handle_id"].nunique()),
            ring_plane=int((f["handle_plane"] == "ring").sum()),
            reason=reason,
            robot=self.robot,
        )


def validate(cfg: GraspConfig) -> None:
    if cfg.filters.order not in ("strided", "literal"):
        raise ConfigError(f"filters.order must be strided or literal, got {cfg.filters.order!r}")
    if cfg.handle.segmentation not in ("door_plane", "roi"):
        raise ConfigError(
            f"handle.segmentation must be door_plane or roi, got {cfg.handle.segmentation!r}"
        )
    if cfg.filters.voxel_size < 0 or cfg.filters.sor_k < 1 or cfg.plane.distance_threshold <= 0:
        raise ConfigError(
            "filters.voxel_size >= 0, filters.sor_k >= 1, plane.distance_threshold > 0"
        )


def _vec(v: np.ndarray | None, prefix: str) -> dict[str, float]:
    v = np.full(3, np.nan) if v is None else v
    return {f"{prefix}{a}": float(x) for a, x in zip(_XYZ, v, strict=True)}


def _quat(m: np.ndarray | None, prefix: str) -> dict[str, float]:
    q = np.full(4, np.nan) if m is None else matrix_to_quat(m[:3, :3])
    return {f"{prefix}{a}": float(x) for a, x in zip(_Q, q, strict=True)}


def split_status(status: str) -> tuple[str, str]:
    """A status as its short fixed phrase and the figures behind it:
    ``"too few points in box (12 < 30)"`` -> ``("too few points in box", "12 < 30")``,
    ``"no tf: <why>"`` -> ``("no tf", "<why>")``."""
    if status.startswith("no tf: "):  # the TF error may hold parentheses of its own
        return "no tf", status[len("no tf: ") :]
    if status.endswith(")") and " (" in status:
        i = status.index(" (")
        return status[:i], status[i + 2 : -1]
    if ": " in status:
        code, detail = status.split(": ", 1)
        return code, detail
    return status, ""


def frame_rows(
    stamp_ns: int,
    feats: list[Feature],
    t_odom_cam: np.ndarray | None,
    tf_error: str,
    cfg: GraspConfig,
) -> tuple[list[dict], list[dict]]:
    """Feature rows and grasp rows of one frame's features (``t_odom_cam`` None: TF missing)."""
    frows, grows = [], []

    def to_odom(p: np.ndarray, point: bool = True) -> np.ndarray | None:
        if t_odom_cam is None or not np.all(np.isfinite(p)):
            return None
        return t_odom_cam[:3, :3] @ p + (t_odom_cam[:3, 3] if point else 0.0)

    for i, f in enumerate(feats):
        d = f.det
        status = f.status
        if status == OK and t_odom_cam is None:
            status = f"no tf: {tf_error}"
        code, detail = split_status(status)
        row = {
            "stamp_ns": stamp_ns,
            "det_index": i,
            "class": d.cls,
            "score": d.score,
            "x1": d.x1,
            "y1": d.y1,
            "x2": d.x2,
            "y2": d.y2,
            "object_id": d.object_id,
            "source": d.source,
            "stride": f.stride,
            "n_roi": f.n_roi,
            "n_finite": f.n_finite,
            "n_sor": f.n_sor,
            "n_voxel": f.n_voxel,
            "inlier_ratio": f.inlier_ratio,
            **_vec(f.normal_cam, "normal_cam_"),
            **_vec(f.centroid_cam, "centroid_cam_"),
            **_vec(to_odom(f.normal_cam, False), "normal_odom_"),
            **_vec(to_odom(f.centroid_cam), "centroid_odom_"),
            "orientation": f.orientation,
            "door_index": f.door,
            "handle_plane": f.handle_plane,
            "n_handle": f.n_handle,
            "handle_grown": f.grown,
            **_vec(f.position_cam, "handle_cam_"),
            **_vec(to_odom(f.position_cam), "handle_odom_"),
            "status": code,
            "detail": detail,
        }
        frows.append(row)
        if f.is_door:
            continue
        c = n = h = g = None
        if status == OK:
            try:
                c, n, h, g = grasp_from_camera(
                    f.position_cam,
                    f.normal_cam,
                    t_odom_cam,
                    f.orientation,  # type: ignore[arg-type]
                    cfg.grasp.standoff,
                    cfg.grasp.horizontal_roll_deg,
                )
            except ValueError as exc:
                status = str(exc)
        elif np.all(np.isfinite(f.position_cam)):
            c = to_odom(f.position_cam)
        grows.append(
            {
                "stamp_ns": stamp_ns,
                "det_index": i,
                "handle_id": -1,
                "object_id": d.object_id,
                "source": d.source,
                "score": d.score,
                "door_index": f.door,
                "door_class": feats[f.door].det.cls if f.door >= 0 else "",
                "orientation": f.orientation,
                **_vec(c, "handle_"),
                **_vec(n, "normal_"),
                **_quat(h, "handle_"),
                **_vec(None if g is None else g[:3, 3], "grasp_"),
                **_quat(g, "grasp_"),
                **_vec(to_odom(f.axis_cam, False), "handle_axis_"),
                "handle_length_m": f.length,
                "handle_height_m": f.height,
                "occluded_ends": f.occluded_ends,
                "touched": f.touched,
                "completed_m": 0.0,
                **dict(zip(("status", "detail"), split_status(status), strict=True)),
            }
        )
    return frows, grows


def _unconfirmed(grasps: pd.DataFrame, grown: np.ndarray, cfg: GraspConfig) -> None:
    """Tracks seen in fewer than ``tracks.min_frames`` frames are not handles (a false detection
    or proposal, mostly), nor those seen in fewer than ``tracks.min_frames_ungrown`` frames none
    of whose rows (``grown``, per row) grew to a whole handle (at most half the log's frames):
    their rows get ``unconfirmed track`` and no track (ids renumbered)."""
    tc = cfg.tracks
    tracked = grasps["handle_id"] >= 0
    by = grasps.loc[tracked, "handle_id"]
    n = grasps.loc[tracked, "stamp_ns"].groupby(by).nunique()
    any_grown = pd.Series(grown[tracked.to_numpy()], index=by.index).groupby(by).any()
    # a short log cannot show a handle 9 times: at most half its frames are asked for
    ungrown = max(tc.min_frames, min(tc.min_frames_ungrown, grasps["stamp_ns"].nunique() // 2))
    need = np.where(any_grown.reindex(n.index).to_numpy(), tc.min_frames, ungrown)
    need = pd.Series(need, index=n.index)
    drop = n.index[n.to_numpy() < need.to_numpy()]
    if len(drop):
        rows = grasps["handle_id"].isin(drop)
        grasps.loc[rows, "detail"] = [
            f"{n[h]} frame(s) < {need[h]}" + ("" if any_grown[h] else ", none grown")
            for h in grasps.loc[rows, "handle_id"]
        ]
        grasps.loc[rows, "status"] = "unconfirmed track"
        grasps.loc[rows, "handle_id"] = -1
    ids = sorted(set(grasps["handle_id"]) - {-1})
    grasps["handle_id"] = grasps["handle_id"].map({**{h: i for i, h in enumerate(ids)}, -1: -1})


def _typed(df: pd.DataFrame, ints: list[str]) -> pd.DataFrame:
    return df.astype({c: "int64" for c in ints if c in df})


def track_table(grasps: pd.DataFrame, cfg: GraspConfig, ik_solver=None) -> pd.DataFrame:
    """Per handle track: robust average pose, spread, grasp pose and IK (``ik_solver`` optional)."""
    rows = []
    ok = grasps[(grasps["status"] == OK) & (grasps["handle_id"] >= 0)]
    for hid, g in ok.groupby("handle_id", sort=True):
        pos = g[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
        nrm = g[["normal_x", "normal_y", "normal_z"]].to_numpy(float)
        s = robust_average(pos, nrm, cfg.tracks.outlier_mad)
        orient = Counter(g["orientation"]).most_common(1)[0][0]
        classes = Counter(c for c in g["door_class"] if c)  # ring rows have no door box
        dcls = classes.most_common(1)[0][0] if classes else ""
        row = {
            "handle_id": int(hid),
            "door_class": dcls,
            "orientation": orient,
            "n_frames": len(g),
            "n_used": s.n_used,
            "first_stamp_ns": int(g["stamp_ns"].min()),
            "last_stamp_ns": int(g["stamp_ns"].max()),
            **_vec(s.position, "handle_"),
            **_vec(s.normal, "normal_"),
            "position_spread_m": s.position_spread,
            "normal_spread_deg": s.normal_spread_deg,
        }
        try:
            goal = gripper_pose(
                handle_frame(s.position, s.normal),
                orient,
                cfg.grasp.standoff,
                cfg.grasp.horizontal_roll_deg,
            )
        except ValueError as exc:
            row.update(status=str(exc))
            rows.append(row)
            continue
        row.update(**_vec(goal[:3, 3], "grasp_"), **_quat(goal, "grasp_"))
        if ik_solver is None:
            row.update(status="ik not run")
        else:
            r = ik_solver.solve(goal)
            row.update({k: r.joints.get(k, np.nan) for k in IK_VALUE_COLUMNS})
            row.update(
                position_error_m=r.position_error,
                orientation_error_deg=r.orientation_error_deg,
                reachable=bool(r.reachable),
                iterations=r.iterations,
                ik_ms=r.seconds * 1e3,
                status=OK if r.reachable else "unreachable",
            )
        rows.append(row)
    df = pd.DataFrame(rows, columns=IK.names)
    df["reachable"] = df["reachable"].astype(object).eq(True)  # not solved (--no-ik): False
    return _typed(df, ["handle_id", "n_frames", "n_used", "first_stamp_ns", "last_stamp_ns"])


def robot_points(tf, cam_frame: str, stamp_ns: int, cfg: GraspConfig) -> np.ndarray | None:
    """Points (camera frame) every 4 cm along the robot's arm: the origins of
    ``handle.robot_frames`` in order, then the fingers (8 cm beyond the last along its z)."""
    poses: list[np.ndarray] = []
    prev = cam_frame
    for name in cfg.handle.robot_frames:  # chained: each lookup walks one short TF branch
        try:
            t = tf.lookup(prev, name, stamp_ns)
        except TFLookupError:
            continue
        poses.append(poses[-1] @ t if poses else t)
        prev = name
    if not poses:
        return None
    chain = [p[:3, 3] for p in poses] + [poses[-1][:3, 3] + 0.08 * poses[-1][:3, 2]]
    out = [chain[0]]
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.04)))
        out += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    return np.array(out)


def grip_point(tf, log_cfg: LogConfig, stamp_ns: int, cfg: GraspConfig) -> np.ndarray | None:
    """Where the hand (``ik.frame``) holds a handle at ``stamp_ns``, in odom: ``grasp.standoff``
    along its z (the grasp pose is the handle frame moved back along z); None without TF."""
    try:
        t = tf.lookup(log_cfg.frames.odom_frame, cfg.ik.frame, stamp_ns)
    except TFLookupError:
        return None
    return t[:3, 3] + cfg.grasp.standoff * t[:3, 2]


def _carrier(grips: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    if not grips:
        return None
    s = np.array(sorted(grips), dtype=np.int64)
    return s, np.array([grips[int(t)] for t in s])


def mark_self_occlusion(
    feats: list[Feature], pts: np.ndarray, k: np.ndarray, cfg: GraspConfig
) -> None:
    """Handles the robot's own arm or hand covers get the status "occluded by the robot": a ball
    of ``handle.robot_radius`` around one of ``pts`` is that near the handle, or in front of it
    with its image overlapping the handle's box. Their visible points' centroid is not the
    handle's."""
    r = cfg.handle.robot_radius
    pts = pts[pts[:, 2] > 0.05]
    if not len(pts):
        return
    u = k[0, 0] * pts[:, 0] / pts[:, 2] + k[0, 2] + 0.5
    v = k[1, 1] * pts[:, 1] / pts[:, 2] + k[1, 2] + 0.5
    m = k[0, 0] * r / pts[:, 2]  # the ball's radius in pixels
    for f in feats:
        if f.is_door or f.status != OK:
            continue
        d, p = f.det, f.position_cam
        over = (u >= d.x1 - m) & (u <= d.x2 + m) & (v >= d.y1 - m) & (v <= d.y2 + m)
        near = np.linalg.norm(pts - p, axis=1) < r
        if (near | (over & (pts[:, 2] < p[2] + r))).any():
            f.status = "occluded by the robot"


def assign_tracks(
    grasps: pd.DataFrame, features: pd.DataFrame, grips: dict[int, np.ndarray], cfg: GraspConfig
) -> None:
    """Per physical handle one row per frame (the others ``duplicate``) and one track
    (``handle_id``; ``grips``: the hand's grip point per frame, see :mod:`.tracks`); tracks seen
    in too few frames ``unconfirmed track`` (:func:`_unconfirmed`). In place."""
    valid = (grasps["status"] == OK).to_numpy().copy()
    pos = grasps[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    rank = grasps["score"].to_numpy(float) + (grasps["source"] != "proposal").to_numpy()
    per_row = grasps[["stamp_ns", "det_index"]].merge(
        features[["stamp_ns", "det_index", "x1", "y1", "x2", "y2", "handle_grown"]], how="left"
    )
    xyxy = per_row[["x1", "y1", "x2", "y2"]].to_numpy(float)
    compact = (
        per_row["handle_grown"].fillna(False).to_numpy(bool)
        & (grasps["occluded_ends"].fillna(0).to_numpy() == -1)
        & ~grasps["touched"].fillna(False).to_numpy(bool)
    )
    dup = duplicates(
        grasps["stamp_ns"].to_numpy(),
        pos,
        rank,
        valid,
        cfg.tracks.duplicate_radius,
        xyxy,
        cfg.tracks.gate,
        compact,
    )
    is_dup = dup >= 0
    if is_dup.any():
        grasps.loc[is_dup, "status"] = "duplicate"
        grasps.loc[is_dup, "detail"] = [
            f"same handle as box {int(grasps['det_index'].iat[k])}" for k in dup[is_dup]
        ]
        valid &= ~is_dup
    stamps = grasps["stamp_ns"].to_numpy()
    ends = None
    if cfg.tracks.complete_min_frames > 0:
        ends = HiddenEnds(
            grasps[["handle_axis_x", "handle_axis_y", "handle_axis_z"]].to_numpy(float),
            grasps["handle_length_m"].to_numpy(float),
            grasps["occluded_ends"].fillna(0).to_numpy(np.int64),
            cfg.tracks.complete_min_frames,
            grasps["handle_height_m"].to_numpy(float),
            cfg.handle.max_above if cfg.handle.max_above > 0 else np.inf,
            grasps["touched"].fillna(False).to_numpy(bool),
        )
    ids, done, covered = associate_completing(
        stamps, pos, valid, cfg.tracks.gate, _carrier(grips), ends=ends
    )
    if covered.any():  # a hand over the handle: its points are the hand's (the track kept)
        grasps.loc[covered, "status"] = "covered by a hand"
        grasps.loc[covered, "detail"] = [
            f"{h:.3f} m off the door" for h in grasps["handle_height_m"][covered]
        ]
    move = np.nan_to_num(done - pos)
    if np.any(move):  # a hand hid one end: the handle and its grasp moved to the whole handle
        for prefix in ("handle_", "grasp_"):
            cols = [f"{prefix}{c}" for c in "xyz"]
            grasps[cols] = grasps[cols].to_numpy(float) + move
        grasps["completed_m"] = np.linalg.norm(move, axis=1)
    grasps["handle_id"] = stitch(stamps, done, ids, cfg.tracks.gate)
    _unconfirmed(grasps, per_row["handle_grown"].fillna(False).to_numpy(bool), cfg)


def run_stage(
    log_path: str | Path,
    source: DetectionSource,
    cfg: GraspConfig | None = None,
    log_cfg: LogConfig | None = None,
    urdf: str | Path | None = None,
    solve_ik: bool = True,
    on_frame: Callable[[], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> StageResult:
    """Run the stage on a log with detections from ``source(stamp_ns, rgb)``; ``warn`` gets
    what the caller should report (an unusable robot description)."""
    from doorlog.io import iter_rgbd_frames, open_log
    from doorlog.io.frame_table import load_tf
    from doorlog.io.prefetch import prefetch

    cfg = cfg or GraspConfig()
    log_cfg = log_cfg or LogConfig()
    validate(cfg)
    rng = np.random.default_rng(cfg.plane.seed)
    frows: list[dict] = []
    grows: list[dict] = []
    n_frames, n_seen, secs = 0, 0, 0.0
    grips: dict[int, np.ndarray] = {}  # per frame: where the hand would hold a handle (odom)
    with open_log(log_path) as reader:
        robot = robot_description.resolve(
            reader, log_cfg.topics.robot_description, urdf, warn or _log.warning
        )
        tf = load_tf(reader, log_cfg)
        for fr in prefetch(iter_rgbd_frames(reader, log_cfg.topics, log_cfg.frames)):
            n_seen += 1
            if on_frame:
                on_frame()
            if tf is not None and (g := grip_point(tf, log_cfg, fr.stamp_ns, cfg)) is not None:
                grips[fr.stamp_ns] = g
            dets = source(fr.stamp_ns, fr.rgb)
            if not dets:
                continue
            n_frames += 1
            t0 = time.perf_counter()
            t_oc, tf_err = None, "log has no TF"
            cam_frame = log_cfg.frames.camera_frame or fr.frame_id
            if tf is not None:
                try:
                    t_oc = tf.lookup(log_cfg.frames.odom_frame, cam_frame, fr.stamp_ns)
                except TFLookupError as exc:
                    tf_err = str(exc)
            if fr.info is None:
                feats = [Feature(d, status="no camera info") for d in dets]
            else:
                up = None if t_oc is None else t_oc[:3, :3].T @ np.array([0.0, 0.0, 1.0])
                feats = frame_features(dets, fr.depth, fr.info.k, cfg, rng, up)
                if tf is not None and cfg.handle.robot_frames and cfg.handle.robot_radius > 0:
                    pts = robot_points(tf, cam_frame, fr.stamp_ns, cfg)
                    if pts is not None:
                        mark_self_occlusion(feats, pts, fr.info.k, cfg)
            fr_rows, gr_rows = frame_rows(fr.stamp_ns, feats, t_oc, tf_err, cfg)
            secs += time.perf_counter() - t0
            frows += fr_rows
            grows += gr_rows
    features = _typed(
        pd.DataFrame(frows, columns=FEATURES.names),
        [
            "stamp_ns",
            "det_index",
            "stride",
            "n_roi",
            "n_finite",
            "n_sor",
            "n_voxel",
            "door_index",
            "n_handle",
        ],
    )
    grasps = _typed(
        pd.DataFrame(grows, columns=GRASPS.names),
        ["stamp_ns", "det_index", "handle_id", "door_index", "occluded_ends"],
    )
    if len(grasps):
        assign_tracks(grasps, features, grips, cfg)
    solver = None
    if solve_ik and len(grasps):
        from doorlog.geometry.ik import WholeBodyIK

        solver = WholeBodyIK(robot, cfg.ik)
    ik = track_table(grasps, cfg, solver)
    return StageResult(features, grasps, ik, n_frames, secs, n_seen, robot.to_json())


def write_outputs(res: StageResult, out: str | Path) -> dict[str, Path]:
    """``features.parquet``, ``grasps.parquet``, ``ik.parquet`` in ``out`` (atomic writes)."""
    out = Path(out)
    return {
        s.name: write_table(getattr(res, s.name), out / s.file, s) for s in (FEATURES, GRASPS, IK)
    }
