"""Collision-aware replanning: sphere distances, the scene map, and OMPL where projection collides."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from doorlog.geometry.ik import VARIABLES
from doorlog.manip.clearance import CollisionChecker
from doorlog.manip.config import ReplanConfig
from doorlog.manip.constrained import plan_constrained
from doorlog.manip.panel import DoorPanel, door_motion, panel_from_views
from doorlog.manip.replan import door_tsr_from_model, executed_clearance, replan_clear, tsr_excess
from doorlog.manip.scene_map import SceneMap, build_scene_map
from doorlog.robot.collision import RobotSpheres, sphere_box_distance


@pytest.fixture(scope="module")
def ik():
    from doorlog.geometry.ik import WholeBodyIK

    return WholeBodyIK()


@pytest.fixture(scope="module")
def spheres(ik):
    return RobotSpheres(ik)


def _grasp(handle) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]])  # the door faces -x
    t[:3, 3] = np.asarray(handle, float) - 0.07 * t[:3, 2]
    return t


def _pull_door():
    """A 90 deg pull door in the plane x = 2 m, hinge at y = 0.8 m, handle at y = 0."""
    door = door_tsr_from_model(
        "revolute", {"center": [2.0, 0.8, 1.0], "axis": [0, 0, 1]}, _grasp([1.94, 0, 1.0]),
        0.07, math.pi / 2,
    )  # fmt: skip
    pose = np.eye(4)
    pose[:3, :3] = np.diag([-1.0, -1.0, 1.0])
    pose[:3, 3] = (2.015, 0.37, 1.0)
    return door, DoorPanel(pose, np.array([0.03, 0.86, 2.0]), "test")


def _wall(x: float) -> SceneMap:
    ys, zs = np.meshgrid(np.arange(-1.5, 2.5, 0.02), np.arange(0.0, 2.0, 0.02))
    return SceneMap(np.column_stack([np.full(ys.size, x), ys.ravel(), zs.ravel()]), 0.02, 0)


def test_sphere_box_distance_matches_coal():
    coal = pytest.importorskip("coal")
    rng = np.random.default_rng(3)
    for _ in range(40):
        pose = np.eye(4)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        pose[:3, :3] = q * np.sign(np.linalg.det(q))
        pose[:3, 3] = rng.uniform(-0.5, 0.5, 3)
        size = rng.uniform(0.05, 0.6, 3)
        c = rng.uniform(-1, 1, 3)
        r = rng.uniform(0.01, 0.2)
        ours = float(sphere_box_distance(c[None], np.array([r]), pose, size)[0])
        if ours <= 0:  # coal reports penetration differently; check the sign only
            local = (c - pose[:3, 3]) @ pose[:3, :3]
            gap = np.linalg.norm(np.maximum(np.abs(local) - size / 2, 0))
            assert gap <= r + 1e-9
            continue
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        d = coal.distance(
            coal.Sphere(r), coal.Transform3s(np.eye(3), c),
            coal.Box(*size), coal.Transform3s(pose[:3, :3], pose[:3, 3]), req, res,
        )  # fmt: skip
        assert ours == pytest.approx(d, abs=1e-6)


def test_robot_spheres_follow_the_palm(ik, spheres):
    x = ik.solve(_grasp([1.94, 0.0, 1.0])).values
    c = spheres.centres(x)
    palm = ik.fk(x)[:3, 3]
    hand = c[spheres.holding]
    assert len(hand) and np.linalg.norm(hand - palm, axis=1).min() < 0.05
    base = c[spheres.links == "base_link"]
    assert np.all(np.abs(base[:, 2] - 0.2) < 0.5)  # the base stays on the floor
    assert np.linalg.norm(base[0, :2] - x[:2]) < 1e-9


def test_projection_path_hits_the_wall_and_ompl_clears_it(ik, spheres):
    door, panel = _pull_door()
    checker = CollisionChecker(spheres, door, panel, _wall(0.65), 0.03)
    start = ik.solve(door.pose_at(0.0)).values
    path, summ = replan_clear(door, ik, start, checker, ReplanConfig(ompl_time_s=20.0))
    # the projection planner backs the base into the wall ...
    assert summ["projection_min_clearance_m"] < 0
    assert summ["projection_closest_link"] == "base_link"
    # ... OMPL's constrained planner goes round it, on the TSR, within the limits, clear
    assert summ["planner"] == "ompl" and summ["status"] == "ok"
    vals = path[list(VARIABLES)].to_numpy()
    assert path.fraction.iloc[0] == pytest.approx(0.0) and path.fraction.iloc[-1] == pytest.approx(
        1.0
    )
    for v, f in zip(vals, path.fraction, strict=True):
        dp, dr = tsr_excess(door, ik.fk(v))
        assert dp < 1e-3 and dr < 0.1
        assert np.linalg.norm(ik.fk(v)[:3, 3] - door.pose_at(f)[:3, 3]) < 1e-3
        assert checker.at(v, f).min_m >= 0.03 - 1e-9
    assert np.all(vals[:, 3:] >= ik.lower[3:] - 1e-9) and np.all(vals[:, 3:] <= ik.upper[3:] + 1e-9)
    # consecutive states are close: the path is continuous, not a jump through the wall
    assert np.abs(np.diff(vals, axis=0)).max() < 0.3


def test_a_start_in_collision_is_refused(ik, spheres):
    door, panel = _pull_door()
    start = ik.solve(door.pose_at(0.0)).values
    # a wall through the arm, 32 cm before the door: no grasp configuration clears it
    checker = CollisionChecker(spheres, door, panel, _wall(1.55), 0.03)
    plan = plan_constrained(door, ik, checker, start)
    assert plan.status.startswith("the start state is blocked by the scene") and not len(
        plan.states
    )
    assert plan.status.endswith("no grasp configuration is collision-free")


def test_a_colliding_start_is_moved_to_the_nearest_clear_grasp(ik, spheres):
    door, panel = _pull_door()
    start = ik.solve(door.pose_at(0.0)).values
    # a post at the edge of the base: the robot can hold the closed door from beside it
    a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.arange(0.0, 0.5, 0.02))
    post = np.column_stack(
        [start[0] + 0.04 * np.cos(a.ravel()), start[1] - 0.2 + 0.04 * np.sin(a.ravel()), z.ravel()]
    )
    gx, gy = np.meshgrid(np.arange(0.0, 2.0, 0.04), np.arange(-1.0, 1.5, 0.04))
    seen = np.column_stack([gx.ravel(), gy.ravel()])  # all floor seen: no unseen cells
    checker = CollisionChecker(spheres, door, panel, SceneMap(post, 0.02, 0, None, seen), 0.03)
    plan = plan_constrained(door, ik, checker, start, 20.0)
    assert plan.status == "ok", plan.status
    assert plan.start_moved_m > 0.05
    first = plan.states[0]
    assert checker.at(first[:8], 0.0).min_m >= 0.03
    assert np.linalg.norm(ik.fk(first[:8])[:3, 3] - door.pose_at(0.0)[:3, 3]) < 1e-3


def test_executed_clearance_finds_the_moment_the_door_hits_the_base(ik, spheres):
    door, panel = _pull_door()
    checker = CollisionChecker(spheres, door, panel, None, 0.03)
    start = ik.solve(door.pose_at(0.0)).values
    # the base stands still while the door swings 0..90 deg towards it: it hits the base
    fr = np.linspace(0, 1, 31)
    vals = np.repeat(start[None], len(fr), 0)
    out = executed_clearance(checker, vals, fr, np.arange(len(fr)) * 10)
    assert out["executed_min_clearance_m"] < 0
    assert out["executed_closest_fraction"] > 0.2
    assert out["executed_closest_link"] != "hand_palm_link"
    # the swung panel at that moment: the rigid door motion of the TSR
    m = door_motion(door, out["executed_closest_fraction"])
    assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3))


def _views(frames_n: int, person_until: int):
    """Depth images of a wall 3 m ahead (+x); a 'person' 1.5 m ahead in the first frames."""
    w, h, f = 64, 48, 50.0
    rows, images = [], []
    cam = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)  # optical z = +x, y down
    for i in range(frames_n):
        d = np.full((h, w), 3.0, np.float32)
        if i < person_until:
            d[10:40, 25:40] = 1.5
        stamp = 1_000 + i
        images.append(
            SimpleNamespace(header=SimpleNamespace(stamp_ns=stamp), encoding="32FC1", data=d)
        )
        q = _quat(cam)
        rows.append(
            {"depth_stamp_ns": stamp, "fx": f, "fy": f, "cx": w / 2, "cy": h / 2, "cam_x": 0.0,
             "cam_y": 0.0, "cam_z": 1.0, "cam_qx": q[0], "cam_qy": q[1], "cam_qz": q[2],
             "cam_qw": q[3]}
        )  # fmt: skip
    return images, pd.DataFrame(rows)


def _quat(r):
    from doorlog.util.geometry import matrix_to_quat

    return matrix_to_quat(r)


def test_scene_map_keeps_the_wall_and_drops_a_passer_by():
    images, frames = _views(8, person_until=2)
    cfg = ReplanConfig(map_pixel_stride=1, map_voxel_m=0.05, map_min_hits=2, floor_m=0.0)
    m = build_scene_map(images, frames, cfg)
    assert m.n_frames == 8
    assert len(m.points) and np.all(np.abs(m.points[:, 0] - 3.0) < 0.1)  # only the wall
    # with the person there all the time, the map keeps it
    images, frames = _views(8, person_until=8)
    m2 = build_scene_map(images, frames, cfg)
    assert np.any(np.abs(m2.points[:, 0] - 1.5) < 0.1)
    # no depth at all: an empty map from no frames (the stage then says so)
    empty = build_scene_map([], frames, cfg)
    assert empty.n_frames == 0 and not len(empty.points)


def test_panel_without_detections_spans_hinge_to_handle():
    door, _ = _pull_door()
    handle = np.array([1.94, 0.0, 1.0])
    p = panel_from_views(None, None, door, handle, "cabinet_door", np.array([2.0, 0.8, 1.0]))
    assert p.source == "model"
    ys = p.pose[:3, 3][1] + np.array([-1, 1]) * p.size[1] / 2
    assert min(ys) == pytest.approx(-0.06, abs=1e-9) and max(ys) == pytest.approx(0.8, abs=1e-9)
    # the panel lies behind the handle (the door's side), its front 6 cm behind it
    assert p.pose[0, 3] > handle[0]
    # a room door reaches the floor
    q = panel_from_views(None, None, door, handle, "door", np.array([2.0, 0.8, 1.0]))
    assert q.pose[2, 3] - q.size[2] / 2 == pytest.approx(0.01, abs=1e-9)


def test_the_base_must_stay_on_floor_the_camera_saw():
    """A camera 1 m up looking along +x at a wall 3 m away sees the floor from ~2.1 m on."""
    w, h, f = 64, 48, 50.0
    v = (np.arange(h)[:, None] - h / 2) / f
    depth = np.where(v > 1e-6, np.minimum(3.0, 1.0 / np.maximum(v, 1e-6)), 3.0)
    depth = np.repeat(depth, w, axis=1).astype(np.float32)
    images = [SimpleNamespace(header=SimpleNamespace(stamp_ns=5), encoding="32FC1", data=depth)]
    q = _quat(np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float))
    frames = pd.DataFrame(
        [{"depth_stamp_ns": 5, "fx": f, "fy": f, "cx": w / 2, "cy": h / 2, "cam_x": 0.0,
          "cam_y": 0.0, "cam_z": 1.0, "cam_qx": q[0], "cam_qy": q[1], "cam_qz": q[2],
          "cam_qw": q[3]}]
    )  # fmt: skip
    cfg = ReplanConfig(map_pixel_stride=1, map_voxel_m=0.05, map_min_hits=1)
    m = build_scene_map(images, frames, cfg)
    r = np.array([0.2])
    assert m.unseen_distance(np.array([[2.6, 0.0]]), r)[0] > 0  # seen floor, 0.5 m from its edge
    assert m.unseen_distance(np.array([[1.0, 0.0]]), r)[0] < 0  # under the camera: never seen
    # where the base stood (before the opening) counts as seen
    m2 = build_scene_map(images, frames, cfg, visited=(np.array([[1.0, 0.0]]), 0.25))
    assert m2.unseen_distance(np.array([[1.0, 0.0]]), r)[0] > 0
    # the checker reports it for the base only, as unseen clearance
    assert np.all(np.abs(m.points[:, 0] - 3.0) < 0.1)  # the floor is not an obstacle


def test_a_base_retracing_its_own_path_is_on_seen_floor(ik, spheres):
    """The floor the base drove over (the opening included) counts as seen: a configuration whose
    base is on the driven path keeps the margin to unseen floor, one 30 cm beside it does not."""
    from doorlog.manip.collision_scene import visited_floor

    cfg = ReplanConfig()
    a = np.linspace(0.0, 1.2, 400)  # an arc the base drove while pulling a door, 1 cm steps
    path = np.column_stack([1.2 + 0.5 * np.sin(a), 0.5 * (1 - np.cos(a))])
    images, frames = _views(2, person_until=0)  # a wall 3 m ahead; the floor is never seen
    m = build_scene_map(images, frames, cfg, visited=visited_floor(path, spheres, cfg))
    fp = spheres.footprint
    for (x, y), yaw in zip(path[::7], a[::7], strict=True):  # between the kept samples too
        c = spheres.centres(np.array([x, y, yaw, 0.2, -0.5, 0.0, -1.0, 0.0]))
        assert m.unseen_distance(c[fp, :2], spheres.radii[fp]).min() >= cfg.clearance_m
        side = np.array([-np.sin(yaw), np.cos(yaw)]) * 0.3
        c2 = spheres.centres(np.array([x + side[0], y + side[1], yaw, 0.2, -0.5, 0.0, -1.0, 0.0]))
        assert m.unseen_distance(c2[fp, :2], spheres.radii[fp]).min() < 0


def test_a_goal_out_of_reach_is_a_status_not_a_path(ik, spheres):
    # a door 2.5 m up: neither planner reaches it
    door = door_tsr_from_model(
        "revolute", {"center": [2.0, 0.8, 2.5], "axis": [0, 0, 1]}, _grasp([1.94, 0, 2.5]),
        0.07, math.pi / 2,
    )  # fmt: skip
    _, panel = _pull_door()
    checker = CollisionChecker(spheres, door, panel, None, 0.03)
    start = ik.solve(door.pose_at(0.0))
    assert not start.reachable
    path, summ = replan_clear(door, ik, start.values, checker)
    assert summ["planner"] == "none" and summ["status"] != "ok"
    assert "no reachable open-door configuration" in summ["status"] or "collides" in summ["status"]
    assert not path.ok.all()


def test_scene_map_distance_agrees_with_coal_octree():
    """The map's sphere clearance (voxel centres less half a diagonal) against coal's octree
    distance to the same voxels: never more, at most (sqrt(3) - 1) / 2 voxels less."""
    coal = pytest.importorskip("coal")
    rng = np.random.default_rng(5)
    v = 0.04
    cells = np.unique(np.floor(rng.uniform(-1, 1, (3000, 3)) / v).astype(int), axis=0)
    m = SceneMap((cells + 0.5) * v, v, 1)
    tree = coal.makeOctree(m.points, v)
    for _ in range(30):
        c = rng.uniform(-1.6, 1.6, 3)
        r = rng.uniform(0.02, 0.15)
        ours = float(m.distance(c[None], np.array([r]))[0])
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        theirs = coal.distance(
            coal.Sphere(r), coal.Transform3s(np.eye(3), c), tree, coal.Transform3s(), req, res
        )
        if theirs <= 0:
            assert ours <= 1e-9  # touching in coal: touching in ours
            continue
        assert -(np.sqrt(3) - 1) / 2 * v - 1e-6 <= ours - theirs <= 1e-6, (ours, theirs)


def test_the_hand_only_has_to_stay_out_of_the_map(ik, spheres):
    door, _ = _pull_door()
    x = ik.solve(door.pose_at(0.0)).values
    c = spheres.centres(x)
    hand = int(np.flatnonzero(spheres.holding)[-1])
    body = int(np.flatnonzero(spheres.links == "arm_flex_link")[0])

    def near(i: int, gap: float) -> SceneMap:
        """One voxel ``gap`` beyond sphere i, on the side away from every other sphere."""
        v = 0.01
        best = None
        for d in np.vstack([np.eye(3), -np.eye(3)]):
            p = c[i] + d * (spheres.radii[i] + gap + v * np.sqrt(3) / 2)
            others = np.delete(np.linalg.norm(c - p, axis=1) - spheres.radii, i)
            if best is None or others.min() > best[0]:
                best = (others.min(), p)
        assert best[0] > 0.04
        return SceneMap(best[1][None], v, 1)

    for i, valid in ((hand, True), (body, False)):  # 1 cm off: the hand may, the arm may not
        checker = CollisionChecker(spheres, door, None, near(i, 0.01), 0.03)
        cl = checker.at(x, 0.0)
        assert checker.valid(x, 0.0) is valid
        assert (cl.hand_m if i == hand else cl.scene_m) == pytest.approx(0.01, abs=1e-6)
    # inside the voxel: the hand collides too
    checker = CollisionChecker(spheres, door, None, near(hand, -0.005), 0.03)
    assert not checker.valid(x, 0.0)
