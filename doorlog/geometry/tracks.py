"""Handle tracks: the same physical handle across frames gets one ``handle_id``.

Frames are taken in time order; the handles of a frame are matched one-to-one to the existing
tracks (Hungarian assignment on the odom distance to each track's latest position, gated at
``tracks.gate``, to its constant-velocity prediction, so a handle that moves with its door
keeps its id, or to the median of its recent positions); unmatched handles start new tracks;
interleaved tracks that never share a frame and lie together are then stitched into one
(:func:`stitch`). A handle the robot's hand holds is hidden by it while the door moves: a track
last seen at the hand's grip point may match anywhere the grip point went since. Each track's
pose is a robust average: the median position, samples farther than ``outlier_mad`` robust
deviations dropped, the mean of the rest; the normal the renormalised mean of the kept samples'
normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


def pieces_of_one_bar(a, b) -> bool:
    """Two xyxy boxes in line along their long axis (their cross extents overlap by more than
    half of the narrower) with a gap along it shorter than the shorter of the two: one bar, split
    by a dropout or an occlusion, or seen by two boxes."""
    for lo, hi, clo, chi in ((1, 3, 0, 2), (0, 2, 1, 3)):  # vertical bars, then horizontal
        la, lb = a[hi] - a[lo], b[hi] - b[lo]  # lengths along the axis
        wa, wb = a[chi] - a[clo], b[chi] - b[clo]
        if la <= wa or lb <= wb:
            continue  # not both elongated along this axis
        cross = min(a[chi], b[chi]) - max(a[clo], b[clo])
        gap = max(a[lo], b[lo]) - min(a[hi], b[hi])
        if cross > 0.5 * min(wa, wb) and gap < min(la, lb):
            return True
    return False


def _covered(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection of two xyxy boxes over the smaller one's area."""
    iw = min(a[2], b[2]) - max(a[0], b[0])
    ih = min(a[3], b[3]) - max(a[1], b[1])
    if iw <= 0 or ih <= 0:
        return 0.0
    small = min((a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1]))
    return float(iw * ih / small) if small > 0 else 0.0


def duplicates(
    stamps: np.ndarray,
    positions: np.ndarray,
    rank: np.ndarray,
    valid: np.ndarray,
    radius: float,
    boxes: np.ndarray | None = None,
    gate: float = 0.1,
    compact: np.ndarray | None = None,
) -> np.ndarray:
    """Index of the row each ``valid`` row duplicates (-1: none): within one frame, a handle
    closer than ``radius`` to a better-ranked one (higher ``rank``) is the same physical handle
    seen by two boxes; so is one within ``2 gate`` whose image box (``boxes``, xyxy) lies
    mostly (over half of the smaller box) on the other's, or in line with it as another piece of
    one bar (:func:`pieces_of_one_bar`): boxes on parts of a long bar. Two rows both
    ``compact`` (seen whole, no hand by them, not elongated: two knobs side by side, whose
    boxes are a little wider than tall) are no pieces of one bar."""
    out = np.full(len(stamps), -1, dtype=np.int64)
    whole = np.zeros(len(stamps), bool) if compact is None else np.asarray(compact, bool)
    order = np.argsort(stamps, kind="stable")
    bounds = np.flatnonzero(np.diff(stamps[order])) + 1
    for group in np.split(order, bounds):
        rows = group[valid[group]]
        if len(rows) < 2:
            continue
        rows = rows[np.argsort(-rank[rows], kind="stable")]
        seen: list[int] = []  # rows of this frame so far, best first; a duplicate of a
        for r in rows:  # duplicate repeats the same kept row
            near = [
                k
                for k in seen
                if (d := float(np.linalg.norm(positions[r] - positions[k]))) < radius
                or (
                    boxes is not None
                    and d < 2 * gate
                    and (
                        _covered(boxes[r], boxes[k]) > 0.5
                        or (not (whole[r] and whole[k]) and pieces_of_one_bar(boxes[r], boxes[k]))
                    )
                )
            ]
            if near:
                out[r] = near[0] if out[near[0]] < 0 else out[near[0]]
            seen.append(int(r))
    return out


