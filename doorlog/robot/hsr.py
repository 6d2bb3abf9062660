"""The project's own kinematic model of the Toyota HSR (HSR-B), written from its published figures.

The table below holds the joints of the chains doorlog needs (base, torso and arm lift, arm flex and
roll, wrist flex and roll, hand, head pan and tilt, head RGB-D camera). ``urdf_string()`` turns it
into a minimal URDF (no meshes, no inertias), ``load_model()`` builds a Pinocchio model from it (or
from a user URDF) with a planar root joint ``odom -> base_footprint`` (x, y, yaw), and ``HSRModel``
gives forward kinematics of named frames. ``torso_lift_joint`` mimics ``arm_lift_joint`` x 0.5.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

HALF_PI = math.pi / 2


@dataclass(frozen=True)
class JointSpec:
    """One joint of the kinematic table (URDF semantics: origin in the parent link, then motion)."""

    name: str
    type: str  # fixed | revolute | continuous | prismatic
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 1.0
    effort: float = 100.0
    mimic: tuple[str, float, float] | None = None  # (joint, multiplier, offset)


_J = JointSpec
#: The HSR-B chain: name, type, parent, child, origin xyz / rpy, axis, limits (published figures).
JOINTS: tuple[JointSpec, ...] = (
    _J("base_footprint_joint", "fixed", "base_footprint", "base_link"),
    _J("base_roll_joint", "continuous", "base_link", "base_roll_link", velocity=2.5, effort=34.46),
    _J(
        "base_r_drive_wheel_joint",
        "continuous",
        "base_roll_link",
        "base_r_drive_wheel_link",
        (-0.11, -0.133, 0.04),
        axis=(0.0, 1.0, 0.0),
        velocity=20.8,
        effort=11.067,
    ),
    _J(
        "base_l_drive_wheel_joint",
        "continuous",
        "base_roll_link",
        "base_l_drive_wheel_link",
        (-0.11, 0.133, 0.04),
        axis=(0.0, 1.0, 0.0),
        velocity=20.8,
        effort=11.067,
    ),
    _J(
        "base_range_sensor_joint",
        "fixed",
        "base_link",
        "base_range_sensor_link",
        (0.1675, 0.0, 0.1844),
    ),
    _J(
        "torso_lift_joint",
        "prismatic",
        "base_link",
        "torso_lift_link",
        (0.0, 0.0, 0.752),
        lower=0.0,
        upper=0.345,
        velocity=0.1,
        mimic=("arm_lift_joint", 0.5, 0.0),
    ),
    _J(
        "head_pan_joint",
        "revolute",
        "torso_lift_link",
        "head_pan_link",
        lower=-3.84,
        upper=1.75,
        velocity=1.0,
    ),
    _J(
        "head_tilt_joint",
        "revolute",
        "head_pan_link",
        "head_tilt_link",
        (0.02, 0.0, 0.0),
        axis=(0.0, -1.0, 0.0),
        lower=-1.57,
        upper=0.52,
        velocity=1.0,
    ),
    _J(
        "head_rgbd_sensor_joint",
        "fixed",
        "head_tilt_link",
        "head_rgbd_sensor_link",
        (-0.079796, 0.022, 0.215172),
        (-HALF_PI, 0.0, -HALF_PI),
    ),
    # Optical frames of the registered RGB-D stream (z forward, x right, y down).
    _J(
        "head_rgbd_sensor_rgb_frame_joint",
        "fixed",
        "head_rgbd_sensor_link",
        "head_rgbd_sensor_rgb_frame",
    ),
    _J(
        "head_rgbd_sensor_depth_frame_joint",
        "fixed",
        "head_rgbd_sensor_link",
        "head_rgbd_sensor_depth_frame",
    ),
    _J(
        "arm_lift_joint",
        "prismatic",
        "base_link",
        "arm_lift_link",
        (0.0, 0.0, 0.340),
        lower=0.0,
        upper=0.69,
        velocity=0.2,
    ),
    _J(
        "arm_flex_joint",
        "revolute",
        "arm_lift_link",
        "arm_flex_link",
        (0.141, 0.078, 0.0),
        axis=(0.0, -1.0, 0.0),
        lower=-2.62,
        upper=0.0,
        velocity=1.2,
    ),
    _J(
        "arm_roll_joint",
        "revolute",
        "arm_flex_link",
        "arm_roll_link",
        (0.005, 0.0, 0.345),
        lower=-2.09,
        upper=3.84,
        velocity=2.0,
    ),
    _J(
        "wrist_flex_joint",
        "revolute",
        "arm_roll_link",
        "wrist_flex_link",
        axis=(0.0, -1.0, 0.0),
        lower=-1.92,
        upper=1.22,
        velocity=1.5,
    ),
    _J(
        "wrist_roll_joint",
        "revolute",
        "wrist_flex_link",
        "wrist_roll_link",
        lower=-1.92,
        upper=3.67,
        velocity=1.5,
    ),
    _J(
        "wrist_ft_sensor_frame_joint",
        "fixed",
        "wrist_roll_link",
        "wrist_ft_sensor_frame",
        (0.0, 0.0, 0.0735),
        (math.pi, 0.0, 0.0),
    ),
    _J(
        "hand_palm_joint",
        "fixed",
        "wrist_roll_link",
        "hand_palm_link",
        (0.012, 0.0, 0.1405),
        (0.0, 0.0, math.pi),
    ),
    _J(
        "hand_motor_joint",
        "revolute",
        "hand_palm_link",
        "hand_motor_dummy_link",
        axis=(1.0, 0.0, 0.0),
        lower=-0.798,
        upper=1.24,
        velocity=1.0,
    ),
    _J(
        "hand_l_spring_proximal_joint",
        "revolute",
        "hand_motor_dummy_link",
        "hand_l_spring_proximal_link",
        axis=(1.0, 0.0, 0.0),
        lower=0.0,
        upper=0.698,
    ),
    _J(
        "hand_r_spring_proximal_joint",
        "revolute",
        "hand_motor_dummy_link",
        "hand_r_spring_proximal_link",
        axis=(-1.0, 0.0, 0.0),
        lower=0.0,
        upper=0.698,
    ),
)

#: Joints reported on ``/hsrb/joint_states`` (as on the real robot; torso is implied by arm lift).
STATE_JOINTS: tuple[str, ...] = (
    "arm_flex_joint",
    "arm_lift_joint",
    "arm_roll_joint",
    "base_l_drive_wheel_joint",
    "base_r_drive_wheel_joint",
    "base_roll_joint",
    "hand_l_spring_proximal_joint",
    "hand_motor_joint",
    "hand_r_spring_proximal_joint",
    "head_pan_joint",
    "head_tilt_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)

ROOT_LINK = "base_footprint"
ODOM_FRAME = "odom"
CAMERA_FRAME = "head_rgbd_sensor_rgb_frame"
PALM_FRAME = "hand_palm_link"
WRENCH_FRAME = "wrist_ft_sensor_frame"
WHEEL_RADIUS = 0.04
WHEEL_TREAD = 0.266


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw (fixed axes x, y, z)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation by ``angle`` about unit ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def make_tf(rot: np.ndarray | None = None, xyz: Sequence[float] | None = None) -> np.ndarray:
    """4x4 homogeneous transform from a rotation and a translation."""
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    if xyz is not None:
        t[:3, 3] = xyz
    return t


def base_tf(x: float, y: float, yaw: float) -> np.ndarray:
    """Transform odom -> base_footprint of a planar base pose."""
    return make_tf(rpy_matrix(0.0, 0.0, yaw), (x, y, 0.0))


def urdf_string(name: str = "hsrb", joints: Iterable[JointSpec] = JOINTS) -> str:
    """A minimal URDF (links, joints, limits, mimic; no meshes or inertias) of the table."""
    joints = tuple(joints)
    links = [ROOT_LINK] + [j.child for j in joints]
    out = ['<?xml version="1.0"?>', f'<robot name="{escape(name)}">']
    out += [f'  <link name="{link}"/>' for link in links]
    for j in joints:
        out.append(f'  <joint name="{j.name}" type="{j.type}">')
        out.append(
            '    <origin xyz="{:.6f} {:.6f} {:.6f}" rpy="{:.10f} {:.10f} {:.10f}"/>'.format(
                *j.xyz, *j.rpy
            )
        )
        out.append(f'    <parent link="{j.parent}"/>')
        out.append(f'    <child link="{j.child}"/>')
        if j.type != "fixed":
            out.append('    <axis xyz="{:g} {:g} {:g}"/>'.format(*j.axis))
        if j.type in ("revolute", "prismatic"):
            out.append(
                f'    <limit lower="{j.lower}" upper="{j.upper}" effort="{j.effort}" '
                f'velocity="{j.velocity}"/>'
            )
        elif j.type == "continuous":
            out.append(f'    <limit effort="{j.effort}" velocity="{j.velocity}"/>')
        if j.mimic is not None:
            out.append(
                f'    <mimic joint="{j.mimic[0]}" multiplier="{j.mimic[1]}" offset="{j.mimic[2]}"/>'
            )
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def load_model(urdf_path: str | Path | None = None):
    """A Pinocchio model of the HSR with a planar root joint ``base`` (odom -> base_footprint).

    Built from the project's own table (``urdf_string()``) or, when given, from a user URDF.
    Mimic joints are kept as independent joints; ``HSRModel`` fills them in.
    """
    import pinocchio as pin

    xml = urdf_string() if urdf_path is None else Path(urdf_path).read_text()
    return pin.buildModelFromXML(xml, pin.JointModelPlanar())


def _mimics_from_urdf(xml: str) -> dict[str, tuple[str, float, float]]:
    import xml.etree.ElementTree as ET

    out: dict[str, tuple[str, float, float]] = {}
    for j in ET.fromstring(xml).iter("joint"):
        m = j.find("mimic")
        if m is not None and j.get("name"):
            out[j.get("name")] = (
                m.get("joint"),
                float(m.get("multiplier", 1.0)),
                float(m.get("offset", 0.0)),
            )
    return out


@dataclass(frozen=True)
class BasePose:
    """Planar pose of ``base_footprint`` in ``odom``."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def matrix(self) -> np.ndarray:
        return base_tf(self.x, self.y, self.yaw)


