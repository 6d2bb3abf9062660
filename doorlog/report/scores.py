"""Every stage's results against the simulator's ground truth (when the log has it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.detect.classes import CLASS_NAMES
from doorlog.outputs import ArticulationResult
from doorlog.report.tables import table_or_none
from doorlog.schemas import TRUTH_BOXES, TRUTH_DOORS, TRUTH_EVENTS, TRUTH_TRAJECTORY, read_table


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.abs((a * b).sum(-1)), 0, 1)))


def detection_scores(dets: pd.DataFrame, boxes: pd.DataFrame) -> dict:
    """VOC AP at IoU 0.5 of the detector's boxes against the visible truth boxes, per class."""
    from doorlog.detect.evaluate import ImageBoxes, evaluate

    stamps = sorted(set(boxes.stamp_ns))
    gts, ds = [], []
    cid = {c: i for i, c in enumerate(CLASS_NAMES)}
    vis = boxes[boxes.visible_px > 0]
    for t in stamps:
        g = vis[vis.stamp_ns == t]
        d = dets[dets.stamp_ns == t]
        gts.append(
            ImageBoxes(
                g[["vx0", "vy0", "vx1", "vy1"]].to_numpy(float), g.cls.map(cid).to_numpy(int)
            )
        )
        ds.append(
            ImageBoxes(
                d[["x1", "y1", "x2", "y2"]].to_numpy(float),
                d["class"].map(cid).to_numpy(int),
                d.score.to_numpy(float),
            )
        )
    res = evaluate(gts, ds, CLASS_NAMES, 0.5, coco=False)
    return {
        "mAP": res.mAP,
        "ap": {k: v.ap for k, v in res.classes.items()},
        "n_images": len(stamps),
    }


def grasp_scores(grasps: pd.DataFrame, boxes: pd.DataFrame) -> dict:
    """Handle position and door normal errors (ok rows whose truth object is known)."""
    ok = grasps[(grasps.status == "ok") & (grasps.object_id.astype(str) != "")]
    truth = boxes[boxes.cls == "handle"][
        ["stamp_ns", "object_id", "cx", "cy", "cz", "nx", "ny", "nz"]
    ]
    m = ok.merge(truth, on=["stamp_ns", "object_id"])
    if not len(m):
        return {"n": 0}
    pos = np.linalg.norm(
        m[["handle_x", "handle_y", "handle_z"]].to_numpy() - m[["cx", "cy", "cz"]].to_numpy(),
        axis=1,
    )
    ang = _angle_deg(
        m[["normal_x", "normal_y", "normal_z"]].to_numpy(), m[["nx", "ny", "nz"]].to_numpy()
    )
    frames = grasps.groupby("stamp_ns").size()
    return {
        "n": int(len(m)),
        "median_position_error_m": float(np.median(pos)),
        "median_normal_error_deg": float(np.median(ang)),
        "p90_position_error_m": float(np.percentile(pos, 90)),
        "max_handles_in_a_frame": int(frames.max()),
    }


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
    return {
        "n": int(len(traj)),
        "rms_m": float(np.sqrt(np.nanmean(err**2))),
        "source": traj.source.iloc[0],
    }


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
    from doorlog.sim.truth import truth_paths

    tp = truth_paths(log)
    if not all(p.is_file() for p in tp.values()):
        return {}
    boxes, doors = read_table(tp["boxes"], TRUTH_BOXES), read_table(tp["doors"], TRUTH_DOORS)
    events = read_table(tp["events"], TRUTH_EVENTS)
    truth_traj = read_table(tp["trajectory"], TRUTH_TRAJECTORY)
    door = doors[doors.is_target].iloc[0]
    scores: dict = {"target_door": door.door_id, "door_class": door.cls}
    dets = table_or_none(folder, "detections.parquet")
    if dets is not None:
        scores["detection"] = detection_scores(dets, boxes)
    grasps = table_or_none(folder, "grasps.parquet")
    if grasps is not None:
        scores["grasp"] = grasp_scores(grasps, boxes)
    ik = table_or_none(folder, "ik.parquet")
    if ik is not None and len(ik):
        scores["ik"] = {"tracks": int(len(ik)), "reachable": int(ik.reachable.sum())}
    unl = table_or_none(folder, "unlatch.parquet")
    if unl is not None and door.is_target and truth_traj.actor.iloc[0] == "robot":
        scores["unlatch"] = unlatch_scores(unl.iloc[0], events, door)
    traj = table_or_none(folder, "trajectory.parquet")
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
            )
        }
    return scores
