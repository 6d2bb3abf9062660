"""Rendered geometry against the scene: depth equals independently computed ray distances, truth
boxes enclose the projected objects, the sensor model behaves like a structured-light camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doorlog.robot import BasePose, HSRModel
from doorlog.sim.config import SimConfig
from doorlog.sim.geometry import part_mesh
from doorlog.sim.render import Renderer, SceneState
from doorlog.sim.scene import build_scene
from doorlog.sim.session import look_at


@pytest.fixture(scope="module")
def setup():
    cfg = SimConfig()
    scene = build_scene(5)
    renderer = Renderer(scene, cfg.camera, cfg.depth_noise, cfg.rgb_noise)
    model = HSRModel()
    door = scene.door("room_door")
    h = door.handle_frame()
    a = h[:3, 2]
    base = np.array([*(h[:2, 3] - a[:2] * 1.3), math.atan2(a[1], a[0]) + 0.1])
    pan, tilt = look_at(base, 0.0, h[:3, 3])
    cam = model.frame_pose({"head_pan_joint": pan, "head_tilt_joint": tilt},
                           "head_rgbd_sensor_rgb_frame", BasePose(*base))  # fmt: skip
    state = SceneState(door_q={"cabinet_left": 0.5, "drawer_1": 0.15})
    clean = renderer.render(state, cam, None)
    noisy = renderer.render(state, cam, np.random.default_rng(0))
    return cfg, scene, renderer, cam, state, clean, noisy


def _ray(cfg, cam, u, v):
    c = cfg.camera
    d = np.array([(u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.0])
    d /= np.linalg.norm(d)
    return cam[:3, 3], cam[:3, :3] @ d, d[2]


def _intersect(origin, direction, verts, tris):
    """Nearest ray-triangle hit distance (Moller-Trumbore), independent of open3d."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = (e1 * p).sum(1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - a
    u = (s * p).sum(1) * inv
    q = np.cross(s, e1)
    v = (direction * q).sum(1) * inv
    t = (e2 * q).sum(1) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return t[hit].min() if hit.any() else np.inf


def _handle_mesh(door, q=0.0):
    panel = door.panel_tf(q)
    vs, ts, n = [], [], 0
    for p in door.handle.parts:
        v, t = part_mesh(p)
        vs.append(v @ panel[:3, :3].T + panel[:3, 3])
        ts.append(t + n)
        n += len(v)
    return np.concatenate(vs), np.concatenate(ts)


def test_depth_at_handle_pixels_equals_ray_distance(setup):
    cfg, scene, renderer, cam, state, clean, _ = setup
    i = [d.id for d in scene.doors].index("room_door")
    ys, xs = np.nonzero(clean.labels == 2 * i + 1)
    assert len(xs) > 30, "the handle must be visible"
    verts, tris = _handle_mesh(scene.door("room_door"))
    rng = np.random.default_rng(0)
    for j in rng.choice(len(xs), 10, replace=False):
        o, d, dz = _ray(cfg, cam, xs[j], ys[j])
        t = _intersect(o, d, verts, tris)
        assert np.isfinite(t)
        assert clean.depth_true[ys[j], xs[j]] == pytest.approx(t * dz, abs=1e-4)
        assert abs(int(clean.depth_mm[ys[j], xs[j]]) - 1000 * t * dz) <= 0.51


def test_depth_of_the_front_wall_is_the_plane_distance(setup):
    cfg, scene, renderer, cam, state, clean, _ = setup
    ys, xs = np.nonzero(clean.labels == -1)
    for j in np.random.default_rng(1).choice(len(xs), 200, replace=False):
        o, d, dz = _ray(cfg, cam, xs[j], ys[j])
        t = (scene.front_wall_x - o[0]) / d[0] if d[0] > 0 else np.inf
        hit = o + t * d
        z = clean.depth_true[ys[j], xs[j]]
        # pixels whose hit point lies on the front wall plane have exactly the plane distance
        if abs((o + d * z / dz)[0] - scene.front_wall_x) < 1e-4 and np.isfinite(t):
            assert z == pytest.approx(t * dz, abs=1e-4)
            assert -3 < hit[1] < 3


def test_boxes_enclose_projected_objects(setup):
    cfg, scene, renderer, cam, state, clean, _ = setup
    inv = np.linalg.inv(cam)
    c = cfg.camera
    seen = 0
    for b in clean.boxes:
        door = scene.door(b.door_id)
        if b.cls == "handle":
            verts = _handle_mesh(door, state.door_q.get(door.id, 0.0))[0]
        else:
            panel = door.panel_tf(state.door_q.get(door.id, 0.0))
            verts = np.concatenate([part_mesh(p)[0] @ panel[:3, :3].T + panel[:3, 3]
                                    for p in door.parts if p.role == "panel"])  # fmt: skip
        pc = verts @ inv[:3, :3].T + inv[:3, 3]
        pc = pc[pc[:, 2] > 0.05]
        u = c.fx * pc[:, 0] / pc[:, 2] + c.cx + 0.5
        v = c.fy * pc[:, 1] / pc[:, 2] + c.cy + 0.5
        tol = 1e-6
        assert b.x0 <= max(u.min(), 0) + tol and b.y0 <= max(v.min(), 0) + tol
        assert b.x1 >= min(u.max(), c.width) - tol and b.y1 >= min(v.max(), c.height) - tol
        if b.visible_px:
            seen += 1
            # the visible box lies inside the projected box and holds exactly the object's pixels
            assert b.x0 - 1 <= b.vx0 < b.vx1 <= b.x1 + 1
            assert b.y0 - 1 <= b.vy0 < b.vy1 <= b.y1 + 1
            i = [d.id for d in scene.doors].index(b.door_id)
            ids = (2 * i + 1,) if b.cls == "handle" else (2 * i, 2 * i + 1)
            mask = np.isin(clean.labels, ids)
            assert mask.sum() == b.visible_px
            assert mask[b.vy0 : b.vy1, b.vx0 : b.vx1].sum() == b.visible_px
    assert seen >= 2
    classes = {b.cls for b in clean.boxes if b.visible_px}
    assert "handle" in classes and "door" in classes