class HSRModel:
    """Forward kinematics of the HSR: named frame poses in ``odom`` from joints and base pose."""

    def __init__(self, urdf_path: str | Path | None = None, *, xml: str | None = None) -> None:
        """From a URDF file, a URDF string (``xml``, e.g. a log's ``/robot_description``), or
        doorlog's own table when neither is given."""
        import pinocchio as pin

        self._pin = pin
        if xml is not None:
            self.urdf = xml
        else:
            self.urdf = urdf_string() if urdf_path is None else Path(urdf_path).read_text()
        self.model = pin.buildModelFromXML(self.urdf, pin.JointModelPlanar())
        self.data = self.model.createData()
        self.mimic = _mimics_from_urdf(self.urdf)
        self._base_id = 1  # the planar root joint
        self._frame_ids = {f.name: i for i, f in enumerate(self.model.frames)}
        self.joint_names: tuple[str, ...] = tuple(
            n for n in list(self.model.names)[2:] if n not in self.mimic
        )
        self._tf_edges = self._body_edges()

    def limits(self, joint: str) -> tuple[float, float]:
        """Position limits (lower, upper) of a 1-dof joint."""
        jid = self.model.getJointId(joint)
        iq = self.model.joints[jid].idx_q
        return float(self.model.lowerPositionLimit[iq]), float(self.model.upperPositionLimit[iq])

    def q(self, joints: Mapping[str, float], base: BasePose | None = None) -> np.ndarray:
        """Pinocchio configuration vector; unknown names are ignored, mimics are applied."""
        pin, model = self._pin, self.model
        q = pin.neutral(model)
        b = base or BasePose()
        jb = model.joints[self._base_id]
        q[jb.idx_q : jb.idx_q + 4] = (b.x, b.y, math.cos(b.yaw), math.sin(b.yaw))
        values = dict(joints)
        for name, (src, mult, off) in self.mimic.items():
            values[name] = mult * values.get(src, 0.0) + off
        for name, v in values.items():
            if not model.existJointName(name):
                continue
            j = model.joints[model.getJointId(name)]
            if j.nq == 1:
                q[j.idx_q] = v
            elif j.nq == 2:
                q[j.idx_q : j.idx_q + 2] = (math.cos(v), math.sin(v))
        return q

    def fk(
        self,
        joints: Mapping[str, float],
        frames: Sequence[str] = (PALM_FRAME, CAMERA_FRAME),
        base: BasePose | None = None,
    ) -> dict[str, np.ndarray]:
        """4x4 poses in ``odom`` of the named frames (links of the URDF)."""
        pin = self._pin
        q = self.q(joints, base)
        pin.forwardKinematics(self.model, self.data, q)
        out = {}
        for name in frames:
            fid = self._frame_ids.get(name)
            if fid is None:
                raise KeyError(f"unknown frame {name!r}")
            out[name] = pin.updateFramePlacement(self.model, self.data, fid).homogeneous.copy()
        return out

    def frame_pose(
        self, joints: Mapping[str, float], frame: str, base: BasePose | None = None
    ) -> np.ndarray:
        """4x4 pose in ``odom`` of one frame."""
        return self.fk(joints, (frame,), base)[frame]

    def poses(
        self, joints: Mapping[str, float], base: BasePose | None = None
    ) -> dict[str, np.ndarray]:
        """4x4 poses in ``odom`` of every link (one FK pass)."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self.q(joints, base))
        pin.updateFramePlacements(self.model, self.data)
        o = self.data.oMf
        out = {ROOT_LINK: o[self._frame_ids[ROOT_LINK]].homogeneous.copy()}
        for _, child, _, ic, _ in self._tf_edges:
            out[child] = o[ic].homogeneous.copy()
        return out

    def _body_edges(self) -> list[tuple[str, str, int, int, bool]]:
        pin, frames = self._pin, self.model.frames
        edges = []
        for i, f in enumerate(frames):
            if f.type != pin.FrameType.BODY or f.name == ROOT_LINK:
                continue
            p, moving = f.parentFrame, False
            while p != 0 and frames[p].type != pin.FrameType.BODY:
                moving |= frames[p].type == pin.FrameType.JOINT
                p = frames[p].parentFrame
            if p != 0:  # frame 0, the universe, is no link (a root other than base_footprint)
                edges.append((frames[p].name, f.name, p, i, moving))
        return edges

    def link_edges(self) -> list[tuple[str, str]]:
        """(parent link, child link) of every link below the root: the robot's tree."""
        return [(parent, child) for parent, child, *_ in self._tf_edges]

    def link_transforms(
        self, joints: Mapping[str, float], moving: bool | None = None
    ) -> list[tuple[str, str, np.ndarray]]:
        """Parent-to-child transforms of every link below ``base_footprint`` (the robot's TF tree).

        ``moving=True`` keeps only edges across a moving joint (``/tf``), ``False`` only fixed
        ones (``/tf_static``), ``None`` all.
        """
        pin = self._pin
        q = self.q(joints)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        o = self.data.oMf
        out = []
        for parent, child, ip, ic, mv in self._tf_edges:
            if moving is not None and mv != moving:
                continue
            out.append((parent, child, (o[ip].inverse() * o[ic]).homogeneous.copy()))
        return out


def wheel_angles(distance_left: float, distance_right: float) -> tuple[float, float]:
    """Drive-wheel angles (left, right) from the distances each wheel rolled."""
    return distance_left / WHEEL_RADIUS, distance_right / WHEEL_RADIUS
