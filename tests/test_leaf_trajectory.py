"""A demonstration's trajectory from its door leaf (``doorlog.manip.leaf.leaf_trajectory``) on a
hand-made session: a hand over the handle pulls the perceived handle 8 cm up while the door
opens, a neighbour handle sits 12 cm away, a far track moves further than the handle, and the
leaf turns about an axis 2 cm behind its face. Everything is checked against the session's own
geometry."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from doorlog.geometry.grasp import rot_z
from doorlog.manip.config import HumanDemoConfig
from doorlog.manip.human import closed_handle, moving_handle, steady_position
from doorlog.manip.leaf import (
    LeafFit,
    chord_hinge,
    depth_hinge,
    follows_leaf,
    leaf_trajectory,
    turned_leaf,
)
from doorlog.schemas import TRAJECTORY

FRAME_NS = 100_000_000  # 10 Hz
AXIS = np.array([2.02, 0.9, 1.0])  # the hinge: 2 cm behind the front (x = 2), at y = 0.9
N0 = np.array([1.0, 0.0, 0.0])  # the front's inward normal
H0 = np.array([1.95, 0.5, 1.0])  # the closed handle, 5 cm in front of the front
FACE = np.array([2.0, 0.65, 1.0])  # a point of the front the camera sees
NEIGHBOUR = np.array([1.95, 0.38, 1.0])  # a still handle 12 cm from the moving one
OPEN = math.radians(70)
N_FRAMES = 200


def angle_at(k: np.ndarray | int) -> np.ndarray:
    """The pulled door's opening (rad, turning about -z): closed to frame 50, 70 deg by 120."""
    u = np.clip((np.asarray(k, float) - 50) / 70, 0.0, 1.0)
    return OPEN * (3 * u**2 - 2 * u**3)


def turned(p: np.ndarray, k) -> np.ndarray:
    """Point ``p`` of the closed leaf at frame(s) ``k``."""
    a = np.atleast_1d(angle_at(k))
    return np.stack([AXIS + rot_z(-q) @ (np.asarray(p) - AXIS) for q in a])


def features(rng: np.random.Generator) -> pd.DataFrame:
    """The leaf's front, a wall facing +y and the closed neighbour door in every frame."""
    rows = []
    for k in range(N_FRAMES):
        r = rot_z(-float(angle_at(k)))
        planes = [
            (r @ N0, AXIS + r @ (FACE - AXIS)),
            (np.array([0.0, 1.0, 0.0]), np.array([1.4, 2.0, 1.1])),
            (N0, np.array([2.0, 0.1, 0.9])),
        ]
        for n, c in planes:
            n = rot_z(math.radians(rng.normal(0, 0.5))) @ n
            c = c + rng.normal(0, 0.005, 3)
            rows.append({"stamp_ns": k * FRAME_NS, "class": "door", "status": "ok",
                         **dict(zip(["normal_odom_x", "normal_odom_y", "normal_odom_z"], n, strict=True)),
                         **dict(zip(["centroid_odom_x", "centroid_odom_y", "centroid_odom_z"], c, strict=True))})  # fmt: skip
    return pd.DataFrame(rows)


def observations(rng: np.random.Generator, far: bool = False) -> pd.DataFrame:
    """Handle tracks as the grasp stage leaves them: the closed handle (track 0) to frame 55;
    from frame 30 the hand's points, 8 cm up, in a track of their own (track 1) that turns with
    the door to frame 140; the handle seen again at rest (track 2) once the person left; the
    neighbour (track 3) all along; with ``far`` a false track 1 m away that moves 0.8 m
    (track 4)."""
    parts = []

    def add(track: int, frames: np.ndarray, xyz: np.ndarray, height: float) -> None:
        xyz = xyz + rng.normal(0, 0.003, xyz.shape)
        parts.append(pd.DataFrame({"stamp_ns": frames * FRAME_NS, "x": xyz[:, 0],
                                   "y": xyz[:, 1], "z": xyz[:, 2], "track": track,
                                   "covered": False, "height": height}))  # fmt: skip

    k0, k1, k2 = np.arange(0, 55), np.arange(30, 140), np.arange(150, N_FRAMES)
    add(0, k0, turned(H0, k0), 0.05)
    add(1, k1, turned(H0, k1) + [0.0, 0.0, 0.08], 0.09)
    add(2, k2, turned(H0, k2), 0.05)
    k = np.arange(N_FRAMES)
    add(3, k, np.repeat(NEIGHBOUR[None], N_FRAMES, 0), 0.05)
    if far:
        kf = np.arange(60, 90)
        add(4, kf, np.array([3.0, -0.5, 1.2]) + np.outer((kf - 60) / 30, [0.0, 0.8, 0.0]), 0.05)
    return pd.concat(parts, ignore_index=True)


