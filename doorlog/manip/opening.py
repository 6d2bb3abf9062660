"""What the door leaf (:mod:`doorlog.manip.leaf`) and the drawer front
(:mod:`doorlog.manip.slide`) share: the plane columns of ``features.parquet`` and the rule that
an opening does not go back."""

from __future__ import annotations

import numpy as np
from scipy.optimize import isotonic_regression

MIN_MONOTONIC = 0.5  # rank correlation of the opening (angle, slide) with time
MONOTONE_DEG = 10.0  # a leaf opens: agreeing planes this far off a non-decreasing angle are not it
NORMAL = ["normal_odom_x", "normal_odom_y", "normal_odom_z"]
CENTROID = ["centroid_odom_x", "centroid_odom_y", "centroid_odom_z"]


def monotone(
    stamps: np.ndarray, angle_deg: np.ndarray, keep: np.ndarray, tol: float = MONOTONE_DEG
) -> np.ndarray:
    """The ``keep`` rows within ``tol`` of the non-decreasing fit (isotonic regression) of
    their ``angle_deg`` (or any opening measure) over time, dropping the worst row at a time (a
    plane that agrees at one angle before the leaf got there, a wall beside it, is not the
    leaf), and not that far below the largest value before them."""
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(stamps[idx], kind="stable")]
    while len(idx) > 2:
        resid = np.abs(angle_deg[idx] - isotonic_regression(angle_deg[idx]).x)
        worst = int(np.argmax(resid))
        if resid[worst] <= tol:
            break
        idx = np.delete(idx, worst)
    # and none that far below an angle already reached (a wall in the closed leaf's plane, seen
    # while the leaf was hidden, pools with a few frames of the leaf into a flat fit)
    idx = idx[angle_deg[idx] >= np.maximum.accumulate(angle_deg[idx]) - tol]
    out = np.zeros(len(keep), bool)
    out[idx] = True
    return out
