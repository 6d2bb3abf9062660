"""TSR-constrained replanning of a door opening: a projection planner first, OMPL when it collides.

The projection planner cuts the opening into waypoints (every ``step_deg`` of a hinge, ``step_m``
of a drawer); each waypoint's end-effector pose lies on the door's constraint TSR and is reached by
the Pinocchio whole-body IK warm-started from the previous waypoint, within the joint limits. Each
achieved pose is checked against the constraint TSR (position and rotation excess) and, with a
:class:`~doorlog.manip.clearance.CollisionChecker`, for clearance to the door panel and the scene.
When that path fails or collides, OMPL's constrained planner (:mod:`doorlog.manip.constrained`)
plans it again. The executed motion is scored the same way for comparison.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from doorlog.geometry.ik import VARIABLES, WholeBodyIK
from doorlog.manip.clearance import CollisionChecker
from doorlog.manip.config import ReplanConfig
from doorlog.tsr import DoorTSR, drawer_tsr, hinge_tsr
from doorlog.tsr.tsr import inv
from doorlog.util.geometry import rotation_deg


def handle_frame_from_palm(palm: np.ndarray, grasp_offset: float) -> np.ndarray:
    """The handle frame (METHOD.md: x vertical, z into the door) behind a grasping palm pose."""
    p = palm[:3, 3] + grasp_offset * palm[:3, 2]
    a = palm[:3, 2].copy()
    a[2] = 0.0
    a /= np.linalg.norm(a)
    t = np.eye(4)
    t[:3, :3] = np.array([[0.0, a[1], a[0]], [0.0, -a[0], a[1]], [1.0, 0.0, 0.0]])
    t[:3, 3] = p
    return t


def door_tsr_from_model(
    kind: str,
    params: dict,
    palm0: np.ndarray,
    grasp_offset: float,
    amount: float,
    push: bool = False,
) -> DoorTSR:
    """The door's TSR from a fitted model: ``revolute`` (center, axis) or ``prismatic`` (direction).

    ``palm0`` is the palm pose at the grasp; ``amount`` the opening (rad or m, positive); ``push``
    for a door pushed open (from the unlatch analysis).
    """
    t_h = handle_frame_from_palm(palm0, grasp_offset)
    t_h_e = inv(t_h) @ palm0
    if kind == "revolute":
        return hinge_tsr(
            t_h,
            np.asarray(params["center"], float),
            abs(amount),
            t_h_e,
            axis=np.asarray(params["axis"], float),
            push=push,
        )
    if kind == "prismatic":
        d = np.asarray(params["direction"], float)
        if d @ t_h[:3, 2] > 0:  # the opening pulls out of the door: against the inward normal
            d = -d
        return drawer_tsr(t_h, abs(amount), t_h_e, direction=d)
    raise ValueError(f"no TSR for a {kind} model")


def tsr_excess(door: DoorTSR, pose: np.ndarray) -> tuple[float, float]:
    """(position excess m, rotation excess deg) of ``pose`` w.r.t. the constraint TSR."""
    dx = door.constraint.excess(pose)
    return float(np.linalg.norm(dx[:3])), math.degrees(float(np.linalg.norm(dx[3:])))


def plan_opening(
    door: DoorTSR, ik: WholeBodyIK, start: np.ndarray | None = None, cfg: ReplanConfig | None = None
) -> tuple[pd.DataFrame, dict]:
    """Joint path along the door's TSR; returns (waypoints table, summary)."""
    cfg = cfg or ReplanConfig()
    t0 = time.perf_counter()
    step = math.radians(cfg.step_deg) if door.kind == "revolute" else cfg.step_m
    n = max(2, int(math.ceil(abs(door.amount) / step)) + 1)
    rows, prev, status = [], start, "ok"
    for i, s in enumerate(np.linspace(0.0, 1.0, n)):
        goal = door.pose_at(float(s))
        res = ik.solve(goal, seeds=[prev] + ik.seeds(goal)[:2] if prev is not None else None)
        dp, dr = tsr_excess(door, res.achieved)
        margin = _limit_margin(ik, res.values)
        ok = res.reachable and dp <= cfg.position_tolerance_m and dr <= cfg.rotation_tolerance_deg
        row = {
            "waypoint": i,
            "fraction": float(s),
            **dict(zip(VARIABLES, res.values.tolist(), strict=True)),
            "ik_position_error_m": res.position_error,
            "ik_orientation_error_deg": res.orientation_error_deg,
            "tsr_position_m": dp,
            "tsr_rotation_deg": dr,
            "limit_margin": margin,
            "ok": ok,
        }
        rows.append(row)
        if not ok:
            status = f"unreachable at {s:.0%} of the opening"
            break
        prev = res.values
    path = pd.DataFrame(rows)
    summary = {
        "kind": door.kind,
        "amount": float(door.amount),
        "n_waypoints": len(path),
        "status": status,
        "max_tsr_position_m": float(path.tsr_position_m.max()),
        "max_tsr_rotation_deg": float(path.tsr_rotation_deg.max()),
        "min_limit_margin": float(path.limit_margin.min()),
        **_joint_lengths(path),
        "planning_s": time.perf_counter() - t0,
    }
    return path, summary


