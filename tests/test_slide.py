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