def grasps(obs: pd.DataFrame) -> pd.DataFrame:
    """``grasps.parquet``'s columns the leaf reads, from the observations (ok rows): the
    inward normal of the leaf the handle is on (turned for tracks 0-2)."""
    k = (obs.stamp_ns // FRAME_NS).to_numpy()
    on_leaf = obs.track.le(2).to_numpy()
    normal = np.stack(
        [rot_z(-float(angle_at(i)) if m else 0.0) @ N0 for i, m in zip(k, on_leaf, strict=True)]
    )
    return pd.DataFrame({
        "stamp_ns": obs.stamp_ns, "status": "ok", "handle_x": obs.x, "handle_y": obs.y,
        "handle_z": obs.z, "handle_height_m": obs.height,
        "normal_x": normal[:, 0], "normal_y": normal[:, 1], "normal_z": normal[:, 2],
    })  # fmt: skip


def truth_at(stamps: np.ndarray) -> np.ndarray:
    return turned(H0, np.asarray(stamps) // FRAME_NS)


def test_the_trajectory_follows_the_leaf_not_the_hand():
    rng = np.random.default_rng(0)
    obs, feats = observations(rng), features(rng)
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    assert summary["track"] == 1  # the hand's points moved with the handle
    # the closed handle: track 0's first frames, not the hand's start nor the neighbour
    closed = summary["closed"]
    assert closed["track"] == 0
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    # the perceived track is 8 cm off; the leaf's trajectory is not
    seen = traj[["x", "y", "z"]].to_numpy()
    assert np.median(np.linalg.norm(seen - truth_at(traj.stamp_ns), axis=1)) > 0.07
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["hinge_from"] == "the closed and the opened handle"
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01 and len(out) > 100
    assert np.linalg.norm(np.asarray(leaf["hinge"])[:2] - AXIS[:2]) < 0.01
    assert leaf["axis"] == [0.0, 0.0, -1.0] and abs(leaf["max_angle_deg"] - 70) < 2
    # the perceived positions are kept where the handle was seen, null where only the leaf was
    hand = out.stamp_ns.between(31 * FRAME_NS, 139 * FRAME_NS) & (out.index > 0)
    assert out.observed_z[hand].notna().all() and out.observed_z[hand].gt(1.07).all()
    assert out.observed_z[~out.stamp_ns.isin(obs.stamp_ns[obs.track <= 2])].isna().all()
    # the handle frame turns with the leaf: its z (into the door) is the turned normal
    q = out[["handle_qx", "handle_qy", "handle_qz", "handle_qw"]].to_numpy()
    from scipy.spatial.transform import Rotation

    z = Rotation.from_quat(q).as_matrix()[:, :, 2]
    want = np.stack([rot_z(-a) @ N0 for a in angle_at(out.stamp_ns // FRAME_NS)])
    assert np.degrees(np.arccos(np.clip(np.sum(z * want, axis=1), -1, 1))).max() < 2.5


def test_the_planes_alone_put_a_thick_leafs_hinge_beside_its_axis():
    """Without the handle seen at rest the hinge is the planes': on the front's line, so 1-2 cm
    off an axis 2 cm behind it (what the opened handle corrects above)."""
    rng = np.random.default_rng(1)
    obs, feats = observations(rng), features(rng)
    obs = obs[obs.track != 2]  # never seen at rest
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["hinge_from"].startswith("leaf planes")
    off = np.linalg.norm(np.asarray(leaf["hinge"])[:2] - AXIS[:2])
    assert 0.005 < off < 0.04
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.04


def test_the_handle_seen_turning_gives_the_axis_behind_the_front():
    """Not seen at rest but seen uncovered while the leaf turned (35-62 deg): the axis 2 cm
    behind the front comes from the planes and the turning handle, not the front's line."""
    rng = np.random.default_rng(2)
    obs, feats = observations(rng), features(rng)
    k = np.arange(85, 106)
    xyz = turned(H0, k) + rng.normal(0, 0.003, (len(k), 3))
    seen = pd.DataFrame({"stamp_ns": k * FRAME_NS, "x": xyz[:, 0], "y": xyz[:, 1],
                         "z": xyz[:, 2], "track": 2, "covered": False, "height": 0.05})  # fmt: skip
    obs = pd.concat([obs[obs.track != 2], seen], ignore_index=True)
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["hinge_from"].startswith("leaf planes, the axis 0.0")
    assert np.linalg.norm(np.asarray(leaf["hinge"])[:2] - AXIS[:2]) < 0.005
    assert abs(leaf["radius_m"] - np.linalg.norm((H0 - AXIS)[:2])) < 0.005
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.006


def test_depth_hinge_drops_the_planes_off_the_axis():
    """``depth_hinge`` on a hand-made fit: 60 leaf planes 2 cm in front of the axis and 10
    outliers (7 cm in front, turned 8 deg further: a leaf seen side-on near 90 deg) over
    0-70 deg, the handle seen turning from 30 deg. The axis and its depth come out, the
    outliers flagged."""
    rng = np.random.default_rng(6)
    k = np.arange(50, 120)
    th = angle_at(k)
    off = np.arange(len(k)) % 7 == 3  # every 7th frame is an outlier
    n = np.stack([rot_z(-(a + math.radians(8) * o)) @ N0 for a, o in zip(th, off, strict=True)])
    c = AXIS - np.where(off, 0.07, 0.02)[:, None] * n + 0.3 * np.cross([0.0, 0.0, 1.0], n)
    planes = np.vstack([np.r_[N0[:2], FACE[:2]], np.column_stack([n[:, :2], c[:, :2]])])
    fit = LeafFit("ok", AXIS + [-0.02, 0.015, 0.0], np.array([0.0, 0.0, -1.0]), 0.4,
                  k * FRAME_NS, th, 0.01, planes)  # fmt: skip
    seen = th >= math.radians(30)
    xyz = turned(H0, k[seen]) + rng.normal(0, 0.003, (int(seen.sum()), 3))
    g = pd.DataFrame({"stamp_ns": k[seen] * FRAME_NS, "status": "ok", "handle_x": xyz[:, 0],
                      "handle_y": xyz[:, 1], "handle_z": xyz[:, 2]})  # fmt: skip
    hinge, depth, keep = depth_hinge(fit, g, H0, 5)
    assert np.linalg.norm(hinge - AXIS[:2]) < 0.003 and abs(depth - 0.02) < 0.003
    assert keep[0] and keep[1:][~off].all() and not keep[1:][off].any()
    # the handle seen in 4 frames: no depth, the planes' meeting point (2 cm in front)
    hinge, depth, keep = depth_hinge(fit, g.iloc[:4], H0, 5)
    assert depth is None and 0.015 < np.linalg.norm(hinge - AXIS[:2]) < 0.03


def test_the_leaf_picks_the_handle_that_moved_with_it():
    """A false track that moves further than the hand-covered handle wins by distance moved,
    but not when tracks must follow the door leaf."""
    rng = np.random.default_rng(2)
    obs, feats = observations(rng, far=True), features(rng)
    _, plain = moving_handle(obs, HumanDemoConfig())
    assert plain["track"] == 4
    _, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(grasps(obs), feats))
    assert summary["track"] == 1 and "moved with the door leaf" in summary["reason"]
    follow = {c["track"]: c.get("leaf_follow_m") for c in summary["candidates"]}
    assert follow[1] < 0.1 and (follow[4] is None or follow[4] > 0.5)


def test_a_handle_hidden_for_the_whole_motion_is_found_closed_and_at_rest():
    """The person covers the handle from before the door moves until after it stopped: no
    track moves, but the handle seen closed (track 0, to frame 45) and at rest (track 2) are
    one handle the leaf took from one place to the other; the still neighbour is not."""
    rng = np.random.default_rng(5)
    obs, feats = observations(rng), features(rng)
    obs = obs[obs.track.isin([0, 2, 3]) & ((obs.track != 0) | (obs.stamp_ns < 45 * FRAME_NS))]
    g = grasps(obs)
    _, plain = moving_handle(obs, HumanDemoConfig())
    assert not plain["moved"]  # by motion alone nothing moved
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    assert summary["moved"] and summary["track"] == 2 and summary["closed"]["track"] == 0
    assert "hid the handle" in summary["reason"]
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["hinge_from"] == "the closed and the opened handle"
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01 and abs(leaf["max_angle_deg"] - 70) < 2
    # without a turning leaf the two stay apart: nothing moved
    wall = feats[feats.normal_odom_y.abs() > 0.9]
    assert not moving_handle(obs, HumanDemoConfig(), follows_leaf(g, wall))[1]["moved"]


def test_a_handle_never_seen_moving_on_a_leaf_that_turned_is_the_moving_handle():
    """The detector loses the handle once its door moves (a dark knob on the turning leaf):
    the handle is seen closed (track 0, to frame 45), never moving nor at rest, the neighbour
    all along; the leaf is seen turning. With ``turned_leaf`` the closed handle turned with the
    leaf is the trajectory; without it, or without a turning leaf, nothing moved."""
    rng = np.random.default_rng(8)
    obs, feats = observations(rng), features(rng)
    obs = obs[obs.track.isin([0, 3]) & ((obs.track != 0) | (obs.stamp_ns < 45 * FRAME_NS))]
    g = grasps(obs)
    follows = follows_leaf(g, feats)
    assert not moving_handle(obs, HumanDemoConfig(), follows)[1]["moved"]
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows, turned_leaf(g, feats))
    assert summary["moved"] and summary["unseen"] and summary["track"] == 0 and not len(traj)
    assert summary["closed"]["track"] == 0 and "not seen moving" in summary["reason"]
    closed = summary["closed"]
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["hinge_from"].startswith("leaf planes")
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03 and len(out) > 50
    assert abs(leaf["max_angle_deg"] - 70) < 2 and out.observed_x.isna().all()
    TRAJECTORY.to_arrow(TRAJECTORY.complete(out.assign(source="human_demo")))  # writable
    # the neighbour, still seen at its place to the end, is never the one: only the wall, no
    # leaf turns, and nothing moved
    wall = feats[feats.normal_odom_y.abs() > 0.9]
    got = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, wall), turned_leaf(g, wall))
    assert not got[1]["moved"]


def test_a_mover_on_a_turned_leaf_wins_when_no_track_follows_one():
    """No track follows a leaf (the hand's points 8 cm off, beyond a 5 cm ``leaf_follow_m``),
    a false track 1 m away moved farthest: the track whose closed view (track 0's) is on the
    leaf that turned is the moving handle, not the farthest mover."""
    rng = np.random.default_rng(9)
    obs, feats = observations(rng, far=True), features(rng)
    obs = obs[(obs.track != 2) & ((obs.track != 0) | (obs.stamp_ns < 45 * FRAME_NS))]
    g = grasps(obs)
    cfg = HumanDemoConfig(leaf_follow_m=0.05)
    assert moving_handle(obs, cfg, follows_leaf(g, feats))[1]["track"] == 4  # the farthest
    traj, summary = moving_handle(obs, cfg, follows_leaf(g, feats), turned_leaf(g, feats))
    assert summary["track"] == 1 and "leaf of its closed handle turned" in summary["reason"]
    assert summary["closed"]["track"] == 0 and not summary.get("unseen")
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert leaf["status"] == "ok" and np.sqrt(np.mean(err**2)) < 0.03


def test_a_handle_seen_closed_and_at_rest_wins_over_a_loose_follower():
    """A track that follows the leaf only 8 cm off (the hand's points, frames 80-110, over 3 s
    from the handle's own tracks, so not linked to them) loses to the handle seen closed (track
    0) and at rest (track 2), 5 mm from where the leaf took it; a close follower keeps it."""
    rng = np.random.default_rng(7)
    obs, feats = observations(rng), features(rng)
    obs = obs[(obs.track != 0) | (obs.stamp_ns < 45 * FRAME_NS)]
    obs = obs[(obs.track != 1) | obs.stamp_ns.between(80 * FRAME_NS, 110 * FRAME_NS)]
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    follow = {c["track"]: c.get("leaf_follow_m") for c in summary["candidates"]}
    assert 0.06 < follow[1] < 0.1  # track 1 moved with the leaf, loosely
    assert summary["track"] == 2 and "hid the handle" in summary["reason"]
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01
    # the hand's points on the handle itself (a close follower) stay the moving handle
    obs.loc[obs.track == 1, "z"] -= 0.08
    _, close = moving_handle(obs, HumanDemoConfig(), follows_leaf(grasps(obs), feats))
    assert close["track"] == 1


def test_no_leaf_leaves_the_track_as_it_is():
    rng = np.random.default_rng(3)
    obs = observations(rng)
    feats = features(rng)
    feats = feats[feats.normal_odom_y.abs() > 0.9]  # only the wall: no leaf turns
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] != "ok" and out is traj
    for t in (out, leaf_trajectory(*moving_handle(observations(rng)), g, features(rng))[0]):
        TRAJECTORY.to_arrow(TRAJECTORY.complete(t.assign(source="human_demo")))  # writable


