"""A drawer's slide from its front, not its handle: the prismatic counterpart of
:mod:`doorlog.manip.leaf`.

While a person pulls a drawer, the hand covers the handle, but the front stays in view and the
grasp stage segments its plane in every frame (``features.parquet`` door rows). The front keeps
its normal and moves along it: its depth behind the closed handle ``h0`` along the inward normal
``n0``, ``(c - h0) . n0``, drops by the slide. :func:`front_slide` takes the planes parallel to
the closed front (within ``PARALLEL_DEG``) whose centroid lies near the handle (``LATERAL_M``
along the front, ``VERTICAL_M`` up or down: the drawer's own front, not the one below), the
closed depth from the closed handle's frames, and per frame the plane slid furthest (a static
front beside it stays at 0), kept while the slide does not decrease
(:func:`doorlog.manip.opening.monotone`). The handle
is then ``h0 + slide * direction``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import spearmanr

from doorlog.detect.classes import HANDLE
from doorlog.manip.opening import CENTROID, MIN_MONOTONIC, NORMAL, monotone

PARALLEL_DEG = 5.0
LATERAL_M = 0.15
VERTICAL_M = 0.2
SLIDE_TOL_M = 0.03  # a front this far behind a slide already reached is not the drawer's
MIN_SLIDE_M = 0.05  # the drawer moved at least this far (``HumanDemoConfig.min_displacement_m``)
MOVED_M = 0.01  # frames slid at least this far count towards ``min_rows``


@dataclass
class SlideFit:
    """The slide found from the front's planes (``status`` says why not when not ``ok``)."""

    status: str
    direction: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # the opening
    stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slide: np.ndarray = field(default_factory=lambda: np.zeros(0))  # m, opening positive

    def summary(self, closed: np.ndarray) -> dict:
        """``trajectory_summary.json``'s ``leaf`` for a slide (an ok fit)."""
        return {
            "status": self.status,
            "kind": "slide",
            "direction": self.direction.tolist(),
            "slide_m": float(self.slide.max()),
            "leaf_frames": int(len(self.slide)),
            "closed": np.asarray(closed, float).tolist(),
        }


def front_slide(
    planes: pd.DataFrame,
    handle0: np.ndarray,
    normal0: np.ndarray,
    closed_window: tuple[int, int],
    from_ns: int,
    min_rows: int = 8,
) -> SlideFit:
    """The slide of the front whose closed handle is ``handle0`` (inward normal ``normal0``)
    from door-plane rows (``stamp_ns``, ``class``, ``status``, ``normal_odom_*``,
    ``centroid_odom_*``): the closed depth over ``closed_window`` (first, last stamp), the
    slide from ``from_ns`` on."""
    h0 = np.asarray(handle0, float)
    n0 = np.array([normal0[0], normal0[1], 0.0], float)
    if not np.all(np.isfinite(n0)) or np.linalg.norm(n0) < 1e-6:
        return SlideFit("no closed front")
    n0 /= np.linalg.norm(n0)
    t = np.cross([0.0, 0.0, 1.0], n0)
    rows = planes[(planes["class"] != HANDLE) & (planes.status == "ok")]
    n = rows[NORMAL].to_numpy(float).copy()
    n[:, 2] = 0.0
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-9)[:, None]
    c = rows[CENTROID].to_numpy(float)
    near = n @ n0 >= math.cos(math.radians(PARALLEL_DEG))
    near &= np.abs((c - h0) @ t) <= LATERAL_M
    near &= np.abs(c[:, 2] - h0[2]) <= VERTICAL_M
    stamp = rows.stamp_ns.to_numpy()
    depth = (c - h0) @ n0
    closed = near & (stamp >= closed_window[0]) & (stamp <= closed_window[1])
    if not closed.any():
        return SlideFit("the closed front was not seen with the closed handle")
    slid = np.median(depth[closed]) - depth  # > 0: the front came towards the handle's side
    later = near & (stamp >= from_ns)
    big = later & (np.abs(slid) > MOVED_M)
    if big.sum() < min_rows:
        return SlideFit(f"the front was seen slid in {int(big.sum())} frames (< {min_rows})")
    sign = float(np.sign(np.median(slid[big])))
    frame = pd.DataFrame({"stamp_ns": stamp[later], "slide": sign * slid[later]})
    frame = frame.sort_values("slide").groupby("stamp_ns", as_index=False).last()
    keep = monotone(frame.stamp_ns.to_numpy(), frame.slide.to_numpy(), np.ones(len(frame), bool),
                    SLIDE_TOL_M)  # fmt: skip
    frame = frame[keep]
    if (frame.slide > MOVED_M).sum() < min_rows or frame.slide.max() < MIN_SLIDE_M:
        return SlideFit(f"the front slid {frame.slide.max():.3f} m (< {MIN_SLIDE_M} m)")
    rho = float(spearmanr(frame.stamp_ns, frame.slide).statistic)
    if not rho >= MIN_MONOTONIC:
        return SlideFit(f"the front's slide does not grow with time (rank corr {rho:.2f})")
    return SlideFit(
        "ok", -sign * n0, frame.stamp_ns.to_numpy(np.int64), frame.slide.to_numpy(float)
    )