@dataclass(frozen=True)
class HiddenEnds:
    """Per row, what a hand hides of the handle (:func:`doorlog.geometry.fallbacks.grown_handle`)."""

    axis: np.ndarray  # (N, 3) unit long axis, towards the hidden end when one is
    length: np.ndarray  # (N,) visible extent along it, m (NaN: unknown)
    hidden: np.ndarray  # (N,) ends hidden: 0, 1 or 2 (-1: not elongated, no ends)
    min_free: int = 3  # rows with both ends free a track needs before it completes others
    height: np.ndarray | None = None  # (N,) the handle's height in front of its door plane, m
    max_above: float = 0.03  # m, a row this much higher than its track's handle is a hand on it
    touched: np.ndarray | None = None  # (N,) something nearer than the handle lies close to it


def associate(
    stamps: np.ndarray,
    positions: np.ndarray,
    valid: np.ndarray,
    gate: float,
    carrier: tuple[np.ndarray, np.ndarray] | None = None,
    max_dt_ns: int = 1_000_000_000,
    recent: int = 7,
) -> np.ndarray:
    """Track ids of handle positions: :func:`associate_completing` without hidden ends."""
    return associate_completing(stamps, positions, valid, gate, carrier, max_dt_ns, recent)[0]


def _median(values: list[float], need: int) -> float:
    return float(np.median(values)) if len(values) >= need else np.nan


def _completed(
    p: np.ndarray,
    rows: np.ndarray,
    ends: HiddenEnds | None,
    lengths: list[float],
    last: list[np.ndarray],
) -> np.ndarray:
    """(R, T, 3): each row's position as it would be in each track: a row with one end hidden
    moved by half its missing length (the track's length less its visible one) towards that
    end; a row with no end seen hidden but under ``SHORT`` of the track's length and a hand by
    it (``touched``: the hand just arriving) towards whichever end brings it nearer the
    track's last position."""
    out = np.repeat(p[rows][:, None, :], len(lengths), axis=1)
    if ends is None or not len(lengths) or not np.isfinite(lengths).any():
        return out
    full = np.asarray(lengths)[None, :]
    vis = ends.length[rows][:, None]
    with np.errstate(invalid="ignore"):
        miss = np.where(np.isfinite(full) & np.isfinite(vis), np.clip(full - vis, 0.0, None), 0.0)
        hid = ends.hidden[rows][:, None]
        by_hand = ends.touched[rows][:, None] if ends.touched is not None else False
        short = (hid == 0) & (vis < SHORT * full) & by_hand
    step = (miss / 2)[..., None] * ends.axis[rows][:, None, :]
    fwd = np.where((hid == 1)[..., None], out + step, out)
    if short.any():
        at = np.asarray(last)[None]
        back = out - step
        nearer = np.linalg.norm(out + step - at, axis=2) <= np.linalg.norm(back - at, axis=2)
        pick = np.where(nearer[..., None], out + step, back)
        fwd = np.where(short[..., None], pick, fwd)
    return fwd


SHORT = 0.75  # a row this much shorter than its track's handle is a partial view of it
MIN_SEEN = 0.4  # ... and one under this part of it, no end seen hidden, too little of it
MERGED = 1.5  # a row this much longer than its track's handle, a hand by it, is one blob with it


class _Shape:
    """What a track's rows with free ends say about its handle (last 25 of them)."""

    def __init__(self) -> None:
        self.lengths: list[float] = []
        self.heights: list[float] = []
        self.elongated: list[bool] = []

    def length(self, need: int) -> float:
        return _median(self.lengths, need)

    def height(self, need: int) -> float:
        return _median(self.heights, need)

    def is_bar(self, need: int) -> bool:
        return len(self.elongated) >= need and float(np.mean(self.elongated)) > 0.5

    def add(self, ends: HiddenEnds, r: int, need: int) -> None:
        """Row ``r`` (seen with no end hidden) unless it is a partial view of the handle."""
        if ends.hidden[r] > 0 or not np.isfinite(ends.length[r]):
            return
        if ends.length[r] < SHORT * self.length(need):
            return
        self.lengths = [*self.lengths, float(ends.length[r])][-25:]
        self.elongated = [*self.elongated, bool(ends.hidden[r] == 0)][-25:]
        if ends.height is not None and np.isfinite(ends.height[r]):
            self.heights = [*self.heights, float(ends.height[r])][-25:]


