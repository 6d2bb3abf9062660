"""A drawer's slide from its front's planes (``doorlog.manip.slide.front_slide``), among static
fronts below, beside and behind it."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from doorlog.geometry.grasp import rot_z
from doorlog.manip.slide import front_slide

FRAME_NS = 100_000_000
H0 = np.array([1.95, 0.0, 0.8])  # the closed handle, 5 cm in front of the front (x = 2)
N0 = np.array([1.0, 0.0, 0.0])


def slide_at(k: np.ndarray) -> np.ndarray:
    u = np.clip((np.asarray(k, float) - 30) / 60, 0.0, 1.0)
    return 0.25 * (3 * u**2 - 2 * u**3)


def planes(sign: float, rng: np.random.Generator, moving: bool = True) -> pd.DataFrame:
    """The drawer's front (moving ``sign`` x along +x: -1 pulled), the front below it, the one
    beside and the carcass around it, 120 frames."""
    rows = []
    for k in range(120):
        s = sign * float(slide_at(k)) if moving else 0.0
        for c in ([2.0 + s, 0.0, 0.75], [2.0, 0.0, 0.45], [2.0, 0.5, 0.8], [2.0, 0.05, 0.9]):
            n = rot_z(math.radians(rng.normal(0, 0.5))) @ N0
            c = np.asarray(c) + rng.normal(0, 0.003, 3)
            rows.append({"stamp_ns": k * FRAME_NS, "class": "cabinet_door", "status": "ok",
                         "normal_odom_x": n[0], "normal_odom_y": n[1], "normal_odom_z": n[2],
                         "centroid_odom_x": c[0], "centroid_odom_y": c[1],
                         "centroid_odom_z": c[2]})  # fmt: skip
    return pd.DataFrame(rows)


def test_a_pulled_and_a_pushed_drawer():
    rng = np.random.default_rng(0)
    for sign in (-1.0, 1.0):
        fit = front_slide(planes(sign, rng), H0, N0, (0, 4 * FRAME_NS), 10 * FRAME_NS)
        assert fit.status == "ok"
        assert np.degrees(np.arccos(fit.direction @ (sign * N0))) < 0.5  # the opening
        truth = slide_at(fit.stamp_ns // FRAME_NS)
        assert np.median(np.abs(fit.slide - truth)) < 0.004
        assert fit.slide.max() > 0.24 and (fit.slide > 0.01).sum() > 50
        s = fit.summary(H0)
        assert s["kind"] == "slide" and abs(s["slide_m"] - 0.25) < 0.01


def test_still_fronts_give_no_slide():
    rng = np.random.default_rng(1)
    fit = front_slide(planes(-1.0, rng, moving=False), H0, N0, (0, 4 * FRAME_NS), 10 * FRAME_NS)
    assert fit.status != "ok" and "slid" in fit.status
    # the closed front must be seen while the closed handle was
    fit = front_slide(planes(-1.0, rng), H0, N0, (500 * FRAME_NS, 501 * FRAME_NS), 0)
    assert fit.status.startswith("the closed front")


def test_a_drawer_handle_lost_behind_the_person_borrows_its_closed_view():
    """The handle seen closed to frame 40 (track 0: it slid 2 cm from frame 30), hidden while
    the drawer slid out, seen again from frame 80 (track 1, the last 4 cm and at rest), a still
    handle below (track 2) all along: track 1 is the moving handle, with track 0's closed view
    (its rows follow that handle moved with the front's slide), so the trajectory starts at the
    closed drawer and follows the truth, not track 1's first, open, view 21 cm out."""
    from doorlog.manip.config import HumanDemoConfig
    from doorlog.manip.human import moving_handle
    from doorlog.manip.leaf import follows_leaf, leaf_trajectory

    rng = np.random.default_rng(3)
    feats = planes(-1.0, rng)

    def track(t: int, k: np.ndarray, at: np.ndarray) -> pd.DataFrame:
        xyz = at + rng.normal(0, 0.002, at.shape)
        return pd.DataFrame({"stamp_ns": k * FRAME_NS, "x": xyz[:, 0], "y": xyz[:, 1],
                             "z": xyz[:, 2], "track": t, "covered": False, "height": 0.05})  # fmt: skip

    def handle(k: np.ndarray) -> np.ndarray:
        return H0 - np.outer(slide_at(k), N0)

    k0, k1, k2 = np.arange(0, 41), np.arange(80, 120), np.arange(120)
    below = np.repeat([[1.95, 0.0, 0.5]], len(k2), 0)
    obs = pd.concat([track(0, k0, handle(k0)), track(1, k1, handle(k1)), track(2, k2, below)],
                    ignore_index=True)  # fmt: skip
    grasps = pd.DataFrame({"stamp_ns": obs.stamp_ns, "status": "ok", "handle_x": obs.x,
                           "handle_y": obs.y, "handle_z": obs.z, "handle_height_m": 0.05,
                           "normal_x": 1.0, "normal_y": 0.0, "normal_z": 0.0})  # fmt: skip
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(grasps, feats))
    assert summary["track"] == 1 and summary["closed"]["track"] == 0
    closed = np.array([summary["closed"][c] for c in "xyz"])
    assert np.linalg.norm(closed - H0) < 0.005
    out, leaf = leaf_trajectory(traj, summary, grasps, feats)
    assert leaf["status"] == "ok" and leaf["kind"] == "slide"
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - handle(out.stamp_ns // FRAME_NS), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01 and abs(leaf["slide_m"] - 0.25) < 0.01
