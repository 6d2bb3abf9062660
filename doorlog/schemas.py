"""Every Parquet table doorlog writes: one schema (name, columns, types, meanings) per table.

Writers call :func:`write_table` (the frame is checked against the schema, put in its column
order and cast to its types, then written atomically); readers call :func:`read_table`, which
checks a file's columns before anything uses them. The column tables in ``docs/`` are rendered
from these schemas (``python -m doorlog.schemas --docs`` rewrites them; a test compares).

Types: ``int64``, ``float64``, ``float32``, ``bool``, ``string``, ``list<float64>``,
``list<string>``. Every column may hold nulls (NaN in pandas) where the meaning says a value could
not be computed. This module is a leaf: it imports nothing from doorlog but the atomic writer.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path

ARROW: dict[str, pa.DataType] = {
    "int64": pa.int64(),
    "float64": pa.float64(),
    "float32": pa.float32(),
    "bool": pa.bool_(),
    "string": pa.string(),
    "list<float64>": pa.list_(pa.float64()),
    "list<string>": pa.list_(pa.string()),
}


class SchemaError(DoorlogError):
    """A table does not have its schema's columns or types."""


@dataclass(frozen=True)
class Column:
    """One column: its name, type (a key of :data:`ARROW`) and what it holds."""

    name: str
    dtype: str
    meaning: str

    def __post_init__(self) -> None:
        if self.dtype not in ARROW:
            raise ValueError(f"column {self.name}: unknown type {self.dtype!r}")


@dataclass(frozen=True)
class TableSchema:
    """One table: its file name, a one-line description of a row, and its columns in order."""

    name: str
    rows: str
    columns: tuple[Column, ...]
    filename: str = ""  # when not ``<name>.parquet`` (the truth beside a log ``X.mcap``)

    @property
    def file(self) -> str:
        return self.filename or f"{self.name}.parquet"

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.columns]

    def arrow(self) -> pa.Schema:
        return pa.schema([(c.name, ARROW[c.dtype]) for c in self.columns])

    def check_columns(self, columns, where: str) -> None:
        """Raise :class:`SchemaError` naming the missing and unexpected columns, if any."""
        have = list(columns)
        missing = [c for c in self.names if c not in have]
        extra = [c for c in have if c not in self.names]
        if missing or extra:
            parts = []
            if missing:
                parts.append("missing column(s) " + ", ".join(missing))
            if extra:
                parts.append("unexpected column(s) " + ", ".join(map(str, extra)))
            raise SchemaError(f"{where}: not a {self.file} table: " + "; ".join(parts))

    def to_arrow(self, df: pd.DataFrame, where: str | None = None) -> pa.Table:
        """``df`` as an Arrow table of this schema (columns checked, ordered and cast)."""
        where = where or self.file
        self.check_columns(df.columns, where)
        arrays = []
        for c in self.columns:
            try:
                arrays.append(
                    pa.array(_values(df[c.name], c.dtype), type=ARROW[c.dtype], from_pandas=True)
                )
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError) as e:
                raise SchemaError(f"{where}: column {c.name} is not {c.dtype}: {e}") from None
        return pa.Table.from_arrays(arrays, schema=self.arrow())

    def complete(self, df: pd.DataFrame | list[dict], where: str | None = None) -> pd.DataFrame:
        """``df`` (or rows as dicts) with this schema's columns in order, the missing ones null;
        :class:`SchemaError` for a column the schema does not have. For writers whose rows hold
        only some columns (a human demonstration has no palm poses, a failed replan no plan)."""
        df = pd.DataFrame(df) if isinstance(df, list) else df
        extra = [c for c in df.columns if c not in self.names]
        if extra:
            raise SchemaError(
                f"{where or self.file}: unexpected column(s) " + ", ".join(map(str, extra))
            )
        return df.reindex(columns=self.names)

    def conform(self, df: pd.DataFrame, where: str | None = None) -> pd.DataFrame:
        """``df`` with this schema's column order and types, as a reader sees it."""
        return self.to_arrow(df, where).to_pandas()

    def empty(self) -> pd.DataFrame:
        """A table without rows, with this schema's columns and types."""
        return self.arrow().empty_table().to_pandas()

    def markdown(self) -> str:
        """The documented column table, under a heading naming :attr:`file` in the docs
        (consecutive columns of one type and meaning share a row)."""
        lines = [f"{self.rows[:1].upper()}{self.rows[1:]}.", "", "| column | type | meaning |"]
        lines.append("|---|---|---|")
        groups: list[list[Column]] = []
        for c in self.columns:
            if groups and (groups[-1][0].dtype, groups[-1][0].meaning) == (c.dtype, c.meaning):
                groups[-1].append(c)
            else:
                groups.append([c])
        for g in groups:
            names = ", ".join(f"`{c.name}`" for c in g)
            meaning = g[0].meaning.replace("|", "\\|")  # a literal bar inside a table cell
            lines.append(f"| {names} | {g[0].dtype} | {meaning} |")
        return "\n".join(lines)


