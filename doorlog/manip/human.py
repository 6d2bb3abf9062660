"""Human demonstrations: which handle moved, from handle tracks over time (METHOD.md).

The handle observations (odom, or the first camera frame for a hand-held recording) come as
tracks: the grasp stage's ``handle_id`` (one per physical handle, a moving one included), or,
without ids, the same association (:func:`doorlog.geometry.tracks.associate`). Fragments of one
handle, hidden for a while by the person's hand, are linked (:func:`link_fragments`) after each
track was cleaned by the thesis' voxel grid and Euclidean clustering (its biggest cluster is
kept: a jump onto a hand or a neighbour is dropped).

The moving handle is chosen by motion, not by cluster size (a still handle seen longer or from
several viewpoints spreads over more voxels): among the tracks seen in at least
``min_track_frames`` frames whose smoothed path (:func:`track_motion`) gets
``min_displacement_m`` and ``noise_factor`` times their own noise from where they were first
seen, the one that moved farthest. Its observations from ``span_margin_s`` before it started
moving to as long after it stopped (:func:`motion_span`) are the trajectory. With the door leaf
(``follows``), the track that moved with it wins, and when none did (or only as loosely as a
hand pulls a handle), a handle seen closed and then at rest nearer where the leaf took it
(:func:`_hidden_motion`: the person hid it for the whole motion). Without either nothing
moved: a robot session that never grasped, not a human demonstration (``summary["moved"]`` is
False and the trajectory empty).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from doorlog.manip.config import HumanDemoConfig


def euclidean_clusters(
    points: np.ndarray, distance: float, extra: np.ndarray | None = None
) -> np.ndarray:
    """Cluster label of each point: connected components of the ``distance`` neighbour graph
    (and of the ``extra`` (M, 2) index pairs, when given)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return np.zeros(0, int)
    pairs = cKDTree(points).query_pairs(distance, output_type="ndarray").reshape(-1, 2)
    if extra is not None and len(extra):
        pairs = np.vstack([pairs, np.asarray(extra, int).reshape(-1, 2)])
    n = len(points)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


class Smoothed(NamedTuple):
    """One track, one position per frame in time order (:func:`_smoothed`)."""

    frames: np.ndarray  # the frames' stamps, ns
    inverse: np.ndarray  # the frame of each row
    per_frame: np.ndarray  # (F, 3) per-frame mean positions
    smooth: np.ndarray  # (F, 3) the running median around each frame


