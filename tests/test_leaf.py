"""The hinge from a turning leaf's planes, among static distractors (``doorlog.manip.leaf``)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from doorlog.geometry.grasp import rot_z
from doorlog.manip.leaf import leaf_agrees, leaf_hinge, leaf_result


def _rows(stamps, normals, centroids) -> pd.DataFrame:
    n, c = np.asarray(normals), np.asarray(centroids)
    return pd.DataFrame(
        {
            "stamp_ns": stamps,
            "normal_odom_x": n[:, 0],
            "normal_odom_y": n[:, 1],
            "normal_odom_z": n[:, 2],
            "centroid_odom_x": c[:, 0],
            "centroid_odom_y": c[:, 1],
            "centroid_odom_z": c[:, 2],
        }  # fmt: skip
    )


def _scene(sign: float, rng: np.random.Generator, with_leaf: bool = True) -> pd.DataFrame:
    """A leaf (front at x = 2, inward normal +x, hinge at y = 0.9) turning 0..70 deg with
    noisy planes, a wall facing +y seen in every frame and the closed neighbour door."""
    n0, hinge = np.array([1.0, 0.0, 0.0]), np.array([2.0, 0.9, 1.0])
    leaf_centre = np.array([2.0, 0.65, 1.0])
    stamps, normals, centroids = [], [], []
    for k, q in enumerate(np.linspace(0.0, math.radians(70), 120)):
        r = rot_z(sign * q)
        frame = [(np.array([0.0, 1.0, 0.0]), np.array([1.4, 2.0, 1.1]))]  # wall
        frame.append((n0, np.array([2.0, 0.2, 0.9])))  # the closed neighbour
        if with_leaf:
            frame.append((r @ n0, hinge + r @ (leaf_centre - hinge)))
        for n, c in frame:
            tilt = rot_z(math.radians(rng.normal(0, 0.5)))
            stamps.append(k * 66_000_000)
            normals.append(tilt @ n)
            centroids.append(c + rng.normal(0, 0.005, 3))
    return _rows(stamps, normals, centroids)


def test_the_hinge_and_angles_of_a_turning_leaf():
    rng = np.random.default_rng(0)
    handle = np.array([1.95, 0.5, 1.0])  # 5 cm in front of the face, 0.4 m from the hinge
    for sign in (1.0, -1.0):
        fit = leaf_hinge(_scene(sign, rng), handle, np.array([1.0, 0.0, 0.0]), standoff=0.05)
        assert fit.status == "ok"
        assert np.linalg.norm(fit.hinge[:2] - [2.0, 0.9]) < 0.01
        assert abs(fit.radius - math.hypot(0.4, 0.05)) < 0.01
        assert fit.axis[2] == sign  # the opening turns positively about the axis
        assert fit.angle.max() > math.radians(65) and fit.angle.min() > -math.radians(2)
        # the angles follow the leaf (the frames between 8 and 70 deg)
        truth = np.linspace(0.0, math.radians(70), 120)[(fit.stamp_ns // 66_000_000)]
        assert np.median(np.abs(fit.angle - truth)) < math.radians(1.0)


def test_static_planes_alone_give_no_hinge():
    rng = np.random.default_rng(1)
    fit = leaf_hinge(
        _scene(1.0, rng, with_leaf=False), [1.95, 0.5, 1.0], [1.0, 0.0, 0.0], standoff=0.05
    )
    assert fit.status != "ok" and "agree" in fit.status
    assert leaf_hinge(_scene(1.0, rng).iloc[:0], [0, 0, 1], [1, 0, 0]).status.startswith("no ")


def test_a_plane_agreeing_before_the_leaf_got_there_is_not_the_leaf():
    """A wall at right angles that happens to meet the hinge line, seen in four frames before
    the door moved, agrees at 88 deg; a leaf opens, so those frames are dropped."""
    rng = np.random.default_rng(3)
    planes = _scene(1.0, rng)
    hinge = np.array([2.0, 0.9, 1.0])
    wall = _rows([k * 66_000_000 for k in (2, 6, 9, 14)], [rot_z(math.radians(88)) @ [1, 0, 0]] * 4,
                 [hinge + [0.3, 0.0, 0.0]] * 4)  # fmt: skip
    fit = leaf_hinge(pd.concat([planes, wall]), [1.95, 0.5, 1.0], [1.0, 0.0, 0.0], standoff=0.05)
    assert fit.status == "ok" and np.linalg.norm(fit.hinge[:2] - hinge[:2]) < 0.01
    early = fit.angle[fit.stamp_ns <= 14 * 66_000_000]
    assert early.size and early.max() < math.radians(12)  # none of the wall's frames


def test_the_leaf_decides_a_hidden_handles_door():
    """``leaf_result`` turns the leaf's hinge into the revolute ``articulation.json`` holds, and
    a handle-track fit with its hinge near the leaf's is left as it is (``leaf_agrees``)."""
    from doorlog.articulation import models as m
    from doorlog.outputs import ArticulationResult

    rng = np.random.default_rng(2)
    handle = np.array([1.95, 0.5, 1.0])
    fit = leaf_hinge(_scene(1.0, rng), handle, np.array([1.0, 0.0, 0.0]), standoff=0.05)
    leaf = fit.summary(handle)
    track = {"status": "ok", "model": "prismatic", "n": 12, "posterior": {"prismatic": 1.0},
             "bic": {}, "params": {}, "warnings": []}  # fmt: skip
    assert not leaf_agrees(leaf, track, 0.03)
    res = ArticulationResult.from_json(leaf_result(leaf, handle, track))
    assert (res.model, res.decided_by) == ("revolute", "leaf") and "track alone" in res.warnings[0]
    model = m.model_from_params("revolute", res.params)
    assert np.allclose(model.center[:2], fit.hinge[:2]) and model.center[2] == handle[2]
    # the model reproduces the closed handle at angle 0 and turns it by the leaf's angles
    assert np.allclose(model.predict(np.array([0.0]))[0], handle, atol=1e-9)
    moved = model.predict(np.array([math.radians(60)]))[0]
    assert np.isclose(np.linalg.norm((moved - fit.hinge)[:2]), fit.radius)
    near = {"model": "revolute", "params": {"center": (fit.hinge + [0.02, 0.0, 0.0]).tolist()}}
    assert leaf_agrees(leaf, near, 0.03) and not leaf_agrees(leaf, near, 0.01)
