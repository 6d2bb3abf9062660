"""Geometry without one of the boxes, on the hand-built scene of ``depth_scene``: a handle box
without a door box (the door plane from a ring of depth), and a door box without handle boxes
(geometric handle proposals, fused with the detector's)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from depth_scene import N_IN, P0, K, _rays, scene

from doorlog.geometry.config import GraspConfig
from doorlog.geometry.features import OK, frame_features


def _angle(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


def _cfg(**fallbacks) -> GraspConfig:
    c = GraspConfig()
    return dataclasses.replace(c, fallbacks=dataclasses.replace(c.fallbacks, **fallbacks))


def test_handle_box_without_door_box_uses_a_ring_of_depth():
    depth, dets, truth = scene(seed=1)
    feats = frame_features(dets[1:], depth, K, GraspConfig())  # no door box
    assert [f.status for f in feats] == [OK, OK]
    for f, name in zip(feats, ("h_bar", "v_bar"), strict=True):
        assert f.handle_plane == "ring" and f.door == -1
        assert np.linalg.norm(f.position_cam - truth[name]) < 0.015, name
        assert _angle(f.normal_cam, N_IN) < 1.0
        assert f.normal_cam[2] > 0  # into the door, away from the camera


def test_ring_off_gives_the_old_status():
    depth, dets, _ = scene()
    feats = frame_features(dets[1:], depth, K, _cfg(ring=False, proposals=False))
    assert [f.status for f in feats] == ["no door for handle"] * 2
    assert np.isfinite(feats[0].position_cam).all()  # from the box's own plane (thesis step)


def test_door_box_without_handle_boxes_gets_proposals():
    depth, dets, truth = scene(seed=2)
    feats = frame_features(dets[:1], depth, K, GraspConfig())  # the door box only
    door, *props = feats
    assert door.status == OK and len(props) == 2
    by_pos = {
        name: min(props, key=lambda f, c=c: np.linalg.norm(f.position_cam - c))
        for name, c in truth.items()
    }
    assert by_pos["h_bar"] is not by_pos["v_bar"]
    for name, f in by_pos.items():
        assert f.status == OK and f.det.source == "proposal" and f.door == 0
        assert np.linalg.norm(f.position_cam - truth[name]) < 0.015, name
    assert by_pos["h_bar"].orientation == "horizontal"
    assert by_pos["v_bar"].orientation == "vertical"


def test_proposals_do_not_duplicate_a_detected_handle():
    depth, dets, truth = scene(seed=3)
    feats = frame_features(dets[:2], depth, K, GraspConfig())  # door + h_bar's box
    assert [f.det.source for f in feats] == ["detector", "detector", "proposal"]
    assert np.linalg.norm(feats[2].position_cam - truth["v_bar"]) < 0.015


def test_proposal_size_limits():
    # a 30 x 30 cm box (not a handle) and a 1 cm speck, both 5 cm in front of the door
    depth, dets, _ = scene(
        handles={"slab": (0.1, -0.3, 0.15, 0.15, 0.05), "speck": (-0.3, 0.4, 0.005, 0.005, 0.05)}
    )
    feats = frame_features(dets[:1], depth, K, GraspConfig())
    assert len(feats) == 1
    assert len(frame_features(dets[:1], depth, K, _cfg(proposal_max_width=0.5))) == 2


def test_proposals_off():
    depth, dets, _ = scene()
    assert len(frame_features(dets[:1], depth, K, _cfg(proposals=False))) == 1


def test_proposals_need_the_door_plane_around_them():
    # a bar 5 cm in front of the door; then the panel cut away right up to the bar's pixels
    # (the wall 2 m behind shows there, as beside a door edge or a frame piece): a third of its
    # surroundings is off the plane; with the panel whole, all of it is on the plane
    depth, dets, _ = scene(handles={"edge": (-0.3, 0.0, 0.015, 0.1, 0.05)})
    r = _rays()
    plane = (N_IN @ P0) / (r @ N_IN) * r[..., 2]  # depth of the door plane at each pixel
    rows, cols = np.nonzero(np.abs(depth - (plane - 0.05)) < 0.01)  # the bar (and a few flyers)
    r0, r1, c0 = (int(np.percentile(v, q)) for v, q in ((rows, 5), (rows, 95), (cols, 5)))
    whole = depth.copy()
    depth[r0 - 20 : r1 + 20, :c0] = 4.0
    strict = _cfg(proposal_min_support=0.75)
    assert len(frame_features(dets[:1], whole, K, strict)) == 2
    assert len(frame_features(dets[:1], depth, K, strict)) == 1
    assert len(frame_features(dets[:1], depth, K, _cfg(proposal_min_support=0.0))) == 2


def test_fuse_proposals():
    from doorlog.geometry.detections import Detection
    from doorlog.geometry.fallbacks import PROPOSAL, fuse_proposals

    def box(x1, y1, x2, y2, source=PROPOSAL):
        return Detection(0, "handle", 0.3, x1, y1, x2, y2, source=source)

    detected = [box(100, 100, 120, 160, "detector")]
    cands = [box(105, 110, 118, 150), box(200, 10, 215, 40), box(201, 42, 214, 80)]
    out = fuse_proposals(cands, detected)
    assert len(out) == 1  # the first overlaps the detector's box, the other two touch: one bar
    assert (out[0].x1, out[0].y1, out[0].x2, out[0].y2) == (200, 10, 215, 80)
    assert out[0].source == PROPOSAL


def test_duplicate_handles_of_one_frame():
    from doorlog.geometry.tracks import duplicates

    stamps = np.array([1, 1, 1, 2, 2])
    pos = np.array([[0, 0, 0], [0.02, 0, 0], [0.3, 0, 0], [0, 0, 0], [0.01, 0, 0]], float)
    rank = np.array([0.5, 0.9, 0.9, 0.9, 0.5])
    valid = np.array([True, True, True, True, False])
    assert duplicates(stamps, pos, rank, valid, 0.04).tolist() == [1, -1, -1, -1, -1]


def test_a_box_on_part_of_a_bar_duplicates_the_whole_bar():
    from doorlog.geometry.tracks import duplicates

    stamps = np.array([1, 1, 1])
    # a bar's centre, a box on its end, and a third box 1 cm from that one (same handle)
    pos = np.array([[0, 0, 0], [0.06, 0, 0], [0.07, 0.0, 0.0]], float)
    rank = np.array([0.9, 0.5, 0.4])
    boxes = np.array([[100, 100, 200, 120], [160, 100, 200, 120], [300, 100, 340, 120]], float)
    valid = np.ones(3, bool)
    assert duplicates(stamps, pos, rank, valid, 0.04, boxes).tolist() == [-1, 0, 0]
    # far apart in space, overlapping only in the image: two handles
    far = pos * [5, 1, 1]
    assert duplicates(stamps, far, rank, valid, 0.04, boxes).tolist() == [-1, -1, -1]


def test_pieces_of_one_bar_are_one_proposal():
    from doorlog.geometry.detections import Detection
    from doorlog.geometry.fallbacks import PROPOSAL, fuse_proposals

    def box(x1, y1, x2, y2):
        return Detection(0, "handle", 0.3, x1, y1, x2, y2, source=PROPOSAL)

    # a vertical bar split by a 12 px dropout into 30 and 40 px pieces, and a bar beside it
    out = fuse_proposals([box(100, 10, 110, 40), box(101, 52, 111, 92), box(140, 10, 150, 92)], [])
    assert [(d.x1, d.y1, d.x2, d.y2) for d in out] == [(100, 10, 111, 92), (140, 10, 150, 92)]
    # two short handles far apart in line (a freezer's and a fridge's) stay two
    assert len(fuse_proposals([box(100, 10, 110, 40), box(100, 100, 110, 130)], [])) == 2


def _grow(on: bool) -> GraspConfig:
    c = GraspConfig()
    return dataclasses.replace(c, handle=dataclasses.replace(c.handle, grow=on))


def _loose_box(depth, dets, top: float = 0.45):
    """The handle box cut to the bar's top ``top`` part (a detector's loose box on a long bar)."""
    from doorlog.geometry.detections import Detection

    d = dets[1]
    return [dets[0], Detection(0, "handle", 0.5, d.x1, d.y1, d.x2, d.y1 + top * (d.y2 - d.y1))]


def test_a_loose_box_on_a_long_bar_grows_to_the_whole_bar():
    bar = {"bar": (0.1, 0.0, 0.012, 0.18, 0.04)}  # a 36 cm vertical bar 4 cm off the door
    depth, dets, truth = scene(seed=5, handles=bar)
    part = _loose_box(depth, dets)
    grown = frame_features(part, depth, K, _grow(True))[1]
    boxed = frame_features(part, depth, K, _grow(False))[1]
    assert grown.status == boxed.status == OK and grown.grown and not boxed.grown
    assert np.linalg.norm(grown.position_cam - truth["bar"]) < 0.015  # 1 cm: depth_offset
    assert np.linalg.norm(boxed.position_cam - truth["bar"]) > 0.08  # the box's part only
    # a dark bar: four in five of its pixels have no depth
    r = _rays()
    plane = (N_IN @ P0) / (r @ N_IN) * r[..., 2]
    on_bar = np.abs(depth - (plane - 0.04)) < 0.01
    dark = depth.copy()
    dark[on_bar & (np.random.default_rng(1).random(depth.shape) < 0.8)] = np.nan
    f, b = (frame_features(part, dark, K, _grow(on))[1] for on in (True, False))
    # about 100 pixels left along 36 cm: the mean is off by ~1 cm (1 sigma), the box's by ~10 cm
    assert f.grown and f.n_handle > 80 and np.linalg.norm(f.position_cam - truth["bar"]) < 0.03
    assert np.linalg.norm(b.position_cam - truth["bar"]) > 0.08


def test_growing_stops_at_what_runs_on_past_the_grown_box():
    # a 1 m "bar" 4 cm off the door (an arm, a door edge): larger than any handle, not grown
    depth, dets, truth = scene(seed=6, handles={"long": (0.1, 0.0, 0.012, 0.5, 0.04)})
    f = frame_features(_loose_box(depth, dets, 0.2), depth, K, _grow(True))[1]
    assert f.status == OK and not f.grown


def test_a_bar_running_out_of_the_image_is_cut_though_its_box_is_not():
    from doorlog.geometry.detections import Detection

    depth, dets, truth = scene(seed=7, handles={"bar": (0.1, -0.3, 0.012, 0.15, 0.04)})
    door, bar = dets
    crop = int(bar.y1) + 25  # the bar's top 20-odd pixels above the image
    k2 = K.copy()
    k2[1, 2] -= crop
    shift = [door.x1, max(door.y1 - crop, 0.0), door.x2, door.y2 - crop]
    seen = [
        Detection(0, "door", 0.9, *shift),
        Detection(0, "handle", 0.8, bar.x1, 8.0, bar.x2, bar.y2 - crop),  # 8 px off the border
    ]
    f = frame_features(seen, depth[crop:], k2, _grow(True))[1]
    assert f.status == "handle cut by the image border (its points run to the border)"
    whole = frame_features(dets, depth, K, _grow(True))[1]
    assert whole.status == OK and whole.grown
    assert np.linalg.norm(whole.position_cam - truth["bar"]) < 0.015


def _held_bar(hand: bool):
    """A 36 cm vertical bar 4 cm off the door; with ``hand`` a hand 9 cm off the door over its
    top 16 cm and an arm 20 cm off it going up. The box holds the bar's visible part."""
    from depth_scene import V, _project, _rect

    from doorlog.geometry.detections import Detection

    parts = {"bar": (0.1, 0.0, 0.012, 0.18, 0.04)}
    if hand:
        parts |= {"hand": (0.1, -0.12, 0.04, 0.08, 0.09), "arm": (0.1, -0.4, 0.04, 0.2, 0.2)}
    depth, dets, truth = scene(seed=8, handles=parts)
    xy = _project(
        _rect(0.1, 0.07, 0.012, 0.11, 0.04) if hand else _rect(0.1, 0.0, 0.012, 0.18, 0.04)
    )
    box = Detection(0, "handle", 0.9, *(xy.min(0) - 2), *(xy.max(0) + 2), "bar")
    return depth, [dets[0], box], truth, V