def _values(s: pd.Series, dtype: str):
    """Values ready for ``pa.array``: whole floats for integer columns, lists for list columns."""
    if dtype == "int64" and s.dtype.kind == "f":
        return s.astype("Int64")
    if dtype.startswith("list<"):
        return [None if v is None else list(v) for v in s]
    if dtype == "string" and s.dtype == object:
        return s.map(lambda v: v if v is None or isinstance(v, str) or pd.isna(v) else str(v))
    return s


def _cols(spec: str) -> tuple[Column, ...]:
    """Columns from lines ``names | type | meaning`` (``names`` space-separated share the rest)."""
    out = []
    for line in spec.strip().splitlines():
        names, dtype, meaning = (p.strip() for p in line.split("|", 2))
        out.extend(Column(n, dtype, meaning) for n in names.split())
    return tuple(out)


def _table(name: str, rows: str, spec: str, filename: str = "") -> TableSchema:
    return TableSchema(name, rows, _cols(spec), filename)


#: Columns (and JSON keys) that hold wall-clock timings: they differ from run to run, so
#: comparisons of two runs' outputs leave them out.
TIMING_COLUMNS: tuple[str, ...] = (
    "ik_ms",
    "planning_s",
    "planned_planning_s",
    "planned_ompl_planning_s",
    "seconds",
)

STAMP = "RGB image header stamp (ns)"
QUAT = "orientation quaternion (x, y, z, w), w >= 0"

# --- ingest -------------------------------------------------------------------------------------
FRAMES = _table(
    "frames",
    "one row per assembled RGB-D frame (also `doorlog frames LOG --out F.parquet`)",
    f"""
stamp_ns | int64 | {STAMP}
depth_stamp_ns | int64 | header stamp of the paired depth image (ns)
dt_ms | float64 | depth minus RGB stamp, milliseconds
frame_id | string | RGB optical frame
width height | int64 | RGB image size, pixels
depth_encoding | string | `16UC1` (mm) or `32FC1` (m) as logged
depth_valid_ratio | float64 | finite depth pixels / all pixels
depth_median_m | float64 | median of valid depth (every 2nd pixel in x and y), metres
fx fy cx cy | float64 | intrinsics from camera info (NaN without)
cam_x cam_y cam_z | float64 | camera position in `odom` at the RGB stamp, m (NaN if unknown)
cam_qx cam_qy cam_qz cam_qw | float64 | camera {QUAT} in `odom` (NaN if unknown)
tf_status | string | `ok`, `no tf`, or the lookup failure
""",
)

# --- detect -------------------------------------------------------------------------------------
DETECTIONS = _table(
    "detections",
    "one row per detected box (`doorlog detect LOG` and the pipeline's detect stage)",
    f"""
stamp_ns | int64 | {STAMP}
class | string | `door`, `handle`, `cabinet_door` or `refrigerator_door`
score | float32 | detector confidence
x1 y1 x2 y2 | float64 | the box, pixels (x right, y down)
""",
)

# --- grasp --------------------------------------------------------------------------------------
FEATURES = _table(
    "features",
    "one row per detection box per frame",
    f"""
stamp_ns | int64 | {STAMP}
det_index | int64 | index of the box among the frame's detections
class | string | `door`, `handle`, `cabinet_door` or `refrigerator_door`
score | float64 | detector confidence (1 for truth boxes)
x1 y1 x2 y2 | float64 | the box, pixels (x right, y down)
object_id | string | the true object's id for truth boxes, else empty
source | string | where the box came from: `detector`, `truth` (the simulator's boxes, an ablation) or `proposal` (a geometric handle proposal in a door box)
stride | int64 | pixel stride used for the ROI (1: every pixel)
n_roi | int64 | ROI pixels looked at (after the stride)
n_finite | int64 | of those, with valid depth
n_sor | int64 | points after statistical outlier removal
n_voxel | int64 | points after the 15 mm voxel grid
inlier_ratio | float64 | RANSAC inliers / points of this box's plane (doors; handles segmented on their own box plane); NaN otherwise
normal_cam_x normal_cam_y normal_cam_z | float64 | unit plane normal in the RGB optical frame, pointing into the door (away from the camera); for handles the assigned door's
centroid_cam_x centroid_cam_y centroid_cam_z | float64 | centroid of this box's plane inliers, optical frame, m (doors; handles with `handle_plane` = `roi`)
normal_odom_x normal_odom_y normal_odom_z | float64 | the normal in odom (TF at `stamp_ns`); NaN without TF
centroid_odom_x centroid_odom_y centroid_odom_z | float64 | the centroid in odom, m; NaN without TF
orientation | string | handles: `horizontal` (box more than `handle.horizontal_aspect`, 1.4, times wider than tall) or `vertical`; empty for doors
door_index | int64 | handles: `det_index` of the assigned door box, -1 if none
handle_plane | string | handles: `door` (segmented on the door's plane), `roi` (on the handle box's own plane) or `ring` (no door box: on the plane of a depth ring around the handle box)
n_handle | int64 | handles: number of handle points (off the plane)
handle_grown | bool | handles: the points were grown beyond the box to the whole handle (`handle.grow`), else the box's own
handle_cam_x handle_cam_y handle_cam_z | float64 | handles: the handle position, optical frame, m
handle_odom_x handle_odom_y handle_odom_z | float64 | handles: the handle position in odom, m
status | string | `ok` or why not, a short fixed phrase (`docs/grasp.md`, Statuses)
detail | string | the figures behind a status that is not `ok` (e.g. `12 < 30`), else empty
""",
)

