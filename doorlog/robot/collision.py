"""The HSR's collision model as spheres on its URDF links, placed by Pinocchio forward kinematics.

The published HSR URDF's collision meshes are not distributed, so each link's volume is a few
spheres in that link's frame, written from the robot's published figures (base 430 mm across and
about 34 cm high, arm links about 10 cm thick). Spheres make every distance a closed form: to a
box (:func:`sphere_box_distance`) and to a point map (a KD-tree query minus the radius).

The spheres of ``HOLDING_LINKS`` (the hand around the handle) touch the door by design: they are
left out of the door-panel check and kept in the scene check. The base's low spheres (the
``footprint``) must also stay on floor the camera saw (:mod:`doorlog.manip.scene_map`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HOLDING_LINKS: tuple[str, ...] = ("hand_palm_link",)
FOOTPRINT_LINK = "base_link"  # its spheres below FOOTPRINT_TOP_M are the base on the floor
FOOTPRINT_TOP_M = 0.35


@dataclass(frozen=True)
class LinkSphere:
    link: str
    centre: tuple[float, float, float]  # in the link frame, m
    radius: float  # m


def _base_spheres() -> list[LinkSphere]:
    """The base cylinder (radius 0.215 m, 0.06-0.34 m high): a core and a ring of eight."""
    out = [LinkSphere("base_link", (0.0, 0.0, 0.2), 0.14)]
    for k in range(8):
        a = 2 * math.pi * k / 8
        out.append(LinkSphere("base_link", (0.12 * math.cos(a), 0.12 * math.sin(a), 0.17), 0.095))
    return out


#: The HSR-B's spheres (link frames as in doorlog.robot.hsr.JOINTS and the public URDF).
HSR_SPHERES: tuple[LinkSphere, ...] = (
    *_base_spheres(),
    # the fixed body column above the base, and the telescoping torso with the head on it
    LinkSphere("base_link", (-0.02, 0.0, 0.42), 0.1),
    LinkSphere("base_link", (-0.02, 0.0, 0.58), 0.1),
    LinkSphere("torso_lift_link", (-0.02, 0.0, -0.1), 0.1),
    LinkSphere("torso_lift_link", (-0.02, 0.0, 0.03), 0.1),
    LinkSphere("head_tilt_link", (0.0, 0.0, 0.12), 0.13),
    # the shoulder block from the column to the flex joint
    LinkSphere("arm_lift_link", (0.03, 0.02, 0.0), 0.09),
    LinkSphere("arm_lift_link", (0.12, 0.07, 0.0), 0.075),
    # the arm, 0.345 m from flex to roll joint
    *(LinkSphere("arm_flex_link", (0.0, 0.0, z), 0.06) for z in (0.06, 0.15, 0.24, 0.32)),
    LinkSphere("wrist_flex_link", (0.0, 0.0, 0.0), 0.055),
    LinkSphere("wrist_roll_link", (0.0, 0.0, 0.07), 0.05),
    # the hand: palm and the finger roots (the fingers close round the handle)
    LinkSphere("hand_palm_link", (0.0, 0.0, -0.01), 0.05),
    LinkSphere("hand_palm_link", (0.0, 0.0, 0.04), 0.04),
)


class RobotSpheres:
    """Sphere centres in odom for a configuration of :class:`doorlog.geometry.ik.WholeBodyIK`.

    Spheres on links the model lacks are dropped (``missing`` names those links)."""

    def __init__(self, ik, spheres: tuple[LinkSphere, ...] = HSR_SPHERES) -> None:
        self.ik = ik
        self.pin = ik.pin
        self.data = ik.model.createData()
        model = ik.model
        kept = [s for s in spheres if model.existFrame(s.link)]
        self.missing = sorted({s.link for s in spheres} - {s.link for s in kept})
        if not kept:
            raise ValueError("the robot model has none of the collision model's links")
        links = sorted({s.link for s in kept})
        self._fids = [model.getFrameId(name) for name in links]
        index = {name: i for i, name in enumerate(links)}
        self._link_of = np.array([index[s.link] for s in kept])
        self._local = np.array([s.centre for s in kept], float)
        self.radii = np.array([s.radius for s in kept], float)
        self.links = np.array([s.link for s in kept])
        self.holding = np.isin(self.links, HOLDING_LINKS)
        self.footprint = (self.links == FOOTPRINT_LINK) & (self._local[:, 2] < FOOTPRINT_TOP_M)

    def __len__(self) -> int:
        return len(self.radii)

    @property
    def footprint_radius(self) -> float:
        """The base's radius on the floor (its low spheres' reach from the base frame's axis)."""
        fp = self.footprint
        return float(np.max(np.linalg.norm(self._local[fp, :2], axis=1) + self.radii[fp]))

    def centres(self, values: np.ndarray) -> np.ndarray:
        """``(N, 3)`` sphere centres for one variable vector (``VARIABLES`` order)."""
        pin, model, data = self.pin, self.ik.model, self.data
        pin.forwardKinematics(model, data, self.ik.q_of(np.asarray(values, float)))
        rot = np.empty((len(self._fids), 3, 3))
        pos = np.empty((len(self._fids), 3))
        for i, fid in enumerate(self._fids):
            m = pin.updateFramePlacement(model, data, fid)
            rot[i], pos[i] = m.rotation, m.translation
        li = self._link_of
        return np.einsum("nij,nj->ni", rot[li], self._local) + pos[li]


def sphere_box_distance(
    centres: np.ndarray, radii: np.ndarray, box_pose: np.ndarray, size: np.ndarray
) -> np.ndarray:
    """Signed distance of spheres to a box (``box_pose`` 4x4 at its centre, full ``size``):
    negative inside (the depth of the deepest point). Stacked boxes (``box_pose`` (M, 4, 4),
    ``size`` (M, 3)) give (M, N)."""
    pose = np.asarray(box_pose, float)
    rel = np.asarray(centres, float) - pose[..., None, :3, 3]
    local = rel @ pose[..., :3, :3]
    q = np.abs(local) - np.asarray(size, float)[..., None, :] / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside - radii
