"""Whole-body IK of the HSR: reachable goals to 1 mm / 0.5 deg, unreachable ones said so."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from doorlog.geometry.grasp import gripper_pose, handle_frame
from doorlog.geometry.ik import VARIABLES, WholeBodyIK


@pytest.fixture(scope="module")
def ik() -> WholeBodyIK:
    return WholeBodyIK()


def _random_values(ik: WholeBodyIK, rng) -> np.ndarray:
    base = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-math.pi, math.pi)])
    return np.concatenate([base, rng.uniform(ik.lower[3:], ik.upper[3:])])


def _check_solution(ik: WholeBodyIK, r, goal: np.ndarray) -> None:
    assert r.reachable, (r.position_error, r.orientation_error_deg)
    assert r.position_error <= 1e-3 and r.orientation_error_deg <= 0.5
    v = r.values
    assert np.all(v[3:] >= ik.lower[3:] - 1e-9) and np.all(v[3:] <= ik.upper[3:] + 1e-9)
    assert r.joints["torso_lift_joint"] == pytest.approx(0.5 * r.joints["arm_lift_joint"])
    achieved = ik.fk(v)
    assert np.linalg.norm(achieved[:3, 3] - goal[:3, 3]) <= 1e-3


def test_reaches_forward_kinematics_goals(ik):
    rng = np.random.default_rng(0)
    times = []
    for _ in range(40):
        goal = ik.fk(_random_values(ik, rng))
        r = ik.solve(goal)
        _check_solution(ik, r, goal)
        times.append(r.seconds)
    assert np.median(times) < 0.005  # < 5 ms per pose


def test_reaches_typical_grasp_poses(ik):
    for z, yaw, orient in (
        (0.25, 0.0, "horizontal"),
        (0.75, 0.6, "vertical"),
        (1.1, -2.0, "vertical"),
    ):
        n = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        goal = gripper_pose(handle_frame(np.array([2.0, 0.5, z]), n), orient)
        _check_solution(ik, ik.solve(goal), goal)


def test_says_unreachable_out_of_reach(ik):
    n = np.array([1.0, 0.0, 0.0])
    for z in (2.3, -0.4):
        goal = gripper_pose(handle_frame(np.array([2.0, 0.0, z]), n), "vertical")
        r = ik.solve(goal)
        assert not r.reachable
        assert r.position_error > 1e-3 or r.orientation_error_deg > 0.5


def test_jacobian_matches_finite_differences(ik):
    import pinocchio as pin

    rng = np.random.default_rng(1)
    x = _random_values(ik, rng)
    x[3:] = np.clip(x[3:], ik.lower[3:] + 0.01, ik.upper[3:] - 0.01)
    m0 = pin.SE3(ik.fk(x))
    jac = ik._jacobian(x, ik.q_of(x))
    for i in range(len(VARIABLES)):
        dx = np.zeros(len(VARIABLES))
        dx[i] = 1e-6
        num = pin.log6(m0.actInv(pin.SE3(ik.fk(x + dx)))).vector / 1e-6
        assert np.allclose(num, jac[:, i], atol=1e-4), VARIABLES[i]


def test_user_urdf_gives_the_same_kinematics(shared, ik):
    user = WholeBodyIK(shared / "robots" / "hsrb4s.urdf")
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = _random_values(ik, rng)
        assert np.allclose(user.fk(x), ik.fk(x), atol=1e-5)
    goal = ik.fk(_random_values(ik, rng))
    _check_solution(user, user.solve(goal), goal)


def test_speed_of_warm_solves(ik):
    rng = np.random.default_rng(3)
    goals = [ik.fk(_random_values(ik, rng)) for _ in range(20)]
    t0 = time.perf_counter()
    for g in goals:
        ik.solve(g)
    assert (time.perf_counter() - t0) / len(goals) < 0.005
