"""Human demonstrations on hand-made tracks: a second track of a neighbour's handle is not the
continuation of a handle lost under the hand (``link_fragments``), and the closed view of a bar
seen whole in some frames and in part in others is the whole bar's (``steady_position``)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from doorlog.manip.config import HumanDemoConfig
from doorlog.manip.human import grasp_positions, link_fragments, steady_position

FRAME_NS = 66_666_667  # 15 Hz
BAR = np.array([2.15, 0.877, 0.70])  # the handle the person opens
KNOB = np.array([2.138, 0.777, 0.708])  # its neighbour, 10 cm away, that never moves


def _tracks(rng: np.random.Generator, with_neighbour: bool = True):
    """(stamps, xyz, ids): the bar (id 3) to frame 90, its last 6 frames the hand's points
    drifting 5 cm towards the knob; the knob (id 0) all along; from frame 100 on every other
    knob detection under a second id (7), as a tracker that split the knob's detections leaves
    them. Without ``with_neighbour`` the knob's own track is left out."""
    parts = []

    def add(track: int, frames: np.ndarray, xyz: np.ndarray) -> None:
        xyz = xyz + rng.normal(0, 0.002, xyz.shape)
        parts.append((frames * FRAME_NS, xyz, np.full(len(frames), track)))

    bar = np.repeat(BAR[None], 90, 0)
    bar[-6:] += np.outer(np.linspace(0.2, 1.0, 6), KNOB - BAR) * 0.5
    add(3, np.arange(90), bar)
    k = np.arange(150)
    second = (k >= 100) & (k % 2 == 1)
    if with_neighbour:
        add(0, k[~second], np.repeat(KNOB[None], (~second).sum(), 0))
    add(7, k[second], np.repeat(KNOB[None], second.sum(), 0))
    stamps, xyz, ids = (np.concatenate(p) for p in zip(*parts, strict=True))
    return stamps.astype(np.int64), xyz, ids.astype(np.int64)


def test_a_second_track_of_a_neighbour_does_not_continue_a_handle_lost_under_the_hand():
    rng = np.random.default_rng(3)
    cfg = HumanDemoConfig()
    stamps, xyz, ids = _tracks(rng)
    out = link_fragments(stamps, xyz, ids, cfg)
    assert set(out[ids == 7]) == {7}, "the knob's second track is not the bar's continuation"
    assert set(out[ids == 3]) == {3} and set(out[ids == 0]) == {0}
    # the same fragment with nothing going on where it starts: it continues the bar (within the
    # link gate of where the bar's track ended), so the guard above is what kept them apart
    stamps, xyz, ids = _tracks(rng, with_neighbour=False)
    out = link_fragments(stamps, xyz, ids, cfg)
    assert set(out[ids == 7]) == {3}


def _bar_rows(rng: np.random.Generator, n: int = 40) -> pd.DataFrame:
    """A still vertical bar (centre 1.215 m up, 43 cm long) seen whole in every third frame and
    by a box around its lower part in the others (centroid 9 cm lower, length unknown)."""
    k = np.arange(n)
    part = k % 3 != 0
    z = np.where(part, 1.125, 1.215) + rng.normal(0, 0.003, n)
    return pd.DataFrame({
        "stamp_ns": k * FRAME_NS, "x": 1.035 + rng.normal(0, 0.002, n),
        "y": 1.455 + rng.normal(0, 0.002, n), "z": z, "height": 0.052,
        "length": np.where(part, np.nan, 0.43 + rng.normal(0, 0.003, n)), "elongated": True,
    })  # fmt: skip


def test_the_closed_view_of_a_bar_takes_the_views_of_the_whole_bar():
    rng = np.random.default_rng(5)
    rows = _bar_rows(rng)
    pos, used = steady_position(rows, 5, first=True)
    assert abs(pos[2] - 1.215) < 0.005 and len(used) == 5
    assert set(used) <= set(rows.stamp_ns[rows.length.notna()])
    pos, _ = steady_position(rows, None, first=True)  # all frames
    assert abs(pos[2] - 1.215) < 0.005
    # the views of part of it only when the whole was not seen in enough of the frames
    few = rows[rows.length.isna() | (rows.stamp_ns < 4 * FRAME_NS)]
    pos, used = steady_position(few, 5, first=True)
    assert len(used) == 5 and pos[2] < 1.2
    # no length (a table without the column), or a handle without ends in most views (a knob,
    # a lever seen short): every row counts, as before, and the views of part of the bar, most
    # of them, pull it 9 cm down
    pos, _ = steady_position(rows.drop(columns="length"), 5, first=True)
    assert abs(pos[2] - 1.125) < 0.01
    short = rows.assign(elongated=rows.length.notna() & (rows.stamp_ns > 20 * FRAME_NS))
    assert abs(steady_position(short, 5, first=True)[0][2] - 1.125) < 0.01


def test_a_handle_with_ends_is_elongated():
    g = pd.DataFrame({
        "stamp_ns": [0, 1, 2], "handle_x": 0.0, "handle_y": 0.0, "handle_z": 0.0,
        "handle_height_m": 0.05, "handle_length_m": [0.43, 0.07, np.nan],
        "occluded_ends": [0, -1, 1],
    })  # fmt: skip
    rows = grasp_positions(g)
    assert rows.elongated.tolist() == [True, False, True]
    assert rows.length[0] == 0.43 and np.isnan(rows.length[2])
    assert not grasp_positions(g.drop(columns="occluded_ends")).elongated.any()
