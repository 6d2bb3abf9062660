# HSR log layout: topics (candidates tried in order) and RGB-D frame assembly.
# Mirrors doorlog.config.LogConfig defaults; copy, edit and pass with --config.
topics:
  rgb:
  - /hsrb/head_rgbd_sensor/rgb/image_rect_color
  - /hsrb/head_rgbd_sensor/rgb/image_raw
  - /hsrb/head_rgbd_sensor/rgb/image_rect_color/compressed
  - /hsrb/head_rgbd_sensor/rgb/image_raw/compressed
  depth:
  - /hsrb/head_rgbd_sensor/depth_registered/image_rect_raw
  - /hsrb/head_rgbd_sensor/depth_registered/image_raw
  - /hsrb/head_rgbd_sensor/depth_registered/image_rect_raw/compressedDepth
  camera_info:
  - /hsrb/head_rgbd_sensor/rgb/camera_info
  - /hsrb/head_rgbd_sensor/depth_registered/camera_info
  points:
  - /hsrb/head_rgbd_sensor/depth_registered/rectified_points
  joint_states:
  - /hsrb/joint_states
  wrench:
  - /hsrb/wrist_wrench/raw
  - /hsrb/wrist_wrench/compensated
  odom:
  - /hsrb/odom
  tf: /tf
  tf_static: /tf_static
  robot_description: /robot_description
frames:
  pair_tolerance_s: 0.02
  odom_frame: odom
  map_frame: map           # when TF has it, the semantic map's frame (empty: always odom)
  camera_frame: ''
  tf_max_gap_s: 1.0
  depth_min_m: 0.05
  depth_max_m: 10.0

