"""Handle tracks: one per physical handle, through a door's motion hidden by the robot's hand."""

from __future__ import annotations

import numpy as np

from doorlog.geometry.tracks import associate, duplicates

GATE = 0.1


def _opening(n_seen: int = 5, n_hidden: int = 12):
    """A handle seen closed, hidden while the hand carries it 60 cm along an arc, seen open; and a
    second handle 30 cm beside it, seen throughout. Returns stamps, positions, the grip points."""
    closed, radius = np.array([2.0, 0.0, 0.8]), 0.6
    hinge = closed + [0.0, radius, 0.0]

    def on_arc(a: float) -> np.ndarray:
        return hinge + radius * np.array([-np.sin(a), -np.cos(a), 0.0])

    angles = np.r_[np.zeros(n_seen), np.linspace(0.0, 1.0, n_hidden), np.ones(n_seen)]
    other = np.array([2.0, -0.3, 0.8])
    stamps, pos, grip_t, grip = [], [], [], []
    for k, a in enumerate(angles):
        hidden = n_seen <= k < n_seen + n_hidden
        if not hidden:
            stamps.append(k)
            pos.append(on_arc(a))
        stamps.append(k)
        pos.append(other)
        grip_t.append(k)  # the hand: far until it reaches the handle, then on it
        grip.append(on_arc(a) if k >= n_seen - 1 else closed + [-0.5, 0.0, 0.0])
    return np.array(stamps), np.array(pos), (np.array(grip_t), np.array(grip))


def test_a_carried_handle_keeps_its_track():
    stamps, pos, carrier = _opening()
    valid = np.ones(len(stamps), bool)
    ids = associate(stamps, pos, valid, GATE, carrier)
    moving = np.linalg.norm(pos - [2.0, -0.3, 0.8], axis=1) > 1e-9
    assert len(set(ids[moving])) == 1 and len(set(ids[~moving])) == 1
    assert set(ids[moving]) != set(ids[~moving])
    # without the hand the opened handle is a new track
    ids = associate(stamps, pos, valid, GATE)
    assert len(set(ids[moving])) == 2


def test_the_hand_passing_far_from_a_handle_does_not_carry_it():
    stamps, pos, (gt, gp) = _opening()
    far = (gt, gp + [0.0, 0.0, 0.5])  # the hand never comes within the gate
    ids = associate(stamps, pos, np.ones(len(stamps), bool), GATE, far)
    moving = np.linalg.norm(pos - [2.0, -0.3, 0.8], axis=1) > 1e-9
    assert len(set(ids[moving])) == 2


def test_invalid_rows_get_no_track():
    stamps, pos, carrier = _opening()
    valid = np.arange(len(stamps)) % 3 != 0
    ids = associate(stamps, pos, valid, GATE, carrier)
    assert (ids[~valid] == -1).all() and (ids[valid] >= 0).all()


def _bar_seen_in_part(n: int = 60, seed: int = 0):
    """A 30 cm horizontal bar whose visible part changes from frame to frame: its centroid
    jumps up to 9 cm along the bar (y); a second bar 25 cm below, seen in every frame."""
    rng = np.random.default_rng(seed)
    a, b = np.array([2.3, 0.12, 0.47]), np.array([2.3, 0.12, 0.22])
    stamps = np.repeat(np.arange(n) * 66_000_000, 2)
    jump = rng.uniform(-0.09, 0.09, size=n)
    pos = np.empty((2 * n, 3))
    pos[0::2] = a + np.c_[np.zeros(n), jump, np.zeros(n)]
    pos[1::2] = b + rng.normal(0.0, 0.003, size=(n, 3))
    return stamps, pos


