"""Door and handle features on a hand-built depth image with a known plane and handles."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from depth_scene import HANDLES, N_IN, P0, H, K, W, scene  # noqa: F401

from doorlog.geometry.config import GraspConfig
from doorlog.geometry.detections import Detection
from doorlog.geometry.features import OK, frame_features


def _cfg(**handle) -> GraspConfig:
    c = GraspConfig()
    return dataclasses.replace(c, handle=dataclasses.replace(c.handle, **handle))


def _angle(a, b) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))


@pytest.mark.parametrize("order", ["strided", "literal"])
def test_known_plane_and_handles(order):
    depth, dets, truth = scene()
    cfg = _cfg(depth_offset=0.0)
    cfg = dataclasses.replace(cfg, filters=dataclasses.replace(cfg.filters, order=order))
    feats = frame_features(dets, depth, K, cfg)
    door, hbar, vbar = feats
    assert [f.status for f in feats] == [OK, OK, OK]
    assert _angle(door.normal_cam, N_IN) < 0.3
    assert door.normal_cam[2] > 0  # away from the camera
    assert abs(N_IN @ door.centroid_cam - N_IN @ P0) < 0.003  # centroid on the plane
    assert door.inlier_ratio > 0.7  # the box also holds some wall
    assert door.n_roi >= door.n_finite >= door.n_sor >= door.n_voxel > 0
    for f, name in ((hbar, "h_bar"), (vbar, "v_bar")):
        assert f.door == 0
        assert np.linalg.norm(f.position_cam - truth[name]) < 0.006, name
        assert np.allclose(f.normal_cam, door.normal_cam)
    assert hbar.orientation == "horizontal" and vbar.orientation == "vertical"
    if order == "literal":
        assert door.stride == 1 and door.n_roi > 50_000


def test_strided_order_equals_literal_order():
    depth, dets, _ = scene(seed=3)
    lit = GraspConfig()
    lit = dataclasses.replace(lit, filters=dataclasses.replace(lit.filters, order="literal"))
    a = frame_features(dets, depth, K, GraspConfig())
    b = frame_features(dets, depth, K, lit)
    assert _angle(a[0].normal_cam, b[0].normal_cam) < 0.2
    for fa, fb in zip(a[1:], b[1:], strict=True):
        assert np.linalg.norm(fa.position_cam - fb.position_cam) < 0.004
    assert a[0].stride > 5  # ~100x fewer points through the outlier removal


def test_depth_offset_moves_the_centroid_along_the_ray():
    depth, dets, _ = scene()
    a = frame_features(dets, depth, K, _cfg(depth_offset=0.0))[1].position_cam
    b = frame_features(dets, depth, K, _cfg(depth_offset=0.01))[1].position_cam
    assert np.allclose(b - a, 0.01 * a / np.linalg.norm(a), atol=1e-9)


def test_roi_segmentation_literal_thesis_step():
    depth, dets, truth = scene()
    feats = frame_features(dets, depth, K, _cfg(segmentation="roi", depth_offset=0.0))
    assert feats[1].status == OK
    assert np.linalg.norm(feats[1].position_cam - truth["h_bar"]) < 0.01


def test_bad_boxes_get_a_status_and_the_others_go_on():
    depth, dets, _ = scene()
    depth[400:, :100] = np.nan  # a corner without depth
    bad = [
        Detection(0, "door", 0.5, 700, 10, 800, 90),  # outside the image
        Detection(0, "door", 0.5, 10, 410, 90, 470),  # all-NaN depth
        Detection(0, "handle", 0.5, 300, 300, 302, 302),  # too few points
        Detection(0, "handle", 0.5, 600, 400, 630, 410),  # on the wall, no door near
        Detection(0, "handle", 0.5, 0, 200, 20, 230),  # touches the image border
    ]
    feats = frame_features(dets + bad, depth, K, GraspConfig())
    status = [f.status for f in feats]
    assert status[:3] == [OK, OK, OK]
    assert status[3] == "box outside image"
    assert status[4] == "no valid depth in box"
    assert status[5].startswith("too few points in box")
    assert status[6].startswith("no handle points")  # the ring plane is the wall: nothing on it
    assert status[7] == "handle cut by the image border"


def test_all_nan_depth():
    depth, dets, _ = scene()
    feats = frame_features(dets, np.full_like(depth, np.nan), K, GraspConfig())
    assert {f.status for f in feats} == {"no valid depth in box"}


def test_too_few_points_for_a_plane():
    depth = np.full((H, W), np.nan, np.float32)
    depth[30, 100:200] = 1.0  # one row of points: collinear, no plane through them
    cfg = dataclasses.replace(
        GraspConfig(), roi=dataclasses.replace(GraspConfig().roi, max_points=10**6)
    )
    (f,) = frame_features([Detection(0, "door", 0.5, 90, 20, 210, 40)], depth, K, cfg)
    assert f.status.startswith("too few points for a plane"), f.status


def test_self_occlusion_by_the_robot_arm():
    from doorlog.geometry.stage import mark_self_occlusion

    depth, dets, truth = scene()
    cfg = GraspConfig()
    feats = frame_features(dets, depth, K, cfg)
    p = truth["h_bar"]
    arm = np.array([p + np.array([0.0, 0.0, -0.5]), p - 0.3 * N_IN])  # in front of h_bar
    mark_self_occlusion(feats, arm, K, cfg)
    assert [f.status for f in feats] == [OK, "occluded by the robot", OK]
    far = np.array([[2.0, -1.5, 1.0]])
    feats = frame_features(dets, depth, K, cfg)
    mark_self_occlusion(feats, far, K, cfg)
    assert [f.status for f in feats] == [OK, OK, OK]


def test_a_door_plane_must_be_upright():
    """With the world's up direction known (TF), a door box whose plane is far from vertical (the
    floor under a loose box) is no door: its handles are not segmented against it."""
    depth, dets, truth = scene()
    up_image = np.array([0.0, -1.0, 0.0])  # camera y points down: the door is upright
    same = frame_features(dets, depth, K, GraspConfig(), up_cam=up_image)
    ref = frame_features(dets, depth, K, GraspConfig())
    assert [f.status for f in same] == [f.status for f in ref] == [OK] * 3
    for a, b in zip(same, ref, strict=True):
        np.testing.assert_allclose(a.position_cam, b.position_cam)
    # the same depth with "up" along the door normal: the panel lies flat like a floor
    flat = frame_features(dets, depth, K, GraspConfig(), up_cam=N_IN)
    assert flat[0].status == "plane not upright (90 deg from vertical > 30)"
    assert all(f.door == -1 and f.handle_plane != "door" for f in flat[1:])
    assert all(f.handle_plane != "ring" for f in flat[1:])  # the ring is flat as well
    # a tilt just inside the limit passes: up 25 deg off the door plane's vertical axis
    a = math.radians(25.0)
    tilted = math.cos(a) * up_image + math.sin(a) * N_IN
    assert frame_features(dets, depth, K, GraspConfig(), up_cam=tilted)[0].status == OK


def test_a_handle_on_a_plane_seen_edge_on_is_rejected():
    from doorlog.geometry.features import Feature, _reject_edge_on

    def feat(normal):
        f = Feature(Detection(0, "handle", 0.9, 10, 10, 20, 60))
        f.position_cam = np.array([0.0, 0.0, 2.0])
        f.normal_cam = np.asarray(normal, float) / np.linalg.norm(normal)
        return f

    grazing, facing = feat([1.0, 0.0, 0.05]), feat([0.3, 0.0, 1.0])  # 87 and 17 deg
    _reject_edge_on([grazing, facing], GraspConfig())
    assert grazing.status == "plane seen edge-on (87 deg from the view ray > 85)"
    assert facing.status == OK