GRASPS = _table(
    "grasps",
    "one row per handle box per frame",
    f"""
stamp_ns | int64 | {STAMP}
det_index | int64 | index of the box among the frame's detections
handle_id | int64 | track id of the physical handle (0, 1, ...); -1 for rows not ok, except `covered by a hand` (the track of the handle the hand covers)
object_id | string | the true object's id for truth boxes, else empty
source | string | `detector`, `truth` or `proposal` (as in features)
score | float64 | detector confidence (1 for truth boxes, `fallbacks.proposal_score` for proposals)
door_index | int64 | `det_index` of the assigned door box (-1: none)
door_class | string | class of the assigned door box (empty: none, e.g. a handle segmented on a depth ring)
orientation | string | `horizontal` or `vertical`
handle_x handle_y handle_z | float64 | handle centroid in odom, m (also on some non-ok rows, e.g. occluded, when a position was computed)
normal_x normal_y normal_z | float64 | inward door normal in odom (unprojected)
handle_qx handle_qy handle_qz handle_qw | float64 | handle frame {QUAT} in odom (METHOD's R; origin = `handle_x..z`)
grasp_x grasp_y grasp_z | float64 | gripper goal position in odom, m (7 cm back along the handle z)
grasp_qx grasp_qy grasp_qz grasp_qw | float64 | gripper goal {QUAT} in odom (handle frame, rolled 90 deg about z if horizontal)
handle_axis_x handle_axis_y handle_axis_z | float64 | grown handles: the long axis in odom (towards the hidden end when one is hidden), else NaN
handle_length_m | float64 | grown handles: visible extent along the axis, m, else NaN
handle_height_m | float64 | the handle points' mean height in front of the door plane, m
occluded_ends | int64 | grown handles: ends beyond which something nearer than the handle (a hand) lies: 0, 1 or 2; -1 for a handle not twice as long as wide (no ends)
touched | bool | grown handles: something nearer than the handle (a hand) lies within 4.5 cm of it in the image
completed_m | float64 | how far the handle (and grasp) was moved towards a hidden end to the track's whole length (0: not)
status | string | `ok` for a good grasp, else why not (a short fixed phrase, as in features; `covered by a hand`: the hand over its track's handle, see docs/grasp.md)
detail | string | the figures behind a status that is not `ok`, else empty
""",
)

IK = _table(
    "ik",
    "one row per handle track",
    f"""
handle_id | int64 | the track
door_class orientation | string | most frequent over the track's rows (the class: over rows with a door box; empty if none had one)
n_frames | int64 | ok rows in the track
n_used | int64 | rows kept by the robust average
first_stamp_ns last_stamp_ns | int64 | first and last RGB stamp of the track (ns)
handle_x handle_y handle_z | float64 | robust average handle centroid in odom, m
normal_x normal_y normal_z | float64 | robust average inward normal in odom
position_spread_m | float64 | RMS distance of the kept rows' positions to the average
normal_spread_deg | float64 | RMS angle of the kept rows' normals to the average
grasp_x grasp_y grasp_z | float64 | gripper goal of the average handle frame in odom, m
grasp_qx grasp_qy grasp_qz grasp_qw | float64 | gripper goal {QUAT} in odom
base_x base_y base_yaw | float64 | IK solution: base_footprint in odom (m, rad)
arm_lift_joint arm_flex_joint arm_roll_joint wrist_flex_joint wrist_roll_joint | float64 | IK solution (m, rad), within the URDF limits
torso_lift_joint | float64 | 0.5 x `arm_lift_joint` (mimic)
position_error_m | float64 | distance of the solution's `hand_palm_link` to the goal
orientation_error_deg | float64 | rotation angle between the solution's and the goal's orientation
reachable | bool | both residuals within tolerance (`ik.position_tolerance`, `ik.orientation_tolerance_deg` in `configs/grasp.yaml`: 1 mm, 0.5 deg)
iterations | int64 | solver iterations over all seeds tried
ik_ms | float64 | solve time, milliseconds
status | string | `ok`, `unreachable` (the best solution found is still given), `ik not run` (`--no-ik`)
""",
)

