"""The hinge from the door leaf's planes (``doorlog.manip.leaf``) on processed demonstrations.

For each run folder of a simulated session (``doorlog run`` output; the log, named by
``info.json``, has its truth tables beside it): the closed handle is the trajectory's first
point, its front the grasp stage's normal before the motion (``held_front``), the standoff the
handle's height in front of its plane (``grasps.parquet``), and the leaf's planes the door rows
of ``features.parquet``. Printed against the target door's truth: hinge error (horizontal), radius
error, axis direction, the median error of the leaf angle over the frames used, and the
pipeline's own model for comparison.

Run: ``.venv/bin/python bench/leaf.py RUN_DIR...``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.manip.leaf import leaf_hinge
from doorlog.outputs import ArticulationResult
from doorlog.pipeline.stages import held_front, opening_points
from doorlog.sim.truth import truth_paths

EARLY_NS = 500_000_000


def standoff(folder: Path, h0: np.ndarray, start_ns: int) -> float:
    """The closed handle's height in front of its door plane (median of its early grasp rows)."""
    g = pd.read_parquet(folder / "grasps.parquet")
    g = g[(g.status == "ok") & (g.stamp_ns <= start_ns + EARLY_NS)]
    near = g[np.linalg.norm(g[["handle_x", "handle_y", "handle_z"]].to_numpy() - h0, axis=1) < 0.05]
    return float(near.handle_height_m.median()) if len(near) else 0.0


def score(folder: Path) -> dict:
    """One run folder against its truth."""
    info = json.loads((folder / "info.json").read_text())
    paths = truth_paths(Path(info["path"]))
    doors = pd.read_parquet(paths["doors"])
    door = doors[doors.is_target].iloc[0]
    truth = pd.read_parquet(paths["trajectory"])
    art = ArticulationResult.load_or_none(folder)
    row = {"run": folder.name, "joint": door.joint, "pipeline": art.model if art else "none"}
    pts, traj = opening_points(folder)
    if not len(pts):
        return {**row, "status": "no trajectory"}
    start = int(traj.stamp_ns.iloc[0])
    normal, _ = held_front(folder, pts, traj)
    if normal is None:
        return {**row, "status": "no closed front (held_front)"}
    feats = pd.read_parquet(folder / "features.parquet")
    planes = feats[(feats["class"] != "handle") & (feats.status == "ok")]
    planes = planes[planes.stamp_ns >= start - 4 * EARLY_NS]
    fit = leaf_hinge(planes, pts[0], normal, standoff=standoff(folder, pts[0], start))
    row["status"] = fit.status
    if fit.status != "ok" or door.joint != "revolute":
        return row
    q = np.interp(fit.stamp_ns, truth.stamp_ns, truth.door_q)
    return {
        **row,
        "hinge_err_m": float(np.linalg.norm(fit.hinge[:2] - [door.origin_x, door.origin_y])),
        "radius_err_m": fit.radius - float(door.radius),
        "axis_right": bool(np.sign(fit.axis[2]) == np.sign(door.axis_z)),
        "angle_err_deg": float(np.degrees(np.median(np.abs(fit.angle - q)))),
        "max_angle_deg": float(np.degrees(fit.angle.max())),
        "true_max_deg": float(np.degrees(truth.door_q.max())),
        "frames": len(fit.angle),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    args = ap.parse_args()
    table = pd.DataFrame([score(f) for f in args.runs])
    with pd.option_context("display.width", 250, "display.max_columns", 20):
        print(table.round(3).to_string(index=False))
    rev = table[table.joint == "revolute"]
    fitted = rev[rev.status == "ok"]
    good = fitted[(fitted.hinge_err_m < 0.03) & fitted.axis_right]
    print(
        f"revolute sessions {len(rev)}: leaf fitted {len(fitted)}, hinge < 3 cm and axis right "
        f"{len(good)}; hinge error median {fitted.hinge_err_m.median():.3f} m, angle error "
        f"median {fitted.angle_err_deg.median():.2f} deg"
    )


if __name__ == "__main__":
    main()