def test_a_hand_over_a_bar_is_cut_away_and_its_end_counted_as_hidden():
    depth, dets, truth, down = _held_bar(hand=False)
    free = frame_features(dets, depth, K, _grow(True))[1]
    assert free.status == OK and free.grown and free.occluded_ends == 0 and not free.touched
    assert abs(free.length - 0.36) < 0.02
    depth, dets, truth, down = _held_bar(hand=True)
    held = frame_features(dets, depth, K, _grow(True))[1]
    assert held.status == OK and held.grown and held.occluded_ends == 1 and held.touched
    assert held.axis_cam @ -down > 0.99  # towards the hidden (upper) end
    # the bar below the hand (and the 1.5 cm of fingers around it), not the hand
    assert 0.17 < held.length < 0.23, held.length
    assert abs((held.position_cam - truth["bar"]) @ down - (0.36 - held.length) / 2) < 0.02


def test_a_held_handle_keeps_its_track_completed_to_the_tracks_length():
    """A 40 cm bar seen whole in 5 frames, then with its top 20 cm under a hand: the visible
    part's centroid lies 10 cm lower, where it would start a track of its own (gate 8 cm);
    completed to the track's length it stays on the track, at the bar's centre."""
    from doorlog.geometry.tracks import HiddenEnds, associate, associate_completing

    n = 10
    stamps = np.arange(n) * 100_000_000
    pos = np.tile([1.0, 0.5, 1.0], (n, 1))
    pos[5:, 2] -= 0.10
    hidden = np.array([0] * 5 + [1] * 5)
    ends = HiddenEnds(np.tile([0.0, 0.0, 1.0], (n, 1)), np.where(hidden, 0.2, 0.4), hidden)
    valid = np.ones(n, bool)
    assert len(set(associate(stamps, pos, valid, 0.08))) == 2
    ids, done, covered = associate_completing(stamps, pos, valid, 0.08, ends=ends)
    assert (ids == 0).all() and not covered.any()
    np.testing.assert_allclose(done[:, 2], 1.0)
    # before the track has 3 rows with both ends free, nothing is completed
    ids, done, _ = associate_completing(
        stamps[3:],
        pos[3:],
        valid[3:],
        0.08,
        ends=HiddenEnds(ends.axis[3:], ends.length[3:], ends.hidden[3:]),
    )
    assert len(set(ids)) == 2 and np.allclose(done, pos[3:])


