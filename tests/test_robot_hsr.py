"""The project's HSR model: its URDF, Pinocchio FK, mimic joint and agreement with the published
URDF (read from ../shared when present)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from doorlog.robot import JOINTS, STATE_JOINTS, BasePose, HSRModel, load_model, urdf_string
from doorlog.robot.hsr import axis_angle_matrix, make_tf, rpy_matrix

SHARED_URDF = Path(__file__).resolve().parents[2] / "shared" / "robots" / "hsrb4s.urdf"
FRAMES = ("hand_palm_link", "wrist_ft_sensor_frame",
          "head_rgbd_sensor_link", "arm_flex_link")  # fmt: skip


def _random_joints(model: HSRModel, rng: np.random.Generator) -> dict[str, float]:
    out = {}
    for name in model.joint_names:
        if "wheel" in name or name == "base_roll_joint":
            out[name] = float(rng.uniform(-3, 3))
        else:
            lo, hi = model.limits(name)
            out[name] = float(rng.uniform(lo, hi))
    return out


def test_urdf_string_is_well_formed_and_has_the_chain():
    root = ET.fromstring(urdf_string())
    names = {j.get("name") for j in root.iter("joint")}
    for j in ("arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint",
              "wrist_roll_joint", "head_pan_joint", "head_tilt_joint", "torso_lift_joint"):  # fmt: skip
        assert j in names
    torso = next(j for j in root.iter("joint") if j.get("name") == "torso_lift_joint")
    mimic = torso.find("mimic")
    assert mimic.get("joint") == "arm_lift_joint" and float(mimic.get("multiplier")) == 0.5
    links = {lk.get("name") for lk in root.iter("link")}
    assert {"base_footprint", "hand_palm_link", "head_rgbd_sensor_rgb_frame"} <= links
    assert set(STATE_JOINTS) <= names


def test_load_model_planar_base():
    model = load_model()
    assert model.names[1] == "root_joint" or model.joints[1].nq == 4
    assert model.existFrame("hand_palm_link")


def test_fk_matches_manual_chain_and_mimic():
    """FK through Pinocchio equals a product of the table's transforms written out by hand."""
    m = HSRModel()
    rng = np.random.default_rng(1)
    spec = {j.child: j for j in JOINTS}
    for _ in range(5):
        js = _random_joints(m, rng)
        base = BasePose(*rng.uniform(-2, 2, 2), float(rng.uniform(-3, 3)))
        vals = dict(js, torso_lift_joint=0.5 * js["arm_lift_joint"])
        for frame in ("hand_palm_link", "head_rgbd_sensor_rgb_frame"):
            chain, link = [], frame
            while link in spec:
                chain.append(spec[link])
                link = spec[link].parent
            t = base.matrix()
            for j in reversed(chain):
                t = t @ make_tf(rpy_matrix(*j.rpy), j.xyz)
                v = vals.get(j.name, 0.0)
                if j.type in ("revolute", "continuous"):
                    t = t @ make_tf(axis_angle_matrix(j.axis, v))
                elif j.type == "prismatic":
                    t = t @ make_tf(None, np.asarray(j.axis) * v)
            np.testing.assert_allclose(m.frame_pose(js, frame, base), t, atol=1e-9)


def test_camera_frame_is_optical():
    m = HSRModel()
    cam = m.frame_pose({"head_tilt_joint": 0.0}, "head_rgbd_sensor_rgb_frame")
    np.testing.assert_allclose(cam[:3, 2], [1, 0, 0], atol=1e-9)  # z forward
    np.testing.assert_allclose(cam[:3, 0], [0, -1, 0], atol=1e-9)  # x right
    np.testing.assert_allclose(cam[:3, 1], [0, 0, -1], atol=1e-9)  # y down
    up = m.frame_pose({"arm_lift_joint": 0.4}, "head_rgbd_sensor_rgb_frame")
    assert up[2, 3] - cam[2, 3] == pytest.approx(0.2)  # torso follows arm lift x 0.5


def test_link_transforms_compose_to_fk():
    m = HSRModel()
    js = _random_joints(m, np.random.default_rng(2))
    edges = {c: (p, t) for p, c, t in m.link_transforms(js)}
    t, link = np.eye(4), "hand_palm_link"
    while link != "base_footprint":
        p, e = edges[link]
        t = e @ t
        link = p
    np.testing.assert_allclose(t, m.frame_pose(js, "hand_palm_link"), atol=1e-9)
    moving = {c for _, c, _ in m.link_transforms(js, moving=True)}
    static = {c for _, c, _ in m.link_transforms(js, moving=False)}
    assert "arm_flex_link" in moving and "hand_palm_link" in static and not moving & static


@pytest.mark.skipif(not SHARED_URDF.is_file(), reason="../shared/robots/hsrb4s.urdf not present")
def test_agrees_with_published_urdf():
    ours, ref = HSRModel(), HSRModel(SHARED_URDF)
    rng = np.random.default_rng(3)
    for _ in range(10):
        js = _random_joints(ours, rng)
        base = BasePose(0.3, -0.2, float(rng.uniform(-math.pi, math.pi)))
        a, b = ours.fk(js, FRAMES, base), ref.fk(js, FRAMES, base)
        for f in FRAMES:
            np.testing.assert_allclose(a[f], b[f], atol=1e-8, err_msg=f)
    for name in ours.joint_names:
        if (
            ref.model.existJointName(name)
            and ours.model.joints[ours.model.getJointId(name)].nq == 1
        ):
            assert ours.limits(name) == pytest.approx(ref.limits(name))
