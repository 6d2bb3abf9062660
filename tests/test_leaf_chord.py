"""The opened handle's hinge (the chord) against the door leaf's planes
(``doorlog.manip.leaf``): a hand-made leaf whose axis lies ``depth`` behind its front, its
planes fitted by ``leaf_hinge`` as the trajectories stage does, then the handle seen at rest
once the door stopped. Checked against the hand-made axis."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from doorlog.geometry.grasp import rot_z
from doorlog.manip.leaf import (
    _refined,
    bisector_hinge,
    chord_hinge,
    leaf_hinge,
    off_family,
    rest_angle,
)

FRAME_NS = 100_000_000
N0 = np.array([1.0, 0.0, 0.0])  # the front's inward normal (the front at x = 2)
H0 = np.array([1.95, 0.5, 1.0])  # the closed handle, 5 cm in front of it
FACE = np.array([2.0, 0.65, 1.0])  # a point of the front the camera sees
K = np.arange(200)


def leaf(depth: float, open_deg: float, seed: int = 0, tilted=None, tilt_deg=None):
    """(axis, angles per frame, the fit of the leaf's planes): the pulled leaf turns about an
    axis ``depth`` behind its front, closed to frame 50, ``open_deg`` from frame 120 on; the
    planes of frames ``tilted`` (a mask of ``K``) turned 4-7 deg further about the axis (by
    ``tilt_deg`` when given)."""
    rng = np.random.default_rng(seed)
    axis = np.array([2.0 + depth, 0.9, 1.0])
    u = np.clip((K - 50) / 70, 0.0, 1.0)
    th = math.radians(open_deg) * (3 * u**2 - 2 * u**3)
    rows = []
    turn = np.radians(4 + 3 * (K % 2)) if tilt_deg is None else np.radians(tilt_deg)
    tilt = np.zeros(len(K)) if tilted is None else np.where(tilted, turn, 0)
    for k, a in zip(K, th + tilt, strict=True):
        n = rot_z(math.radians(rng.normal(0, 0.5))) @ rot_z(-a) @ N0
        c = axis + rot_z(-a) @ (FACE - axis) + rng.normal(0, 0.005, 3)
        rows.append({"stamp_ns": k * FRAME_NS, "normal_odom_x": n[0], "normal_odom_y": n[1],
                     "normal_odom_z": n[2], "centroid_odom_x": c[0], "centroid_odom_y": c[1],
                     "centroid_odom_z": c[2]})  # fmt: skip
    return axis, th, leaf_hinge(pd.DataFrame(rows), H0, N0, standoff=0.05)


def at_rest(axis: np.ndarray, th: np.ndarray, shift=(0.0, 0.0, 0.0), seed: int = 1):
    """``grasps.parquet`` rows of the handle seen at rest (frames 150-199), moved by ``shift``
    in the opened leaf's frame (x along its inward normal)."""
    rng = np.random.default_rng(seed)
    k = K[150:]
    turn = rot_z(-th[-1])
    xyz = axis + (turn @ (H0 - axis)) + turn @ np.asarray(shift, float)
    xyz = xyz + rng.normal(0, 0.003, (len(k), 3))
    return pd.DataFrame({"stamp_ns": k * FRAME_NS, "status": "ok", "handle_x": xyz[:, 0],
                         "handle_y": xyz[:, 1], "handle_z": xyz[:, 2],
                         "handle_height_m": 0.05})  # fmt: skip


def test_a_thick_leafs_opened_handle_gives_its_axis():
    """An axis 4 cm behind the front, the door opened 100 deg: the planes' hinge (on the front's
    line) lies more than 5 cm off, so a gate about it refused the chord and the prediction
    from it missed the opened handle; the chord passes the planes' test and gives the axis."""
    axis, th, fit = leaf(0.04, 100)
    assert fit.status == "ok" and np.linalg.norm(fit.hinge[:2] - axis[:2]) > 0.05
    refined, why = _refined(fit, at_rest(axis, th), H0, 5)
    assert why == "the closed and the opened handle"
    assert np.linalg.norm(refined.hinge[:2] - axis[:2]) < 0.005
    assert abs(refined.radius - np.linalg.norm((H0 - axis)[:2])) < 0.005


def test_an_opened_handle_off_the_leafs_axes_is_not_the_chord():
    """The handle at rest seen 5 cm off along the leaf's normal (a partial view): its chord lies
    4 cm off the axis and off every axis the planes allow, so the hinge comes from the planes
    and the handle seen at 30 deg or more (here its rest), within 1 cm; the reason says so."""
    axis, th, fit = leaf(0.02, 70)
    rest = at_rest(axis, th, shift=(0.05, 0.0, 0.0))
    chord = chord_hinge(H0, rest[["handle_x", "handle_y"]].median().to_numpy(), -th[-1])
    assert np.linalg.norm(chord - axis[:2]) > 0.035 and off_family(chord, fit.planes) > 0.03
    refined, why = _refined(fit, rest, H0, 5)
    assert why.startswith("leaf planes, the axis") and "opened handle's hinge is" in why
    assert np.linalg.norm(refined.hinge[:2] - axis[:2]) < 0.01


def test_an_edge_on_leafs_tilted_planes_at_rest_do_not_move_the_chord():
    """A leaf opened 85 deg is seen nearly edge-on: at rest 40 % of its planes, the last frames
    among them, come out turned 4-7 deg further (still through the axis, so they agree on the
    hinge). The last frames' median angle is over 3 deg too far, which puts the chord's hinge
    over 1 cm off; the median since the leaf came to rest is the rest angle, and the hinge and
    radius come out within 5 mm."""
    tilted = (K >= 120) & (np.isin(K % 5, (1, 3)) | (K >= 195))
    axis, th, fit = leaf(0.01, 85, tilted=tilted)
    assert fit.status == "ok"
    assert math.degrees(np.median(fit.angle[-5:]) - th[-1]) > 3.0
    assert abs(math.degrees(rest_angle(fit.angle, 5) - th[-1])) < 1.0
    refined, why = _refined(fit, at_rest(axis, th), H0, 5)
    assert why == "the closed and the opened handle"
    assert np.linalg.norm(refined.hinge[:2] - axis[:2]) < 0.005
    assert abs(refined.radius - np.linalg.norm((H0 - axis)[:2])) < 0.005
    stale = chord_hinge(H0, at_rest(axis, th)[["handle_x", "handle_y"]].median().to_numpy(),
                        float(np.median(fit.angle[-5:])) * fit.axis[2])  # fmt: skip
    assert np.linalg.norm(stale - axis[:2]) > 0.01


def test_the_bisector_places_the_axis_without_the_angle_at_rest():
    """A leaf opened 75 deg, seen edge-on at rest: its planes there come out 3 deg short (every
    frame from 110 on). The chord's hinge with that angle is 1.5 cm or more off the axis; the
    chord's bisector crosses the planes' axes 2 cm behind the front, at the axis; the hinge,
    the middle of the two, has half the chord's error."""
    axis, th, fit = leaf(0.02, 75, tilted=K >= 110, tilt_deg=-3.0)
    rest = at_rest(axis, th)
    h1 = rest[["handle_x", "handle_y"]].median().to_numpy()
    short = rest_angle(fit.angle, 5)
    assert abs(math.degrees(short - th[-1]) + 3.0) < 0.5
    chord = chord_hinge(H0, h1, short * fit.axis[2])
    assert np.linalg.norm(chord - axis[:2]) > 0.015
    met = bisector_hinge(H0, h1, fit.planes)
    assert met is not None and np.linalg.norm(met[0] - axis[:2]) < 0.005
    assert abs(met[1] - 0.02) < 0.005
    refined, why = _refined(fit, rest, H0, 5)
    assert why == "the closed and the opened handle"
    err = np.linalg.norm(refined.hinge[:2] - axis[:2])
    assert err < 0.6 * np.linalg.norm(chord - axis[:2])
    # the bisector is where the chord's hinge is for any angle
    for a in np.radians([40.0, 75.0, 110.0]):
        c = chord_hinge(H0, h1, -a)
        assert abs(np.linalg.norm(c - H0[:2]) - np.linalg.norm(c - h1)) < 1e-9


def test_a_leaf_still_opening_at_its_last_frames_keeps_their_angle():
    """A leaf last seen still opening (the view lost before it came to rest) has no rest: the
    median since it came within 5 deg of its end would lag the end by about 2 deg, so its
    last frames' median stands; at rest with noise the median of the rest is taken."""
    rng = np.random.default_rng(3)
    ramp = np.radians(np.linspace(20, 76, 60) + rng.normal(0, 0.3, 60))
    assert rest_angle(ramp, 5) == np.median(ramp[-5:])
    rest = np.concatenate([ramp, np.radians(77 + rng.normal(0, 0.5, 80))])
    assert abs(math.degrees(rest_angle(rest, 5)) - 77) < 0.3
    flat = np.concatenate([ramp, np.full(20, math.radians(77))])
    assert rest_angle(flat, 5) == math.radians(77)  # constant: no correlation, no warning


def test_off_family_is_zero_on_the_axis_and_grows_off_it():
    """``off_family``: the true axis (2 cm behind) is one the planes allow; points 4 cm beside it
    along the closed front are not (the leaf's normals over 0-70 deg point 0-70 deg from the
    front's, so at least 4 cm x cos(70 deg) off, at most 4 cm)."""
    axis, _, fit = leaf(0.02, 70)
    assert off_family(axis[:2], fit.planes) < 0.004
    for side in (1, -1):
        off = off_family(axis[:2] + [0.0, 0.04 * side], fit.planes)
        assert 0.04 * math.cos(math.radians(70)) < off <= 0.041
