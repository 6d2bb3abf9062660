"""TSR displacement and distance on hand-computed poses; door TSRs from known models."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from doorlog.tsr import TSR, TSRChain, drawer_tsr, hinge_tsr, rpy_from_matrix, transform_from_xyzrpy


def pose(xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return transform_from_xyzrpy([*xyz, *rpy])


def test_rpy_convention_matches_scipy_extrinsic_xyz():
    rpy = np.array([0.3, -0.4, 2.5])
    r = Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic x, y, z == Rz Ry Rx
    np.testing.assert_allclose(pose(rpy=rpy)[:3, :3], r, atol=1e-12)
    np.testing.assert_allclose(rpy_from_matrix(r), rpy, atol=1e-12)


BW = np.array([[-0.1, 0.1], [0, 0], [0, 0.2], [0, 0], [-0.2, 0.2], [0, 0]])


@pytest.mark.parametrize(
    "d, expected",
    [
        ((0.05, 0, 0.1, 0, 0.1, 0), np.zeros(6)),  # inside
        ((0.3, 0, 0.1, 0, 0, 0), [0.2, 0, 0, 0, 0, 0]),  # above x max
        ((-0.25, 0, 0.1, 0, 0, 0), [-0.15, 0, 0, 0, 0, 0]),  # below x min
        ((0, 0.07, 0.1, 0, 0, 0), [0, 0.07, 0, 0, 0, 0]),  # y bound is a point
        ((0, 0, -0.05, 0, 0, 0), [0, 0, -0.05, 0, 0, 0]),  # below z min
        ((0, 0, 0.1, 0.3, 0, 0), [0, 0, 0, 0.3, 0, 0]),  # roll
        ((0, 0, 0.1, 0, 0.5, 0), [0, 0, 0, 0, 0.3, 0]),  # pitch above
        ((0, 0, 0.1, 0, 0, -0.4), [0, 0, 0, 0, 0, -0.4]),  # yaw
    ],
)
def test_excess_each_bound(d, expected):
    t0_w = pose((1, 2, 0.5), (0, 0, np.pi / 3))
    tw_e = pose((0, 0, 0.07), (0, 0, np.pi / 2))
    tsr = TSR(t0_w, tw_e, BW)
    t0_s = t0_w @ pose(d[:3], d[3:]) @ tw_e
    np.testing.assert_allclose(tsr.displacement(t0_s), d, atol=1e-12)
    np.testing.assert_allclose(tsr.excess(t0_s), expected, atol=1e-12)
    assert tsr.distance(t0_s) == pytest.approx(np.linalg.norm(expected), abs=1e-12)


def test_rotation_bounds_across_pi():
    bw = np.zeros((6, 2))
    bw[5] = (3.0, np.pi)  # yaw up to pi
    tsr = TSR(Bw=bw)
    # yaw -3.1 is 3.1832 modulo 2 pi: 0.0416 past pi, not 6.1 below 3.0
    assert tsr.distance(pose(rpy=(0, 0, -3.1))) == pytest.approx(2 * np.pi - 3.1 - np.pi, abs=1e-12)
    assert tsr.distance(pose(rpy=(0, 0, 3.05))) == pytest.approx(0, abs=1e-12)
    assert tsr.distance(pose(rpy=(0, 0, 2.9))) == pytest.approx(0.1, abs=1e-12)
    bw = np.zeros((6, 2))
    bw[3] = (-np.pi, -3.0)
    tsr = TSR(Bw=bw)
    # roll 3.1 is -3.1832 modulo 2 pi: 0.0416 below -pi, not 6.1 above -3.0
    np.testing.assert_allclose(tsr.excess(pose(rpy=(3.1, 0, 0)))[3], -(np.pi - 3.1), atol=1e-12)
    assert tsr.contains(pose(rpy=(-3.05, 0, 0)))
    # full-circle bounds accept any angle
    bw[3] = (-np.pi, np.pi)
    assert TSR(Bw=bw).contains(pose(rpy=(3.14159, 0, 0)))


def test_rotation_weight_and_sampling():
    bw = np.array([[0, 1], [0, 0], [0, 0], [0, 0], [0, 0], [-0.5, 0.5]])
    tsr = TSR(Bw=bw)
    assert tsr.distance(pose((0, 0.3, 0), (0, 0, 0.9)), rot_weight=0.5) == pytest.approx(
        np.hypot(0.3, 0.2)
    )
    rng = np.random.default_rng(1)
    samples = [tsr.sample(rng) for _ in range(200)]
    assert all(tsr.contains(s, 1e-9) for s in samples)
    xs = np.array([s[0, 3] for s in samples])
    assert xs.min() < 0.05 and xs.max() > 0.95
    far = pose((2, 0.5, 0), (0, 0, 1.0))
    assert tsr.contains(tsr.project(far), 1e-9)


def handle_frame(a, p):
    """METHOD.md's handle frame for a projected inward normal a (x vertical)."""
    ax, ay = a[0], a[1]
    t = np.eye(4)
    t[:3, :3] = np.array([[0, ay, ax], [0, -ax, ay], [1, 0, 0]])
    t[:3, 3] = p
    return t