def _hidden_by_hand(ends: HiddenEnds, r: int, shape: _Shape) -> bool:
    """Whether row ``r`` matched to a track with handle ``shape`` is a hand over that handle:
    higher off the door by ``ends.max_above``, both ends hidden, or, with something nearer
    close by (``ends.touched``): under ``MIN_SEEN`` of it seen with no end seen hidden (a
    fragment beside the hand), over ``MERGED`` times as long (a hand holding a knob, one blob
    with it), or a bar no longer seen as one (the hand widens it)."""
    need = ends.min_free
    h = ends.height[r] if ends.height is not None else np.nan
    if h > shape.height(need) + ends.max_above or ends.hidden[r] == 2:
        return True
    if ends.touched is None or not ends.touched[r]:  # no hand by it: a partial view, kept
        return False
    seen = ends.length[r] / shape.length(need)
    if ends.hidden[r] != 1 and seen < MIN_SEEN or seen > MERGED:
        return True
    return bool(ends.hidden[r] == -1 and shape.is_bar(need))


def _costs(
    cand: np.ndarray,
    hist: list[list[np.ndarray]],
    vel: list[np.ndarray],
    last_t: list[int],
    now: int,
    carrier: tuple[np.ndarray, np.ndarray],
    gate: float,
) -> np.ndarray:
    """(R, T) distance of each row (as it would be in each track, ``cand``) to each track: to
    its last position, its constant-velocity prediction (a door swinging open), the median of
    its recent positions, or the hand's grip point since the hand came to it."""
    last = [h[-1] for h in hist]
    cost = np.linalg.norm(cand - np.array(last)[None], axis=2)
    ahead = np.array([p + v * (now - t) for p, v, t in zip(last, vel, last_t, strict=True)])
    cost = np.minimum(cost, np.linalg.norm(cand - ahead[None], axis=2))
    mid = np.array([np.median(h, axis=0) for h in hist])
    cost = np.minimum(cost, np.linalg.norm(cand - mid[None], axis=2))
    cs, cp = carrier
    for t in range(len(last)):
        span = cp[np.searchsorted(cs, last_t[t]) : np.searchsorted(cs, now, side="right")]
        reach = np.flatnonzero(np.linalg.norm(span - last[t], axis=1) <= gate)
        if len(reach):  # the hand came to the handle: it may have carried it since
            d = np.linalg.norm(cand[:, t][:, None, :] - span[reach[0] :][None], axis=2)
            cost[:, t] = np.minimum(cost[:, t], d.min(axis=1))
    return cost


