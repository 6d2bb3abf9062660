"""The simulated robot keeps clear of the scene (doorlog.sim.clearance), checked independently:
every sphere against every part with doorlog.robot.collision.sphere_box_distance, one at a time."""

from __future__ import annotations

import numpy as np
import pytest

from doorlog.geometry.ik import ARM_JOINTS, WholeBodyIK
from doorlog.robot.collision import RobotSpheres, sphere_box_distance
from doorlog.robot.hsr import STATE_JOINTS
from doorlog.sim.clearance import MARGIN_M, scene_boxes, sphere_distances
from doorlog.sim.config import load_config
from doorlog.sim.scene import FRIDGE_CLEAR_M, build_scene
from doorlog.sim.simulate import SimOptions, script_session
from doorlog.sim.truth import door_table


@pytest.fixture(scope="module")
def spheres() -> RobotSpheres:
    return RobotSpheres(WholeBodyIK())


def _part_boxes(scene, target, q):
    """(pose, size, on target) per part, written out again (cylinders by their bounding box)."""
    out = []
    for p in scene.static:
        if p.role != "floor":
            out.append((p.pose, p, False))
    for d in scene.doors:
        body = d.panel_tf(q if d.id == target else 0.0)
        out += [(body @ p.pose, p, d.id == target) for p in d.parts + d.handle.parts]
    boxes = []
    for pose, p, tgt in out:
        size = p.size
        if p.shape == "cylinder":
            size = (2 * size[0], 2 * size[0], size[1])
        elif p.shape == "sphere":
            size = (2 * size[0],) * 3
        boxes.append((pose, np.asarray(size, float), tgt))
    return boxes


def _worst(spheres, ses, every: int = 20) -> float:
    """Smallest slack over the session: body spheres against MARGIN_M, the hand against 0 (not
    against its own door)."""
    cols = [STATE_JOINTS.index(n) for n in ARM_JOINTS]
    tl, worst = ses.tl, np.inf
    for k in range(0, len(tl.t), every):
        c = spheres.centres(np.concatenate([tl.base[k], tl.joints[k, cols]]))
        for pose, size, tgt in _part_boxes(ses.scene, ses.target, float(tl.door_q[k])):
            d = sphere_box_distance(c, spheres.radii, pose, size)
            need = np.where(spheres.holding, 0.0, MARGIN_M)
            keep = ~spheres.holding if tgt else np.ones(len(c), bool)
            worst = min(worst, float((d - need)[keep].min()))
    return worst


def test_vectorised_distances_equal_one_box_at_a_time(spheres):
    scene = build_scene(21)
    boxes = scene_boxes(scene, "cabinet_left", 0.4)
    rng = np.random.default_rng(0)
    c = rng.uniform([0.5, -1.5, 0.0], [2.8, 1.5, 1.8], (24, 3))
    r = rng.uniform(0.03, 0.15, 24)
    got = sphere_distances(c, r, boxes)
    ref = _part_boxes(scene, "cabinet_left", 0.4)
    assert got.shape == (len(ref), 24)
    for m, (pose, size, _) in enumerate(ref):
        np.testing.assert_allclose(got[m], sphere_box_distance(c, r, pose, size), atol=1e-12)


# sessions whose scripted motion collided before the robot kept clear (found over seeds
# 97000-98011): a wide cabinet opening into the refrigerator, a pushed room door's wrist through
# its casing, a refrigerator against the front wall; and one that never collided
@pytest.mark.parametrize(
    "scenario,seed,changed",
    [
        ("cabinet-left", 97000, True),
        ("room-door", 98002, True),
        ("refrigerator", 97000, True),
        ("cabinet-right", 98000, False),
    ],
)
def test_scripted_robot_keeps_clear(spheres, scenario, seed, changed):
    cfg = load_config()
    ses = script_session(SimOptions(scenario=scenario, seed=seed, scene_seed=seed), cfg)
    drawn = build_scene(seed, cfg.scene, ses.target).door(ses.target)
    assert _worst(spheres, ses) >= -1e-3  # 1 mm: between the checked ticks
    if changed:
        assert ses.door.opening < drawn.opening
    else:
        assert ses.door.opening == drawn.opening
    assert np.isclose(ses.tl.door_q.max(), ses.door.opening)
    # the truth records what the session did
    table = door_table(ses.scene, ses.target, ses.tl.push).set_index("door_id")
    assert np.isclose(table.loc[ses.target, "opening"], ses.door.opening)


def test_refrigerator_leaves_room_in_front_of_the_cabinet():
    cfg = load_config()
    for seed in range(60):
        scene = build_scene(seed, cfg.scene)
        fridge = scene.door("refrigerator")
        side = fridge.frame[0, 3] + fridge.width / 2  # towards the front wall
        front = scene.door("cabinet_left").frame[0, 3]  # the cabinet's front plane (x)
        assert side <= max(0.9 + fridge.width / 2, front - FRIDGE_CLEAR_M) + 0.03, seed
