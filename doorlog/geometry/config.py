"""Settings of the geometry and grasp stage: typed dataclasses whose defaults equal
``configs/grasp.yaml`` (a test keeps the two equal). ``load_grasp_config(path)`` reads a YAML file
with any subset of the sections over the defaults; unknown keys are a ``ConfigError``."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from doorlog.config import load_config


@dataclass(frozen=True)
class RoiConfig:
    """ROI extraction from the organized cloud."""

    max_points: int = 400  # door boxes: pixel stride chosen to keep at most about this many pixels
    handle_max_points: int = 1200  # handle boxes: the same
    min_points: int = 30  # fewer finite points: status "too few points"


@dataclass(frozen=True)
class FilterConfig:
    """Statistical outlier removal and voxel grid."""

    order: str = "strided"  # strided: ROI pixel stride, SOR, voxel | literal: full ROI, SOR, voxel
    sor_k: int = 50  # neighbours at full resolution
    sor_min_k: int = 8  # strided: k / stride^2 neighbours (same radius), at least this many
    sor_std_ratio: float = 1.0
    voxel_size: float = 0.015  # m


@dataclass(frozen=True)
class PlaneConfig:
    """RANSAC plane fit (iterations ``log(1-p)/log(1-(1-eps)^3)``, eps updated from the best)."""

    distance_threshold: float = 0.01  # m
    probability: float = 0.99
    outlier_ratio: float = 0.5  # initial eps
    max_iterations: int = 500
    min_inliers: int = 20
    refine: bool = True  # least-squares refit on the inliers
    area_weighted: bool = True  # strided ROIs: consensus weighted by z^2 (area per pixel)
    seed: int = 0
    # door planes (and rings) tilted farther than this from vertical are no door: the floor or a
    # table top seen by a loose box ("plane not upright"); needs the camera pose (TF); 90: off
    max_tilt_deg: float = 30.0


@dataclass(frozen=True)
class HandleConfig:
    """Handle segmentation and handle-door assignment."""

    segmentation: str = "door_plane"  # door_plane: outliers of the assigned door's plane | roi
    horizontal_aspect: float = 1.4  # horizontal: box wider than this times its height (METHOD: 1)
    min_points: int = 5  # handle points (plane outliers) needed
    min_height: float = 0.02  # m, handle points lie at least this far in front of the plane
    max_height: float = 0.15  # m, and at most this far
    reject_cut: bool = True  # handle boxes touching the image border: "cut by the image border"
    max_behind: float = 0.3  # door plane in front of more of the handle box: use the box's plane
    depth_offset: float = 0.01  # m, centroid moved this far along the viewing ray (0: literal)
    max_incidence_deg: float = 85.0  # handle plane seen nearly edge-on: "plane seen edge-on"
    grow: bool = True  # the handle's points grown beyond its box to the whole handle (fallbacks)
    grow_margin: float = 0.25  # m at the handle's depth, the box grown by this on every side
    grow_max_points: int = 40000  # grown box pixels looked at (a pixel stride keeps at most these)
    # grown: handles are grouped from the pixels above the panel's depth noise around the box,
    # its median plus this many robust standard deviations, where that exceeds min_height (a far
    # panel's quantised depth; 0: off)
    noise_sigmas: float = 3.0
    max_above: float = (
        0.03  # m, grown: pixels farther out than the handle by this are a hand (0: off)
    )
    max_door_distance: float = 0.25  # m, nearest door plane farther than this: "no door"
    # the robot's arm in TF, shoulder to hand (empty: no self-occlusion check)
    robot_frames: list[str] = field(
        default_factory=lambda: ["arm_flex_link", "arm_roll_link", "hand_palm_link"]
    )
    robot_radius: float = 0.055  # m, arm as balls along it: over or this near a handle hides it


@dataclass(frozen=True)
class FallbackConfig:
    """Geometry that does not depend on one box: a door plane for a handle box without a door box
    (a ring of depth around it), and handles no detector box holds (geometric proposals)."""

    ring: bool = True  # handle box without a door box: door plane from a ring around the box
    ring_margin: float = 0.08  # m, ring width at the handle's depth
    ring_max_points: int = 600  # ring pixels kept (pixel stride as for ROIs)
    proposals: bool = True  # door boxes: connected points in front of the plane are handles
    proposal_min_inlier_ratio: float = 0.6  # door planes fitting fewer of their box's points: none
    proposal_max_points: int = 6000  # door box pixels looked at (pixel stride chosen to keep these)
    proposal_min_height: float = 0.02  # m in front of the door plane, at least
    proposal_max_height: float = 0.10  # m, at most
    proposal_min_points: int = 6  # pixels of a proposal (at the stride)
    proposal_min_length: float = 0.03  # m, longest extent along the door plane
    proposal_max_length: float = 0.45  # m
    proposal_max_width: float = 0.08  # m, extent across the longest
    proposal_support_tol: float = 0.015  # m, pixels around a proposal this near the plane ...
    proposal_min_support: float = 0.6  # ... at least this part of them: mounted on the panel
    proposal_score: float = 0.3  # score of a proposal in the tables


@dataclass(frozen=True)
class GraspPoseConfig:
    """Gripper goal relative to the handle frame."""

    standoff: float = 0.07  # m back along the handle z
    horizontal_roll_deg: float = 90.0


@dataclass(frozen=True)
class TrackConfig:
    """Association of handles across frames (odom)."""

    gate: float = 0.10  # m, a handle farther than this from every track starts a new track
    duplicate_radius: float = (
        0.04  # m, two handles of one frame this near are one (the better kept)
    )
    min_frames: int = 3  # a track seen in fewer frames is no handle (a false detection, mostly)
    # ... and one none of whose rows grew to a whole handle (handle.grow: its points never made a
    # handle-sized component, so its positions are the box's part) needs this many
    min_frames_ungrown: int = 9
    outlier_mad: float = 3.0  # robust average: drop samples beyond this many MADs
    # a hand hides one end of a handle: completed to the track's length, measured in at least
    # this many rows with both ends free (0: off)
    complete_min_frames: int = 3


@dataclass(frozen=True)
class IKConfig:
    """Whole-body IK (damped least squares with joint limits)."""

    frame: str = "hand_palm_link"
    max_iterations: int = 100
    damping: float = 1.0e-4
    step_limit: float = 0.5  # max joint step per iteration (rad or m)
    position_tolerance: float = 0.001  # m
    orientation_tolerance_deg: float = 0.5
    n_seeds: int = 6
    base_standoff: float = 0.6  # m, first seed: base this far behind the goal, facing it
    seed: int = 0


@dataclass(frozen=True)
class GraspConfig:
    """All settings of ``doorlog grasp``."""

    roi: RoiConfig = field(default_factory=RoiConfig)
    filters: FilterConfig = field(default_factory=FilterConfig)
    plane: PlaneConfig = field(default_factory=PlaneConfig)
    handle: HandleConfig = field(default_factory=HandleConfig)
    fallbacks: FallbackConfig = field(default_factory=FallbackConfig)
    grasp: GraspPoseConfig = field(default_factory=GraspPoseConfig)
    tracks: TrackConfig = field(default_factory=TrackConfig)
    ik: IKConfig = field(default_factory=IKConfig)


def load_grasp_config(path: str | Path | None = None) -> GraspConfig:
    """Defaults overridden by the YAML file ``path`` (``None``: the defaults)."""
    return load_config(GraspConfig, path)