def _smoothed(stamp_ns: np.ndarray, xyz: np.ndarray, window: int) -> Smoothed | None:
    """One track's positions per frame and their running median over ``window`` frames around
    each frame; None with fewer frames."""
    frames, inverse = np.unique(np.asarray(stamp_ns), return_inverse=True)
    inverse = inverse.reshape(-1)
    window = max(int(window), 1)
    if len(frames) < window:
        return None
    per_frame = np.zeros((len(frames), 3))
    np.add.at(per_frame, inverse, np.asarray(xyz, float))
    per_frame /= np.bincount(inverse, minlength=len(frames))[:, None]
    smooth = np.median(np.lib.stride_tricks.sliding_window_view(per_frame, window, axis=0), axis=-1)
    around = np.clip(np.arange(len(frames)) - window // 2, 0, len(smooth) - 1)
    return Smoothed(frames.astype(np.int64), inverse, per_frame, smooth[around])


def track_motion(stamp_ns: np.ndarray, xyz: np.ndarray, window: int) -> tuple[float, float]:
    """(displacement, noise) of one handle's observations, in m.

    The observations are averaged per frame, in time order, and smoothed by a running median over
    ``window`` frames (which rejects up to ``(window - 1) // 2`` consecutive outliers). The
    displacement is the largest distance of the smoothed track from its start (how far the handle
    got from where it was first seen); the noise the upper quartile of the frames' distances from
    the smoothed track around them (~1.9 sigma for Gaussian jitter of sigma per axis; a detection
    that flickers between two spots in a quarter of the frames or more has a noise as large as
    the flicker). (0, 0) with fewer than ``window`` frames.
    """
    return _motion(_smoothed(stamp_ns, xyz, window))


def _motion(sm: Smoothed | None) -> tuple[float, float]:
    if sm is None:
        return 0.0, 0.0
    noise = float(np.percentile(np.linalg.norm(sm.per_frame - sm.smooth, axis=1), 75))
    return float(np.linalg.norm(sm.smooth - sm.smooth[0], axis=1).max()), noise


def flicker_hops(stamp_ns: np.ndarray, xyz: np.ndarray, window: int) -> int:
    """How often one track hops straight between where it was first seen and the farthest point
    of its smoothed path, from one frame to the next (at most ``RUN_GAP_S`` apart): the fewer
    of the hops out and the hops back.

    A frame is at the start below a quarter of the way (along the line from the start to that
    point), at the end beyond three quarters. A handle that moved passes the middle, and does not
    jump back; a detection that flickers between two fixed spots (a knob alone, then grown
    together with its neighbour) jumps out and back again and again. 0 with fewer than
    ``window`` frames.
    """
    return _hops(_smoothed(stamp_ns, xyz, window))


def _hops(sm: Smoothed | None) -> int:
    if sm is None:
        return 0
    per_frame, smooth = sm.per_frame, sm.smooth
    away = np.linalg.norm(smooth - smooth[0], axis=1)
    far = float(away.max())
    if not far > 0:
        return 0
    u = (smooth[int(np.argmax(away))] - smooth[0]) / far
    s = (per_frame - smooth[0]) @ u / far
    spot = np.where(s < 0.25, 0, np.where(s > 0.75, 1, -1))
    near = np.diff(sm.frames) <= RUN_GAP_S * 1e9
    a, b = spot[:-1], spot[1:]
    out = int(((a == 0) & (b == 1) & near).sum())
    back = int(((a == 1) & (b == 0) & near).sum())
    return min(out, back)


def off_path(stamp_ns: np.ndarray, xyz: np.ndarray, window: int, limit: float) -> np.ndarray:
    """Rows farther than ``limit`` from the running median of their track centred on their
    frame (a jump onto the hand or a neighbour for a frame or two); none with fewer frames,
    and none in the first and last ``window // 2`` frames (no centred window there: a handle
    still moving at the end would lead its median)."""
    sm = _smoothed(stamp_ns, xyz, window)
    if sm is None or not limit > 0:
        return np.zeros(len(xyz), bool)
    inverse, per_frame, smooth = sm.inverse, sm.per_frame, sm.smooth
    half = max(int(window), 1) // 2
    inner = (inverse >= half) & (inverse < len(per_frame) - half)
    return inner & (np.linalg.norm(np.asarray(xyz, float) - smooth[inverse], axis=1) > limit)


RUN_GAP_S = 0.5  # clean_track: observations this near in time are one run of a track ...
MIN_RUN = 3  # ... and a run this long is the handle seen, not a detection that flickered


def clean_track(
    xyz: np.ndarray,
    voxel_m: float,
    cluster_m: float,
    stamp_ns: np.ndarray | None = None,
    speed_m_s: float = 0.0,
    max_gap_s: float = 0.0,
    min_run: int = 1,
) -> np.ndarray:
    """Rows of one track's observations in its biggest cluster (voxel grid, then Euclidean
    clustering of the occupied voxels, counted in observations): the thesis' step per track.

    With ``stamp_ns``, two observations one after the other (in time), at most ``max_gap_s``
    apart, also join their voxels when they lie within ``cluster_m + speed_m_s`` x the time
    between them, and both lie in runs of ``min_run`` observations or more (a run: observations
    at most ``RUN_GAP_S`` apart): a handle moving while it was out of view for a while
    reappears farther on, and is still the same handle (the gap would otherwise split the
    track, and its smaller part be dropped), as :func:`link_fragments` joins two tracks; a
    sparse track of false detections, jumping about, is cleaned as before."""
    keys = np.floor(xyz / voxel_m).astype(np.int64)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    centres = np.zeros((len(uniq), 3))
    np.add.at(centres, inverse, xyz)
    centres /= np.bincount(inverse, minlength=len(uniq))[:, None]
    extra = None
    if stamp_ns is not None and len(xyz) > 1 and speed_m_s > 0:
        stamp_ns = np.asarray(stamp_ns)
        order = np.argsort(stamp_ns, kind="stable")
        a, b = order[:-1], order[1:]
        gap_s = (stamp_ns[b] - stamp_ns[a]) / 1e9
        near = np.linalg.norm(xyz[b] - xyz[a], axis=1) <= cluster_m + speed_m_s * gap_s
        near &= gap_s <= max_gap_s
        run = np.concatenate([[0], np.cumsum(gap_s > RUN_GAP_S)])  # per row in time order
        long_run = (np.bincount(run) >= min_run)[run]
        near &= long_run[:-1] & long_run[1:]
        extra = np.column_stack([inverse[a[near]], inverse[b[near]]])
    labels = euclidean_clusters(centres, cluster_m, extra)[inverse]
    return labels == np.argmax(np.bincount(labels))


def link_fragments(
    stamps: np.ndarray, xyz: np.ndarray, ids: np.ndarray, cfg: HumanDemoConfig
) -> np.ndarray:
    """Track ids with fragments of one handle joined: a track that starts at most
    ``link_gap_s`` after another ended, its first positions (median of 3) within
    ``track_gate_m + link_speed_m_s * gap`` of that one's last, continues it (the nearest such
    end; each track continues at most one). Tracks that overlap in time are never joined, and
    a track that starts where another one goes on (:func:`_double`) continues none: it is a
    second track of that handle (its detections split between two ids), not the one that
    ended, e.g. a neighbour's handle lost under the hand that opens it."""
    out = ids.copy()
    tracks = sorted(set(ids[ids >= 0].tolist()), key=lambda t: stamps[ids == t].min())
    ends: dict[int, tuple[int, np.ndarray]] = {}  # open chain ends: track -> (stamp, position)
    chain = {t: t for t in tracks}
    for t in tracks:
        rows = np.flatnonzero(ids == t)
        rows = rows[np.argsort(stamps[rows], kind="stable")]
        t0, first = stamps[rows[0]], np.median(xyz[rows[:3]], axis=0)
        best, best_d = None, np.inf
        double = _double(stamps, xyz, ids, t, t0, first)
        for c, (t1, last) in ({} if double else ends).items():
            gap_s = (t0 - t1) / 1e9
            if not 0 < gap_s <= cfg.link_gap_s:
                continue
            d = float(np.linalg.norm(first - last))
            if d <= cfg.track_gate_m + cfg.link_speed_m_s * gap_s and d < best_d:
                best, best_d = c, d
        if best is not None:  # its end is taken: each track continues at most one
            chain[t] = chain[best]
            ends.pop(best)
        ends[t] = (int(stamps[rows[-1]]), np.median(xyz[rows[-3:]], axis=0))
    for t in tracks:
        root = t
        while chain[root] != root:
            root = chain[root]
        out[ids == t] = root
    return out


DOUBLE_M = 0.03  # _double: a track that starts this near one going on is a second track of it


def _double(
    stamps: np.ndarray, xyz: np.ndarray, ids: np.ndarray, t: int, t0: int, first: np.ndarray
) -> bool:
    """Whether another track, seen on from ``t0`` (track ``t``'s first stamp), lies within
    ``DOUBLE_M`` of ``first`` (its median over its rows within ``RUN_GAP_S`` of ``t0``)."""
    window = (np.abs(stamps - t0) <= RUN_GAP_S * 1e9) & (ids >= 0) & (ids != t)
    for k in np.unique(ids[window]):
        if stamps[ids == k].max() < t0:
            continue  # ended before: a track it may continue
        if np.linalg.norm(np.median(xyz[window & (ids == k)], axis=0) - first) <= DOUBLE_M:
            return True
    return False


def motion_span(
    stamp_ns: np.ndarray, xyz: np.ndarray, noise: float, cfg: HumanDemoConfig
) -> tuple[int, int]:
    """(first, last) stamp of a moving track's fitted span. Its smoothed path leaves its start
    by more than ``noise_factor`` x its noise (1 cm at least) at some frame; the span starts
    ``span_margin_s`` before the last frame it was still within its noise (5 mm at least) of the
    start, and ends as long after the first frame it came that near its end after last being
    that far short of it."""
    frames, inverse = np.unique(stamp_ns, return_inverse=True)
    per = np.zeros((len(frames), 3))
    np.add.at(per, inverse.reshape(-1), xyz)
    per /= np.bincount(inverse.reshape(-1), minlength=len(frames))[:, None]
    w = min(max(int(cfg.median_frames), 1), len(frames))
    smooth = np.median(np.lib.stride_tricks.sliding_window_view(per, w, axis=0), axis=-1)
    thr = max(cfg.noise_factor * noise, 0.01)
    d0 = np.linalg.norm(smooth - smooth[0], axis=1)
    d1 = np.linalg.norm(smooth - smooth[-1], axis=1)
    left, short = np.flatnonzero(d0 > thr), np.flatnonzero(d1 > thr)
    if not len(left) or not len(short):
        return int(frames[0]), int(frames[-1])
    # back to where it was last within its noise of the start, on to where it first came that
    # near its end (the threshold crossing lags the start of the motion)
    near = max(noise, 0.005)
    before = np.flatnonzero(d0[: left[0]] <= near)
    after = np.flatnonzero(d1[short[-1] + 1 :] <= near)
    i = int(before[-1]) if len(before) else 0
    j = int(short[-1] + 1 + after[0]) if len(after) else len(d1) - 1
    margin = int(cfg.span_margin_s * 1e9)
    start = frames[min(i + w // 2, len(frames) - 1)] - margin
    end = frames[min(j + w // 2, len(frames) - 1)] + margin
    return int(max(start, frames[0])), int(min(end, frames[-1]))


STAYED_M = 0.03  # a track seen this near its closed position after the motion did not move
XYZ = ["x", "y", "z"]
# observation columns the trajectory drops
OWN = ("track", "covered", "height", "length", "elongated", "touched")
FLICKER = 3  # steady_position: frames looked at per frame used
HEIGHT_TOL_M = 0.01  # ... rows this far below the whole handle's height are a part of it
LENGTH_TOL_M = 0.02  # ... rows this much shorter than the whole handle's length are a part of it
HIDDEN_FOLLOW_M = 0.06  # _hidden_motion: a still handle this near where the leaf took one
TOUCH_M = 0.02  # before_touch: a still handle's track this far from its first place was touched
TOUCH_RUN = 3  # ... in this many frames in a row


def steady_position(
    rows: pd.DataFrame, frames: int | None, first: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The median position of a still handle over its first (or last) ``frames`` frames of
    ``rows`` (``stamp_ns, x, y, z``, optionally ``height`` and ``length``; None: all of them),
    and those frames' stamps.

    A handle seen whole stands furthest from its door; a view of part of it (a lever's rose, a
    bar cut by the box) sits closer and centimetres off. With ``length`` (the visible length of
    a grown handle) and ``elongated`` (a handle with ends), of the ``FLICKER`` x ``frames`` first
    (last) frames of a handle elongated in most of them only the rows within ``LENGTH_TOL_M`` of
    their 90th percentile length count, when they hold ``frames`` frames (``FLICKER`` without
    ``frames``): a bar seen in part, in a box of part of it, has its centroid off along the bar
    by up to half its length. With ``height`` (the grasp
    stage's ``handle_height_m``), of those only the rows within ``HEIGHT_TOL_M`` of their 90th
    percentile height count. With ``touched`` (something nearer by the handle: a hand reaching
    it, pressing a lever, gripping a knob, whose points merge with the handle's and stand out
    further), only the untouched rows when they hold ``frames`` frames (``FLICKER`` without
    ``frames``)."""
    need = FLICKER if frames is None else frames
    if "touched" in rows:
        free = rows[~rows["touched"].to_numpy(bool)]
        if free.stamp_ns.nunique() >= need:
            rows = free
    stamps = np.unique(rows.stamp_ns.to_numpy())
    frames = len(stamps) if frames is None else frames
    pick = stamps[: FLICKER * frames] if first else stamps[-FLICKER * frames :]
    sel = _longest(rows[rows.stamp_ns.isin(pick)], need)
    h = sel["height"].to_numpy(float) if "height" in sel else np.full(len(sel), np.nan)
    if np.isfinite(h).any():
        sel = sel[h >= np.nanpercentile(h, 90) - HEIGHT_TOL_M]
    stamps = np.unique(sel.stamp_ns.to_numpy())
    used = stamps[:frames] if first else stamps[-frames:]
    return np.median(sel[sel.stamp_ns.isin(used)][XYZ].to_numpy(float), axis=0), used


def _longest(sel: pd.DataFrame, frames: int) -> pd.DataFrame:
    """The rows of ``sel``, most of them views of an elongated handle (``elongated``), within
    ``LENGTH_TOL_M`` of their 90th percentile ``length`` (the views of the whole of it) when
    they hold ``frames`` frames; else all of them."""
    if "length" not in sel or "elongated" not in sel or not len(sel):
        return sel
    elongated = sel["elongated"].to_numpy(bool)
    length = np.where(elongated, sel["length"].to_numpy(float), np.nan)
    if elongated.mean() < 0.5 or not np.isfinite(length).any():
        return sel  # a knob, or a handle seen too short to have ends in most views
    whole = sel[length >= np.nanpercentile(length, 90) - LENGTH_TOL_M]
    return whole if whole.stamp_ns.nunique() >= frames else sel


def before_touch(rows: pd.DataFrame, keep: int) -> pd.DataFrame:
    """The rows of a still handle's track (``stamp_ns, x, y, z``) before it first left its
    first frames' place: per frame the median position, and from the first of ``TOUCH_RUN``
    frames in a row farther than ``TOUCH_M`` from the median of its first ``FLICKER`` x
    ``keep`` frames on, the rows are left out. The hand that reaches a handle, presses its lever
    or grips its knob merges with it, and the track's centroid moves centimetres before the
    door does; partial views of the handle alone flicker. All the rows when fewer than ``keep``
    frames would remain."""
    by = rows.groupby("stamp_ns")[XYZ].median()  # in time order
    stamps, per = by.index.to_numpy(), by.to_numpy(float)
    if len(stamps) <= keep:
        return rows
    ref = np.median(per[: FLICKER * keep], axis=0)
    far = np.linalg.norm(per - ref, axis=1) > TOUCH_M
    run = np.convolve(far.astype(int), np.ones(TOUCH_RUN, int), "valid") == TOUCH_RUN
    if not run.any() or int(np.argmax(run)) < keep:
        return rows
    return rows[rows.stamp_ns.to_numpy() < stamps[int(np.argmax(run))]]


def grasp_positions(g: pd.DataFrame) -> pd.DataFrame:
    """``stamp_ns, x, y, z, height, length, elongated, touched`` of grasp-stage rows
    (``grasps.parquet`` columns; ``length``: ``handle_length_m``, NaN for a handle not grown;
    ``elongated``: a handle with ends, ``occluded_ends`` >= 0; ``touched`` False where the
    table has none)."""
    ends = g["occluded_ends"].fillna(-1).to_numpy() if "occluded_ends" in g else -1
    length = g["handle_length_m"] if "handle_length_m" in g else pd.Series(np.nan, g.index)
    return pd.DataFrame({
        "stamp_ns": g.stamp_ns.to_numpy(np.int64), "x": g.handle_x.to_numpy(float),
        "y": g.handle_y.to_numpy(float), "z": g.handle_z.to_numpy(float),
        "height": g.handle_height_m.to_numpy(float), "length": length.to_numpy(float),
        "elongated": np.broadcast_to(np.asarray(ends) >= 0, (len(g),)),
        "touched": g["touched"].fillna(False).to_numpy(bool) if "touched" in g else False,
    })  # fmt: skip


def uncovered(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows no hand covers (all of them without a ``covered`` column)."""
    return rows[~rows.covered] if "covered" in rows else rows


def _stayed(after: pd.DataFrame, pos: np.ndarray, cfg: HumanDemoConfig) -> bool:
    """Whether ``after`` (observations) sees a handle within ``STAYED_M`` of ``pos`` in
    ``closed_frames`` frames or more: a handle still at that place did not move."""
    near = np.linalg.norm(after[XYZ].to_numpy(float) - pos, axis=1) < STAYED_M
    return np.unique(after.stamp_ns.to_numpy()[near]).size >= cfg.closed_frames


def _left(mov: pd.DataFrame, start: np.ndarray, gate: float) -> int:
    """The first stamp of three rows in a row of ``mov`` (time order) farther than ``gate``
    from ``start``: the moving handle had left its closed place; the last stamp if never."""
    far = np.linalg.norm(mov[XYZ].to_numpy(float) - start, axis=1) > gate
    run = far[:-2] & far[1:-1] & far[2:] if len(far) >= 3 else np.zeros(0, bool)
    stamps = mov.stamp_ns.to_numpy()
    return int(stamps[np.argmax(run)]) if run.any() else int(stamps[-1])


def closed_handle(
    obs: pd.DataFrame, moving: pd.DataFrame, span: tuple[int, int], cfg: HumanDemoConfig
) -> dict:
    """Where the moving handle was before it moved: ``x, y, z``, the ``stamp_ns`` and
    ``until_ns`` of the frames used, their ``track`` and number (``frames``), and ``reason``.

    The hand that reaches for a handle covers it before the door moves, and its points shift
    the handle's centroid (centimetres, mostly along the grip) or start a track of their own
    beside it. So the closed handle is the track seen earliest before the span within
    ``closed_gate_m`` of the moving track's first positions, leaving out tracks still seen at
    their position (within ``STAYED_M`` in ``closed_frames`` frames) once the moving track
    left the gate (:func:`_left`) or after the span: neighbours that did not move. The median
    of its frames before the span (:func:`steady_position`: the views of the whole handle) is
    the position (``seen_closed``). Without one, the moving track's own first
    ``closed_frames`` frames: a handle first seen with its door open."""
    seen, mov = uncovered(obs), uncovered(moving)
    mov = (mov if len(mov) else moving).sort_values("stamp_ns", kind="stable")
    start = np.median(mov[XYZ].to_numpy(float)[:3], axis=0)
    near = np.linalg.norm(seen[XYZ].to_numpy(float) - start, axis=1) <= cfg.closed_gate_m
    before = seen[near & (seen.stamp_ns.to_numpy() < span[0])]
    after = seen[seen.stamp_ns.to_numpy() > min(span[1], _left(mov, start, cfg.closed_gate_m))]
    found = []
    for t, rows in before.groupby("track"):
        if rows.stamp_ns.nunique() < cfg.closed_frames:
            continue  # a glimpse is not a view of the closed handle
        pos, frames = steady_position(before_touch(rows, cfg.closed_frames), None, first=True)
        if not _stayed(after, pos, cfg):
            found.append((int(frames[0]), int(t), pos, frames))
    if found:
        first, t, pos, frames = min(found, key=lambda f: f[0])
        reason = (f"track {t}, seen first within {cfg.closed_gate_m:g} m of the moving track's "
                  f"start before it moved, not there after")  # fmt: skip
    else:
        pos, frames = steady_position(mov, cfg.closed_frames, first=True)
        t, reason = int(mov.track.iloc[0]), "the moving track's first frames (none seen before)"
    return {
        "x": float(pos[0]), "y": float(pos[1]), "z": float(pos[2]),
        "stamp_ns": int(frames[0]), "until_ns": int(frames[-1]), "track": t,
        "frames": int(len(frames)), "seen_closed": bool(found), "reason": reason,
    }  # fmt: skip


def _tracks(obs: pd.DataFrame, cfg: HumanDemoConfig) -> pd.DataFrame:
    """The observations in tracks (``track``): the grasp stage's ids, else by association; each
    cleaned (:func:`clean_track`), then fragments of one handle linked."""
    from doorlog.geometry.tracks import associate

    stamps = obs.stamp_ns.to_numpy(np.int64)
    xyz = obs[["x", "y", "z"]].to_numpy(float)
    if "track" in obs and (obs.track.to_numpy() >= 0).any():
        ids = obs.track.to_numpy(np.int64)
    else:
        ids = associate(stamps, xyz, np.ones(len(obs), bool), cfg.track_gate_m)
    keep = ids >= 0
    for t in np.unique(ids[keep]):
        k = np.flatnonzero(ids == t)
        keep[k] = clean_track(
            xyz[k],
            cfg.voxel_m,
            cfg.cluster_m,
            stamps[k],
            cfg.link_speed_m_s,
            cfg.link_gap_s,
            MIN_RUN,
        )
    obs = obs[keep]
    ids = link_fragments(stamps[keep], xyz[keep], ids[keep], cfg)
    return obs.assign(track=ids)


FLICKER_HOPS = 2  # a track that hops out and back this often flickers between two spots


class Motion(NamedTuple):
    """How one track moved (:func:`_motions`)."""

    track: int
    frames: int
    displacement: float  # m (:func:`track_motion`)
    noise: float  # m
    moving: bool
    rows: pd.DataFrame
    hops: int  # :func:`flicker_hops` (0 for a track that did not get far enough)


def _motions(obs: pd.DataFrame, cfg: HumanDemoConfig) -> list[Motion]:
    """Per track, farthest first."""
    rows = []
    for t, g in obs.groupby("track"):
        n = int(g.stamp_ns.nunique())
        sm = _smoothed(g.stamp_ns.to_numpy(), g[XYZ].to_numpy(float), cfg.median_frames)
        moved, noise = _motion(sm)
        need = max(cfg.min_displacement_m, cfg.noise_factor * noise)
        far = n >= cfg.min_track_frames and moved >= need
        hops = _hops(sm) if far else 0
        rows.append(Motion(int(t), n, moved, noise, far and hops < FLICKER_HOPS, g, hops))
    return sorted(rows, key=lambda r: -r.displacement)


Follows = Callable[[pd.DataFrame, tuple[int, int], dict], "tuple[float, int] | None"]


def _views(
    moving: list, rows: list, obs: pd.DataFrame, cfg: HumanDemoConfig, follows: Follows
) -> dict:
    """{track: (span, closed handle, how it follows the leaf or None when not yet known)} of
    the ``leaf_candidates`` tracks that moved farthest; one first seen with its door open
    takes the closed view it follows the leaf best under (:func:`_seen_closed`), with the
    span from that view's start."""
    own = {}
    for r in moving[: cfg.leaf_candidates]:
        g = r.rows.sort_values("stamp_ns")
        span = motion_span(g.stamp_ns.to_numpy(), g[XYZ].to_numpy(float), r.noise, cfg)
        own[r.track] = (span, closed_handle(obs, g, span, cfg), g)
    out = {}
    for t, (span, closed, g) in own.items():
        got = None
        if not closed["seen_closed"]:
            pool = {k: v[:2] for k, v in own.items() if k != t and v[1]["seen_closed"]}
            pool.update(_still_views(rows, obs, span[0], cfg))
            s0, closed, got = _seen_closed(g, span[0], closed, pool, cfg, follows)
            span = (s0, span[1])
        out[t] = (span, closed, got)
    return out


def _by_leaf(moving: list, views: dict, cfg: HumanDemoConfig, follows: Follows) -> tuple:
    """(index into ``moving``, reason, {track: (median distance, frames)}) of the moving track
    that ``follows`` says stays nearest the closed handle turned with the door leaf, within
    ``leaf_follow_m`` over 2 frames or more; (0, None, ...) when none does."""
    best, seen = None, {}
    for i, r in enumerate(moving[: cfg.leaf_candidates]):
        span, closed, got = views[r.track]
        got = got or follows(r.rows.sort_values("stamp_ns"), span, closed)
        if got is None:
            continue
        seen[r.track] = got
        if got[1] >= 2 and got[0] <= cfg.leaf_follow_m and (best is None or got[0] < best[1]):
            best = (i, got[0], got[1])
    if best is None:
        return 0, None, seen
    i, med, k = best
    return i, (f"track {moving[i][0]} moved with the door leaf or drawer front (median "
               f"{med:.3f} m from the closed handle moved with it over {k} frames) of the "
               f"{len(moving)} track(s) seen moving"), seen  # fmt: skip


def _still_view(
    t: int, before: pd.DataFrame, keep: int
) -> tuple[tuple[int, int], dict, np.ndarray]:
    """(span, closed handle, position) of track ``t`` seen closed in the rows ``before`` (until
    a hand touched it, :func:`before_touch`): the span is the last frame it was seen there."""
    pos, frames = steady_position(before_touch(before, keep), None, first=True)
    return (int(frames[-1]), int(frames[-1])), {
        "x": float(pos[0]), "y": float(pos[1]), "z": float(pos[2]),
        "stamp_ns": int(frames[0]), "until_ns": int(frames[-1]), "track": int(t),
        "frames": int(len(frames)), "seen_closed": True,
        "reason": f"track {t}, which did not move, seen before the span, not there after",
    }, pos  # fmt: skip


def _still_views(rows: list[Motion], obs: pd.DataFrame, s0: int, cfg: HumanDemoConfig) -> dict:
    """{track: (span, closed handle)} of the tracks that did not move but were seen before
    ``s0`` (the span start of a moving track first seen with its door open) in
    ``closed_frames`` frames or more, with nothing at their place (within ``STAYED_M`` in
    ``closed_frames`` frames) from then on: where that handle may have been seen closed, before
    the person hid it and the door took it out of the track gate (:func:`_still_view`)."""
    seen = uncovered(obs)
    after = seen[seen.stamp_ns.to_numpy() >= s0]
    out = {}
    for r in rows:
        t, moved, g = r.track, r.moving, r.rows
        before = uncovered(g)
        before = before[before.stamp_ns.to_numpy() < s0]
        if moved or before.stamp_ns.nunique() < cfg.closed_frames:
            continue
        span, view, pos = _still_view(t, before, cfg.closed_frames)
        if not _stayed(after, pos, cfg):
            out[t] = (span, view)
    return out


def _seen_closed(
    g: pd.DataFrame, s0: int, closed: dict, views: dict, cfg: HumanDemoConfig, follows: Follows
) -> tuple[int, dict, tuple[float, int] | None]:
    """(span start, closed handle, how ``g`` follows the leaf under it from that start, or
    None) of the moving track ``g`` first seen with its door open
    (its own span start ``s0`` and ``closed``): of the closed ``views`` of other tracks ({track:
    (span, closed)}: candidates seen closed before they moved, e.g. an earlier fragment of the
    same handle lost behind the person before the door opened far, and tracks that did not
    move, :func:`_still_views`), the one under which ``g``'s rows follow the leaf best, within
    ``leaf_follow_m`` over 2 frames or more, and the earlier of the two span starts (the door
    moved from then on); else its own."""
    best = None
    for span, view in views.values():
        got = follows(g, span, view)
        if got and got[1] >= 2 and got[0] <= cfg.leaf_follow_m and (not best or got < best[0]):
            best = (got, span, view)
    if best is None:
        return s0, closed, None
    (med, k), span, view = best
    why = (f"track {view['track']}'s closed view ({view['reason']}; the moving track was first "
           f"seen with its door open; its rows lie a median {med:.3f} m from that handle moved "
           f"with the leaf or front over {k} frames)")  # fmt: skip
    start = min(s0, span[0])  # the fit from an earlier start is another one: not known
    return start, {**view, "reason": why}, (med, k) if start == span[0] else None


def _hidden_motion(rows: list[Motion], obs: pd.DataFrame, cfg: HumanDemoConfig, follows: Follows):
    """(track, its rows, its noise, closed view, (median distance, frames)) of a handle the
    person hid for the whole motion: a track seen from some time on in ``closed_frames`` frames or more, within
    ``HIDDEN_FOLLOW_M`` (median) of where the door leaf took the closed view of a track seen
    before it in as many frames and not at its place after (:func:`_still_view`, of any
    track: noise makes a still one move a few centimetres): the handle seen closed, then at
    rest with its door open. The nearest such pair; None without."""
    seen = uncovered(obs)
    tracks = {}
    for r in rows:
        g = uncovered(r.rows).sort_values("stamp_ns", kind="stable")
        if g.stamp_ns.nunique() >= cfg.closed_frames:
            tracks[r.track] = (g, g.stamp_ns.to_numpy(), g[XYZ].to_numpy(float), r.noise)
    views, best = {}, None  # views: {(track, rows before): _still_view}
    for t, (g, own, _, noise) in tracks.items():
        after = seen[seen.stamp_ns.to_numpy() >= own[0]]
        for c, (cg, cs, cxyz, _) in tracks.items():
            k = int(np.searchsorted(cs, own[0]))
            if c == t or np.unique(cs[:k]).size < cfg.closed_frames:
                continue
            there = np.linalg.norm(cxyz[k:] - np.median(cxyz[:k], axis=0), axis=1) < STAYED_M
            if np.unique(cs[k:][there]).size >= cfg.closed_frames:
                continue  # its own track goes on where it was: it did not move
            if (c, k) not in views:
                views[(c, k)] = _still_view(c, cg.iloc[:k], cfg.closed_frames)
            span, view, pos = views[(c, k)]
            if _stayed(after, pos, cfg):
                continue  # still seen at its place: it did not move
            got = follows(g, span, view)
            if got and got[1] >= cfg.closed_frames and got[0] <= HIDDEN_FOLLOW_M:
                if best is None or got < best[4]:
                    best = (t, g, noise, view, got)
    return best


def _hidden_summary(best: tuple) -> tuple[pd.DataFrame, dict]:
    """:func:`moving_handle`'s trajectory and summary fields for a :func:`_hidden_motion` pair:
    the track seen at rest, its rows, the span from the closed view's last frame to the first
    frame it was seen at rest."""
    t, g, noise, view, (med, k) = best
    xyz = g[XYZ].to_numpy(float)
    closed = np.array([view["x"], view["y"], view["z"]])
    traj = g.drop(columns=[c for c in OWN if c in g]).reset_index(drop=True)
    why = (f"track {t}, seen at rest, lies a median {med:.3f} m from track "
           f"{view['track']}'s closed handle moved with the door leaf or drawer front over {k} "
           "frames: the person hid the handle while the door moved")  # fmt: skip
    return traj, {
        "track": int(t),
        "n_points": int(len(traj)),
        "displacement_m": float(np.linalg.norm(np.median(xyz, axis=0) - closed)),
        "noise_m": float(noise),
        "extent_m": float(np.linalg.norm(np.ptp(xyz, axis=0))),
        "span_start_ns": int(view["until_ns"]),
        "span_end_ns": int(g.stamp_ns.iloc[0]),
        "trimmed": 0,
        "covered": 0,
        "spikes": 0,
        "closed": {
            **view,
            "reason": f"track {view['track']}'s frames before track {t} was seen, "
            f"nothing at its place after ({why})",
        },
        "reason": why,
    }


Turned = Callable[[tuple[int, int], dict], Any]  # doorlog.manip.leaf.turned_leaf: a Turn or None


def _turned_mover(
    moving: list[Motion], views: dict, cfg: HumanDemoConfig, turned: Turned
) -> tuple[int, str | None]:
    """(index into ``moving``, reason) of the moving track whose closed view's door leaf
    turned farthest (``turned``): its rows did not follow the leaf (a hand's points, a track
    lost early), but the leaf carried its closed handle; (0, None) when no leaf turned."""
    best = None
    for i, r in enumerate(moving[: cfg.leaf_candidates]):
        if r.track not in views:
            continue
        span, closed, _ = views[r.track]
        turn = turned(span, closed)
        if turn is not None and (best is None or turn.angle > best[1].angle):
            best = (i, turn)
    if best is None:
        return 0, None
    i, turn = best
    return i, (f"track {moving[i].track} moved ({moving[i].displacement:.3f} m) and the door "
               f"leaf of its closed handle turned {math.degrees(turn.angle):.1f} deg over "
               f"{turn.frames} frames (its rows did not follow the leaf)")  # fmt: skip


def _unseen_motion(rows: list[Motion], obs: pd.DataFrame, cfg: HumanDemoConfig, turned: Turned):
    """(track, its noise, closed view, :class:`~doorlog.manip.leaf.Turn`) of a handle seen
    closed and never seen moving whose door leaf turned: a track that did not move, seen in
    ``closed_frames`` frames or more (until a hand touched it, :func:`_still_view`), nothing at
    its place (within ``STAYED_M`` in ``closed_frames`` frames) after its last frame, and a
    leaf turning from its last closed frame on (``turned``). The detector lost the handle once
    its door moved (a dark knob on the turning leaf) while the leaf stayed in view. The one
    whose leaf turned farthest; None without."""
    seen = uncovered(obs)
    best = None
    for r in rows:
        g = uncovered(r.rows).sort_values("stamp_ns", kind="stable")
        if r.moving or g.stamp_ns.nunique() < cfg.closed_frames:
            continue
        span, view, pos = _still_view(r.track, g, cfg.closed_frames)
        if _stayed(seen[seen.stamp_ns.to_numpy() > int(r.rows.stamp_ns.max())], pos, cfg):
            continue  # seen at its place again: it did not move
        turn = turned(span, view)
        if turn is not None and (best is None or turn.angle > best[3].angle):
            best = (r.track, r.noise, view, turn)
    return best


def _unseen_summary(best: tuple, columns: list[str]) -> tuple[pd.DataFrame, dict]:
    """:func:`moving_handle`'s (empty) trajectory and summary fields for an
    :func:`_unseen_motion` handle: its positions are the closed handle turned with the leaf
    (``unseen``: :func:`doorlog.manip.leaf.leaf_trajectory` makes them)."""
    t, noise, view, turn = best
    why = (f"track {t}, seen closed, was not seen again, and its door leaf turned "
           f"{math.degrees(turn.angle):.1f} deg over {turn.frames} frames: the handle was not "
           "seen moving (the detector lost it on the turning leaf)")  # fmt: skip
    return pd.DataFrame(columns=[c for c in columns if c not in OWN]), {
        "track": int(t),
        "n_points": 0,
        "displacement_m": float(2 * turn.radius * math.sin(turn.angle / 2)),
        "noise_m": float(noise),
        "extent_m": 0.0,
        "span_start_ns": int(view["until_ns"]),
        "span_end_ns": int(turn.end_ns),
        "trimmed": 0,
        "covered": 0,
        "spikes": 0,
        "closed": {**view, "reason": f"track {t}'s frames before a hand touched it ({why})"},
        "unseen": True,
        "reason": why,
    }


def _candidate(r: Motion) -> dict:
    """A row of :func:`_motions` as the summary's ``candidates`` give it."""
    return {"track": r.track, "frames": r.frames, "displacement_m": r.displacement,
            "noise_m": r.noise, "moving": r.moving, "flicker_hops": r.hops}  # fmt: skip


def _nothing_moved(rows: list, cfg: HumanDemoConfig) -> dict:
    """The summary's fields when no track moved: the status, with the track that came closest
    (the largest displacement over what it needed)."""
    k = max(
        rows,
        key=lambda r: (
            r.displacement / max(cfg.min_displacement_m, cfg.noise_factor * r.noise, 1e-9)
        ),
        default=None,
    )
    moved_m, noise_m = (k.displacement, k.noise) if k else (0.0, 0.0)
    flickers = [r for r in rows if r.hops >= FLICKER_HOPS]
    why = "".join(
        f"; track {r.track} got {r.displacement:.3f} m away but hopped between two spots "
        f"{r.hops} times (a flicker, not a motion)"
        for r in flickers[:2]
    )
    return {
        "status": f"no handle moved {cfg.min_displacement_m:g} m and {cfg.noise_factor:g} x "
        f"its noise in {cfg.min_track_frames} frames or more (closest: {moved_m:.3f} m, noise "
        f"{noise_m:.3f} m){why}",
        "moved": False,
        "n_points": 0,
        "displacement_m": float(moved_m),
        "noise_m": float(noise_m),
    }


def _chosen(
    chosen: Motion, views: dict, obs: pd.DataFrame, cfg: HumanDemoConfig
) -> tuple[pd.DataFrame, dict]:
    """:func:`moving_handle`'s trajectory and summary fields for the ``chosen`` moving track:
    its rows over its span (:func:`motion_span`), those a hand covers and the spikes
    (:func:`off_path`) left out, and its closed handle (from ``views`` when it has one)."""
    t, noise_m, g = chosen.track, chosen.noise, chosen.rows.sort_values("stamp_ns")
    s0, s1 = motion_span(g.stamp_ns.to_numpy(), g[["x", "y", "z"]].to_numpy(float), noise_m, cfg)
    inside = (g.stamp_ns >= s0) & (g.stamp_ns <= s1)
    covered = g.covered if "covered" in g else pd.Series(False, index=g.index)
    # the hand's points moved with the handle, but are not its trajectory
    traj = g[inside & ~covered].drop(columns=[c for c in OWN if c in g])
    limit = max(cfg.noise_factor * noise_m, cfg.spike_m) if cfg.spike_m > 0 else 0.0
    spikes = off_path(
        traj.stamp_ns.to_numpy(), traj[["x", "y", "z"]].to_numpy(float), cfg.median_frames, limit
    )
    traj = traj[~spikes].reset_index(drop=True)
    closed = views[t][1] if t in views else closed_handle(obs, g, (s0, s1), cfg)
    s0 = views[t][0][0] if t in views else s0  # from a borrowed closed view's start
    xyz = traj[["x", "y", "z"]].to_numpy()
    return traj, {
        "track": t,
        "n_points": int(len(traj)),
        "displacement_m": float(chosen.displacement),
        "noise_m": float(noise_m),
        "extent_m": float(np.linalg.norm(np.ptp(xyz, axis=0))) if len(traj) else 0.0,
        "span_start_ns": s0,
        "span_end_ns": s1,
        "trimmed": int((~inside).sum()),
        "covered": int((inside & covered).sum()),
        "spikes": int(spikes.sum()),
        "closed": closed,
    }


def moving_handle(
    obs: pd.DataFrame,
    cfg: HumanDemoConfig | None = None,
    follows: Follows | None = None,
    turned: Turned | None = None,
) -> tuple[pd.DataFrame, dict]:
    """The moving handle's observations (rows of ``obs`` with ``stamp_ns, x, y, z`` and
    optionally ``track``) in time order, over the span it moved (:func:`motion_span`).

    With ``follows`` (track rows, span, closed handle -> (median distance of the rows from
    where the door leaf puts the closed handle, frames), or None without a leaf; e.g.
    :func:`doorlog.manip.leaf.follows_leaf`), the moving track that follows its leaf best
    (:func:`_by_leaf`) is chosen, else the one that moved farthest. With ``turned`` (span,
    closed handle -> how far its leaf turned, :func:`doorlog.manip.leaf.turned_leaf`), when no
    track was seen moving with a leaf, a handle seen closed whose leaf turned
    (:func:`_unseen_motion`) is the moving handle: no rows (``unseen``), its positions come from
    the leaf.

    Returns (trajectory, summary): ``moved`` (a handle was seen moving: a human demonstration),
    ``n_tracks``, ``n_moving_tracks``, ``candidates`` (the tracks that moved farthest: id,
    frames, displacement and noise, moving or not, flicker hops), the chosen ``track`` with its
    ``displacement_m``, ``noise_m`` (:func:`track_motion`; when none moved: of the track that
    came closest), ``extent_m``, the fitted ``span_start_ns``/``span_end_ns`` and a ``reason``.
    """
    cfg = cfg or HumanDemoConfig()
    obs = obs[np.isfinite(obs[["x", "y", "z"]].to_numpy(float)).all(axis=1)]
    base = {
        "min_displacement_m": float(cfg.min_displacement_m),
        "noise_factor": float(cfg.noise_factor),
        "min_track_frames": int(cfg.min_track_frames),
    }
    if len(obs) < cfg.min_points:
        return obs.iloc[0:0], {
            "status": f"only {len(obs)} handle observations",
            "moved": False,
            "n_tracks": 0,
            "n_points": 0,
            **base,
        }
    obs = _tracks(obs, cfg)
    rows = _motions(obs, cfg)
    moving = [r for r in rows if r.moving]
    summary = {
        "status": "ok",
        "moved": True,
        "n_tracks": len(rows),
        "n_moving_tracks": len(moving),
        "candidates": [_candidate(r) for r in rows[:5]],
        **base,
    }
    views = _views(moving, rows, obs, cfg, follows) if follows and moving else {}
    pick, why, seen = _by_leaf(moving, views, cfg, follows) if views else (0, None, {})
    for c in summary["candidates"]:
        if c["track"] in seen:
            c["leaf_follow_m"], c["leaf_follow_frames"] = seen[c["track"]]
    # a track that moved with the leaf only as loosely as a hand pulls a handle (or none did):
    # a handle seen closed and at rest where the leaf took it, nearer, wins
    loose = why is None or seen[moving[pick].track][0] > HIDDEN_FOLLOW_M
    hidden = _hidden_motion(rows, obs, cfg, follows) if follows and loose else None
    if hidden is not None and (why is None or hidden[4][0] < seen[moving[pick].track][0]):
        traj, fields = _hidden_summary(hidden)
        return traj, {**summary, **fields}
    # no track moved with a leaf: one that moved from a closed view whose leaf turned, else a
    # handle seen closed, never seen moving, on a leaf that turned
    if turned and why is None:
        pick, why = _turned_mover(moving, views, cfg, turned)
        unseen = _unseen_motion(rows, obs, cfg, turned) if why is None else None
        if unseen is not None:
            traj, fields = _unseen_summary(unseen, list(obs.columns))
            return traj, {**summary, **fields}
    if not moving:
        summary.update(_nothing_moved(rows, cfg))
        return obs.iloc[0:0].drop(columns=[c for c in OWN if c in obs]), summary
    traj, fields = _chosen(moving[pick], views, obs, cfg)
    fields["reason"] = why or (
        f"track {fields['track']} moved farthest ({moving[pick].displacement:.3f} m over "
        f"{moving[pick].frames} frames) of the {len(moving)} track(s) seen moving"
    )
    return traj, {**summary, **fields}
