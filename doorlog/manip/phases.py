"""Session phases from the hand joint and the palm motion: approach, grasp, unlatch, open, release.

- grasp: the hand joint closes by at least ``hand_change_rad`` (start of the fall to when it settles);
- release: the first re-opening of the hand after the grasp, to the end of the log;
- open: from the first time after the unlatch turns that the palm is ``open_start_m`` away from
  where it was then, to release;
- unlatch: between grasp and open, when the wrist turned (see :mod:`doorlog.manip.unlatch`);
- approach: everything before the grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from doorlog.manip.config import PhaseConfig

PHASES = ("approach", "grasp", "unlatch", "open", "release")


@dataclass(frozen=True)
class Phases:
    start_ns: int
    end_ns: int
    grasp: tuple[int, int] | None  # (start, end) ns of the closing
    release_ns: int | None
    open_ns: int | None
    status: str  # ok, or why a phase is missing

    def table(self, unlatch: tuple[int, int] | None = None) -> pd.DataFrame:
        rows = []

        def add(name: str, a: int | None, b: int | None) -> None:
            if a is not None and b is not None and b >= a:
                rows.append(
                    {
                        "phase": name,
                        "start_ns": int(a),
                        "end_ns": int(b),
                        "duration_s": (b - a) / 1e9,
                    }
                )

        g = self.grasp
        add("approach", self.start_ns, g[0] if g else self.end_ns)
        if g:
            add("grasp", g[0], g[1])
            if unlatch is not None:
                add("unlatch", unlatch[0], unlatch[1])
            if self.open_ns is not None:
                add("open", self.open_ns, self.release_ns or self.end_ns)
            if self.release_ns is not None:
                add("release", self.release_ns, self.end_ns)
        df = pd.DataFrame(rows, columns=["phase", "start_ns", "end_ns", "duration_s"])
        df["status"] = self.status
        return df


def _moves(t: np.ndarray, q: np.ndarray, cfg: PhaseConfig, sign: int) -> list[tuple[int, int]]:
    """Index ranges where ``q`` moves monotonically by >= hand_change_rad in direction ``sign``."""
    dt = np.diff(t) / 1e9
    v = np.diff(q) / np.maximum(dt, 1e-6)
    moving = sign * v > cfg.hand_settle_rad_s
    out = []
    i, n = 0, len(moving)
    while i < n:
        if moving[i]:
            j = i
            while j < n and (moving[j] or (j + 1 < n and moving[j + 1])):
                j += 1
            if sign * (q[j] - q[i]) >= cfg.hand_change_rad:
                out.append((i, j))
            i = j + 1
        else:
            i += 1
    return out


def find_phases(t_ns: np.ndarray, hand: np.ndarray, cfg: PhaseConfig) -> Phases:
    """Grasp and release from the hand joint ``hand`` sampled at ``t_ns`` (opening: see
    :func:`opening_start`)."""
    start, end = int(t_ns[0]), int(t_ns[-1])
    ok = np.isfinite(hand)
    if ok.sum() < 3:
        return Phases(start, end, None, None, None, "no hand joint in joint states")
    t, q = t_ns[ok], hand[ok]
    closes = _moves(t, q, cfg, -1)
    if not closes:
        return Phases(start, end, None, None, None, "no grasp: the hand never closed")
    c0, c1 = closes[0]
    grasp = (int(t[c0]), int(t[c1]))
    opens = [o for o in _moves(t, q, cfg, +1) if o[0] >= c1]
    release = int(t[opens[0][0]]) if opens else None
    status = "ok" if release is not None else "no release: the hand stayed closed"
    return Phases(start, end, grasp, release, None, status)


def opening_start(
    t_ns: np.ndarray, palm_xyz: np.ndarray, after_ns: int, until_ns: int, cfg: PhaseConfig
) -> int | None:
    """First time after ``after_ns`` (the end of the unlatch turns) that the palm is
    ``open_start_m`` away from where it was then; None if it never moves before ``until_ns``."""
    win = (t_ns >= after_ns) & (t_ns <= until_ns)
    if not win.any():
        return None
    p, t = palm_xyz[win], t_ns[win]
    far = np.nonzero(np.linalg.norm(p - p[0], axis=1) > cfg.open_start_m)[0]
    return int(t[far[0]]) if far.size else None
