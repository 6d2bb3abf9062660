"""Handle tracks: the same physical handle across frames gets one ``handle_id``.

Frames are taken in time order; the handles of a frame are matched one-to-one to the existing
tracks (Hungarian assignment on the odom distance to each track's latest position, gated at
``tracks.gate``, so a handle that moves with its door keeps its id); unmatched handles start new
tracks. Each track's pose is a robust average: the
median position, samples farther than ``outlier_mad`` robust deviations dropped, the mean of the
rest; the normal the renormalised mean of the kept samples' normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


def associate(
    stamps: np.ndarray, positions: np.ndarray, valid: np.ndarray, gate: float
) -> np.ndarray:
    """Track ids (0, 1, ...; -1 where not ``valid``) of handle positions ``(N, 3)`` in odom."""
    n = len(stamps)
    ids = np.full(n, -1, dtype=np.int64)
    last: list[np.ndarray] = []
    order = np.argsort(stamps, kind="stable")
    s_sorted = stamps[order]
    bounds = np.flatnonzero(np.diff(s_sorted)) + 1
    for group in np.split(order, bounds):
        rows = group[valid[group]]
        if not len(rows):
            continue
        matched: dict[int, int] = {}
        if last:
            cost = np.linalg.norm(positions[rows][:, None, :] - np.array(last)[None], axis=2)
            big = np.where(cost <= gate, cost, 1e6)
            ri, ci = linear_sum_assignment(big)
            matched = {int(r): int(c) for r, c in zip(ri, ci, strict=True) if big[r, c] < 1e6}
        for k, r in enumerate(rows):
            t = matched.get(k)
            if t is None:
                t = len(last)
                last.append(positions[r])
            ids[r] = t
            last[t] = positions[r]
    return ids


@dataclass(frozen=True)
class TrackSummary:
    """Robust average of a track: position, unit normal, spreads, samples used."""

    position: np.ndarray
    normal: np.ndarray
    position_spread: float  # m, RMS distance of kept samples to the mean
    normal_spread_deg: float  # RMS angle of kept normals to the mean normal
    n_samples: int
    n_used: int


def robust_average(
    positions: np.ndarray, normals: np.ndarray, outlier_mad: float = 3.0
) -> TrackSummary:
    """Robust mean position and normal of one track's samples ``(N, 3)``."""
    med = np.median(positions, axis=0)
    r = np.linalg.norm(positions - med, axis=1)
    mad = 1.4826 * np.median(r)
    keep = r <= max(outlier_mad * mad, 1e-3) if len(r) > 2 else np.ones(len(r), bool)
    p = positions[keep].mean(axis=0)
    nm = normals[keep].mean(axis=0)
    nm = nm / max(np.linalg.norm(nm), 1e-12)
    spread = float(np.sqrt(np.mean(np.sum((positions[keep] - p) ** 2, axis=1))))
    cos = np.clip(normals[keep] @ nm, -1.0, 1.0)
    nspread = float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))
    return TrackSummary(p, nm, spread, nspread, len(positions), int(keep.sum()))
