# Articulation learning defaults (doorlog.articulation.config.ArticulationConfig).
# The dataclass defaults must equal this file; tests/test_articulation_config.py checks it.

# MLESAC observation model
sigma: 0.01               # inlier noise standard deviation of the handle position [m]
sigma_orientation: 0.2    # inlier noise of the handle orientation [rad] (use_orientation only)
e_max: 0.5                # half-width of the uniform outlier density 1/(2 e_max) [m]
gamma_init: 0.5           # initial inlier ratio of the EM
em_iterations: 3          # EM iterations when scoring hypotheses
em_iterations_final: 50   # max Newton steps to the EM fixed point (likelihood of the refined model)
iterations: 100           # MLESAC hypotheses per model
score_points: 300         # hypotheses are scored on at most this many random observations
refine_points: 200        # the best hypothesis is refined on at most this many (evenly spaced)
refine_rounds: 2          # (EM -> weighted least squares) rounds on the best hypothesis
inlier_threshold: 0.5     # z_i above which an observation counts as an inlier
max_radius: 2.0           # largest hinge radius considered; larger circles are rejected [m]
estimate_sigma: true      # each model's noise sigma by EM from the data, in [sigma_floor, sigma]
sigma_floor: 0.002        # least noise sigma: tracker bias below which fits count as equal [m]

# Physical plausibility (explicit priors, docs/articulation.md); log prior 0 at the most plausible
priors: true              # false: BIC alone (the thesis)
gravity: [0.0, 0.0, 1.0]  # up direction of the trajectory frame (odom, REP 103); null: unknown
direction_prior_deg: 5.0  # std of a hinge axis from vertical / a slide from horizontal [deg]
horizontal_hinge_weight: 0.2  # prior weight of a horizontal hinge (dishwasher, oven)
vertical_slide_weight: 0.1    # prior weight of a vertical slide (sash window)
radius_range: [0.1, 1.2]  # plausible hinge radius (handle to hinge) from door sizes [m]
radius_prior_width: 0.05  # Gaussian tail of the radius prior above that range [m]

# Track segmentation and fit quality
trim_release: true        # drop leading/trailing runs of outliers (the release hook) and refit
min_explained: 0.75       # below this share of observations within 2.5 sigma: "no model fits"
use_orientation: false    # add the orientation error to the likelihood when quaternions exist

# Hinged doors: parameters from the held hand's orientation (doorlog.articulation.hand_turn)
turn_evidence: true       # the hand's turn about the hinge axis joins each model's score
turn_refine: true         # refine a selected revolute model on positions and hand orientations
turn_sigma_floor_deg: 0.1 # least noise of the hand's orientation about the leaf (encoders, odometry) [deg]
turn_min_rigid: 0.5       # least share of the track the hand holds rigidly to the leaf
turn_seed: true           # also try the hinge from the turn itself (a short or biased arc)
turn_seed_min_deg: 5.0    # ... when the orientations turn at least this much [deg]

# Slides: the direction from the track and the perceived front (doorlog.articulation.front_normal)
front_normal_refine: true # combine a selected prismatic direction with the front's normal (grasps.parquet)
front_normal_deg: 1.0     # accuracy of the perceived front normal [deg]
leaf_hinge: true          # human demonstrations: a hinge the door leaf's turning planes agree on decides the model (docs/articulation.md)
leaf_agree_m: 0.03        # ... unless the handle track's own revolute fit has its hinge this close to the leaf's [m]
seed: 0                   # numpy Generator seed (reproducible fits)

# Incremental fitting
incremental_min_n: 5      # first prefix length evaluated
incremental_iterations: 30  # MLESAC hypotheses per model when warm-started from the last prefix

# Priors from experience (Algorithm 6.2)
merge_top_k: 5            # joint refits per new trajectory after cheap pruning
merge_max_angle_deg: 30.0   # prune stored models whose axis/direction differs more than this
merge_max_radius_ratio: 2.0 # prune revolute models whose radius ratio exceeds this
merge_max_center_dist: 0.5  # prune revolute models whose centres (handle frame) differ more [m]

# Semantic map
map_match_radius: 0.15    # `doorlog map lookup/plan`: the nearest handle within this distance [m]
# An opening is the revisit of a stored door when every observed key agrees within (docs/articulation.md):
map_tol_position: 0.03    # closed handle position [m]
map_tol_hinge: 0.04       # hinge line, horizontal distance [m]
map_tol_radius: 0.025     # hinge radius [m]
map_tol_angle_deg: 10.0   # door normal, opening direction [deg]
map_tol_width: 0.05       # door front width [m]
map_tol_handle_length: 0.03  # grown handle's visible length [m]
plan_steps: 20            # poses in an open-loop plan