# --- unlatch ------------------------------------------------------------------------------------
PHASES = _table(
    "phases",
    "one row per session phase",
    """
phase | string | `approach`, `grasp`, `unlatch`, `open` or `release`
start_ns end_ns | int64 | the phase's start and end (ns)
duration_s | float64 | end minus start, seconds
status | string | `ok` or why the phase is missing
""",
)

UNLATCH = _table(
    "unlatch",
    "one row: the unlatching of the session",
    """
mechanism | string | the first turn not blocked: `clockwise` or `counterclockwise` (seen along the palm's +z); `none` when the wrist did not turn; `unknown` when every turn was blocked
direction | string | `pull`, `push` or `unknown`
n_attempts | int64 | wrist turns tried
n_blocked | int64 | of those, stopped by the torque threshold
peak_abs_torque_nm | float64 | peak |torque z| (bias-compensated, grasp to release), Nm
pull_probe_peak_n | float64 | max force z between the last turn and the opening, N
open_force_mean_n | float64 | mean force z while opening, N
grasp_ns open_ns release_ns | int64 | when the grasp, the opening and the release started (ns)
status | string | `ok` or why not
""",
)

UNLATCH_ATTEMPTS = _table(
    "unlatch_attempts",
    "one row per wrist turn",
    """
attempt | int64 | 0, 1, ...
sign | int64 | turn direction about the palm z (+1 clockwise)
start_ns end_ns | int64 | the turn's start and end (ns)
turn_rad | float64 | wrist roll turned, rad
peak_abs_torque_nm | float64 | peak |torque z| during the turn, Nm
crossed_ns | int64 | when |torque z| first passed the threshold (ns), -1 never
blocked | bool | the turn was stopped by the threshold
""",
)

WRENCH = _table(
    "wrench",
    "one row per wrist wrench sample, in the palm frame (+z into the door), bias removed",
    """
stamp_ns | int64 | header stamp (ns)
fx fy fz | float64 | force, N
tx ty tz | float64 | torque, Nm
""",
)

_TRAJECTORY = f"""
stamp_ns | int64 | sample stamp (ns)
x y z | float64 | handle position in odom, m (a human demo whose door leaf turned about a hinge: the closed handle turned with the leaf, `trajectory_summary.json` `positions` and `leaf`)
palm_x palm_y palm_z | float64 | robot: `hand_palm_link` position by FK of the logged joints, odom, m
palm_qx palm_qy palm_qz palm_qw | float64 | robot: palm orientation by FK, quaternion (x, y, z, w)
force_x force_y force_z | float64 | robot: contact force on the hand in odom, N
tf_palm_x tf_palm_y tf_palm_z | float64 | robot: palm position from the log's TF, odom, m
fk_tf_error_m | float64 | distance between the FK and the TF palm, m
handle_qx handle_qy handle_qz handle_qw | float64 | human demo: the perceived handle frame's {QUAT} in odom (as `grasps.parquet`'s: z the door front's inward normal on the floor plane, x up), which turns with the leaf; robot: null
source | string | `robot_fk`, `human_demo` or `human_demo_icp`
"""
ROBOT_TRAJECTORY = _table(
    "robot_trajectory",
    "one row per joint-state sample while the hand holds the handle",
    _TRAJECTORY,
)
TRAJECTORY = _table(
    "trajectory",
    "the handle trajectory: the robot's FK or a human demonstration (no rows when nothing moved)",
    _TRAJECTORY
    + """observed_x observed_y observed_z | float64 | human demo: the perceived handle centroid in this frame, odom, m (a hand over the handle pulls it off; null where only the leaf was seen); robot: null
""",
)

# --- articulation -------------------------------------------------------------------------------
ARTICULATION_SERIES = _table(
    "articulation_series",
    "one row per refit as observations arrive (the models on the first `n` points)",
    """
n | int64 | observations used
best | string | the selected model: `rigid`, `prismatic` or `revolute`
p_rigid p_prismatic p_revolute | float64 | posteriors `exp(-dBIC/2)`, normalised
radius | float64 | the revolute model's radius, m
""",
)

