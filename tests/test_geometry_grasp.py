"""Frame conventions of the handle frame and gripper pose (METHOD.md, "Grasp pose")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from doorlog.geometry.grasp import (
    grasp_from_camera,
    gripper_pose,
    handle_frame,
    handle_rotation,
    inward_normal_cam,
    orientation_from_box,
)  # fmt: skip

# camera optical frame looking along odom +x from 1.2 m height: z_cam = x_odom, x_cam = -y_odom,
# y_cam = -z_odom
T_ODOM_CAM = np.array([[0, 0, 1, 0.1], [-1, 0, 0, 0.0], [0, -1, 0, 1.2], [0, 0, 0, 1.0]])


def test_normal_flip_points_away_from_the_camera():
    assert np.allclose(inward_normal_cam(np.array([0.0, 0.0, -1.0])), [0, 0, 1])
    assert np.allclose(inward_normal_cam(np.array([0.0, 0.0, 2.0])), [0, 0, 1])
    n = inward_normal_cam(np.array([0.6, 0.0, -0.8]))
    assert n[2] > 0 and np.allclose(n, [-0.6, 0, 0.8])
    # with a point of the plane: away from the camera at the origin (n . p > 0); for a plane seen
    # at a grazing angle off the optical axis the z rule would get it wrong
    p = np.array([-1.5, 0.0, 1.0])
    n = np.array([0.8, 0.0, 0.6])  # plane through p: n . p = -0.6 < 0 -> the camera is in front
    assert np.allclose(inward_normal_cam(n, p), -n)
    assert np.allclose(inward_normal_cam(n), n)  # METHOD's z rule keeps it
    assert np.allclose(inward_normal_cam(-n, np.array([0.0, 0.0, 2.0])), [0.8, 0.0, 0.6])


def test_handle_rotation_is_the_method_matrix_with_vertical_x():
    a = np.array([math.cos(0.3), math.sin(0.3), 0.0])
    r = handle_rotation(a + np.array([0, 0, 0.2]))  # z component projected away
    assert np.allclose(r, [[0, a[1], a[0]], [0, -a[0], a[1]], [1, 0, 0]])
    assert np.allclose(r[:, 0], [0, 0, 1])  # x vertical (odom z)
    assert np.allclose(r[:, 2], a)  # z = projected inward normal
    assert np.allclose(np.cross(r[:, 2], r[:, 0]), r[:, 1])  # y = z x x
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        handle_rotation(np.array([0.0, 0.0, 1.0]))


def test_gripper_is_7cm_back_and_rolled_90deg_for_horizontal_handles():
    h = handle_frame(np.array([2.0, 0.5, 1.0]), np.array([1.0, 0.0, 0.0]))
    g_v = gripper_pose(h, "vertical")
    assert np.allclose(g_v[:3, 3], [1.93, 0.5, 1.0])  # 7 cm back along z (towards the robot)
    assert np.allclose(g_v[:3, :3], h[:3, :3])
    g_h = gripper_pose(h, "horizontal")
    assert np.allclose(g_h[:3, 3], [1.93, 0.5, 1.0])
    assert np.allclose(g_h[:3, 2], h[:3, 2])  # same approach axis
    assert np.allclose(g_h[:3, 0], h[:3, 1])  # x rolled +90 deg about z: onto the old y
    assert np.allclose(g_h[:3, 0], [0, -1, 0])  # horizontal
    assert np.allclose(gripper_pose(h, "horizontal", roll_deg=0.0), g_v)


def test_grasp_from_camera_in_odom():
    # door facing the camera 2 m ahead: its fitted normal may come out either way
    for n_cam in (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])):
        c, n, h, g = grasp_from_camera(np.array([0.1, -0.2, 2.0]), n_cam, T_ODOM_CAM, "vertical")
        assert np.allclose(c, [2.1, -0.1, 1.4])
        assert np.allclose(n, [1, 0, 0])  # into the door, away from the robot
        assert np.allclose(h[:3, 3], c) and np.allclose(h[:3, 0], [0, 0, 1])
        assert np.allclose(g[:3, 3], [2.03, -0.1, 1.4])


def test_orientation_from_box_aspect():
    assert orientation_from_box(10, 10, 60, 20) == "horizontal"
    assert orientation_from_box(10, 10, 20, 60) == "vertical"
    assert orientation_from_box(10, 10, 20, 20) == "vertical"
    # with a margin a knob's near-square box is vertical whichever way it tips
    assert orientation_from_box(10, 10, 21.5, 20) == "horizontal"  # METHOD: wider than tall
    assert orientation_from_box(10, 10, 21.5, 20, aspect=1.4) == "vertical"
    assert orientation_from_box(10, 10, 24.5, 20, aspect=1.4) == "horizontal"
