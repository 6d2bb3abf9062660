"""Human demonstrations from handle tracks (hand-made): the moving handle chosen by motion, its
fragments joined, its span trimmed, and the door model right on what is kept."""

from __future__ import annotations

import numpy as np
import pandas as pd

from doorlog.articulation.select import fit_all
from doorlog.manip.config import HumanDemoConfig
from doorlog.manip.human import MIN_RUN, clean_track, moving_handle

FRAME_NS = 100_000_000  # 10 Hz
HINGE = np.array([2.0, 0.6, 1.0])
RADIUS = 0.7


def arc(a0: float, a1: float, n: int, noise: float = 0.004, seed: int = 0) -> np.ndarray:
    """A door handle on a hinge at ``HINGE`` (vertical axis), from angle ``a0`` to ``a1``."""
    a = np.linspace(a0, a1, n)
    p = HINGE + RADIUS * np.column_stack([-np.sin(a), -np.cos(a), np.zeros(n)])
    return p + np.random.default_rng(seed).normal(0.0, noise, p.shape)


def rows(xyz: np.ndarray, track: int, first_frame: int = 0) -> pd.DataFrame:
    k = np.arange(len(xyz)) + first_frame
    return pd.DataFrame(
        {"stamp_ns": k * FRAME_NS, "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "track": track}
    )


def still(c, n: int, noise: float, seed: int) -> np.ndarray:
    return np.asarray(c, float) + np.random.default_rng(seed).normal(0.0, noise, (n, 3))


def _hinge_error(traj: pd.DataFrame) -> tuple[str, float, float]:
    sel = fit_all(traj[["x", "y", "z"]].to_numpy())
    if sel.best != "revolute":
        return sel.best, np.inf, np.inf
    m = sel.fits["revolute"].model
    axis = np.degrees(np.arccos(min(1.0, abs(float(m.axis @ [0.0, 0.0, 1.0])))))
    off = m.center - HINGE
    off -= (off @ m.axis) * m.axis  # distance between the two vertical axes
    return sel.best, float(axis), float(np.linalg.norm(off[:2]))


def test_a_still_handle_seen_longer_loses_to_the_moving_one():
    still_h = rows(still([2.1, -0.4, 0.9], 300, 0.015, 1), 0)  # seen all along, 1.5 cm jitter
    door = rows(np.r_[arc(0, 0, 20), arc(0, 1.0, 60, seed=2), arc(1.0, 1.0, 20, seed=3)], 1, 100)
    traj, summ = moving_handle(pd.concat([still_h, door]))
    assert summ["moved"] and summ["track"] == 1 and summ["n_moving_tracks"] == 1
    frames = {c["track"]: c["frames"] for c in summ["candidates"]}
    assert frames[0] > 2 * frames[1]
    # the approach and the release are trimmed to 1 s around the motion
    assert summ["trimmed"] > 0
    assert summ["span_start_ns"] >= (100 + 20 - 15) * FRAME_NS
    assert summ["span_end_ns"] <= (100 + 80 + 15) * FRAME_NS
    assert set(traj.stamp_ns) <= set(door.stamp_ns) and len(traj) >= 60
    model, axis_deg, hinge_m = _hinge_error(traj)
    assert model == "revolute" and axis_deg < 5.0 and hinge_m < 0.03


def test_a_person_hiding_the_handle_mid_motion():
    """The hand hides the handle for 1.5 s: two fragments (two track ids) are one handle; a
    hand that moves fast for a few frames is not the moving handle."""
    path = arc(0.0, 1.2, 90, seed=4)
    before, after = rows(path[:35], 1), rows(path[50:], 2, 50)
    hand = rows(np.array([2.0, 0.3, 1.1]) + np.linspace(0, 0.3, 8)[:, None] * [-1, 0, 0], 3, 40)
    still_h = rows(still([2.1, -0.4, 0.9], 90, 0.004, 5), 0)
    traj, summ = moving_handle(pd.concat([still_h, before, hand, after]))
    assert summ["moved"] and summ["track"] == 1
    assert set(traj.stamp_ns) == set(before.stamp_ns) | set(after.stamp_ns)
    model, axis_deg, hinge_m = _hinge_error(traj)
    assert model == "revolute" and axis_deg < 5.0 and hinge_m < 0.03
    # without linking one fragment is all there is
    one, _ = moving_handle(pd.concat([still_h, before, hand, after]), HumanDemoConfig(link_gap_s=0))
    assert set(one.stamp_ns) in (set(before.stamp_ns), set(after.stamp_ns))


def test_a_release_hook_at_the_end():
    """After the door stops the track follows the hand 15 cm away for 10 frames: the model
    fit trims it and the hinge is right."""
    path = arc(0.0, 1.0, 80, seed=6)
    hook = path[-1] + np.linspace(0.01, 0.15, 10)[:, None] * np.array([-0.6, -0.8, 0.0])
    traj, summ = moving_handle(rows(np.r_[path, hook], 1))
    assert summ["moved"] and len(traj) == 90  # the hook moves: it is in the span
    sel = fit_all(traj[["x", "y", "z"]].to_numpy())
    assert sel.trimmed[1] >= 5  # the articulation fit drops it as a release hook
    model, axis_deg, hinge_m = _hinge_error(traj)
    assert model == "revolute" and axis_deg < 5.0 and hinge_m < 0.03


def test_nothing_moved_and_a_track_that_ends_early():
    still_a = rows(still([2.1, -0.4, 0.9], 100, 0.004, 7), 0)
    _, summ = moving_handle(still_a)
    assert not summ["moved"] and summ["status"].startswith("no handle moved")
    short = rows(arc(0.0, 1.0, 8, seed=8), 1)  # a handle seen moving for 8 frames only
    _, summ = moving_handle(pd.concat([still_a, short]))
    assert not summ["moved"] and "10 frames or more" in summ["status"]


def test_a_jump_onto_the_hand_for_a_frame_is_dropped():
    """Two single frames of the opening jump 5 cm (onto the person's hand; within the 6 cm
    clustering distance, so the thesis' clustering keeps them): they leave the trajectory
    (``spikes``), every other row stays, and a jump is no spike with ``spike_m: 0`` or at the
    track's ends."""
    path = np.r_[arc(0.0, 0.0, 15), arc(0.0, 1.0, 70, seed=9)]
    jumped = path.copy()
    jumped[[40, 60]] += [0.0, 0.0, 0.05]
    traj, summ = moving_handle(rows(jumped, 1))
    kept, summ0 = moving_handle(rows(jumped, 1), HumanDemoConfig(spike_m=0.0))
    assert summ["spikes"] == 2 and summ0["spikes"] == 0
    assert set(kept.stamp_ns) - set(traj.stamp_ns) == {40 * FRAME_NS, 60 * FRAME_NS}
    end = path.copy()
    end[-1] += [0.0, 0.0, 0.05]
    _, summ = moving_handle(rows(end, 1))
    assert summ["spikes"] == 0


def test_rows_a_hand_covers_count_for_the_motion_not_the_trajectory():
    """The hand covers the handle for most of the opening: its rows (``covered``, 4 cm off
    the handle) show the door moving, so the track is the moving handle, while the trajectory
    keeps only the handle's own rows; a still handle's track stays still."""
    path = np.r_[arc(0.0, 0.0, 20), arc(0.0, 0.8, 60, seed=10)]
    door = rows(path, 1).assign(covered=False)
    held = np.arange(len(path)) % 6 != 0  # 5 in 6 rows of the opening are the hand's
    held[:20] = False
    door.loc[held, "covered"] = True
    door.loc[held, "x"] += 0.04
    still_h = rows(still([2.1, -0.4, 0.9], 80, 0.004, 11), 0).assign(covered=False)
    traj, summ = moving_handle(pd.concat([still_h, door]))
    assert summ["moved"] and summ["track"] == 1 and summ["covered"] > 0
    assert not set(traj.stamp_ns) & set(door.stamp_ns[held]) and "covered" not in traj
    d = np.linalg.norm(traj[["x", "y", "z"]].to_numpy() - path[traj.stamp_ns // FRAME_NS], axis=1)
    assert d.max() < 0.02  # only the handle's own rows
    # without the covered rows the opening is seen once in 6 frames, 5-6 cm apart: the track's
    # clustering (6 cm) keeps only its still start, and nothing moved
    _, summ = moving_handle(pd.concat([still_h, door[~door.covered]]))
    assert not summ["moved"]


def test_a_track_that_reappears_farther_on_after_a_gap_is_kept_whole():
    """The handle is out of view for 1.5 s while the door swings, and the same track (one id)
    picks it up 15 cm on: the thesis' clustering alone splits it at the gap and would keep
    only the bigger part; joined over the gap, both are the trajectory. A jump onto the hand
    for two frames, 8 cm off, is still dropped, and so is the far part of a sparse track (a
    false detection now and then) that jumps as far."""
    path = arc(0.0, 1.2, 100, seed=12)
    seen = np.r_[np.arange(45), np.arange(60, 100)]
    track = rows(path, 1).iloc[seen].reset_index(drop=True)
    step = np.linalg.norm(path[60] - path[44])
    assert 0.1 < step < 0.06 + 0.1 * 1.6  # beyond the clustering distance, within the link
    track.loc[[20, 21], "z"] += 0.08
    xyz, stamps = track[["x", "y", "z"]].to_numpy(), track.stamp_ns.to_numpy()
    keep = clean_track(xyz, 0.02, 0.06, stamps, 0.1, 3.0, MIN_RUN)
    assert keep.sum() == len(track) - 2 and not keep[[20, 21]].any()
    alone = clean_track(xyz, 0.02, 0.06)
    assert alone.sum() <= 45  # the thesis' step keeps one side of the gap
    traj, summ = moving_handle(track)
    assert summ["moved"] and len(traj) == len(track) - 2
    sparse = np.arange(0, len(xyz), 15)  # every 1.5 s
    keep = clean_track(xyz[sparse], 0.02, 0.06, stamps[sparse], 0.1, 3.0, MIN_RUN)
    assert keep.sum() < len(sparse)


def test_a_knob_flickering_onto_its_neighbour_is_no_moving_handle():
    """A knob seen alone (its centre) and, in some frames, grown together with the neighbouring
    knob (the pair's centre, 5 cm aside): the early frames mostly alone, the late ones mostly
    merged, so the smoothed path gets 5 cm from its start. It hops there and back from frame
    to frame: a flicker, not a motion; the door that opened is the moving handle."""
    rng = np.random.default_rng(11)
    alone, merged = np.array([2.45, 0.785, 0.733]), np.array([2.457, 0.735, 0.733])
    early = np.arange(30) % 6 == 3  # merged in one early frame of 6 ...
    late = np.arange(35) % 8 != 5  # ... and in 7 late ones of 8 (seen 8 s later)
    spots = np.r_[np.where(early[:, None], merged, alone), np.where(late[:, None], merged, alone)]
    spots = spots + rng.normal(0.0, 0.002, spots.shape)
    knob = pd.concat([rows(spots[:30], 5, 0), rows(spots[30:], 5, 110)])
    _, flick = moving_handle(knob)
    assert not flick["moved"] and flick["candidates"][0]["flicker_hops"] >= 2
    assert flick["status"].startswith("no handle moved") and "track 5 got" in flick["status"]
    assert flick["candidates"][0]["displacement_m"] > 0.05  # it did get that far: no stillness
    door = rows(np.r_[arc(0, 0, 20), arc(0, 1.0, 60, seed=12), arc(1.0, 1.0, 20, seed=13)], 1, 20)
    traj, summ = moving_handle(pd.concat([knob, door]))
    assert summ["moved"] and summ["track"] == 1 and summ["n_moving_tracks"] == 1
    model, axis_deg, hinge_m = _hinge_error(traj)
    assert model == "revolute" and axis_deg < 5.0 and hinge_m < 0.03
    # a door handle pulled 5 cm and more away is not a flicker, however noisy its start
    pulled = rows(np.r_[still(alone, 30, 0.004, 14), alone + np.linspace(0, 0.12, 40)[:, None]
                        * [0, -1, 0] + rng.normal(0, 0.004, (40, 3))], 6)  # fmt: skip
    _, summ = moving_handle(pulled)
    assert summ["moved"] and summ["candidates"][0]["flicker_hops"] == 0
