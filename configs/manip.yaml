# Manipulation analyses (doorlog unlatch / trajectories / replan): mirrors doorlog.manip.config.ManipConfig.
# Copy, edit and pass with --config; topics/frames sections as in hsr.yaml may be added.
phases:
  hand_joint: hand_motor_joint
  hand_change_rad: 0.3
  hand_settle_rad_s: 0.05
  open_start_m: 0.01
unlatch:
  torque_threshold_nm: 1.2
  force_threshold_n: 12.0
  min_open_force_n: 0.5
  min_turn_rad: 0.01
  success_turn_rad: 0.2
  bias_window_s: 0.5
trajectory:
  grasp_offset_m: 0.07
  hand_stiffness_n_per_m: 900.0
  palm_frame: hand_palm_link
  odom_frame: odom
human:
  voxel_m: 0.02
  cluster_m: 0.06
  min_points: 5
  min_displacement_m: 0.05
  noise_factor: 3.0
  median_frames: 5
  min_track_frames: 10     # a track seen in fewer frames is not the moving handle
  track_gate_m: 0.1        # association gate when the observations carry no track ids
  link_gap_s: 3.0          # a track starting this soon after another ended ...
  link_speed_m_s: 0.1      # ... no farther than gate + this x gap from its end continues it
  span_margin_s: 1.0       # fitted span: this long before the handle moved to after it stopped
  spike_m: 0.03            # span rows off its running median by 3 x the noise and this: dropped
  closed_gate_m: 0.15      # the closed handle: the earliest track this near the moving one's start
  closed_frames: 5         # ... first seen with the door open: its first frames; opened handle frames
  leaf: true               # positions from the door leaf's planes where they turn about a hinge
  leaf_candidates: 8       # ... and the moving handle: of this many tracks that moved farthest,
  leaf_follow_m: 0.15      # ... the one staying nearest (median, at most this) where the leaf puts it
egomotion:
  stride: 2
  min_range_m: 0.3
  max_range_m: 6.0
  voxel_m: 0.05
  initial_threshold_m: 0.3
  min_motion_m: 0.01
  # where it degenerates (trajectory_summary.json egomotion, and a warning per span):
  min_points: 500          # fewer valid depth points in range: the frame is not registered
  min_constraint: 0.003    # weakest eigenvalue of the normals' mean n n^T (one wall + floor < 0.002)
  merge_gap: 5             # flagged frames this close make one span
  max_speed_m_s: 2.0       # a faster step is a jump
  max_turn_deg_s: 180.0
  still_m: 0.01            # moved less over the whole log (and turned less): a still camera
  still_deg: 1.0
replan:
  step_deg: 2.0              # waypoints every 2 deg of a hinge ...
  step_m: 0.01               # ... or 1 cm of a drawer
  position_tolerance_m: 0.01 # a waypoint farther from its TSR fails
  rotation_tolerance_deg: 2.0
  clearance_m: 0.03          # collision-free: the robot clears the door panel and the scene map by this
  collisions: true           # false: IK only, no collision check, no OMPL fallback
  ompl_time_s: 5.0           # OMPL's planning time limit
  ompl_states: 60            # states of the interpolated OMPL path
  map_voxel_m: 0.04          # the scene map from the depth frames
  map_frame_stride: 5        # every n-th depth image
  map_pixel_stride: 4        # every n-th pixel in x and y
  map_max_range_m: 3.5
  map_min_hits: 2            # frames hitting a voxel before it counts
  floor_m: 0.04              # lower points are the floor
  self_filter_m: 0.06        # points this near the robot's own spheres are dropped
