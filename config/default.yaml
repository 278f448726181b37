# graphmap defaults. Override with `--config FILE` (same layout, any subset) and
# `--set section.key=value`. Units: metres, radians, seconds.

topics:                       # input contract (ROS 2 names)
  scan: /scan                 # sensor_msgs/msg/LaserScan
  odom: /odom                 # nav_msgs/msg/Odometry (T265 VIO, odom -> base_link)
  tf: /tf                     # tf2_msgs/msg/TFMessage
  tf_static: /tf_static       # tf2_msgs/msg/TFMessage
  color_image: /camera/color/image_raw                      # sensor_msgs/msg/Image rgb8/bgr8
  camera_info: /camera/color/camera_info                    # sensor_msgs/msg/CameraInfo
  depth_image: /camera/aligned_depth_to_color/image_raw     # 16UC1 mm or 32FC1 m
  detections: /detections     # vision_msgs/msg/Detection2DArray (optional)

frames:                       # REP-105
  map: map
  odom: odom
  base_link: base_link
  laser: laser
  camera_link: camera_link
  camera_optical: camera_color_optical_frame

# Static extrinsics used when the source has no /tf_static (pose of child in parent).
extrinsics:
  - {parent: base_link, child: laser, xyz: [0.20, 0.0, 0.30], rpy: [0.0, 0.0, 0.0]}
  - {parent: base_link, child: camera_link, xyz: [0.30, 0.0, 0.25], rpy: [0.0, 0.0, 0.0]}
  # REP-103 optical frame: z forward, x right, y down
  - {parent: camera_link, child: camera_color_optical_frame, xyz: [0.0, 0.0, 0.0], rpy: [-1.5707963267948966, 0.0, -1.5707963267948966]}

semantic:                     # paper, Table I
  confidence_cutoff: 0.65     # per-class confidence cutoff (all classes)
  class_cutoffs: {}           # per-class overrides, e.g. {person: 0.5}
  classes: []                 # classes to map; empty = every class
  merge_radius_m: 0.20        # same-frame merge radius
  reuse_radius_m: 0.80        # reuse radius in map
  promotion:                  # promotion gate (hits / s / mean)
    min_hits: 10
    window_s: 2.0
    min_mean_score: 0.50
  depth:                      # depth gate and robust-depth patch
    min_m: 0.3
    max_m: 5.0
    patch_px: 5               # side [px] of the centre patch whose median (zeros ignored) is the depth
  candidate_expiry_s: 1.5     # a short-term candidate not seen for longer is dropped (author's code)
  dynamic_classes: [person]   # objects of these classes are flagged dynamic (for negative evidence)
  refine_positions: false     # paper mode: a confirmed object's pose is never updated after promotion
  refine_huber_m: 0.10        # refine mode only: Huber width of the robust running mean of sightings
  anchoring: anchored         # anchored: objects ride on their keyframe through loop closures; frozen: the paper

detector:                     # used instead of /detections when `model` is set
  model: null                 # an ultralytics-style ONNX export (yolo export format=onnx)
  conf: 0.25
  iou: 0.7
  max_detections: 300
  providers: [CPUExecutionProvider]
  intra_op_threads: 2
  inter_op_threads: 1
  allow_spinning: false       # do not busy-wait: the detector shares the cores with SLAM

slam:                         # SLAM Toolbox-like defaults
  map_resolution_m: 0.05      # occupancy raster cell size
  max_laser_range_m: 20.0     # beams beyond are not matched
  keyframes:                  # a new keyframe after this much travel, turn or time
    min_travel_m: 0.5
    min_heading_rad: 0.5
    max_interval_s: 10.0
  odometry_noise:             # used when /odom covariances carry no information about the motion
    sigma_xy_per_m: 0.05
    sigma_yaw_per_rad: 0.1
    sigma_xy_min_m: 0.02
    sigma_yaw_min_rad: 0.01
    kernel: huber             # odometry slips and bumps: heavy-tailed errors (calibrated online, see README)
    kernel_width: 1.345
  scan_matching:              # every scan against a local map of the last keyframes
    resolution_m: 0.05
    voxel_m: 0.05
    local_map_keyframes: 10
    linear_window_m: 0.3
    angular_window_rad: 0.26
  loop_closure:
    enabled: true
    search_radius_m: 3.0      # candidates within this distance of the current estimate (plus drift)
    min_separation_keyframes: 20
    min_separation_m: 5.0     # path travelled between a candidate and now
    drift_per_m: 0.03         # search window grows with the path since the last closure
    max_window_m: 5.0
    angular_window_rad: 0.52
    submap_keyframes: 5       # candidate submap: the candidate and this many keyframes on each side
    max_candidates: 2
    cooldown_keyframes: 5     # keyframes without a search after an accepted closure
    min_score: 0.55
    min_inlier_fraction: 0.6
    max_ambiguity: 0.9        # reject when a distinct second peak scores this close to the best
    kernel: cauchy            # none | huber | cauchy | dcs
    kernel_width: 3.0         # in standard deviations of the closure
  occupancy:
    log_odds_hit: 0.85
    log_odds_miss: -0.4
    occupied_thresh: 0.65
    free_thresh: 0.196
    missing_ray_m: 5.0        # no-return beams clear this far (0: not at all)
  batch_optimize: true        # a final Levenberg-Marquardt pass over the whole graph

run:
  progress: true              # progress bar when stderr is a terminal
  reorder_window_s: 0.5       # bag records are re-sorted by header stamp within this window
  gap_factor: 3.0             # a gap is a period longer than gap_factor x the median period