# --- replan -------------------------------------------------------------------------------------
REPLAN = _table(
    "replan",
    "one row per waypoint of the replanned opening",
    """
waypoint | int64 | 0, 1, ...
fraction | float64 | 0..1 of the opening
base_x base_y base_yaw | float64 | base_footprint in odom (m, rad)
arm_lift_joint arm_flex_joint arm_roll_joint wrist_flex_joint wrist_roll_joint | float64 | the joint path (m, rad); the torso follows the arm lift x0.5
ik_position_error_m | float64 | palm to waypoint goal, m
ik_orientation_error_deg | float64 | palm to waypoint goal orientation, deg
tsr_position_m | float64 | position excess over the TSR bounds, m
tsr_rotation_deg | float64 | rotation excess over the TSR bounds, deg
limit_margin | float64 | smallest distance of a joint to its limit (m or rad)
ok | bool | the waypoint meets the IK and TSR tolerances and, when collisions are checked, clears the door panel, the scene map and (unless the summary's status is `unverified: ...`) the unseen floor by `replan.clearance_m`
panel_clearance_m | float64 | robot (less the hand holding the handle) to the door panel at this fraction, m; null when collisions are not checked
scene_clearance_m | float64 | robot (less the hand holding the handle) to the scene map (occupied voxels' centres less their half diagonal), m; null when collisions are not checked
unseen_clearance_m | float64 | the base to floor the camera never saw (nor the base stood on), m
hand_clearance_m | float64 | the hand holding the handle to the scene map, m (it must be at the handle: it only has to stay out of the voxels, > 0)
clearance_m | float64 | the smallest of the four, m
closest_link | string | the robot link nearest to the panel or the scene
panel_x panel_y panel_z | float64 | the door panel's centre at this fraction (odom, m); null without a panel
panel_qx panel_qy panel_qz panel_qw | float64 | its orientation (x along the door normal towards the robot, z up)
""",
)

REPLAN_SUMMARY = _table(
    "replan_summary",
    "one row: the replanned opening against what was executed",
    """
status | string | `ok` or why not
model | string | the articulation model planned on
posterior | float64 | its posterior
kind | string | the opening's kind: `revolute` (an arc about the hinge) or `prismatic` (a line)
amount | float64 | rad or m, signed along the TSR axis
planned_n_waypoints | int64 | waypoints planned
planned_max_tsr_position_m | float64 | largest position excess over the TSR, m
planned_max_tsr_rotation_deg | float64 | largest rotation excess over the TSR, deg
planned_min_limit_margin | float64 | smallest joint limit margin along the path
planned_joint_path_length | float64 | sum of |joint steps| of the arm joints
planned_base_path_length_m | float64 | base path length, m
planned_planning_s | float64 | planning time, s (both planners when the second ran)
planner | string | `projection` (IK waypoints, collision-free), `ompl` (its path collided or failed: OMPL's constrained planner) or `none` (no valid path)
collision_status | string | `ok`, or why collisions were not checked (no log, no depth, checking off)
planned_min_clearance_m | float64 | smallest clearance along the planned path, m
planned_min_panel_clearance_m | float64 | ... to the door panel, m
planned_min_scene_clearance_m | float64 | ... to the scene map, m
planned_min_unseen_clearance_m | float64 | ... of the base to unseen floor, m
planned_min_hand_clearance_m | float64 | ... of the hand to the scene map, m
planned_closest_link | string | the link at the smallest clearance
planned_projection_min_clearance_m | float64 | the projection planner's path: smallest clearance, m (negative: it collides)
planned_projection_min_panel_clearance_m | float64 | ... to the door panel, m
planned_projection_min_scene_clearance_m | float64 | ... to the scene map, m
planned_projection_min_unseen_clearance_m | float64 | ... of the base to unseen floor, m
planned_projection_min_hand_clearance_m | float64 | ... of the hand to the scene map, m
planned_projection_closest_link | string | ... the link at its smallest clearance
planned_ompl_status | string | OMPL's result when it ran
planned_ompl_planning_s | float64 | OMPL's time (goal IK, planning, shortcutting), s
planned_start_moved_m | float64 | OMPL's start: how far its base is from the executed grasp's (0: the same; more: that one collided and the nearest collision-free grasp configuration was taken)
panel_source | string | the door panel's size: `detections` (door boxes cut with their planes) or `model` (hinge to handle)
panel_views | int64 | door detections the panel was measured from
panel_thickness_m panel_width_m panel_height_m | float64 | the door panel's size, m
map_frames | int64 | depth frames in the scene map
map_voxels | int64 | occupied voxels of the scene map
executed_max_tsr_position_m | float64 | executed palm: largest distance to the TSR, m
executed_mean_tsr_position_m | float64 | executed palm: mean distance to the TSR, m
executed_max_tsr_rotation_deg | float64 | executed palm: largest rotation excess, deg
executed_palm_path_m | float64 | executed palm path length, m
executed_duration_s | float64 | executed opening duration, s
executed_min_clearance_m | float64 | executed configurations (joint states and odometry): smallest clearance, m
executed_min_panel_clearance_m | float64 | ... to the door panel, m
executed_min_scene_clearance_m | float64 | ... to the scene map, m
executed_min_unseen_clearance_m | float64 | ... of the base to unseen floor, m
executed_min_hand_clearance_m | float64 | ... of the hand to the scene map, m
executed_closest_ns | int64 | when the executed motion came closest (joint-state stamp, ns)
executed_closest_link | string | the link nearest then
executed_closest_fraction | float64 | the fraction of the opening then
peak_radial_n | float64 | peak radial hand force while opening, N
mean_radial_n | float64 | mean radial hand force, N
mean_abs_tangential_n | float64 | mean |tangential| hand force, N
robot | string | the IK's robot model: `log` (the log's `/robot_description`), `file` (`--urdf`) or `doorlog` (its own HSR model)
""",
)