def associate_completing(
    stamps: np.ndarray,
    positions: np.ndarray,
    valid: np.ndarray,
    gate: float,
    carrier: tuple[np.ndarray, np.ndarray] | None = None,
    max_dt_ns: int = 1_000_000_000,
    recent: int = 7,
    ends: HiddenEnds | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Track ids (0, 1, ...; -1 where not ``valid``) of handle positions ``(N, 3)`` in odom,
    the positions completed where a hand hides one end of a handle, and which rows a hand
    covers (``ends``; all False without).

    A handle matches a track within ``gate`` of its last position, of its constant-velocity
    prediction (velocity from its last two positions, when at most ``max_dt_ns`` apart), or of
    the median of its last ``recent`` positions (a bar seen in part: its centroid jumps along
    the bar from frame to frame, the median stays near the middle).

    ``carrier`` (stamps ``(M,)`` sorted, points ``(M, 3)``): where the robot's hand would hold a
    handle (its grip point) at each frame. Once the grip point came within ``gate`` of a track's
    last position, the hand may have carried that handle: a later handle also matches the track
    when within ``gate`` of the grip point at any frame since (the door's handle, hidden by the
    hand while it opens the door, keeps its track).

    ``ends``: a track's length is the median visible length of its rows with both ends free
    (once it has ``ends.min_free`` of them); a row with one end hidden is compared, and kept,
    as completed to the length of the track it is compared with (:func:`_completed`): the
    centroid of the part of a bar below a hand lies half the hidden part away from the bar's,
    and would start a track of its own. A row matched to a track whose handle (the median
    height of its free rows in front of the door) it lies ``ends.max_above`` higher than is a
    hand covering the handle: it keeps the track's id but is flagged and does not move the
    track."""
    n = len(stamps)
    ids = np.full(n, -1, dtype=np.int64)
    done = np.asarray(positions, float).copy()
    covered = np.zeros(n, bool)
    shapes: list[_Shape] = []  # per track: its handle, from its rows with free ends
    last_t: list[int] = []
    vel: list[np.ndarray] = []  # m/ns, from a track's last two positions (0 if far apart in time)
    hist: list[list[np.ndarray]] = []  # a track's last ``recent`` positions
    order = np.argsort(stamps, kind="stable")
    s_sorted = stamps[order]
    bounds = np.flatnonzero(np.diff(s_sorted)) + 1
    cs, cp = carrier if carrier is not None else (np.zeros(0, np.int64), np.zeros((0, 3)))

    for group in np.split(order, bounds):
        rows = group[valid[group]]
        if not len(rows):
            continue
        now = int(stamps[group[0]])
        matched: dict[int, int] = {}
        need = ends.min_free if ends is not None else 0
        lengths = [sh.length(need) if ends is not None else np.nan for sh in shapes]
        last = [h[-1] for h in hist]
        cand = _completed(done, rows, ends, lengths, last)  # (R, T, 3)
        if hist:
            cost = _costs(cand, hist, vel, last_t, now, (cs, cp), gate)
            if ends is not None:  # a hand over a track's handle is no handle: out of the match
                best = cost.argmin(axis=1)
                hide = np.array(
                    [
                        cost[k, t] <= gate and _hidden_by_hand(ends, r, shapes[t])
                        for k, (r, t) in enumerate(zip(rows, best, strict=True))
                    ],
                    bool,
                )
                ids[rows[hide]], covered[rows[hide]] = best[hide], True
                rows, cand, cost = rows[~hide], cand[~hide], cost[~hide]
            big = np.where(cost <= gate, cost, 1e6)
            ri, ci = linear_sum_assignment(big)
            matched = {int(r): int(c) for r, c in zip(ri, ci, strict=True) if big[r, c] < 1e6}
        for k, r in enumerate(rows):
            t = matched.get(k)
            if t is None:
                t = len(hist)
                hist.append([])
                shapes.append(_Shape())
                last_t.append(now)
                vel.append(np.zeros(3))
            else:
                done[r] = cand[k, t]
                if 0 < now - last_t[t] <= max_dt_ns:
                    vel[t] = (done[r] - hist[t][-1]) / (now - last_t[t])
                else:
                    vel[t] = np.zeros(3)
            ids[r] = t
            last_t[t] = now
            hist[t] = [*hist[t], done[r]][-recent:]
            if ends is not None:
                shapes[t].add(ends, r, need)
    return ids, done, covered


def stitch(stamps: np.ndarray, positions: np.ndarray, ids: np.ndarray, radius: float) -> np.ndarray:
    """Track ids with interleaved tracks of one handle merged (ids renumbered by first frame).

    A bar seen in part now and then gives a centroid far along it, which may start a second
    track; the two then take turns. A later track B joins an earlier track A when B starts
    before A's last frame, the two never share a frame (two handles seen together are two), and
    the median of B's positions lies within ``radius`` of the median of A's positions over B's
    time span (so a handle moving with its door compares like with like)."""
    out = ids.copy()
    tracks = sorted(set(ids[ids >= 0].tolist()), key=lambda t: stamps[ids == t].min())
    rows = {t: np.flatnonzero(out == t) for t in tracks}
    for j, b in enumerate(tracks):
        rb = rows[b]
        b0, b1 = stamps[rb].min(), stamps[rb].max()
        for a in tracks[:j]:
            ra = rows[a]
            if not len(ra) or stamps[ra].max() <= b0:
                continue
            if np.intersect1d(stamps[ra], stamps[rb]).size:
                continue
            win = ra[(stamps[ra] >= b0) & (stamps[ra] <= b1)]
            if not len(win):
                continue
            d = np.linalg.norm(np.median(positions[win], axis=0) - np.median(positions[rb], axis=0))
            if d < radius:
                rows[a] = np.sort(np.r_[ra, rb])
                rows[b] = rb[:0]
                break
    for t in tracks:
        out[rows[t]] = t
    live = sorted((t for t in tracks if len(rows[t])), key=lambda t: stamps[rows[t]].min())
    renum = {t: i for i, t in enumerate(live)}
    return np.array([renum.get(int(t), -1) for t in out], dtype=np.int64)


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
