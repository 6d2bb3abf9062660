"""Handle frame and gripper goal pose (``METHOD.md``, "Grasp pose").

Handle frame: origin at the handle centroid; z along the door normal pointing into the door (in
the camera frame flipped so that its z component is positive, away from the camera), transformed
to odom and projected onto the odom x-y plane; x vertical (odom z); ``y = z x x``. With ``a`` the
projected unit normal, ``R = [[0, a_y, a_x], [0, -a_x, a_y], [1, 0, 0]]``. Gripper goal: the
handle frame moved ``standoff`` back along its z and, for a horizontal handle, rolled 90 deg about
z.
"""

from __future__ import annotations

import math

import numpy as np

HORIZONTAL, VERTICAL = "horizontal", "vertical"


def orientation_from_box(x1: float, y1: float, x2: float, y2: float, aspect: float = 1.0) -> str:
    """``horizontal`` when the box is more than ``aspect`` times wider than tall, else
    ``vertical`` (METHOD: ``aspect`` 1; above 1 a knob's near-square box is ``vertical``, no roll,
    whichever way the box's few pixels of jitter tip it)."""
    return HORIZONTAL if abs(x2 - x1) > aspect * abs(y2 - y1) else VERTICAL


def inward_normal_cam(normal_cam: np.ndarray, point_cam: np.ndarray | None = None) -> np.ndarray:
    """The door normal flipped, if needed, to point away from the camera.

    Without ``point_cam`` (METHOD's rule): its camera z component is made positive. With a point of
    the plane: ``n . point > 0`` (the camera, at the origin, is on the side ``n`` points away
    from); the two agree unless the plane is seen at a grazing angle away from the optical axis,
    where only the second is right.
    """
    n = np.asarray(normal_cam, float)
    n = n / np.linalg.norm(n)
    s = n[2] if point_cam is None else float(n @ np.asarray(point_cam, float))
    return -n if s < 0 else n


def handle_rotation(normal_odom: np.ndarray) -> np.ndarray:
    """Handle frame rotation in odom from the inward normal in odom (projected on x-y).

    Raises ``ValueError`` when the normal is (nearly) vertical: the projection is undefined.
    """
    a = np.array([normal_odom[0], normal_odom[1], 0.0], float)
    length = float(np.linalg.norm(a))
    if length < 1e-6:
        raise ValueError("door normal is vertical: no horizontal approach direction")
    a /= length
    return np.array([[0.0, a[1], a[0]], [0.0, -a[0], a[1]], [1.0, 0.0, 0.0]])


def handle_frame(centroid_odom: np.ndarray, normal_odom: np.ndarray) -> np.ndarray:
    """4x4 handle frame in odom from the handle centroid and inward door normal (both odom)."""
    t = np.eye(4)
    t[:3, :3] = handle_rotation(normal_odom)
    t[:3, 3] = centroid_odom
    return t


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def gripper_pose(
    handle: np.ndarray, orientation: str, standoff: float = 0.07, roll_deg: float = 90.0
) -> np.ndarray:
    """Gripper goal ``handle @ Trans(0, 0, -standoff) @ RotZ(roll if horizontal)``."""
    off = np.eye(4)
    off[2, 3] = -standoff
    if orientation == HORIZONTAL:
        off[:3, :3] = rot_z(math.radians(roll_deg))
    return handle @ off


def grasp_from_camera(
    centroid_cam: np.ndarray,
    normal_cam: np.ndarray,
    t_odom_cam: np.ndarray,
    orientation: str,
    standoff: float = 0.07,
    roll_deg: float = 90.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Handle centroid and inward normal in odom, handle frame and gripper pose (4x4, odom)."""
    n_cam = inward_normal_cam(normal_cam, centroid_cam)
    c_odom = t_odom_cam[:3, :3] @ np.asarray(centroid_cam, float) + t_odom_cam[:3, 3]
    n_odom = t_odom_cam[:3, :3] @ n_cam
    h = handle_frame(c_odom, n_odom)
    return c_odom, n_odom, h, gripper_pose(h, orientation, standoff, roll_deg)