COMPLIANCE = _table(
    "compliance",
    "one row per trajectory sample while opening: the hand force split along the door's motion",
    """
stamp_ns | int64 | sample stamp (ns)
tangential_n | float64 | force along the opening direction (signed), N
radial_n | float64 | force across it (revolute: + away from the axis), N
magnitude_n | float64 | force magnitude, N
""",
)

# --- simulator ground truth (beside X.mcap as X.truth*.parquet) ----------------------------------
TRUTH_BOXES = _table(
    "truth",
    "per rendered frame and per door or handle that projects into the image (even when hidden)",
    """
frame | int64 | index of the RGB-D frame in the log (0, 1, ...)
stamp_ns | int64 | header stamp of that frame's images
object_id | string | `room_door`, `cabinet_left`, ..., or `<door_id>/handle`
door_id | string | the door the object belongs to
cls | string | `door`, `handle`, `cabinet_door`, `refrigerator_door`
x0 y0 x1 y1 | float64 | box of the object's projected mesh, clipped to the image (pixels, x right, y down, pixel edges: a pixel `i` spans `[i, i+1)`); a door's box includes its handle
vx0 vy0 vx1 vy1 | int64 | box of the object's visible pixels (`x1`/`y1` exclusive); 0 when not visible
visible_px | int64 | number of pixels where the object is the first surface hit
visible_fraction | float64 | `visible_px` over the area of the convex hull of the object's projected mesh (not clipped to the image), 0..1: occlusion and truncation together; under 0.3 the object is `difficult` for detection scores
truncated | bool | the projection leaves the image (or the object is partly behind the camera)
cx cy cz | float64 | 3-D centroid: the handle's grip centroid (handles) or the panel's centre (doors) at that frame
nx ny nz | float64 | unit door normal at that frame, pointing into the door (away from the side the handle is on), as METHOD.md's handle z
cam_x cam_y cam_z | float64 | camera (optical frame) position
cam_qx cam_qy cam_qz cam_qw | float64 | camera orientation
""",
    "X.truth.parquet",
)

TRUTH_DOORS = _table(
    "truth.doors",
    "articulation per door",
    """
door_id cls handle_id | string | identifiers and class
is_target | bool | the door opened in this session
joint | string | `revolute` or `prismatic`
hinge_side | string | `left` / `right` seen from the front (revolute), else empty
push | bool | the door opens away from the approaching robot (room doors may; furniture never)
axis_x axis_y axis_z | float64 | revolute: unit hinge axis, opening is a positive rotation about it; prismatic: unit opening direction
origin_x origin_y origin_z | float64 | revolute: the circle centre (hinge axis at the handle's height); prismatic: the closed handle centroid
radius | float64 | revolute: distance from the handle centroid to the hinge axis (0.3 to 0.9 m); prismatic: 0
opening | float64 | how far the door is opened by a session: angle (rad) or distance (m)
width height thickness | float64 | panel size
panel_x panel_y panel_z | float64 | panel centre, closed
handle_type | string | `lever`, `knob` or `bar`
handle_orientation | string | `horizontal` or `vertical` (the grasp roll)
handle_x handle_y handle_z | float64 | handle centroid, closed: area-weighted centroid of the grip surfaces (lever bar, knob ball, bar; not a lever's spindle, a knob's neck or a bar's posts)
normal_x normal_y normal_z | float64 | door normal, closed, pointing into the door
handle_dark | bool | black handle (depth drops out on it) rather than metal (specular)
unlatch | string | mechanism: `lever` (turn one way), `knob` (either way), `magnet` (pull past a breakaway force), `none`
unlatch_dir | int64 | lever: sign of the unlatching turn about the handle z (into the door); 0 otherwise
""",
    "X.truth.doors.parquet",
)

