"""Parameters of the manipulation analyses (mirrored in ``configs/manip.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from doorlog.config import bounded


@dataclass(frozen=True)
class PhaseConfig:
    hand_joint: str = "hand_motor_joint"
    hand_change_rad: float = 0.3  # a close/open moves the hand joint at least this much
    hand_settle_rad_s: float = 0.05  # |velocity| below this: the hand is still
    open_start_m: float = 0.01  # the opening starts when the palm has moved this far from the grasp


@dataclass(frozen=True)
class UnlatchConfig:
    torque_threshold_nm: float = 1.2  # |torque z| above this: the turn is blocked
    force_threshold_n: float = 12.0  # pull force above this before the door moves: a push door
    min_open_force_n: float = 0.5  # mean |force z| while opening below this: fall back on the probe
    min_turn_rad: float = 0.01  # smaller wrist turns are not attempts (a blocked lever stops early)
    success_turn_rad: float = 0.2  # a turn this large worked, whatever the torque ("if it moves")
    bias_window_s: float = 0.5  # the wrench bias is the mean over this window before the grasp


@dataclass(frozen=True)
class TrajectoryConfig:
    grasp_offset_m: float = 0.07  # the handle is this far ahead of the palm along its z
    # grasp compliance: the palm yields by F / k under the door's force F (0 = no correction).
    # 900 N/m is the simulator's value; calibrate it for a real hand.
    hand_stiffness_n_per_m: float = 900.0
    palm_frame: str = "hand_palm_link"
    odom_frame: str = "odom"


@dataclass(frozen=True)
class HumanDemoConfig:
    voxel_m: float = 0.02  # voxel grid over all handle centroids (constant density)
    cluster_m: float = 0.06  # Euclidean clustering distance
    min_points: int = 5
    # A handle was seen moving (a human demonstration, not a robot session that never grasped)
    # when its track, one position per frame smoothed by a running median over ``median_frames``
    # frames (up to 2 consecutive outliers of 5 rejected), gets ~5 sigma of detection noise from
    # where it was first seen (doorlog.manip.human.track_motion):
    # - at least ``min_displacement_m``: 5 x the 1 cm observation noise the articulation fit
    #   assumes (ArticulationConfig.sigma), 2.5 voxels. Still handles seen by a driving robot
    #   wander by <= 2.5 cm after smoothing; an opening worth fitting moves a handle 10 cm or more;
    # - and ``noise_factor`` x the track's own noise, the upper quartile of its frames' distances
    #   from the smoothed track (~1.9 sigma for Gaussian jitter, so 3 x ~ 5.5 sigma). Pure
    #   Gaussian or uniform jitter of 6 to 1000 frames gets past 3 x in at most 1 track in 10 000
    #   (2.3 x at the 99.9th percentile); a coarse or flickering detection has to move further.
    min_displacement_m: float = bounded(0.05, ge=0.0)
    noise_factor: float = bounded(3.0, ge=0.0)
    median_frames: int = bounded(5, ge=1)
    # Tracks (the grasp stage's handle_id; made by the same association when the observations
    # have none): a track seen in fewer frames cannot be the moving handle (a person's hand or
    # a false detection that moves for a few frames)
    min_track_frames: int = bounded(10, ge=1)
    track_gate_m: float = bounded(0.1, gt=0.0)  # association gate without the grasp stage's ids
    # fragments of one handle (hidden by the person's hand for a while): a track that starts
    # at most ``link_gap_s`` after another ended, no farther from its end than the gate plus
    # ``link_speed_m_s`` times the gap, continues it
    link_gap_s: float = bounded(3.0, ge=0.0)
    link_speed_m_s: float = bounded(0.1, ge=0.0)
    # the fitted span: from ``span_margin_s`` before the handle left its first position to as
    # long after it reached its last (the approach and the release are trimmed)
    span_margin_s: float = bounded(1.0, ge=0.0)
    # rows of the fitted span off its running median by more than noise_factor x the track's
    # noise and this (a jump onto the hand or a neighbour for a frame or two) are dropped (0: none)
    spike_m: float = bounded(0.03, ge=0.0)
    # where the moving handle was closed (doorlog.manip.human.closed_handle): the median of the
    # frames before its span of the track seen earliest within ``closed_gate_m`` of the moving
    # track's start (a hand that arrived first started its own track there) and no longer seen
    # there once the moving track left (a neighbour that stayed); without one the moving
    # track's first ``closed_frames`` frames (also the opened handle's frames)
    closed_gate_m: float = bounded(0.15, gt=0.0)
    closed_frames: int = bounded(5, ge=1)
    # the trajectory from the door leaf's planes (doorlog.manip.leaf) where they turn about a
    # hinge: the hand covers the handle for most of an opening, not the leaf. The moving handle
    # is then, of the ``leaf_candidates`` tracks that moved farthest, the one whose rows stay
    # nearest (median, at most ``leaf_follow_m``: a hand on the handle pulls its centroid up to
    # ~10 cm) the closed handle turned with the leaf
    leaf: bool = True
    leaf_candidates: int = bounded(8, ge=1)
    leaf_follow_m: float = bounded(0.15, gt=0.0)


@dataclass(frozen=True)
class EgoMotionConfig:
    """KISS-ICP on the depth clouds, for recordings without TF (doorlog.manip.egomotion)."""

    stride: int = bounded(2, ge=1)  # use every n-th pixel in x and y
    min_range_m: float = bounded(0.3, ge=0.0)
    max_range_m: float = bounded(6.0, gt=0.0)
    voxel_m: float = bounded(0.05, gt=0.0)
    initial_threshold_m: float = 0.3
    min_motion_m: float = 0.01
    # where ego-motion degenerates (doorlog.manip.egomotion): a frame with fewer
    # valid points in range is not registered; a frame whose surface normals leave a direction
    # of translation unconstrained (the weakest eigenvalue of their mean n n^T below
    # ``min_constraint``: one wall, or a wall and the floor) is flagged; so is a step faster
    # than ``max_speed_m_s`` / ``max_turn_deg_s``, and a camera that moved less than
    # ``still_m`` / ``still_deg`` over the whole log
    min_points: int = bounded(500, ge=10)
    min_constraint: float = bounded(0.003, ge=0.0, le=1 / 3)
    merge_gap: int = bounded(5, ge=1)  # flagged frames this close make one span
    max_speed_m_s: float = bounded(2.0, gt=0.0)
    max_turn_deg_s: float = bounded(180.0, gt=0.0)
    still_m: float = bounded(0.01, ge=0.0)
    still_deg: float = bounded(1.0, ge=0.0)


@dataclass(frozen=True)
class ReplanConfig:
    """TSR replanning (doorlog.manip.replan) and its collision checking against the scene."""

    step_deg: float = bounded(2.0, gt=0.0)
    step_m: float = bounded(0.01, gt=0.0)
    position_tolerance_m: float = bounded(0.01, gt=0.0)  # a waypoint farther from its TSR fails
    rotation_tolerance_deg: float = bounded(2.0, gt=0.0)
    # a configuration is collision-free when the robot's spheres clear the door panel and the
    # scene map by this much (the map's voxels count half a voxel wide)
    clearance_m: float = bounded(0.03, ge=0.0)
    collisions: bool = True  # check collisions (and fall back on OMPL); false: IK only
    ompl_time_s: float = bounded(5.0, gt=0.0)  # OMPL's planning time limit
    ompl_states: int = bounded(60, ge=2)  # states of the interpolated OMPL path
    # the scene map (doorlog.manip.scene_map)
    map_voxel_m: float = bounded(0.04, gt=0.0)
    map_frame_stride: int = bounded(5, ge=1)  # every n-th depth image
    map_pixel_stride: int = bounded(4, ge=1)  # every n-th pixel in x and y
    map_max_range_m: float = bounded(3.5, gt=0.0)
    map_min_hits: int = bounded(2, ge=1)  # frames that hit a voxel before it counts
    floor_m: float = bounded(0.04, ge=0.0)  # points lower than this are the floor
    self_filter_m: float = bounded(0.06, ge=0.0)  # points this near the robot's spheres: itself


@dataclass(frozen=True)
class ManipConfig:
    phases: PhaseConfig = field(default_factory=PhaseConfig)
    unlatch: UnlatchConfig = field(default_factory=UnlatchConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    human: HumanDemoConfig = field(default_factory=HumanDemoConfig)
    egomotion: EgoMotionConfig = field(default_factory=EgoMotionConfig)
    replan: ReplanConfig = field(default_factory=ReplanConfig)
