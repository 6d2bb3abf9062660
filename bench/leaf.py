"""Human demonstrations against the truth: the moving handle, its trajectory, its door model.

For each run folder of a simulated human demonstration (``doorlog run`` output, e.g. the
``default/`` folders ``bench/accuracy.py`` leaves; the log, named by ``info.json``, has its truth
tables beside it) one row: the moving handle chosen right, trajectory RMS, model, axis and hinge
(revolute) or direction (prismatic) errors, and whether the session is *right* (all of: the
moving handle, RMS < 2 cm, the model, axis < 5 deg, hinge < 3 cm). Then what the trajectory came
from (``trajectory_summary.json``): the positions (leaf or track), where the hinge came from, the
closed handle's error and the leaf's angle error against the truth. Last, per scenario: right
sessions and the spread of each figure.

Run: ``.venv/bin/python bench/leaf.py RUN_DIR...``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.sim.truth import truth_paths

RMS_M, AXIS_DEG, HINGE_M = 0.02, 5.0, 0.03  # the "right"


def is_right(row: dict) -> bool:
    """All of: moving handle, RMS, model, axis, and the hinge for a revolute door."""
    ok = bool(row.get("handle_right")) and row.get("rms_m", np.inf) < RMS_M
    ok = ok and bool(row.get("model_right")) and row.get("axis_deg", np.inf) < AXIS_DEG
    return ok and (row.get("true_model") != "revolute" or row.get("hinge_m", np.inf) < HINGE_M)


def leaf_figures(folder: Path, summary: dict) -> dict:
    """The closed handle's and the leaf angles' errors against the truth."""
    info = json.loads((folder / "info.json").read_text())
    truth = pd.read_parquet(truth_paths(Path(info["path"]))["trajectory"])
    out = {"positions": summary.get("positions", "track")}
    leaf = summary.get("leaf") or {}
    out["leaf"] = leaf.get("status", "-")[:40]
    out["hinge_from"] = (leaf.get("hinge_from") or "-")[:32]
    closed = summary.get("closed")
    if closed:
        i = int(np.clip(np.searchsorted(truth.stamp_ns, closed["until_ns"]), 0, len(truth) - 1))
        h = truth[["handle_x", "handle_y", "handle_z"]].to_numpy()[i]
        out["closed_err_m"] = float(np.linalg.norm([closed[c] for c in "xyz"] - h))
    return out


def score(folder: Path) -> dict:
    """One run folder's row."""
    scores = json.loads((folder / "scores.json").read_text())
    summary = json.loads((folder / "trajectory_summary.json").read_text())
    t, a = scores.get("trajectory", {}), scores.get("articulation", {})
    name = folder.name
    row = {
        "scenario": name.rsplit("-", 1)[0],
        "seed": int(name.rsplit("-", 1)[1]) if name.rsplit("-", 1)[1].isdigit() else -1,
        "handle_right": bool(t.get("moving_handle_correct")),
        "rms_m": float(t["rms_m"]) if t.get("rms_m") is not None else np.inf,
        "true_model": a.get("true_model"),
        "model": a.get("model"),
        "model_right": bool(a.get("model_correct")),
        "axis_deg": a["axis_error_deg"] if a.get("axis_error_deg") is not None else np.inf,
        "hinge_m": a["hinge_error_m"] if a.get("hinge_error_m") is not None else np.nan,
    }
    row["right"] = is_right(row)
    return {**row, **leaf_figures(folder, summary)}


def spread(values: pd.Series) -> str:
    v = values.replace([np.inf, -np.inf], np.nan).dropna()
    if not len(v):
        return "-"
    return f"{v.median():.3f} [{v.min():.3f}, {v.max():.3f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    args = ap.parse_args()
    runs = [f for f in args.runs if (f / "scores.json").is_file()]
    table = pd.DataFrame([score(f) for f in runs]).sort_values(["scenario", "seed"])
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(table.round(3).to_string(index=False))
    for name, g in table.groupby("scenario"):
        print(
            f"{name}: right {int(g.right.sum())}/{len(g)}; moving handle {int(g.handle_right.sum())}"
            f"; RMS < 2 cm {int((g.rms_m < RMS_M).sum())}; model {int(g.model_right.sum())}; "
            f"hinge < 3 cm {int((g.hinge_m < HINGE_M).sum())}/{int((g.true_model == 'revolute').sum())}"
            f"; RMS m median [min, max] {spread(g.rms_m)}; hinge m {spread(g.hinge_m)}; "
            f"closed handle m {spread(g.get('closed_err_m', pd.Series(dtype=float)))}"
        )


if __name__ == "__main__":
    main()