def test_structured_light_noise(setup):
    cfg, scene, renderer, cam, state, clean, noisy = setup
    valid = (noisy.depth_mm > 0) & (clean.depth_mm > 0)
    assert 0.005 < 1 - valid.mean() < 0.4  # some dropouts, not too many
    err = noisy.depth_mm[valid].astype(float) - clean.depth_mm[valid]
    z = clean.depth_mm[valid] / 1000.0
    near = z < 1.5
    # the same door from farther back: its depth noise grows with distance
    h = scene.door("room_door").handle_frame()
    a = h[:3, 2]
    base = np.array([*(h[:2, 3] - a[:2] * 3.0), math.atan2(a[1], a[0])])
    pan, tilt = look_at(base, 0.0, h[:3, 3])
    back = HSRModel().frame_pose(
        {"head_pan_joint": pan, "head_tilt_joint": tilt},
        "head_rgbd_sensor_rgb_frame",
        BasePose(*base),
    )
    clean_b = renderer.render(state, back, None)
    noisy_b = renderer.render(state, back, np.random.default_rng(0))
    valid_b = (noisy_b.depth_mm > 0) & (clean_b.depth_mm > 0)
    err_b = noisy_b.depth_mm[valid_b].astype(float) - clean_b.depth_mm[valid_b]
    far = clean_b.depth_mm[valid_b] / 1000.0 > 2.5
    assert near.sum() > 10_000 and far.sum() > 10_000
    assert np.abs(err_b[far]).mean() > np.abs(err[near]).mean()  # noise grows with distance
    assert np.abs(np.median(err)) < 3.0
    # edges (in the view from farther back) drop out more often than flat areas
    zt = clean_b.depth_true
    jump = np.zeros_like(valid_b)
    jump[:, 1:] = np.abs(np.diff(zt, axis=1)) > 0.2
    drop = noisy_b.depth_mm == 0
    assert jump.sum() > 100
    assert drop[jump].mean() > 3 * drop[~jump].mean()
    # out-of-range is invalid; images are the expected types
    assert noisy.rgb.dtype == np.uint8 and noisy.rgb.shape == (480, 640, 3)
    assert noisy.depth_mm.dtype == np.uint16
    assert (noisy_b.depth_mm[np.isinf(zt)] == 0).all()


@pytest.mark.parametrize("dark", [1.0, 0.0])
def test_dark_and_specular_handles_drop_out(dark):
    cfg = SimConfig()
    cfg.scene.dark_handle_prob = dark
    scene = build_scene(5, cfg.scene)
    assert all(d.handle.dark == bool(dark) for d in scene.doors)
    renderer = Renderer(scene, cfg.camera, cfg.depth_noise, cfg.rgb_noise)
    door = scene.door("room_door")
    h = door.handle_frame()
    a = h[:3, 2]
    base = np.array([*(h[:2, 3] - a[:2] * 1.0), math.atan2(a[1], a[0])])
    pan, tilt = look_at(base, 0.0, h[:3, 3])
    cam = HSRModel().frame_pose({"head_pan_joint": pan, "head_tilt_joint": tilt},
                                "head_rgbd_sensor_rgb_frame", BasePose(*base))  # fmt: skip
    clean = renderer.render(SceneState(), cam, None)
    handles = np.isin(clean.labels, [2 * i + 1 for i in range(len(scene.doors))])
    walls = clean.labels == -1
    assert handles.sum() > 100
    drop_h = np.mean([(renderer.render(SceneState(), cam, np.random.default_rng(k)).depth_mm == 0)[handles].mean()
                      for k in range(3)])  # fmt: skip
    drop_w = (renderer.render(SceneState(), cam, np.random.default_rng(9)).depth_mm == 0)[
        walls
    ].mean()
    # black handles lose most of their depth; metal ones lose it where they face the sensor
    assert drop_h > (0.5 if dark else 0.15) and drop_h > 5 * drop_w


def test_a_levers_truth_centroid_is_its_bar_not_its_spindle():
    # the grip centroid (the truth's handle point, and where the simulated hands grasp) is the
    # lever bar's centre; the spindle behind it turns with the lever but is no part of the grip
    from doorlog.sim.parts import LEVER_ROLES

    levers = [d for s in range(12) for d in build_scene(s).doors if d.handle.type == "lever"]
    assert levers
    for d in levers:
        roles = {p.role for p in d.handle.parts}
        assert {"lever", "lever_neck"} <= roles and set(LEVER_ROLES) <= roles
        bar = next(p for p in d.handle.parts if p.role == "lever" and p.shape == "box")
        np.testing.assert_allclose(d.grip_centroid_local(), bar.pose[:3, 3], atol=1e-9)
        turned = (d.lever_tf(0.5) @ np.append(bar.pose[:3, 3], 1.0))[:3]
        d.__dict__.pop("_grip_c", None)
        np.testing.assert_allclose(d.grip_centroid_local(0.5), turned, atol=1e-9)
