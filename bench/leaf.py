"""The hinge from the door leaf's planes (``doorlog.manip.leaf``) on processed demonstrations.

For each run folder of a simulated session (``doorlog run`` output; the log, named by
``info.json``, has its truth tables beside it): ``door_leaf`` as the articulation stage calls it
(the closed handle is the trajectory's first point, its front the grasp stage's normal before
the motion or the track's first half second, the leaf's planes the door rows of
``features.parquet``). Printed against the target door's truth: hinge error (horizontal), radius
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

from doorlog.manip.leaf import door_leaf
from doorlog.outputs import ArticulationResult
from doorlog.pipeline.stages import held_front, opening_points
from doorlog.report.scores import articulation_scores
from doorlog.sim.truth import truth_paths


def score(folder: Path) -> dict:
    """One run folder against its truth."""
    info = json.loads((folder / "info.json").read_text())
    paths = truth_paths(Path(info["path"]))
    doors = pd.read_parquet(paths["doors"])
    door = doors[doors.is_target].iloc[0]
    truth = pd.read_parquet(paths["trajectory"])
    art = ArticulationResult.load_or_none(folder)
    row = {"run": folder.name, "joint": door.joint, "pipeline": art.model if art else "none"}
    if art is not None and art.model != "none":
        row["pipeline_hinge_m"] = articulation_scores(art, door).get("hinge_error_m")
    pts, traj = opening_points(folder)
    if not len(pts):
        return {**row, "status": "no trajectory"}
    normal, _ = held_front(folder, pts, traj)
    fit = door_leaf(folder, pts, int(traj.stamp_ns.iloc[0]), normal)
    row["status"] = fit.status
    if fit.status != "ok" or door.joint != "revolute":
        return row
    q = np.interp(fit.stamp_ns, truth.stamp_ns, truth.door_q)
    origin = np.array([door.origin_x, door.origin_y])
    return {
        **row,
        "hinge_err_m": float(np.linalg.norm(fit.hinge[:2] - origin)),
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
