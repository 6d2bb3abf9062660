"""Simulator settings: typed dataclasses whose defaults equal ``configs/simulator.yaml``.

``load_config(path)`` reads a YAML file (any subset of the sections below) over the defaults; an
unknown section or key, or a value of the wrong type, raises :class:`~doorlog.errors.ConfigError`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from doorlog.config import from_dict, load_yaml
from doorlog.errors import ConfigError
from doorlog.resources import configs_dir


@dataclass
class CameraConfig:
    """Head RGB-D camera (Xtion-like), registered depth, ROS optical frame."""

    width: int = 640
    height: int = 480
    fx: float = 537.0
    fy: float = 537.0
    cx: float = 319.5
    cy: float = 239.5
    fps: float = 15.0
    min_range: float = 0.4
    max_range: float = 6.0


@dataclass
class DepthNoiseConfig:
    """Structured-light depth model: axial noise ``a + b (z - 0.4)^2``, disparity steps, dropouts."""

    sigma_a: float = 0.0012
    sigma_b: float = 0.0019
    baseline: float = 0.075
    disparity_step: float = 0.125
    edge_jump: float = 0.05
    p_edge: float = 0.7
    grazing_cos: float = 0.15
    dark_luma: float = 0.1
    p_dark: float = 0.8
    specular_cos: float = 0.85
    p_specular: float = 0.7
    p_random: float = 0.003


@dataclass
class RGBNoiseConfig:
    """Colour sensor: Gaussian pixel noise (0-255 scale) and vignetting."""

    sigma: float = 2.0
    vignette: float = 0.25


@dataclass
class SessionConfig:
    """Timing of a session and its streams."""

    duration: float = 30.0
    control_rate: float = 100.0
    odom_rate: float = 50.0
    start_stamp_ns: int = 1_700_000_000_000_000_000
    start_distance: tuple[float, float] = (1.25, 1.6)
    joint_noise: float = 0.0


@dataclass
class WrenchConfig:
    """Wrist force-torque sensor and the door force model (friction, latch, spring)."""

    bias_force: float = 2.0
    bias_torque: float = 0.15
    noise_force: float = 0.35
    noise_torque: float = 0.02
    hand_mass: float = 0.6
    hand_com: float = 0.07
    compliance: float = 900.0
    drift: float = 0.003
    torque_threshold: float = 1.2
    force_threshold: float = 12.0
    door_friction: float = 1.5
    door_spring: float = 2.0
    door_damping: float = 1.0
    drawer_friction: float = 6.0
    latch_force: float = 25.0
    magnet_force: float = 18.0
    lever_stiffness: float = 0.95
    lever_preload: float = 0.3
    blocked_stiffness: float = 30.0


@dataclass
class SceneConfig:
    """Ranges the scene draws from (``[low, high]``) and fixed choices for the target door.

    ``target_*`` values of ``null`` are drawn from the seed.
    """

    revolute_radius: tuple[float, float] = (0.3, 0.9)
    cabinet_door_width: tuple[float, float] = (0.36, 0.48)
    room_door_width: tuple[float, float] = (0.8, 0.95)
    fridge_width: tuple[float, float] = (0.55, 0.7)
    room_handle_height: tuple[float, float] = (0.9, 1.05)
    cabinet_opening_deg: tuple[float, float] = (60.0, 95.0)
    fridge_opening_deg: tuple[float, float] = (55.0, 85.0)
    room_opening_deg: tuple[float, float] = (45.0, 75.0)
    drawer_opening: tuple[float, float] = (0.2, 0.32)
    p_push: float = 0.5
    dark_handle_prob: float = 0.3
    target_hinge: str | None = None
    target_handle: str | None = None
    target_handle_height: float | None = None
    target_opening: float | None = None
    target_push: bool | None = None


@dataclass
class SimConfig:
    """All simulator settings."""

    camera: CameraConfig = field(default_factory=CameraConfig)
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    rgb_noise: RGBNoiseConfig = field(default_factory=RGBNoiseConfig)
    session: SessionConfig = field(default_factory=SessionConfig)
    wrench: WrenchConfig = field(default_factory=WrenchConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)


DEFAULT_CONFIG_PATH = configs_dir() / "simulator.yaml"


def config_from_dict(data: dict[str, Any] | None) -> SimConfig:
    """A :class:`SimConfig` from a nested mapping over the defaults (validated)."""
    cfg = from_dict(SimConfig, data or {}, "")
    validate(cfg)
    return cfg


def validate(cfg: SimConfig) -> None:
    """Raise :class:`ConfigError` on values out of their meaningful range."""
    c = cfg.camera
    if c.width < 16 or c.height < 16 or c.fx <= 0 or c.fy <= 0:
        raise ConfigError("camera: width/height must be >= 16 and focal lengths > 0")
    if not 0 < c.fps <= 60:
        raise ConfigError(f"camera.fps must be in (0, 60], got {c.fps}")
    if not 0 < c.min_range < c.max_range:
        raise ConfigError("camera: need 0 < min_range < max_range")
    s = cfg.session
    if not 0 < s.duration <= 600:
        raise ConfigError(f"session.duration must be in (0, 600] s, got {s.duration}")
    if not 10 <= s.control_rate <= 1000:
        raise ConfigError("session.control_rate must be in [10, 1000] Hz")
    lo, hi = cfg.scene.revolute_radius
    if lo < 0.05 or hi > 2.0:
        raise ConfigError("scene.revolute_radius must lie in [0.05, 2.0] m")
    if cfg.scene.target_hinge not in (None, "left", "right"):
        raise ConfigError("scene.target_hinge must be left, right or null")
    if cfg.scene.target_handle not in (None, "lever", "knob", "bar"):
        raise ConfigError("scene.target_handle must be lever, knob, bar or null")
    for name in ("p_push", "dark_handle_prob"):
        if not 0 <= getattr(cfg.scene, name) <= 1:
            raise ConfigError(f"scene.{name} must be a probability")


def load_config(path: str | os.PathLike[str] | None = None) -> SimConfig:
    """Read a simulator YAML config over the defaults; ``None`` gives the defaults."""
    if path is None:
        return SimConfig()
    data = load_yaml(path)
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