def test_a_hand_over_a_handle_is_flagged_not_tracked():
    """A 10 cm knob-like handle 4 cm off the door, seen free in 5 frames; then, with a hand by
    it: a blob 2.5 times as long (hand and knob), a row 6 cm off the door (the hand on it), a
    fragment of a fifth of it, and rows with both ends hidden. Each is flagged as covered,
    keeps the track's id and leaves the track where it was; a partial view with no hand by it
    is kept."""
    from doorlog.geometry.tracks import HiddenEnds, associate_completing

    n = 10
    stamps = np.arange(n) * 100_000_000
    pos = np.tile([1.0, 0.5, 1.0], (n, 1))
    pos[5:] += [0.0, 0.0, 0.03]  # what the flagged rows see is off the handle
    length = np.array([0.1] * 5 + [0.25, 0.1, 0.02, 0.1, 0.02])
    height = np.array([0.04] * 5 + [0.04, 0.08, 0.04, 0.04, 0.04])
    hidden = np.array([-1] * 5 + [-1, -1, -1, 2, -1])
    touched = np.array([False] * 5 + [True] * 4 + [False])
    ends = HiddenEnds(np.tile([0.0, 0.0, 1.0], (n, 1)), length, hidden, 3, height, 0.03, touched)
    ids, done, covered = associate_completing(stamps, pos, np.ones(n, bool), 0.08, ends=ends)
    assert covered.tolist() == [False] * 5 + [True] * 4 + [False]
    assert (ids == 0).all()
    np.testing.assert_allclose(done, pos)


