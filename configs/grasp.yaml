# Geometry and grasp stage (doorlog grasp). Equal to doorlog.geometry.config.GraspConfig defaults
# (a test checks); pass a file with any subset of these keys to `doorlog grasp --config FILE`.
roi:
  max_points: 400          # door boxes: every s-th pixel, s chosen to keep about this many
  handle_max_points: 1200  # handle boxes: the same
  min_points: 30           # fewer points with valid depth in a box: status "too few points"
filters:
  order: strided           # strided: pixel stride, outlier removal, voxel | literal: full ROI
  sor_k: 50                # outlier removal neighbours at full resolution (thesis: 50)
  sor_min_k: 8             # strided: k / stride^2 neighbours (same radius), at least this many
  sor_std_ratio: 1.0       # keep mean neighbour distance <= mu + ratio * sigma (thesis: 1)
  voxel_size: 0.015        # m (thesis: 15 mm)
plane:
  distance_threshold: 0.01 # m, RANSAC inlier distance
  probability: 0.99        # p in k = log(1-p) / log(1-(1-eps)^3)
  outlier_ratio: 0.5       # initial eps; lowered to the best plane's outlier ratio as it runs
  max_iterations: 500
  min_inliers: 20          # fewer: status "too few points for a plane"
  refine: true             # least-squares refit on the inliers
  area_weighted: true      # strided ROIs: consensus weighted by z^2 (the area a pixel covers)
  seed: 0
  max_tilt_deg: 30.0       # a door plane (or ring) farther than this from vertical is the floor or
                           # a table top seen by a loose box: "plane not upright" (needs TF; 90: off)
handle:
  segmentation: door_plane # door_plane: handle = points off the assigned door's plane | roi:
                           # off a RANSAC plane of the handle box itself (thesis' literal step)
  horizontal_aspect: 1.4   # horizontal when the box is wider than this times its height, else
                           # vertical (METHOD: 1; a knob's near-square box is then vertical, no roll)
  min_points: 5            # fewer handle points: status "no handle points off the door plane"
  min_height: 0.02         # m, handle points lie at least this far in front of the plane
  max_height: 0.15         # m, and at most this far
  reject_cut: true         # handle boxes touching the image border: "handle cut by the image border"
  max_behind: 0.3          # if more of the handle box lies behind the door plane, that plane is
                           # another surface: segment on the handle box's own plane instead
  depth_offset: 0.01       # m, centroid moved back along the viewing ray (visible-surface bias)
  max_incidence_deg: 85.0  # the handle's plane seen nearly edge-on (normal this far from the view
                           # ray): "plane seen edge-on" (its depth is degenerate; on 60 dev
                           # sessions such rows were off every true handle in 47 of 89)
  grow: true               # handle points grown beyond the box to the whole handle: the points in
                           # front of the door plane connected to the box's (a loose box on a long
                           # bar); not when they run on past the grown box (a hand, an open drawer)
  grow_margin: 0.25        # m at the handle's depth: the box grown by this on every side
  grow_max_points: 40000   # grown box pixels looked at (a pixel stride keeps at most these)
  noise_sigmas: 3.0        # grown: handle pixels stand above the panel's depth noise around the
                           # box (median + this many robust std; far views' quantisation; 0: off)
  max_above: 0.03          # m, grown: pixels farther out than the handle (the box's median height)
                           # by this are a hand or an arm over it, not the handle (0: off)
  max_door_distance: 0.25  # m, handle outside every door box and farther from every door plane
  robot_frames: [arm_flex_link, arm_roll_link, hand_palm_link]  # the arm in TF ([]: no check)
  robot_radius: 0.055      # m, arm as balls along it; over a handle box or this near: "occluded
                           # by the robot"
fallbacks:                 # geometry that does not depend on one box
  ring: true               # handle box without a door box: door plane from a ring of depth around it
  ring_margin: 0.08        # m, ring width at the handle's depth
  ring_max_points: 600     # ring pixels kept (pixel stride as for ROIs)
  proposals: true          # door boxes: connected points in front of the plane are handle proposals
  proposal_min_inlier_ratio: 0.6  # only door boxes whose plane holds this part of their points
                           # (a box seen at a grazing angle or over two surfaces: no proposals)
  proposal_max_points: 6000  # door box pixels looked at (pixel stride chosen to keep about these)
  proposal_min_height: 0.02  # m in front of the door plane, at least
  proposal_max_height: 0.10  # m, at most
  proposal_min_points: 6   # pixels of a proposal (at that stride)
  proposal_min_length: 0.03  # m, longest extent along the door plane
  proposal_max_length: 0.45  # m
  proposal_max_width: 0.08 # m, extent across the longest
  proposal_support_tol: 0.015  # m, the pixels around a proposal this near the door plane ...
  proposal_min_support: 0.6    # ... at least this part of them (a handle is mounted on the panel)
  proposal_score: 0.3      # score of a proposal in the tables
grasp:
  standoff: 0.07           # m, gripper goal this far back along the handle z
  horizontal_roll_deg: 90.0
tracks:
  gate: 0.1                # m, farther from every track's latest position: a new handle
  duplicate_radius: 0.04   # m, two ok handles of one frame this near are one handle: the better box
                           # (detector before proposal, then score) kept, the other "duplicate"
  min_frames: 3            # a track seen in fewer frames is no handle (false detections, mostly):
                           # its rows "unconfirmed track", no track
  min_frames_ungrown: 9    # ... and one none of whose rows grew to a whole handle (handle.grow):
                           # its positions are only the box's part (on the dev sessions no grown
                           # row was off every true handle; 11 % of the others were)
  outlier_mad: 3.0         # track average drops samples beyond this many robust deviations
  complete_min_frames: 3   # a hand hides one end of a handle: moved to the track's whole length,
                           # measured in at least this many rows with both ends free (0: off)
ik:
  frame: hand_palm_link
  max_iterations: 100      # per seed
  damping: 0.0001          # Levenberg-Marquardt damping (plus 0.05 |error|^2)
  step_limit: 0.5          # max change of one variable per iteration (m or rad)
  position_tolerance: 0.001    # m: reachable when within this ...
  orientation_tolerance_deg: 0.5  # ... and this
  n_seeds: 6
  base_standoff: 0.6       # m, first seed: base this far behind the goal, facing it
  seed: 0
