"""Every stage's results against the simulator's ground truth (when the log has it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.detect.classes import CLASS_NAMES
from doorlog.outputs import HUMAN_DEMO_ICP, ArticulationResult
from doorlog.report.tables import table_or_none
from doorlog.schemas import TRUTH_DOORS, TRUTH_EVENTS, TRUTH_TRAJECTORY, read_table

OK = "ok"
MATCH_GATE_M = 0.1  # an estimated handle farther than this from every true one matches none
DIFFICULT_BELOW = 0.3  # visible fraction under which a truth box is difficult (VOC)
IN_VIEW_PX = 50  # visible pixels of a handle the detector can be asked to find


# human demos: the right handle was chosen when the median distance of its observations to the
# true moving handle is under this (identity, not accuracy: handles of one piece of furniture lie
# 20 cm or more apart; the person's hand biases the right one by 4-8 cm; trajectory.rms_m says how
# well it was followed)
MOVING_HANDLE_M = 0.15


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.abs((a * b).sum(-1)), 0, 1)))


def _rows_by_stamp(df: pd.DataFrame) -> dict[int, np.ndarray]:
    """Row positions of each ``stamp_ns``, in table order."""
    return {int(t): np.asarray(i) for t, i in df.groupby("stamp_ns", sort=False).indices.items()}


def detection_scores(dets: pd.DataFrame, boxes: pd.DataFrame) -> dict:
    """VOC all-point AP at IoU 0.5 of the detector's boxes (as the detect stage kept them, at the
    pipeline's confidence threshold) against the visible truth boxes, per class; truth boxes of
    objects under :data:`DIFFICULT_BELOW` visible (``visible_fraction``) are ``difficult``:
    neither a hit nor a miss."""
    from doorlog.detect.evaluate import ImageBoxes, evaluate

    stamps = sorted(set(boxes.stamp_ns))
    gts, ds = [], []
    cid = {c: i for i, c in enumerate(CLASS_NAMES)}
    vis = boxes[boxes.visible_px > 0]
    # each frame's rows, in table order, from one pass over each table
    g_rows, d_rows = _rows_by_stamp(vis), _rows_by_stamp(dets)
    g_box, g_cls = vis[["vx0", "vy0", "vx1", "vy1"]].to_numpy(float), vis.cls.map(cid)
    g_diff = (vis.visible_fraction < DIFFICULT_BELOW).to_numpy()
    d_box, d_cls = dets[["x1", "y1", "x2", "y2"]].to_numpy(float), dets["class"].map(cid)
    d_score = dets.score.to_numpy(float)
    none = np.zeros(0, int)
    for t in stamps:
        g, d = g_rows.get(t, none), d_rows.get(t, none)
        gts.append(ImageBoxes(g_box[g], g_cls.iloc[g].to_numpy(int), difficult=g_diff[g]))
        ds.append(ImageBoxes(d_box[d], d_cls.iloc[d].to_numpy(int), d_score[d]))
    res = evaluate(gts, ds, CLASS_NAMES, 0.5, coco=False)
    return {
        "mAP": res.mAP,
        "ap": {k: v.ap for k, v in res.classes.items()},
        "n_gt": {k: v.n_gt for k, v in res.classes.items()},
        "n_difficult": int((vis.visible_fraction < DIFFICULT_BELOW).sum()),
        "n_images": len(stamps),
    }


def match_handles(
    grasps: pd.DataFrame, boxes: pd.DataFrame, gate_m: float = MATCH_GATE_M
) -> pd.Series:
    """The true handle (``object_id``) each grasp row stands for, by position: per frame, the
    rows with a finite handle position are assigned one-to-one (Hungarian, odom distance) to the
    true handles of that frame; farther than ``gate_m``: no match (""). The box a row came from
    plays no part, so truth-box and detector-driven runs are scored alike."""
    from scipy.optimize import linear_sum_assignment

    out = pd.Series("", index=grasps.index, dtype=object)
    truth = boxes[boxes.cls == "handle"]
    by_stamp = {int(s): g for s, g in truth.groupby("stamp_ns")}
    pos = grasps[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    finite = np.isfinite(pos).all(axis=1)
    for s, idx in grasps.groupby("stamp_ns").indices.items():
        t = by_stamp.get(int(s))
        rows = idx[finite[idx]]
        if t is None or not len(rows):
            continue
        cost = np.linalg.norm(pos[rows][:, None] - t[["cx", "cy", "cz"]].to_numpy()[None], axis=2)
        ri, ci = linear_sum_assignment(np.where(cost <= gate_m, cost, 1e6))
        for r, c in zip(ri, ci, strict=True):
            if cost[r, c] <= gate_m:
                out.iloc[rows[r]] = t.object_id.iloc[c]
    return out


def handles_in_view(
    boxes: pd.DataFrame, min_px: int = IN_VIEW_PX, min_frames: int = 3
) -> list[str]:
    """True handles seen whole (not cut by the border) with at least ``min_px`` visible pixels in
    at least ``min_frames`` frames (or in every frame of a shorter log)."""
    h = boxes[(boxes.cls == "handle") & (boxes.visible_px >= min_px) & ~boxes.truncated]
    need = min(min_frames, max(boxes.stamp_ns.nunique(), 1))
    n = h.groupby("object_id").stamp_ns.nunique()
    return sorted(n[n >= need].index)


def grasp_scores(grasps: pd.DataFrame, boxes: pd.DataFrame, doors: pd.DataFrame) -> dict:
    """Handles found, missed and spurious, position and normal errors, orientation: estimated
    handles matched to true handles by position in odom (:func:`match_handles`)."""
    ok = grasps[grasps.status == OK].copy()
    ok["truth"] = match_handles(ok, boxes)
    view = handles_in_view(boxes)
    target = doors[doors.is_target]
    target_h = f"{target.door_id.iloc[0]}/handle" if len(target) else ""
    orient = {
        f"{d}/handle": o for d, o in zip(doors.door_id, doors.handle_orientation, strict=True)
    }
    out: dict = {"n_ok": int(len(ok)), "handles_in_view": len(view)}
    # per track: the true handle most of its rows match ("" when most match none: spurious)
    tracks = ok[ok.handle_id >= 0].groupby("handle_id")
    track_obj = tracks.truth.agg(lambda s: s.value_counts().index[0])
    track_orient = tracks.orientation.agg(lambda s: s.value_counts().index[0])
    found = sorted(set(track_obj[track_obj != ""]))
    out.update(
        tracks=int(len(track_obj)),
        found=len([h for h in view if h in found]),
        missed=len([h for h in view if h not in found]),
        spurious=int((track_obj == "").sum()),
        duplicate=int((track_obj != "").sum() - len(found)),
        target_found=target_h in found,
    )
    right = [track_orient[t] == orient.get(o) for t, o in track_obj.items() if o]
    out["orientation_correct"] = float(np.mean(right)) if right else None
    tt = [t for t, o in track_obj.items() if o == target_h]
    if tt:
        biggest = max(tt, key=lambda t: len(tracks.get_group(t)))
        out["target_orientation"] = track_orient[biggest]
        out["target_orientation_correct"] = track_orient[biggest] == orient.get(target_h)
    m = ok[ok.truth != ""].merge(
        boxes[boxes.cls == "handle"][["stamp_ns", "object_id", "cx", "cy", "cz", "nx", "ny", "nz"]],
        left_on=["stamp_ns", "truth"],
        right_on=["stamp_ns", "object_id"],
        suffixes=("", "_truth"),
    )
    out["n"] = int(len(m))
    if len(m):
        pos = np.linalg.norm(
            m[["handle_x", "handle_y", "handle_z"]].to_numpy() - m[["cx", "cy", "cz"]].to_numpy(),
            axis=1,
        )
        ang = _angle_deg(
            m[["normal_x", "normal_y", "normal_z"]].to_numpy(), m[["nx", "ny", "nz"]].to_numpy()
        )
        tgt = (m.truth == target_h).to_numpy()
        out.update(
            median_position_error_m=float(np.median(pos)),
            p90_position_error_m=float(np.percentile(pos, 90)),
            median_normal_error_deg=float(np.nanmedian(ang)),
            target_median_position_error_m=float(np.median(pos[tgt])) if tgt.any() else None,
        )
    if len(grasps):
        out["max_handles_in_a_frame"] = int(grasps.groupby("stamp_ns").size().max())
    return out


def articulation_scores(art: ArticulationResult, door: pd.Series) -> dict:
    """The articulation stage's fit against the door's truth: model, axis, radius, hinge."""
    if not art.fitted:
        return {"model_correct": False}
    true_model = door.joint
    out = {
        "true_model": true_model,
        "model": art.model,
        "model_correct": art.model == true_model,
    }
    p = art.params
    axis = np.array([door.axis_x, door.axis_y, door.axis_z])
    if art.model == "revolute":
        out["axis_error_deg"] = float(_angle_deg(np.asarray(p["axis"]), axis))
        if true_model == "revolute":
            out["radius_error_m"] = float(abs(p["radius"] - door.radius))
            # distance between the fitted and the true hinge lines at the handle's height
            c = np.asarray(p["center"], float)
            o = np.array([door.origin_x, door.origin_y, door.origin_z])
            d = c - o
            out["hinge_error_m"] = float(np.linalg.norm(d - (d @ axis) * axis))
    elif art.model == "prismatic":
        out["axis_error_deg"] = float(_angle_deg(np.asarray(p["direction"]), axis))
    return out


def trajectory_scores(traj: pd.DataFrame, truth: pd.DataFrame) -> dict:
    if not len(traj):
        return {"n": 0}
    t = truth.set_index("stamp_ns")
    if traj.source.iloc[0] == "robot_fk":
        m = t.reindex(traj.stamp_ns.to_numpy())
        err = np.linalg.norm(
            traj[["x", "y", "z"]].to_numpy() - m[["handle_x", "handle_y", "handle_z"]].to_numpy(),
            axis=1,
        )
    else:  # a human demo: the distance of each observation to the true handle at that time
        idx = np.clip(np.searchsorted(t.index.to_numpy(), traj.stamp_ns.to_numpy()), 0, len(t) - 1)
        err = np.linalg.norm(
            traj[["x", "y", "z"]].to_numpy()
            - t[["handle_x", "handle_y", "handle_z"]].to_numpy()[idx],
            axis=1,
        )
    out = {
        "n": int(len(traj)),
        "rms_m": float(np.sqrt(np.nanmean(err**2))),
        "source": traj.source.iloc[0],
    }
    if traj.source.iloc[0] != "robot_fk":
        # the moving handle chosen: most observations lie near the true handle (a still handle
        # chosen instead lies tens of centimetres off the opening door's handle)
        out["median_m"] = float(np.nanmedian(err))
        out["moving_handle_correct"] = bool(out["median_m"] < MOVING_HANDLE_M)
    return out


def first_camera(folder: Path, boxes: pd.DataFrame) -> np.ndarray | None:
    """The true camera pose (4 x 4, in odom) at the log's first RGB-D frame with intrinsics
    (``frames.parquet``): the frame a recording without TF is expressed in
    (:func:`doorlog.manip.egomotion.camera_motion`). From the truth row nearest that stamp (a
    frame with nothing in view has none); None without frames or truth rows."""
    from doorlog.util.geometry import matrix_from_pose

    frames = table_or_none(folder, "frames.parquet")
    if frames is None or not len(boxes):
        return None
    frames = frames[np.isfinite(frames.fx.to_numpy(float))]
    if not len(frames):
        return None
    t0 = int(frames.stamp_ns.min())
    r = boxes.iloc[int(np.argmin(np.abs(boxes.stamp_ns.to_numpy(np.int64) - t0)))]
    return matrix_from_pose(
        np.array([r.cam_x, r.cam_y, r.cam_z]), np.array([r.cam_qx, r.cam_qy, r.cam_qz, r.cam_qw])
    )


def in_frame(
    cam0: np.ndarray, truth_traj: pd.DataFrame, door: pd.Series
) -> tuple[pd.DataFrame, pd.Series]:
    """The true handle trajectory and door (hinge origin and axis) moved from odom into the
    frame ``cam0`` (its pose in odom)."""
    inv = np.linalg.inv(cam0)
    xyz = truth_traj[["handle_x", "handle_y", "handle_z"]].to_numpy(float)
    xyz = xyz @ inv[:3, :3].T + inv[:3, 3]
    traj = truth_traj.assign(handle_x=xyz[:, 0], handle_y=xyz[:, 1], handle_z=xyz[:, 2])
    o = inv[:3, :3] @ np.array([door.origin_x, door.origin_y, door.origin_z]) + inv[:3, 3]
    a = inv[:3, :3] @ np.array([door.axis_x, door.axis_y, door.axis_z])
    door = door.copy()
    door[["origin_x", "origin_y", "origin_z", "axis_x", "axis_y", "axis_z"]] = [*o, *a]
    return traj, door


def unlatch_scores(unl: pd.Series, events: pd.DataFrame, door: pd.Series) -> dict:
    e = events[events.event == "unlatched"]
    true_mech = (
        "none" if not len(e) else ("clockwise" if int(e.value.iloc[0]) > 0 else "counterclockwise")
    )
    true_dir = "push" if bool(door.push) else "pull"
    return {
        "mechanism": unl.mechanism,
        "true_mechanism": true_mech,
        "mechanism_correct": unl.mechanism == true_mech,
        "direction": unl.direction,
        "true_direction": true_dir,
        "direction_correct": unl.direction == true_dir,
    }


def score_folder(folder: Path, log: Path | None) -> dict:
    """Scores of every stage output in ``folder`` against the truth beside ``log`` ({} without)."""
    if log is None:
        return {}
    from doorlog.sim.truth import read_truth_boxes, truth_paths

    tp = truth_paths(log)
    if not all(p.is_file() for p in tp.values()):
        return {}
    boxes, notes = read_truth_boxes(tp["boxes"]), []
    if "visible_fraction" not in boxes.attrs.get("had", ()):
        notes.append("truth without visible_fraction (an older simulator): no box is difficult")
    doors = read_table(tp["doors"], TRUTH_DOORS)
    events = read_table(tp["events"], TRUTH_EVENTS)
    truth_traj = read_table(tp["trajectory"], TRUTH_TRAJECTORY)
    door = doors[doors.is_target].iloc[0]
    scores: dict = {"target_door": door.door_id, "door_class": door.cls}
    if notes:
        scores["notes"] = notes
    dets = table_or_none(folder, "detections.parquet")
    if dets is not None:
        scores["detection"] = detection_scores(dets, boxes)
    grasps = table_or_none(folder, "grasps.parquet")
    if grasps is not None:
        scores["grasp"] = grasp_scores(grasps, boxes, doors)
    ik = table_or_none(folder, "ik.parquet")
    if ik is not None and len(ik):
        scores["ik"] = {"tracks": int(len(ik)), "reachable": int(ik.reachable.sum())}
    unl = table_or_none(folder, "unlatch.parquet")
    if unl is not None and door.is_target and truth_traj.actor.iloc[0] == "robot":
        scores["unlatch"] = unlatch_scores(unl.iloc[0], events, door)
    traj = table_or_none(folder, "trajectory.parquet")
    if traj is not None and len(traj) and traj.source.iloc[0] == HUMAN_DEMO_ICP:
        # no TF: the trajectory and the fit are in the first camera frame; so is the truth here
        cam0 = first_camera(folder, boxes)
        if cam0 is None:
            scores.setdefault("notes", []).append("no first camera pose: scored in odom")
        else:
            truth_traj, door = in_frame(cam0, truth_traj, door)
            scores["frame"] = "first camera frame (truth aligned at its true pose)"
    if traj is not None:
        scores["trajectory"] = trajectory_scores(traj, truth_traj)
    art = ArticulationResult.load_or_none(folder)
    if art is not None:
        scores["articulation"] = articulation_scores(art, door)
    rep = table_or_none(folder, "replan_summary.parquet")
    if rep is not None and len(rep):
        r = rep.iloc[0]
        scores["replan"] = {
            k: (r[k] if k in r else None)
            for k in (
                "status",
                "planned_max_tsr_position_m",
                "planned_max_tsr_rotation_deg",
                "planned_min_limit_margin",
                "planned_planning_s",
                "planner",
                "planned_min_clearance_m",
                "planned_projection_min_clearance_m",
                "executed_min_clearance_m",
            )
        }
    return scores
