"""Unlatch analysis from the wrist roll and the wrench (the thesis's "if it moves, it works").

Between the grasp and the start of the opening, each turn of the palm about its approach axis away
from where it was is an attempt. An attempt is blocked when the bias-compensated |torque z| crosses
the threshold; the first attempt that is not blocked gives the mechanism: ``clockwise`` or
``counterclockwise`` as seen from the robot looking at the door (along the palm's +z), or ``none``
when the wrist did not turn. Pull vs push from force z (palm frame, +z into the door): while
the door moves it resists the motion, along +z when pulled and -z when pushed; when that resistance
is too weak to tell, a pull probe pushed back beyond the force threshold means a push door.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from doorlog.manip.config import UnlatchConfig
from doorlog.schemas import UNLATCH_ATTEMPTS


def palm_roll(palm_rot: np.ndarray) -> np.ndarray:
    """Rotation angle of the palm about its own z relative to the first sample (unwrapped)."""
    r0 = palm_rot[0]
    rel = np.einsum("ji,njk->nik", r0, palm_rot)  # R0^T R
    return np.unwrap(np.arctan2(rel[:, 1, 0], rel[:, 0, 0]))


def _runs(a: np.ndarray, h: float) -> list[tuple[int, int]]:
    """Monotone runs of ``a`` (zigzag with hysteresis ``h``): (start, end) index pairs."""
    pivots, direction, ext = [0], 0, 0
    for i in range(1, len(a)):
        if direction == 0:
            if abs(a[i] - a[0]) >= h:
                direction, ext = int(np.sign(a[i] - a[0])), i
        elif direction * (a[i] - a[ext]) > 0:
            ext = i
        elif direction * (a[ext] - a[i]) >= h:
            pivots.append(ext)
            direction, ext = -direction, i
    if direction != 0:
        pivots.append(ext)
    runs = []
    for p0, p1 in zip(pivots[:-1], pivots[1:], strict=True):
        seg = a[p0 : p1 + 1]
        # the run starts when it leaves the start value and ends when it reaches its extreme
        # (within 0.1 h: slow creep after the turn is not part of it)
        still = np.nonzero(np.abs(seg - seg[0]) < 0.1 * h)[0]
        there = np.nonzero(np.abs(seg - seg[-1]) < 0.1 * h)[0]
        runs.append((p0 + int(still[-1]) if still.size else p0, p0 + int(there[0])))
    return runs


def attempts_of(angle: np.ndarray, h: float) -> list[tuple[int, int, int]]:
    """Turns away from the grasp angle (returns towards it are not attempts): (start, end, sign).

    A run that comes back through the grasp angle and goes on the other way is an attempt from
    where it left the grasp angle.
    """
    out = []
    for a, b in _runs(angle, h):
        if abs(angle[b]) > abs(angle[a]) + 0.5 * h:
            sign = int(np.sign(angle[b] - angle[a]))
            seg = angle[a : b + 1]
            behind = np.nonzero((np.sign(seg) != np.sign(angle[b])) | (np.abs(seg) < 0.1 * h))[0]
            start = a + int(behind[-1]) if behind.size else a
            out.append((start, b, sign))
    return out


def find_attempts(
    t_ns: np.ndarray,
    palm_rot: np.ndarray,
    torque_z: np.ndarray,
    start_ns: int,
    end_ns: int,
    cfg: UnlatchConfig,
) -> pd.DataFrame:
    """Wrist turn attempts between ``start_ns`` and ``end_ns`` with their peak |torque z|.

    Blocked: |torque z| crossed the threshold and the wrist did not get through
    ``success_turn_rad`` ("if it moves, it works").
    """
    win = (t_ns >= start_ns) & (t_ns < end_ns)
    rows = []
    if win.sum() >= 3:
        tw, ang, tz = t_ns[win], palm_roll(palm_rot[win]), np.abs(torque_z[win])
        for n_att, (a, b, sign) in enumerate(attempts_of(ang, cfg.min_turn_rad)):
            over = np.nonzero(tz[a : b + 1] > cfg.torque_threshold_nm)[0]
            turn = float(ang[b] - ang[a])
            rows.append(
                {
                    "attempt": n_att,
                    "sign": sign,
                    "start_ns": int(tw[a]),
                    "end_ns": int(tw[b]),
                    "turn_rad": turn,
                    "peak_abs_torque_nm": float(tz[a : b + 1].max()),
                    "crossed_ns": int(tw[a + over[0]]) if over.size else -1,
                    "blocked": bool(over.size) and abs(turn) < cfg.success_turn_rad,
                }
            )
    return pd.DataFrame(rows, columns=UNLATCH_ATTEMPTS.names)


def mechanism_of(attempts: pd.DataFrame) -> str:
    if not len(attempts):
        return "none"
    ok = attempts[~attempts.blocked]
    if not len(ok):
        return "unknown"
    return "clockwise" if int(ok.iloc[0].sign) > 0 else "counterclockwise"


def push_or_pull(
    t_ns: np.ndarray,
    force_z: np.ndarray,
    unlatch_end_ns: int,
    open_ns: int | None,
    release_ns: int,
    cfg: UnlatchConfig,
) -> tuple[str, float, float]:
    """(direction, peak force z of the pull probe, mean force z while opening)."""
    probe_end = open_ns if open_ns is not None else release_ns
    probe = (t_ns >= unlatch_end_ns) & (t_ns < probe_end)
    peak_probe = float(np.max(force_z[probe])) if probe.any() else np.nan
    opening = (
        (t_ns >= probe_end) & (t_ns < release_ns)
        if open_ns is not None
        else np.zeros(len(t_ns), bool)
    )
    mean_open = float(np.mean(force_z[opening])) if opening.any() else np.nan
    # the door resists the motion: +z (into the door) while pulled, -z while pushed; a weak
    # resistance falls back on the thesis's probe rule (a blocked pull means a push door)
    if np.isfinite(mean_open) and abs(mean_open) >= cfg.min_open_force_n:
        direction = "pull" if mean_open > 0 else "push"
    elif np.isfinite(peak_probe):
        direction = "push" if peak_probe > cfg.force_threshold_n else "pull"
    else:
        direction = "unknown"
    return direction, peak_probe, mean_open
