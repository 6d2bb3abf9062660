"""Palm and sensor poses in odom over a session, by Pinocchio FK of the logged joints and base."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doorlog.manip.signals import Signals
from doorlog.robot.hsr import PALM_FRAME, WRENCH_FRAME, BasePose, HSRModel


@dataclass(frozen=True)
class PoseSeries:
    t_ns: np.ndarray
    palm: np.ndarray  # (N, 4, 4) palm pose in odom
    sensor_in_palm: np.ndarray  # (N, 3, 3) rotation of the wrench frame in the palm frame


def palm_poses(
    sig: Signals, model: HSRModel | None = None, wrench_frame: str = WRENCH_FRAME, stride: int = 1
) -> PoseSeries:
    """FK of every ``stride``-th joint sample; the base from odometry (identity without it)."""
    if sig.joints is None:
        raise ValueError("no joint states")
    model = model or HSRModel()
    js = sig.joints
    idx = np.arange(0, len(js), stride)
    t = js.t_ns[idx]
    base = sig.base.at(t) if sig.base is not None else np.zeros((len(t), 3))
    palms = np.empty((len(idx), 4, 4))
    rots = np.empty((len(idx), 3, 3))
    frames = (PALM_FRAME, wrench_frame)
    try:
        model.fk({}, frames)
    except KeyError:
        frames = (PALM_FRAME,)
    for k, i in enumerate(idx):
        p = model.fk(js.at(i), frames, BasePose(*base[k]))
        palms[k] = p[PALM_FRAME]
        rots[k] = p[PALM_FRAME][:3, :3].T @ p[frames[-1]][:3, :3]
    return PoseSeries(t, palms, rots)