TRUTH_TRAJECTORY = _table(
    "truth.trajectory",
    "per control tick (100 Hz)",
    """
tick | int64 | tick index
t | float64 | seconds from the start
stamp_ns | int64 | stamp of that tick's joint state / TF
phase | string | session phase
actor | string | `robot` or `human`
door_id | string | the target door
door_q | float64 | its opening: angle (rad) or distance (m), 0 closed
lever | float64 | lever/knob turn about the handle z (rad), 0 at rest
handle_x handle_y handle_z | float64 | the target handle's centroid (follows the door exactly; a turned lever moves it too)
handle_qx handle_qy handle_qz handle_qw | float64 | METHOD.md's handle frame (z into the door, x up)
palm_x palm_y palm_z palm_qx palm_qy palm_qz palm_qw | float64 | `hand_palm_link` by FK of the logged joints (differs from the grasp pose by the compliance error while opening)
base_x base_y base_yaw | float64 | `base_footprint` in odom
force_x force_y force_z | float64 | contact force on the hand in odom (N), before the sensor model
contact | bool | the hand (robot or person) holds the handle
""",
    "X.truth.trajectory.parquet",
)

TRUTH_EVENTS = _table(
    "truth.events",
    "one row per session event",
    """
tick | int64 | control tick
stamp_ns | int64 | when (ns)
event | string | `approach`, `grasp_pose`, `grasped`, `unlatch_blocked` (value: the blocked direction), `unlatched` / `unlatch` (value: the direction that worked), `no_latch_mechanism` (value: `magnet` or `none`), `pull` or `pull_blocked` (value `push`), `magnet_released`, `door_moving`, `release`
value | string | event detail as text
""",
    "X.truth.events.parquet",
)

# --- across logs: batch, priors, semantic map ---------------------------------------------------
SUMMARY = _table(
    "summary",
    "`doorlog batch`: one row per log and stage, and one `(log)` row per log with its overall status",
    """
log_id | string | the log's folder under `logs/` (name + short hash of the absolute path)
log | string | the log's path
stage | string | the stage, or `(log)`
status | string | `done`, `cached`, `failed`, `skipped` or `ok`
reason | string | why a stage failed or was skipped
seconds | float64 | wall time, s
n_warnings | int64 | warnings the stage reported
""",
)

KNOWLEDGE = _table(
    "knowledge",
    "`doorlog batch`: one row per log whose door moved, in the order of the logs' start times",
    """
log_id | string | the log
start_ns | int64 | the log's start (ns)
door_id | string | the semantic map's door (empty: not learned, see `status`)
door_class | string | `door`, `cabinet_door` or `refrigerator_door` (empty: unknown)
kind | string | the class, or `drawer` (a cabinet door whose model is prismatic)
revisit | bool | the door was already in the map (its signature matched a stored door's)
match_distance | float64 | revisits: the worst key's difference over its tolerance (<= 1); NaN otherwise
prior | string | `map` (the door's stored opening), `class` (the prior store of the kind the front suggests) or `none`
prior_kind | string | the store the prior came from (`drawer` for a cabinet door front wider than tall); empty without a prior
model | string | the articulation stage's model
model_without | string | the model the observation counts select after all observations without a prior (empty when not learned)
model_with | string | the same with the prior: differs from `model_without` when the prior changed the model
n_observations | int64 | observations of the opening (one per 5 mm of motion)
n_needed_without | int64 | observations after which `model` keeps a posterior >= 0.9 without a prior (the articulation stage's settings; -1 never)
n_needed_with | int64 | the same with the prior (-1 never)
status | string | `ok` (a revisit), `new door` (with why the nearest stored door of the class did not match), or why the log was not learned
""",
)

PRIORS = _table(
    "priors",
    "the prior store (Algorithm 6.2): one row per stored entry",
    """
entry_id | int64 | id, unique in the store
door_class | string | `door`, `cabinet_door` or `refrigerator_door`
kind | string | the store the entry is kept in: its class, or `drawer` (a cabinet door whose fitted model is prismatic)
n | int64 | number of observations (after merges)
model | string | selected model
bic loglik | float64 | BIC and log-likelihood of the selected model
params | string | JSON of the model parameters (as in `doorlog fit --json`)
row | list<float64> | packed parameter row (rigid p; prismatic a, e; revolute c, n, r)
trajectory_x trajectory_y trajectory_z | list<float64> | observations, handle frame [m]
sources | list<string> | the trajectories merged into the entry
""",
)

