"""Door force model and the wrist force-torque sensor.

Generalised resistance of a door to opening (Nm for hinged doors, N for drawers): Coulomb friction,
viscous damping and a self-closing spring; a latched door, a magnetic catch or a push door pulled
against its stop resist until released. The sensor reports the wrench the environment applies to
the hand, in ``wrist_ft_sensor_frame``, plus the hand's weight, a per-session bias and noise.
"""

from __future__ import annotations

import numpy as np

from doorlog.sim.config import WrenchConfig
from doorlog.sim.scene import Door

GRAVITY = 9.81


def door_resistance(door: Door, q: np.ndarray, qdot: np.ndarray, cfg: WrenchConfig) -> np.ndarray:
    """Generalised force resisting the opening motion (same sign as the opening direction)."""
    smooth = np.tanh(qdot / 0.02)
    if door.joint == "prismatic":
        return cfg.drawer_friction * smooth + 2.0 * cfg.door_damping * qdot
    return cfg.door_friction * smooth + cfg.door_damping * qdot + cfg.door_spring * q


def handle_force(door: Door, q: np.ndarray, qdot: np.ndarray, cfg: WrenchConfig) -> np.ndarray:
    """Force (N) the door applies to a hand at the handle, against the opening motion."""
    gen = door_resistance(door, q, qdot, cfg)
    if door.joint == "prismatic":
        return gen
    return gen / max(door.radius(), 1e-3)


def lever_torque(angle: np.ndarray, blocked: np.ndarray, cfg: WrenchConfig) -> np.ndarray:
    """Torque (Nm, about the turn) resisting a lever or knob turned by ``angle`` (rad).

    Turned the right way: preload plus return spring; the wrong way (``blocked``): a stiff stop.
    """
    a = np.abs(angle)
    right = np.where(a > 1e-4, cfg.lever_preload + cfg.lever_stiffness * a, 0.0)
    wrong = cfg.lever_preload * (a > 1e-4) + cfg.blocked_stiffness * a
    return np.where(blocked, wrong, right) * np.sign(angle)


def sensor_wrench(
    force_odom: np.ndarray,
    torque_odom: np.ndarray,
    sensor_rot: np.ndarray,
    bias: np.ndarray,
    cfg: WrenchConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sensor readings ``(N, 6)`` (force, torque in the sensor frame).

    ``force_odom``/``torque_odom`` ``(N, 3)``: contact wrench on the hand in odom (torque about the
    sensor origin); ``sensor_rot`` ``(N, 3, 3)``: sensor orientation in odom. The hand's weight
    acts at ``hand_com`` below the sensor along its -z (the palm's approach axis).
    """
    rt = np.transpose(sensor_rot, (0, 2, 1))
    f = np.einsum("nij,nj->ni", rt, force_odom)
    t = np.einsum("nij,nj->ni", rt, torque_odom)
    g = np.einsum("nij,j->ni", rt, np.array([0.0, 0.0, -cfg.hand_mass * GRAVITY]))
    com = np.array([0.0, 0.0, -cfg.hand_com])
    f = f + g
    t = t + np.cross(com, g)
    n = len(f)
    noise = np.concatenate(
        [rng.normal(0, cfg.noise_force, (n, 3)), rng.normal(0, cfg.noise_torque, (n, 3))], axis=1
    )
    return np.concatenate([f, t], axis=1) + bias + noise
