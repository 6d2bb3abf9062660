"""Door TSRs from a fitted articulation model (``../shared/METHOD.md``).

Drawer: ``T0_w`` at the initial handle frame, constraint ``z in [-d, 0]`` (pull along -z, out of
the door), goal ``z = -d``. Hinged door: ``T0_w`` at the hinge with the initial handle frame's
orientation (x vertical, z into the door), constraint ``roll in [0, phi]`` when the handle is at
negative y of the hinge frame, ``[-phi, 0]`` when at positive y; goal ``roll = +-phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from doorlog.tsr.tsr import TSR, inv


@dataclass
class DoorTSR:
    """The constraint TSR of an opening, its goal TSR, and how far the opening goes."""

    kind: str  # prismatic or revolute
    constraint: TSR
    goal: TSR
    amount: float  # metres (drawer) or radians (hinge), signed along the constrained axis
    axis_index: int  # which displacement component moves: 2 (z) or 3 (roll)

    def pose_at(self, fraction: float) -> np.ndarray:
        """End-effector pose after ``fraction`` (0..1) of the opening."""
        d = np.zeros(6)
        d[self.axis_index] = fraction * self.amount
        return self.constraint.pose_at(d)


def drawer_tsr(
    t0_handle: np.ndarray,
    distance: float,
    t_handle_e: np.ndarray | None = None,
    direction: np.ndarray | None = None,
) -> DoorTSR:
    """Drawer opening by ``distance`` metres along -z of the handle frame ``t0_handle`` (4x4).

    With a fitted pull ``direction`` the TSR frame's z is turned onto ``-direction`` (x kept as
    vertical as possible) and ``t_handle_e`` re-expressed in it.
    """
    tw_e = np.eye(4) if t_handle_e is None else t_handle_e
    if direction is not None:
        z = -np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        x = t0_handle[:3, 0] - (t0_handle[:3, 0] @ z) * z
        x /= np.linalg.norm(x)
        frame = np.eye(4)
        frame[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        frame[:3, 3] = t0_handle[:3, 3]
        tw_e = inv(frame) @ t0_handle @ tw_e
        t0_handle = frame
    bw = np.zeros((6, 2))
    bw[2] = (-distance, 0.0)
    goal = np.zeros((6, 2))
    goal[2] = (-distance, -distance)
    return DoorTSR("prismatic", TSR(t0_handle, tw_e, bw), TSR(t0_handle, tw_e, goal), -distance, 2)


def hinge_tsr(
    t0_handle: np.ndarray,
    hinge_point: np.ndarray,
    angle: float,
    t_handle_e: np.ndarray | None = None,
    axis: np.ndarray | None = None,
    push: bool = False,
) -> DoorTSR:
    """Hinged door opening by ``angle`` rad about the hinge line through ``hinge_point``.

    The sign of the roll follows METHOD.md for a door pulled open; ``push`` reverses it.

    ``t0_handle`` is the initial handle frame (x vertical, z into the door). The hinge frame has the
    handle frame's orientation (for a hinge ``axis`` that is not vertical, x is turned onto the
    axis) and its origin on the hinge line level with the handle.
    """
    t0_w = np.eye(4)
    t0_w[:3, :3] = t0_handle[:3, :3]
    if axis is not None:
        x = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        if x @ t0_handle[:3, 0] < 0:
            x = -x
        z = t0_handle[:3, 2] - (t0_handle[:3, 2] @ x) * x
        z /= np.linalg.norm(z)
        t0_w[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    p = np.asarray(hinge_point, dtype=float)
    x_axis = t0_w[:3, 0]
    # origin on the hinge line, level with the handle (along the frame's x)
    p = p + x_axis * float(x_axis @ (t0_handle[:3, 3] - p))
    t0_w[:3, 3] = p
    t_handle_e = np.eye(4) if t_handle_e is None else t_handle_e
    tw_e = inv(t0_w) @ t0_handle @ t_handle_e
    y = float((inv(t0_w) @ t0_handle)[1, 3])
    sign = (1.0 if y < 0 else -1.0) * (-1.0 if push else 1.0)
    bw = np.zeros((6, 2))
    bw[3] = sorted((0.0, sign * angle))
    goal = np.zeros((6, 2))
    goal[3] = (sign * angle, sign * angle)
    return DoorTSR("revolute", TSR(t0_w, tw_e, bw), TSR(t0_w, tw_e, goal), sign * angle, 3)