SEMANTIC_MAP = _table(
    "map",
    "the semantic map: one row per door",
    """
door_id | string | door id (given, or `<class>_<k>`)
door_class | string | `door`, `cabinet_door` or `refrigerator_door`
handle_x handle_y handle_z | float64 | handle position when the door was closed [m] (default: first observation)
handle_qx handle_qy handle_qz handle_qw | float64 | handle orientation (NaN when unknown)
kind | string | the class, or `drawer` for a cabinet door whose model is prismatic
frame | string | the frame of the positions: `map` when the log had one, else `odom`
normal_x normal_y normal_z | float64 | inward door normal, horizontal (NaN when unknown)
hinge_side | string | revolute: `left` or `right` seen from the front; else empty
hinge_x hinge_y hinge_z | float64 | revolute: the hinge axis at the handle's height, m (NaN otherwise)
radius | float64 | revolute: handle to hinge axis, m (NaN otherwise)
direction_x direction_y direction_z | float64 | prismatic: unit opening direction (NaN otherwise)
width height | float64 | door front size from its boxes on the door plane, m (NaN when not seen whole)
handle_orientation | string | `horizontal`, `vertical` or empty
handle_length | float64 | visible length of the grown handle, m (NaN when unknown)
model | string | `rigid`, `prismatic` or `revolute`
posterior | float64 | posterior of that model
params | string | JSON of the model parameters
n | int64 | observations of the stored opening
trajectory_x trajectory_y trajectory_z | list<float64> | the stored opening, map frame [m]
visits | int64 | number of openings recorded
updated_ns | int64 | wall-clock time of the last update [ns since the epoch]
""",
)

SCHEMAS: dict[str, TableSchema] = {
    s.name: s
    for s in (
        FRAMES,
        DETECTIONS,
        FEATURES,
        GRASPS,
        IK,
        PHASES,
        UNLATCH,
        UNLATCH_ATTEMPTS,
        WRENCH,
        ROBOT_TRAJECTORY,
        TRAJECTORY,
        ARTICULATION_SERIES,
        REPLAN,
        REPLAN_SUMMARY,
        COMPLIANCE,
        TRUTH_BOXES,
        TRUTH_DOORS,
        TRUTH_TRAJECTORY,
        TRUTH_EVENTS,
        SUMMARY,
        KNOWLEDGE,
        PRIORS,
        SEMANTIC_MAP,
    )
}


def schema_of(name: str) -> TableSchema:
    """The schema called ``name`` (``grasps`` or ``grasps.parquet``)."""
    key = name.removesuffix(".parquet")
    if key not in SCHEMAS:
        raise KeyError(f"no table schema {name!r}")
    return SCHEMAS[key]


def write_table(df: pd.DataFrame, path: str | os.PathLike[str], schema: TableSchema) -> Path:
    """Write ``df`` as ``schema`` to ``path`` atomically (checked, ordered, cast) and return the path."""
    table = schema.to_arrow(df, str(path))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def read_table(
    path: str | os.PathLike[str], schema: TableSchema, extra: bool = False
) -> pd.DataFrame:
    """Read ``path`` and check it holds ``schema``'s columns (:class:`SchemaError` if not), in the
    schema's order. ``extra``: a file from elsewhere may hold more columns (kept, after these)."""
    p = Path(path)
    if not p.is_file():
        raise SchemaError(f"{p}: no such file")
    try:
        names = pq.read_schema(p).names
        df = pd.read_parquet(p)
    except (OSError, pa.ArrowInvalid) as e:
        raise SchemaError(f"{p}: not a readable Parquet file ({e})") from None
    more = [c for c in names if c not in schema.names]
    schema.check_columns([c for c in names if c not in more] if extra else names, str(p))
    return df[schema.names + (more if extra else [])]


# --- documentation ------------------------------------------------------------------------------
DOCS = Path(__file__).resolve().parent.parent / "docs"
_BLOCK = re.compile(
    r"<!-- schema: (?P<name>[\w.]+) \(generated from doorlog/schemas\.py\) -->\n"
    r"(?P<body>.*?)\n<!-- end schema -->",
    re.S,
)


def _block(s: TableSchema) -> str:
    return f"<!-- schema: {s.name} (generated from doorlog/schemas.py) -->\n{s.markdown()}\n<!-- end schema -->"


def doc_blocks(text: str) -> dict[str, str]:
    """The generated schema blocks of a Markdown text: table name -> body."""
    return {m["name"]: m["body"] for m in _BLOCK.finditer(text)}


def render_docs(text: str) -> str:
    """``text`` with every schema block replaced by its schema's current rendering."""
    return _BLOCK.sub(lambda m: _block(schema_of(m["name"])), text)


def main(argv: list[str] | None = None) -> int:
    """``python -m doorlog.schemas --docs``: rewrite the schema blocks in ``docs/*.md``;
    ``--check`` only reports the files that differ (exit 1 if any)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m doorlog.schemas", description=main.__doc__)
    ap.add_argument("--docs", action="store_true", help="rewrite the blocks in docs/*.md")
    ap.add_argument("--check", action="store_true", help="report stale blocks, exit 1 if any")
    args = ap.parse_args(argv)
    stale = []
    for md in sorted(DOCS.glob("*.md")):
        text = md.read_text()
        new = render_docs(text)
        if new != text:
            stale.append(md.name)
            if args.docs:
                md.write_text(new)
    for name in stale:
        print(("rewrote " if args.docs else "stale: ") + name)
    return 1 if stale and not args.docs else 0


if __name__ == "__main__":
    raise SystemExit(main())