def test_the_closed_handle_skips_partial_views_and_neighbours():
    rng = np.random.default_rng(4)
    obs = observations(rng)
    # every other early frame sees only part of the handle: 4 cm aside, 3 cm nearer the door
    part = (obs.track == 0) & (obs.stamp_ns // FRAME_NS % 2 == 1)
    obs.loc[part, "y"] += 0.04
    obs.loc[part, "height"] = 0.02
    pos, used = steady_position(obs[obs.track == 0], 5, first=True)
    assert np.linalg.norm(pos - H0) < 0.005 and len(used) == 5
    moving = obs[obs.track == 1]
    span = (int(45 * FRAME_NS), int(125 * FRAME_NS))
    closed = closed_handle(obs, moving, span, HumanDemoConfig())
    assert closed["track"] == 0
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    # with the handle never seen before the hand, the neighbour (seen there after the motion
    # too) is not taken: the moving track's own first frames are, the hand's 8 cm up
    closed = closed_handle(obs[obs.track != 0], moving, span, HumanDemoConfig())
    assert closed["track"] == 1 and abs(closed["z"] - H0[2] - 0.08) < 0.005
    closed = closed_handle(obs[obs.track == 3], moving, span, HumanDemoConfig())
    assert closed["track"] == 1 and "none seen before" in closed["reason"]


def test_the_closed_view_leaves_out_rows_a_hand_touched():
    rng = np.random.default_rng(6)
    obs = observations(rng).assign(touched=False)
    # the last 10 frames before the span: a hand grips the knob, one blob with it that stands
    # 2 cm further out and 4 cm lower (not covered: within max_above of the handle's height)
    first = obs[obs.track == 0].stamp_ns.sort_values().unique()
    held = (obs.track == 0) & obs.stamp_ns.isin(first[-10:])
    obs.loc[held, ["z", "height", "touched"]] = [H0[2] - 0.04, obs.height.max() + 0.02, True]
    pos, used = steady_position(obs[obs.track == 0], None, first=True)
    assert np.linalg.norm(pos - H0) < 0.005 and not set(used) & set(first[-10:])
    # without the column the taller rows win the height test: the hand's position
    plain = obs[obs.track == 0].drop(columns="touched")
    assert abs(steady_position(plain, None, first=True)[0][2] - (H0[2] - 0.04)) < 0.005
    # a handle touched in every frame keeps its rows
    all_held = obs[obs.track == 0].assign(touched=True)
    assert len(steady_position(all_held, None, first=True)[1]) > 0


def test_the_closed_view_ends_where_a_hand_moved_the_handle():
    from doorlog.manip.human import before_touch

    rng = np.random.default_rng(7)
    obs = observations(rng)
    # from frame 35 the hand presses the lever: the track's centroid 3 cm lower, its height
    # the same (no touched column, nothing covered): the door does not move before frame 50
    pressed = (obs.track == 0) & (obs.stamp_ns >= 35 * FRAME_NS)
    obs.loc[pressed, "z"] -= 0.03
    g = obs[obs.track == 0]
    kept = before_touch(g, 5)
    assert kept.stamp_ns.max() == 34 * FRAME_NS
    moving = obs[obs.track == 1]
    span = (int(45 * FRAME_NS), int(125 * FRAME_NS))
    closed = closed_handle(obs, moving, span, HumanDemoConfig())
    assert closed["track"] == 0 and closed["until_ns"] < 35 * FRAME_NS
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    # partial views every other frame (4 cm aside) are no touch: nothing is cut
    part = obs[obs.track == 0].copy()
    part.loc[part.stamp_ns // FRAME_NS % 2 == 1, "y"] += 0.04
    assert len(before_touch(part[part.stamp_ns < 35 * FRAME_NS], 5)) == 35
    # a move within the first frames leaves too few: all rows are kept
    assert len(before_touch(g[g.stamp_ns >= 32 * FRAME_NS], 5)) == len(
        g[g.stamp_ns >= 32 * FRAME_NS]
    )


def test_chord_hinge_is_the_rotation_centre():
    rng = np.random.default_rng(5)
    for _ in range(20):
        centre, p = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        a = rng.uniform(0.2, 2.5) * rng.choice([-1, 1])
        q = centre + rot_z(a)[:2, :2] @ (p - centre)
        assert np.allclose(chord_hinge(p, q, a), centre, atol=1e-9)


def test_a_handle_first_seen_with_the_door_open():
    """A person stood in front of the closed handle: the handle is first seen with the leaf at
    ~35 deg. The planes that held the hinge line before then reach back to the closed leaf, so
    the closed handle and the whole opening are recovered."""
    rng = np.random.default_rng(6)
    obs, feats = observations(rng), features(rng)
    obs = obs[(obs.track == 3) | (obs.stamp_ns >= 85 * FRAME_NS)].copy()
    obs.loc[obs.track == 1, "z"] -= 0.08  # the hand holds it from the far side
    g = grasps(obs)
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok"
    closed = summary["closed"]  # the first frames the handle was seen in
    first = math.degrees(float(angle_at((closed["stamp_ns"] + closed["until_ns"]) / 2 / FRAME_NS)))
    assert first > 25 and abs(leaf["first_seen_deg"] - first) < 3
    assert np.linalg.norm(np.asarray(leaf["closed"]) - H0) < 0.02
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.02
    assert out.stamp_ns.min() < 50 * FRAME_NS  # from before the door moved


def test_a_neighbour_the_detector_flickers_to_is_not_the_closed_handle():
    """A double door's other handle 12 cm away is detected in every other frame, first too, and
    the log ends while the door is still open (nothing "after the span"): it is still seen at
    its place once the moving handle left, so the closed handle is the moving track's own."""
    rng = np.random.default_rng(7)
    obs = observations(rng)
    k = obs.stamp_ns // FRAME_NS
    moving = (obs.track == 0) & (k % 2 == 1)  # the handle, seen from frame 1 on ...
    moving |= (obs.track == 1) & (k % 2 == 1) & (k >= 55)  # ... and on as it opens
    flicker = (obs.track == 3) & (k % 2 == 0) & (k < 125)
    obs = obs[moving | flicker].copy()
    obs.loc[obs.track == 1, "z"] -= 0.08  # no hand: the handle itself
    obs.loc[obs.track == 1, "height"] = 0.05
    obs.loc[obs.track <= 1, "track"] = 0
    g = grasps(obs)
    feats = features(rng)
    feats = feats[feats.stamp_ns < 125 * FRAME_NS]
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    closed = summary["closed"]
    assert summary["track"] == 0 and closed["track"] == 0 and closed["seen_closed"]
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    assert closed["frames"] > 10  # all its frames before the span, not the first few


def test_an_earlier_fragment_seen_closed_gives_the_closed_handle():
    """The handle is seen closed and, covered by the hand, as the door starts to open, then
    lost behind the person; seen again from ~40 deg (the hand's pull: 2 cm), that later track
    follows the leaf and is the moving one. Its own first frames are not the closed handle;
    the earlier fragment's closed view is."""
    rng = np.random.default_rng(8)
    obs = observations(rng)
    k = obs.stamp_ns // FRAME_NS
    early = (obs.track == 0) | ((obs.track == 1) & (k >= 55) & (k < 72))
    late = (obs.track == 1) & (k >= 88)  # 1.6 s later: too late to link (link_gap_s 1 s)
    obs = obs[early | late | obs.track.isin([2, 3])].copy()
    hand = early & (obs.track == 1)
    obs.loc[hand, "z"] -= 0.08  # where the handle is, but covered by the hand
    obs.loc[hand, "covered"] = True
    obs.loc[late & (obs.track == 1), "z"] -= 0.06  # 2 cm up
    obs.loc[early & (obs.track == 1), "track"] = 0
    obs.loc[obs.track == 1, "track"] = 5
    g = grasps(obs.assign(track=obs.track.where(obs.track != 5, 1)))
    feats = features(rng)
    cfg = HumanDemoConfig(link_gap_s=1.0)
    traj, summary = moving_handle(obs, cfg, follows_leaf(g, feats))
    closed = summary["closed"]
    assert summary["track"] == 5, (summary["candidates"], summary["reason"])
    assert closed["track"] == 0 and closed["seen_closed"] and "closed view" in closed["reason"]
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    assert summary["span_start_ns"] < 55 * FRAME_NS  # the door moved from the fragment's span on
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf.get("first_seen_deg", 0.0) == 0.0
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01 and out.stamp_ns.min() < 50 * FRAME_NS


def test_a_handle_seen_closed_then_hidden_long_gives_the_closed_handle():
    """The handle is seen closed (track 0, frames 0-40), then the person hides it for 4.5 s,
    longer than fragments are linked over; the next track picks it up at ~35 deg, farther
    than the closed gate from where it was. That still track, nothing at its place after the
    door opened, is the closed handle (not the moving track's first, open frames), and the
    trajectory reaches back to it."""
    rng = np.random.default_rng(9)
    obs, feats = observations(rng), features(rng)
    k = obs.stamp_ns // FRAME_NS
    obs = obs[(obs.track == 3) | ((obs.track == 0) & (k <= 40)) | (k >= 85)].copy()
    obs.loc[obs.track == 1, "z"] -= 0.08  # the hand holds it from the far side
    g = grasps(obs)
    cfg = HumanDemoConfig()
    first = np.median(obs[obs.track == 1].sort_values("stamp_ns")[["x", "y", "z"]][:3], axis=0)
    assert np.linalg.norm(first - H0) > cfg.closed_gate_m
    traj, summary = moving_handle(obs, cfg, follows_leaf(g, feats))
    closed = summary["closed"]
    assert closed["track"] == 0 and closed["seen_closed"], closed
    assert np.linalg.norm([closed["x"], closed["y"], closed["z"]] - H0) < 0.005
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    assert leaf["status"] == "ok" and leaf["first_seen_deg"] == 0.0
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01 and out.stamp_ns.min() <= 41 * FRAME_NS
    # the neighbour (track 3) is still seen at its place: never the closed handle
    obs.loc[obs.track == 0, ["x", "y", "z"]] = NEIGHBOUR + rng.normal(0, 0.003, (41, 3))
    _, summary = moving_handle(obs, cfg, follows_leaf(grasps(obs), feats))
    assert summary["closed"]["track"] != 0


def test_a_handle_first_seen_nearly_open_is_chosen_by_its_closed_view():
    """As above, but the handle is picked up again only ~10 deg before the door stops, too
    little turning for a leaf of its own, and a false track moves farther: under the still
    track's closed view its rows follow the leaf, so it is the moving handle."""
    rng = np.random.default_rng(10)
    obs, feats = observations(rng, far=True), features(rng)
    k = obs.stamp_ns // FRAME_NS
    obs = obs[obs.track.isin([3, 4]) | ((obs.track == 0) & (k <= 40)) | (k >= 103)].copy()
    obs.loc[obs.track == 1, "z"] -= 0.08
    g = grasps(obs)
    assert math.degrees(OPEN - float(angle_at(103))) < 12
    traj, summary = moving_handle(obs, HumanDemoConfig(), follows_leaf(g, feats))
    assert summary["track"] in (1, 2) and summary["closed"]["track"] == 0, summary["reason"]
    out, leaf = leaf_trajectory(traj, summary, g, feats)
    err = np.linalg.norm(out[["x", "y", "z"]].to_numpy() - truth_at(out.stamp_ns), axis=1)
    assert leaf["status"] == "ok" and np.sqrt(np.mean(err**2)) < 0.01