def score_executed(door: DoorTSR, palms: np.ndarray, t_ns: np.ndarray) -> dict:
    """The executed motion against the same TSR: deviation, path length, duration."""
    ex = np.array([tsr_excess(door, p) for p in palms]) if len(palms) else np.zeros((0, 2))
    xyz = palms[:, :3, 3] if len(palms) else np.zeros((0, 3))
    return {
        "executed_max_tsr_position_m": float(ex[:, 0].max()) if len(ex) else np.nan,
        "executed_mean_tsr_position_m": float(ex[:, 0].mean()) if len(ex) else np.nan,
        "executed_max_tsr_rotation_deg": float(ex[:, 1].max()) if len(ex) else np.nan,
        "executed_palm_path_m": float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
        if len(xyz) > 1
        else 0.0,
        "executed_duration_s": float((t_ns[-1] - t_ns[0]) / 1e9) if len(t_ns) > 1 else 0.0,
    }


def _limit_margin(ik: WholeBodyIK, values: np.ndarray) -> float:
    return float(np.min(np.minimum(values[3:] - ik.lower[3:], ik.upper[3:] - values[3:])))


def _with_clearance(path: pd.DataFrame, checker: CollisionChecker) -> pd.DataFrame:
    """The path's rows with their clearance (panel, scene, smallest, nearest link)."""
    vals = path[list(VARIABLES)].to_numpy()
    cl = [checker.at(v, f) for v, f in zip(vals, path.fraction.to_numpy(), strict=True)]
    path = path.copy()
    path["panel_clearance_m"] = [c.panel_m for c in cl]
    path["scene_clearance_m"] = [c.scene_m for c in cl]
    path["unseen_clearance_m"] = [c.unseen_m for c in cl]
    path["hand_clearance_m"] = [c.hand_m for c in cl]
    path["clearance_m"] = [c.min_m for c in cl]
    path["closest_link"] = [c.link for c in cl]
    path["ok"] = path.ok & np.array([checker.blocking(c) >= checker.margin_m for c in cl], bool)
    if checker.panel is not None and len(path):
        from doorlog.util.geometry import matrix_to_quat

        poses = np.stack([checker.panel.at(checker.door, float(f)) for f in path.fraction])
        path[["panel_x", "panel_y", "panel_z"]] = poses[:, :3, 3]
        path[["panel_qx", "panel_qy", "panel_qz", "panel_qw"]] = matrix_to_quat(poses[:, :3, :3])
    return path


def _ompl_path(door: DoorTSR, ik: WholeBodyIK, states: np.ndarray, cfg: ReplanConfig):
    rows = []
    for i, x in enumerate(states):
        pose = ik.fk(x[:8])
        goal = door.pose_at(float(x[8]))
        dp, dr = tsr_excess(door, pose)
        rows.append(
            {
                "waypoint": i,
                "fraction": float(x[8]),
                **dict(zip(VARIABLES, x[:8].tolist(), strict=True)),
                "ik_position_error_m": float(np.linalg.norm(pose[:3, 3] - goal[:3, 3])),
                "ik_orientation_error_deg": rotation_deg(pose[:3, :3].T @ goal[:3, :3]),
                "tsr_position_m": dp,
                "tsr_rotation_deg": dr,
                "limit_margin": _limit_margin(ik, x[:8]),
                "ok": dp <= cfg.position_tolerance_m and dr <= cfg.rotation_tolerance_deg,
            }
        )
    return pd.DataFrame(rows)


def _path_summary(path: pd.DataFrame, prefix: str = "") -> dict:
    if not len(path):
        return {}
    return {
        f"{prefix}min_clearance_m": float(path.clearance_m.min()),
        f"{prefix}min_panel_clearance_m": float(path.panel_clearance_m.min()),
        f"{prefix}min_scene_clearance_m": float(path.scene_clearance_m.min()),
        f"{prefix}min_unseen_clearance_m": float(path.unseen_clearance_m.min()),
        f"{prefix}min_hand_clearance_m": float(path.hand_clearance_m.min()),
        f"{prefix}closest_link": str(path.closest_link.iloc[int(path.clearance_m.argmin())]),
    }


