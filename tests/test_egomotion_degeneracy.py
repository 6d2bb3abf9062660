"""Ego-motion says where it degenerates: synthetic depth of planes, rendered exactly."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.io.frames import RGBDFrame
from doorlog.io.records import CameraInfo, Header
from doorlog.manip.config import EgoMotionConfig
from doorlog.manip.egomotion import (
    FEW_POINTS,
    JUMP,
    ONE_FREE,
    ONE_PLANE,
    STILL,
    Degeneracy,
    camera_motion,
    spans,
)

W, H = 160, 120
K = np.array([[130.0, 0.0, 80.0], [0.0, 130.0, 60.0], [0.0, 0.0, 1.0]])
INFO = CameraInfo(Header(0, "cam"), W, H, K, np.zeros(5), "plumb_bob", np.zeros((3, 4)))
# planes n . x = c in the world; the camera looks along +y at the wall y = 2.5
WALL = (np.array([0.0, 1.0, 0.0]), 2.5)
FLOOR = (np.array([0.0, 0.0, 1.0]), -0.6)
SIDE = (np.array([1.0, 0.0, 0.0]), 1.0)
# optical frame: x right, y down, z forward -> world x right, z up, y forward
R_CAM = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _depth(planes, pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Depth (z along the optical axis) of the nearest plane hit by each pixel's ray."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1)
    world = rays @ pose[:3, :3].T
    best = np.full((H, W), np.inf)
    for n, c in planes:
        den = world @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (c - n @ pose[:3, 3]) / den
        best = np.where((t > 0) & (t < best), t, best)
    z = np.where(np.isfinite(best), best, np.nan)  # t scales rays whose z is 1
    return (z * (1.0 + 0.002 * rng.standard_normal(z.shape))).astype(np.float32)


def _frames(planes, xs, ys=None, nan_from=None, seed=0):
    """Frames of a camera at ``(x, y)`` positions (m) in front of the wall, 15 per second."""
    rng = np.random.default_rng(seed)
    ys = np.zeros(len(xs)) if ys is None else ys
    out = []
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        pose = np.eye(4)
        pose[:3, :3] = R_CAM
        pose[:3, 3] = (x, y, 0.2)
        d = _depth(planes, pose, rng)
        if nan_from is not None and i >= nan_from:
            d[:] = np.nan
        stamp = 1_000_000_000 + i * 66_666_667
        out.append(RGBDFrame(stamp, stamp, "cam", np.zeros((H, W, 3), np.uint8), d, "32FC1", INFO))
    return out


CFG = EgoMotionConfig(stride=1, voxel_m=0.05, min_points=200)
SWEEP = np.linspace(0.0, 0.6, 40)  # sideways, along the wall


def test_a_room_corner_is_not_degenerate_and_is_tracked():
    em = camera_motion(_frames([WALL, FLOOR, SIDE], SWEEP, ys=0.3 * SWEEP), CFG)
    assert em.degenerate == () and em.trusted
    assert em.constraint.min() > CFG.min_constraint
    truth = np.column_stack([SWEEP, np.zeros_like(SWEEP), 0.3 * SWEEP])  # optical x, y, z
    assert np.abs(em.poses[:, :3, 3] - truth).max() < 0.03


def test_a_single_wall_is_one_plane_over_every_frame():
    em = camera_motion(_frames([WALL], SWEEP), CFG)
    assert [(d.first, d.last, d.reason) for d in em.degenerate] == [(0, 39, ONE_PLANE)]
    assert not em.trusted  # and not "still": KISS-ICP's path barely moves along the wall
    assert em.constraint.max() < CFG.min_constraint


def test_a_wall_and_the_floor_leave_one_direction_free():
    em = camera_motion(_frames([WALL, FLOOR], SWEEP), CFG)
    assert [(d.first, d.last, d.reason) for d in em.degenerate] == [(0, 39, ONE_FREE)]


def test_frames_without_depth_are_a_span_and_are_not_registered():
    em = camera_motion(_frames([WALL, FLOOR, SIDE], SWEEP, ys=0.3 * SWEEP, nan_from=30), CFG)
    assert len(em.t_ns) == 30 and em.n_frames == 40
    few = [d for d in em.degenerate if d.reason == FEW_POINTS]
    assert [(d.first, d.last) for d in few] == [(30, 39)]
    assert few[0].t0_ns == 1_000_000_000 + 30 * 66_666_667


def test_a_still_camera_is_said_once_and_is_not_an_error():
    em = camera_motion(_frames([WALL, FLOOR, SIDE], np.zeros(20)), CFG)
    assert [(d.first, d.last, d.reason) for d in em.degenerate] == [(0, 19, STILL)]
    assert em.trusted
    # before a single wall the depth could not have seen a sideways motion: not "still"
    flat = camera_motion(_frames([WALL], np.zeros(20)), CFG)
    assert [d.reason for d in flat.degenerate] == [ONE_PLANE]
    assert np.abs(em.poses[:, :3, 3]).max() < 0.005


def test_a_step_faster_than_the_camera_moves_is_a_jump():
    xs = np.concatenate([np.linspace(0.0, 0.1, 10), np.linspace(0.5, 0.6, 10)])  # 0.4 m in 67 ms
    em = camera_motion(_frames([WALL, FLOOR, SIDE], xs, ys=0.3 * xs), CFG)
    jumps = [d for d in em.degenerate if d.reason == JUMP]
    assert jumps and all(9 <= d.first <= d.last <= 12 for d in jumps)


def test_spans_merge_runs_per_reason():
    flags = [(0, 10, JUMP), (3, 13, ONE_FREE), (4, 14, ONE_FREE), (6, 16, ONE_FREE)]
    got = spans(flags)
    assert got == [
        Degeneracy(0, 0, 10, 10, JUMP),
        Degeneracy(3, 4, 13, 14, ONE_FREE),
        Degeneracy(6, 6, 16, 16, ONE_FREE),
    ]
    assert str(got[1]) == f"frames 3-4: {ONE_FREE}" and str(got[0]) == f"frame 0: {JUMP}"
    assert spans(flags, gap=2)[1:] == [Degeneracy(3, 6, 13, 16, ONE_FREE)]


@pytest.mark.parametrize("bad", [{"min_points": 0}, {"min_constraint": 0.5}])
def test_bad_thresholds_are_refused(bad):
    from doorlog.config import ConfigError, from_dict

    with pytest.raises(ConfigError):
        from_dict(EgoMotionConfig, bad)