def _quantised(depth: np.ndarray, step_px: float = 0.125, fb: float = 500.0 * 0.075) -> np.ndarray:
    """A structured-light sensor's depth: disparity ``fb / z`` in steps of ``step_px`` pixels."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return (fb / (np.round(fb / depth / step_px) * step_px)).astype(np.float32)


def test_a_far_lever_stands_out_of_the_panels_quantised_depth():
    from doorlog.geometry.fallbacks import surface_floor

    # a lever 6 cm off a panel at about 2.6 m: the sensor's depth there comes in 2.3 cm steps
    # (plus 8 mm noise), so the panel's own pixels reach past the 2 cm lower bound and, grouped
    # by the closing, run over the grown box
    c = GraspConfig()
    off = dataclasses.replace(c, handle=dataclasses.replace(c.handle, noise_sigmas=0.0))
    scale = 1.3  # the whole scene 30 % farther
    for seed in (11, 12, 13):
        depth, dets, truth = scene(
            noise=0.008, seed=seed, handles={"lever": (0.25, 0, 0.05, 0.01, 0.06)}
        )
        depth, lever = _quantised(depth * scale), truth["lever"] * scale
        f = frame_features(dets, depth, K, c)[1]
        g = frame_features(dets, depth, K, off)[1]
        assert f.status == OK and f.grown
        assert np.linalg.norm(f.position_cam - lever) < 0.015  # 1 cm of it: depth_offset
        assert g.status == OK and not g.grown  # without the floor: the box's voxels only
    # the floor: a tilted panel at 2.6 m, 8 mm noise, depth in 2.3 cm steps: about 3 sigma
    r = np.random.default_rng(0)
    z = 2.6 + 0.3 * r.uniform(-0.5, 0.5, 5000)
    far = _quantised((z + r.normal(0.0, 0.008, z.shape)).astype(np.float32)) - z
    assert 0.015 < surface_floor(far, 3.0) < 0.05 and surface_floor(far, 0.0) == 0.0
    # a near panel (1 mm noise) with a gap behind it and a bar's ends in front in its band:
    # no noise, no floor above the 2 cm bound
    near = np.concatenate([r.normal(0.0, 0.001, 800), np.full(150, -0.04), np.full(150, 0.04)])
    assert surface_floor(near, 3.0) < 0.01
    assert surface_floor(np.zeros(5), 3.0) == 0.0  # too few pixels: no floor


def test_a_neighbouring_knob_grazing_a_loose_box_is_not_grown_into_it():
    from doorlog.geometry.detections import Detection

    # two cabinet knobs 10 cm apart (6 cm wide, 5 cm off the door: a 4 cm gap between them);
    # the detector's box on the first runs 3 px onto the second
    knobs = {"a": (0.1, 0.1, 0.03, 0.03, 0.05), "b": (0.2, 0.1, 0.03, 0.03, 0.05)}
    for seed in (21, 22, 23):
        depth, dets, truth = scene(seed=seed, handles=knobs)
        door, a, b = dets
        loose = Detection(0, "handle", 0.9, a.x1, a.y1, b.x1 + 2 + 3, a.y2, "a")
        f = frame_features([door, loose], depth, K, _grow(True))[1]
        assert f.status == OK and f.grown
        assert np.linalg.norm(f.position_cam - truth["a"]) < 0.015  # not between the two
        assert f.length < 0.09  # one knob, not both (16 cm)