def test_drawer_tsr_from_known_model():
    h = handle_frame(np.array([0.0, 1.0, 0.0]), [1.0, 2.0, 0.6])  # drawer front faces -y
    door = drawer_tsr(h, 0.4)
    pulled = h.copy()
    pulled[:3, 3] -= 0.25 * h[:3, 2]  # pulled 25 cm out (towards the robot, -z)
    assert door.constraint.distance(pulled) == pytest.approx(0, abs=1e-12)
    over = h.copy()
    over[:3, 3] -= 0.5 * h[:3, 2]
    assert door.constraint.distance(over) == pytest.approx(0.1, abs=1e-12)
    pushed = h.copy()
    pushed[:3, 3] += 0.02 * h[:3, 2]
    assert door.constraint.distance(pushed) == pytest.approx(0.02, abs=1e-12)
    assert door.goal.distance(door.pose_at(1.0)) == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(door.pose_at(1.0)[:3, 3], [1.0, 2.0 - 0.4, 0.6], atol=1e-12)


@pytest.mark.parametrize("side", [-1, 1])
def test_hinge_tsr_from_known_model(side):
    # door normal into the door along +x: the robot stands at -x and pulls towards itself
    hp = np.array([2.0, 0.0, 0.9])
    h = handle_frame(np.array([1.0, 0.0, 0.0]), hp)
    hinge = hp + np.array([0, 0.6 * side, -0.9])  # hinge line 60 cm to the side, on the floor
    door = hinge_tsr(h, hinge, np.pi / 2)
    # hinge frame y is odom -y: a hinge at odom +y puts the handle at positive y of the hinge
    # frame, so the opening is a negative roll (METHOD.md), and vice versa
    expected_sign = -side
    assert np.sign(door.amount) == expected_sign
    # the true door motion: rotate the handle about the vertical hinge line, opening towards -x
    for theta in (0.2, 0.9, np.pi / 2):
        rz = Rotation.from_rotvec([0, 0, -side * theta]).as_matrix()
        moved = np.eye(4)
        moved[:3, :3] = rz @ h[:3, :3]
        moved[:3, 3] = np.array([hinge[0], hinge[1], hp[2]]) + rz @ (
            hp - [hinge[0], hinge[1], hp[2]]
        )
        assert moved[0, 3] < hp[0]  # towards the robot
        assert door.constraint.distance(moved) == pytest.approx(0, abs=1e-9)
        np.testing.assert_allclose(door.pose_at(theta / (np.pi / 2)), moved, atol=1e-9)
    assert door.goal.distance(door.pose_at(1.0)) == pytest.approx(0, abs=1e-9)
    # pushing the door (the wrong way) by 0.1 rad is 0.1 outside
    rz = Rotation.from_rotvec([0, 0, side * 0.1]).as_matrix()
    wrong = np.eye(4)
    wrong[:3, :3] = rz @ h[:3, :3]
    wrong[:3, 3] = np.array([hinge[0], hinge[1], hp[2]]) + rz @ (hp - [hinge[0], hinge[1], hp[2]])
    assert door.constraint.distance(wrong) == pytest.approx(0.1, abs=1e-9)


def test_chain_reproduces_arc_then_slide():
    arc = TSR(
        np.eye(4),
        pose((1, 0, 0)),
        np.array([[0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, np.pi / 2]]),
    )
    slide = TSR(np.eye(4), np.eye(4), np.array([[0, 0.5], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0]]))
    chain = TSRChain([arc, slide])
    p = chain.pose_at([[0, 0, 0, 0, 0, 0.3], [0.2, 0, 0, 0, 0, 0]])
    np.testing.assert_allclose(p[:3, 3], [1.2 * np.cos(0.3), 1.2 * np.sin(0.3), 0], atol=1e-12)
    assert chain.distance(p) < 1e-5
    up = p.copy()
    up[2, 3] += 0.1
    assert chain.distance(up) == pytest.approx(0.1, abs=1e-4)
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert chain.distance(chain.sample(rng)) < 1e-4
