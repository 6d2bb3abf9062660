"""Defaults of articulation learning; ``configs/articulation.yaml`` holds the same values."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from doorlog.config import from_dict, load_yaml
from doorlog.errors import ConfigError
from doorlog.resources import configs_dir

DEFAULT_CONFIG_PATH = configs_dir() / "articulation.yaml"


@dataclass(frozen=True)
class MatchTolerance:
    """Largest differences two observations of one door show (``configs/articulation.yaml``,
    ``map_*``)."""

    position: float = 0.03  # handle, m
    hinge: float = 0.04  # hinge line, horizontal distance, m
    radius: float = 0.025  # m
    angle_deg: float = 10.0  # normal and opening direction
    width: float = 0.05  # door front, m
    handle_length: float = 0.03  # m


@dataclass(frozen=True)
class ArticulationConfig:
    """Parameters of MLESAC, BIC selection, the prior store and the semantic map."""

    sigma: float = 0.01
    sigma_orientation: float = 0.2
    e_max: float = 0.5
    gamma_init: float = 0.5
    em_iterations: int = 3
    em_iterations_final: int = 50
    iterations: int = 100
    score_points: int = 300
    refine_points: int = 200
    refine_rounds: int = 2
    inlier_threshold: float = 0.5
    max_radius: float = 2.0
    estimate_sigma: bool = True
    sigma_floor: float = 0.002
    priors: bool = True
    gravity: tuple[float, float, float] | None = (0.0, 0.0, 1.0)
    direction_prior_deg: float = 5.0
    horizontal_hinge_weight: float = 0.2
    vertical_slide_weight: float = 0.1
    radius_range: tuple[float, float] = (0.1, 1.2)
    radius_prior_width: float = 0.05
    trim_release: bool = True
    min_explained: float = 0.75
    use_orientation: bool = False
    turn_evidence: bool = True
    turn_refine: bool = True
    turn_sigma_floor_deg: float = 0.1
    turn_min_rigid: float = 0.5
    turn_seed: bool = True
    turn_seed_min_deg: float = 5.0
    front_normal_refine: bool = True
    front_normal_deg: float = 1.0
    leaf_hinge: bool = True
    leaf_agree_m: float = 0.03
    seed: int = 0
    incremental_min_n: int = 5
    incremental_iterations: int = 30
    merge_top_k: int = 5
    merge_max_angle_deg: float = 30.0
    merge_max_radius_ratio: float = 2.0
    merge_max_center_dist: float = 0.5
    map_match_radius: float = 0.15
    map_tol_position: float = 0.03
    map_tol_hinge: float = 0.04
    map_tol_radius: float = 0.025
    map_tol_angle_deg: float = 10.0
    map_tol_width: float = 0.05
    map_tol_handle_length: float = 0.03
    plan_steps: int = 20

    def __post_init__(self) -> None:
        positive = (
            "sigma",
            "sigma_orientation",
            "e_max",
            "max_radius",
            "map_match_radius",
            "map_tol_position",
            "map_tol_hinge",
            "map_tol_radius",
            "map_tol_angle_deg",
            "map_tol_width",
            "map_tol_handle_length",
            "sigma_floor",
            "direction_prior_deg",
            "radius_prior_width",
            "turn_sigma_floor_deg",
            "turn_seed_min_deg",
            "front_normal_deg",
            "leaf_agree_m",
        )
        for name in positive:
            if not float(getattr(self, name)) > 0:
                raise ConfigError(f"articulation config: {name} must be > 0")
        if self.sigma_floor > self.sigma:
            raise ConfigError("articulation config: sigma_floor must be <= sigma")
        for name in (
            "horizontal_hinge_weight",
            "vertical_slide_weight",
            "min_explained",
            "turn_min_rigid",
        ):
            if not 0.0 <= float(getattr(self, name)) < 1.0:
                raise ConfigError(f"articulation config: {name} must be in [0, 1)")
        if self.gravity is not None and not np.linalg.norm(self.gravity) > 0:
            raise ConfigError("articulation config: gravity must be a non-zero vector or null")
        if not 0.0 <= self.radius_range[0] < self.radius_range[1]:
            raise ConfigError(
                "articulation config: radius_range must be [low, high], 0 <= low < high"
            )
        if not 0.0 < self.gamma_init < 1.0:
            raise ConfigError("articulation config: gamma_init must be in (0, 1)")
        for name in (
            "iterations",
            "score_points",
            "em_iterations",
            "em_iterations_final",
            "plan_steps",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"articulation config: {name} must be >= 1")

    def match_tolerance(self) -> MatchTolerance:
        """The semantic map's association tolerances (``map_tol_*``)."""
        return MatchTolerance(
            self.map_tol_position,
            self.map_tol_hinge,
            self.map_tol_radius,
            self.map_tol_angle_deg,
            self.map_tol_width,
            self.map_tol_handle_length,
        )

    def replace(self, **changes: Any) -> ArticulationConfig:
        """A copy with ``changes`` applied (``None`` values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})


def load_config(path: str | os.PathLike[str] | None = None) -> ArticulationConfig:
    """Read a YAML file of overrides (unknown keys are an error); ``None`` gives the defaults."""
    if path is None:
        return ArticulationConfig()
    return from_dict(ArticulationConfig, load_yaml(path), str(path))
