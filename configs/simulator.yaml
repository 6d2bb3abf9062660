# doorlog simulator defaults (doorlog/sim/config.py's dataclass defaults equal this file; a test checks).
# Pass a file with any subset of these keys to `doorlog simulate --config FILE`.
camera:            # head RGB-D camera, Xtion-like, registered depth (ROS optical frame)
  width: 640
  height: 480
  fx: 537.0
  fy: 537.0
  cx: 319.5
  cy: 239.5
  fps: 15.0
  min_range: 0.4   # m, closer is invalid (0)
  max_range: 6.0
depth_noise:       # structured-light model
  sigma_a: 0.0012  # axial sigma = a + b (z - 0.4)^2  [m]
  sigma_b: 0.0019
  baseline: 0.075  # m, projector-camera baseline for disparity quantisation
  disparity_step: 0.125  # px (1/8 sub-pixel disparity)
  edge_jump: 0.05  # m, depth jump that marks an edge
  p_edge: 0.7      # dropout probability on edge pixels
  grazing_cos: 0.15  # |cos incidence| below this is dropped
  dark_luma: 0.1   # albedo luminance below this is "dark"
  p_dark: 0.8
  specular_cos: 0.85  # specular (metal) surfaces facing the sensor above this cos drop out
  p_specular: 0.7
  p_random: 0.003
rgb_noise:
  sigma: 2.0       # Gaussian noise, 0-255 scale
  vignette: 0.25
session:
  duration: 30.0   # s
  control_rate: 100.0  # Hz: joint_states, tf, wrench
  odom_rate: 50.0
  start_stamp_ns: 1700000000000000000
  start_distance: [1.25, 1.6]  # m, robot start in front of the target handle
  joint_noise: 0.0 # rad, encoder noise on logged joints (TF follows the logged joints)
wrench:            # wrist F/T sensor and door force model
  bias_force: 2.0  # N, sigma of the per-session bias
  bias_torque: 0.15
  noise_force: 0.35
  noise_torque: 0.02
  hand_mass: 0.6   # kg, below the sensor
  hand_com: 0.07   # m, along the palm approach axis
  compliance: 900.0  # N/m, hand stiffness: palm error = force / compliance
  drift: 0.003     # m, slow random palm error
  torque_threshold: 1.2  # Nm, unlatch turn cancelled above this
  force_threshold: 12.0  # N, pull/push probe switches above this
  door_friction: 1.5     # Nm, hinged doors (Coulomb)
  door_spring: 2.0       # Nm/rad (self-closing)
  door_damping: 1.0      # Nm s/rad
  drawer_friction: 6.0   # N
  latch_force: 25.0      # N, a latched door resists up to this
  magnet_force: 18.0     # N, magnetic catch breakaway (cabinets, refrigerator)
  lever_stiffness: 0.95  # Nm/rad, lever/knob return spring (turned fully, lever 0.7 or knob 0.9 rad: under the 1.2 Nm threshold)
  lever_preload: 0.3     # Nm
  blocked_stiffness: 30.0  # Nm/rad, lever turned the wrong way
scene:             # ranges are [low, high]; target_* null = drawn from the seed
  revolute_radius: [0.3, 0.9]
  cabinet_door_width: [0.36, 0.48]
  room_door_width: [0.8, 0.95]
  fridge_width: [0.55, 0.7]
  room_handle_height: [0.9, 1.05]
  cabinet_opening_deg: [60.0, 95.0]
  fridge_opening_deg: [55.0, 85.0]
  room_opening_deg: [45.0, 75.0]
  drawer_opening: [0.2, 0.32]
  p_push: 0.5            # probability a room door opens by pushing
  dark_handle_prob: 0.3  # probability a handle is black (depth dropouts)
  target_hinge: null     # left | right (revolute targets)
  target_handle: null    # lever | knob | bar
  target_handle_height: null
  target_opening: null   # rad (revolute) or m (drawer)
  target_push: null      # true | false (room doors)
