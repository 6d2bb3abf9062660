"""Replanning speed: TSR-constrained whole-body plans for a 90 deg hinged door and a 40 cm drawer.

Each plan: waypoints every 2 deg / 1 cm on the door's TSR, whole-body IK (Pinocchio) warm-started
from the previous waypoint, every achieved pose checked against the TSR. Target: under 2 s each.
Usage: ``.venv/bin/python bench/replan.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from doorlog.geometry.ik import WholeBodyIK
from doorlog.manip.replan import door_tsr_from_model, plan_opening


def grasp(handle: list[float], horizontal: bool) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]])  # door normal +x
    if horizontal:
        t[:3, :3] = t[:3, :3] @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    t[:3, 3] = handle
    t[:3, 3] -= 0.07 * t[:3, 2]
    return t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    ik = WholeBodyIK()
    cases = {
        "hinged door 90 deg": (
            "revolute",
            {"center": [2.0, 0.8, 1.0], "axis": [0, 0, 1]},
            np.pi / 2,
            grasp([2.0, 0.0, 1.0], True),
        ),
        "drawer 40 cm": (
            "prismatic",
            {"direction": [-1, 0, 0]},
            0.40,
            grasp([2.0, 0.0, 0.6], True),
        ),
    }
    for name, (kind, params, amount, palm0) in cases.items():
        door = door_tsr_from_model(kind, params, palm0, 0.07, amount)
        times, summ = [], {}
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            _, summ = plan_opening(door, ik)
            times.append(time.perf_counter() - t0)
        print(
            f"{name:<20} median {statistics.median(times):.3f} s  max {max(times):.3f} s  "
            f"({summ['n_waypoints']} waypoints, status {summ['status']}, "
            f"max TSR error {summ['max_tsr_position_m'] * 1000:.3f} mm / {summ['max_tsr_rotation_deg']:.4f} deg, "
            f"min joint-limit margin {summ['min_limit_margin']:.3f})  target < 2 s"
        )


if __name__ == "__main__":
    main()