def test_a_bar_seen_in_part_is_one_track():
    from doorlog.geometry.tracks import stitch

    stamps, pos = _bar_seen_in_part()
    valid = np.ones(len(stamps), bool)
    one_sample = associate(stamps, pos, valid, GATE, recent=1)
    assert len(set(one_sample[0::2])) > 1  # the last sample alone: the jumps start new tracks
    ids = stitch(stamps, pos, associate(stamps, pos, valid, GATE), GATE)
    assert len(set(ids[0::2])) == 1 and len(set(ids[1::2])) == 1
    assert set(ids[0::2]) != set(ids[1::2])  # the two bars, seen together, stay two
    assert sorted(set(ids)) == [0, 1]


def test_stitch_merges_interleaved_tracks_only():
    from doorlog.geometry.tracks import stitch

    stamps = np.arange(20)
    pos = np.tile([2.0, 0.0, 0.8], (20, 1))
    pos[1::2, 1] += 0.06  # two ids taking turns, 6 cm apart, never in one frame
    ids = np.arange(20) % 2
    assert set(stitch(stamps, pos, ids, GATE)) == {0}
    assert set(stitch(stamps, pos, ids, 0.05)) == {0, 1}  # farther than the radius
    seq = (np.arange(20) >= 10).astype(np.int64)  # one after the other: association's job
    assert set(stitch(stamps, pos, seq, GATE)) == {0, 1}
    both = np.r_[stamps, stamps], np.r_[pos, pos + [0, 0.05, 0]], np.r_[ids * 0, ids * 0 + 1]
    assert set(stitch(*both, GATE)) == {0, 1}  # seen in the same frames: two handles
    ids[3] = -1
    assert stitch(stamps, pos, ids, GATE)[3] == -1


def _tracked(n_log: int, frames: dict[int, int]):
    """A grasps table: track t seen in the first ``frames[t]`` of ``n_log`` frames."""
    import pandas as pd

    rows = [{"stamp_ns": s, "handle_id": -1, "status": "other", "detail": ""} for s in range(n_log)]
    rows += [
        {"stamp_ns": s, "handle_id": t, "status": "ok", "detail": ""}
        for t, n in frames.items()
        for s in range(n)
    ]
    return pd.DataFrame(rows)


def test_a_track_that_never_grew_to_a_whole_handle_needs_more_frames():
    from doorlog.geometry.config import GraspConfig
    from doorlog.geometry.stage import _unconfirmed

    g = _tracked(30, {0: 4, 1: 4, 2: 12})
    grown = (g.handle_id == 0).to_numpy()  # track 0's rows grew; 1 and 2 never did
    _unconfirmed(g, grown, GraspConfig())
    assert sorted(g.loc[g.status == "ok", "handle_id"].unique()) == [0, 1]  # 0 and 2, renumbered
    assert set(g.loc[g.status == "unconfirmed track", "detail"]) == {"4 frame(s) < 9, none grown"}
    short = _tracked(6, {0: 3, 1: 3})  # a 6-frame log: at most half of it is asked for
    _unconfirmed(short, np.zeros(len(short), bool), GraspConfig())
    assert (short.status[short.stamp_ns.index >= 6] == "ok").all()


def test_two_knobs_side_by_side_are_no_pieces_of_one_bar():
    # two knobs 10 cm apart whose loose boxes (a little wider than tall) touch in line
    stamps = np.array([1, 1])
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])
    rank = np.array([0.65, 0.6])
    boxes = np.array([[331.0, 233.0, 353.0, 246.0], [316.0, 233.0, 336.0, 246.0]])
    valid = np.ones(2, bool)
    assert duplicates(stamps, pos, rank, valid, 0.04, boxes).tolist() == [-1, 0]
    both = np.array([True, True])
    assert duplicates(stamps, pos, rank, valid, 0.04, boxes, compact=both).tolist() == [-1, -1]
    # one of them elongated (a piece of a bar), or a hand by it: pieces of one bar as before
    one = np.array([True, False])
    assert duplicates(stamps, pos, rank, valid, 0.04, boxes, compact=one).tolist() == [-1, 0]