def replan_clear(
    door: DoorTSR,
    ik: WholeBodyIK,
    start: np.ndarray | None,
    checker: CollisionChecker | None,
    cfg: ReplanConfig | None = None,
) -> tuple[pd.DataFrame, dict]:
    """The projection planner's path if it is collision-free, else OMPL's; without a checker
    the projection planner's path unchecked. When no path keeps the base on floor the camera saw,
    the plan is made again with unseen floor taken as free: status ``unverified: ...``. Returns
    (waypoints, summary)."""
    cfg = cfg or ReplanConfig()
    path, summ = plan_opening(door, ik, start, cfg)
    summ["planner"] = "projection"
    if checker is None:
        return path, summ
    strict = _collision_free(door, ik, start, checker, cfg, path, dict(summ))
    if strict[1]["planner"] != "none" or not checker.unseen:
        return strict
    loose = _collision_free(door, ik, start, checker.relaxed(), cfg, path, dict(summ))
    if loose[1]["planner"] == "none" or loose[1]["status"] != "ok":
        return strict
    by = loose[1]["min_unseen_clearance_m"]
    loose[1]["status"] = (
        f"unverified: the base leaves the floor the camera saw (clearance {by:.3f} m); "
        f"on seen floor only: {strict[1]['status']}"
    )
    loose[1]["planning_s"] += strict[1]["planning_s"]
    return loose


def _collision_free(door, ik, start, checker, cfg, path, summ) -> tuple[pd.DataFrame, dict]:
    """The projection path (``path``, ``summ``) checked; OMPL's when it fails or collides."""
    path = _with_clearance(path, checker)
    summ.update(_path_summary(path, "projection_"))
    if summ["status"] == "ok" and bool(path.ok.all()):
        summ.update(_path_summary(path))
        return path, summ
    why = summ["status"] if summ["status"] != "ok" else "collides"
    from doorlog.manip.constrained import plan_constrained

    if start is None:
        summ["status"] = f"projection path {why}; no start configuration for OMPL"
        summ["planner"] = "none"
        return path, summ
    vals = path[list(VARIABLES)].to_numpy()
    plan = plan_constrained(
        door, ik, checker, start, cfg.ompl_time_s, hint=vals[-1], n_states=cfg.ompl_states
    )
    summ.update(
        ompl_status=plan.status, ompl_planning_s=plan.seconds, start_moved_m=plan.start_moved_m
    )
    summ["planning_s"] += plan.seconds
    if plan.status != "ok":
        summ["status"] = f"projection path {why}; OMPL: {plan.status}"
        summ["planner"] = "none"
        return path, summ
    opath = _with_clearance(_ompl_path(door, ik, plan.states, cfg), checker)
    summ.update(
        planner="ompl",
        n_waypoints=len(opath),
        max_tsr_position_m=float(opath.tsr_position_m.max()),
        max_tsr_rotation_deg=float(opath.tsr_rotation_deg.max()),
        min_limit_margin=float(opath.limit_margin.min()),
        **_joint_lengths(opath),
        **_path_summary(opath),
    )
    bad = opath[~opath.ok]
    summ["status"] = (
        "ok"
        if not len(bad)
        else f"OMPL path fails its check at {bad.fraction.iloc[0]:.0%} of the opening"
    )
    return opath, summ


def _joint_lengths(path: pd.DataFrame) -> dict:
    vals = path[list(VARIABLES)].to_numpy()
    if len(vals) < 2:
        return {"joint_path_length": 0.0, "base_path_length_m": 0.0}
    return {
        "joint_path_length": float(np.abs(np.diff(vals[:, 2:], axis=0)).sum()),
        "base_path_length_m": float(np.linalg.norm(np.diff(vals[:, :2], axis=0), axis=1).sum()),
    }


def executed_clearance(
    checker: CollisionChecker, values: np.ndarray, fractions: np.ndarray, t_ns: np.ndarray
) -> dict:
    """Clearance of the executed configurations (``VARIABLES`` order) at their fractions of the
    opening: the smallest, and when and where it was."""
    if not len(values):
        return {}
    cl = [checker.at(v, f) for v, f in zip(values, fractions, strict=True)]
    mins = np.array([c.min_m for c in cl])
    i = int(np.argmin(mins))
    return {
        "executed_min_clearance_m": float(mins[i]),
        "executed_min_panel_clearance_m": float(min(c.panel_m for c in cl)),
        "executed_min_scene_clearance_m": float(min(c.scene_m for c in cl)),
        "executed_min_unseen_clearance_m": float(min(c.unseen_m for c in cl)),
        "executed_min_hand_clearance_m": float(min(c.hand_m for c in cl)),
        "executed_closest_ns": int(t_ns[i]),
        "executed_closest_link": cl[i].link,
        "executed_closest_fraction": float(fractions[i]),
    }
