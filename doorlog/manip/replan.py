"""TSR-constrained replanning of a door opening with whole-body IK (a projection planner).

The opening is cut into waypoints (every ``step_deg`` of a hinge, ``step_m`` of a drawer); each
waypoint's end-effector pose lies on the door's constraint TSR and is reached by the Pinocchio
whole-body IK warm-started from the previous waypoint, within the joint limits. Each achieved pose
is checked against the constraint TSR (position and rotation excess). The executed motion is
scored the same way for comparison.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from doorlog.geometry.ik import VARIABLES, WholeBodyIK
from doorlog.tsr import DoorTSR, drawer_tsr, hinge_tsr
from doorlog.tsr.tsr import inv


@dataclass(frozen=True)
class ReplanConfig:
    step_deg: float = 2.0
    step_m: float = 0.01
    position_tolerance_m: float = 0.01  # a waypoint farther from its TSR fails
    rotation_tolerance_deg: float = 2.0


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
        margin = float(
            np.min(np.minimum(res.values[3:] - ik.lower[3:], ik.upper[3:] - res.values[3:]))
        )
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
    vals = path[list(VARIABLES)].to_numpy()
    summary = {
        "kind": door.kind,
        "amount": float(door.amount),
        "n_waypoints": len(path),
        "status": status,
        "max_tsr_position_m": float(path.tsr_position_m.max()),
        "max_tsr_rotation_deg": float(path.tsr_rotation_deg.max()),
        "min_limit_margin": float(path.limit_margin.min()),
        "joint_path_length": float(np.abs(np.diff(vals[:, 2:], axis=0)).sum())
        if len(vals) > 1
        else 0.0,
        "base_path_length_m": float(np.linalg.norm(np.diff(vals[:, :2], axis=0), axis=1).sum())
        if len(vals) > 1
        else 0.0,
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
