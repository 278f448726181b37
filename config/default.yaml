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
  depth_unaligned: /camera/depth/image_rect_raw     # the depth camera's own depth, registered to colour where
  depth_camera_info: /camera/depth/camera_info      # depth_image is absent (its intrinsics)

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

semantic:                     # paper, Table I (+ graphmap-mode extensions below)
  mode: graphmap              # graphmap: centre estimation, LiDAR range fusion, refinement, negative evidence
                              # paper: Table I behaviour only (box-centre depth, pose frozen at promotion, frozen anchoring)
  # Detections' class labels are mapped onto the COCO names the per-class settings use (semantic/classes.py):
  # lower case, '_' and '-' as spaces, then numeric ids and other vocabularies' names as below.
  class_names: null           # numeric class ids (ROS 1 vision_msgs 1.x, index strings): null = kept as
                              # given, coco80 = COCO's 80 classes in ultralytics order, or a list of names
  class_aliases:              # other names of COCO classes (VOC's, and common synonyms; a user file adds to
                              # these, and keeps a name as it is by mapping it to itself: {sofa: sofa})
    aeroplane: airplane
    diningtable: dining table
    motorbike: motorcycle
    pottedplant: potted plant
    sofa: couch
    tvmonitor: tv
    tv monitor: tv
    television: tv
    fridge: refrigerator
    cellphone: cell phone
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
  refine_positions: null      # null = by mode (graphmap: robust running mean of sightings; paper: never updated)
  refine_huber_m: 0.10        # refine mode only: Huber width of the robust running mean of sightings
  anchoring: null             # null = by mode (graphmap: anchored, objects ride on their keyframe; paper: frozen)
  centre:                     # footprint centre from the visible surface (semantic/centre.py)
    enabled: null             # null = by mode
    box_core: 0.8             # central fraction of the box used for the surface outline
    near_quantile: 0.2        # per image column: this quantile of the depths in the box's upper half
    surface_band_m: 0.15      # nearest-surface cluster: depths within (prior diagonal + band) of the nearest
    partial_weight: 0.01      # an elongated object cut by the image border (no LiDAR silhouette) is placed
                              # with the prior's length beyond the border: a hit, at this position weight
                              # (alone it places an object only where its far end is seen, a depth edge)
    partial_direction_weight: 0.1  # ... and votes on the direction its face runs with this weight
    size_tolerance: 0.3       # a side its LiDAR silhouette spans is as long as seen, within 30 % of the prior
    joint_orientation: true   # an elongated object takes the orientation its sightings agree on
    # ... and the length among these multiples of the prior's: a far end's bearing shows a table or TV longer
    # than its prior; a shorter one is told by where its sightings agree it stands (footprint.py's spread);
    # 5 % apart: a long object placed from its near end sits half the length's error off (0.1 apart, a
    # couch's 0.2 m: up to 5 cm)
    length_scales: [0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.25, 1.3, 1.35, 1.4, 1.45, 1.5]
    # ... and the width among these multiples of the prior's: seen across a corner, the end face shows it
    width_scales: [0.85, 1.0, 1.15]
    length_penalty_m: 0.10    # fit cost [m] per unit |log multiple|, and twice that per unit |log ratio| of
                              # a side measured within size_tolerance (the prior's size is preferred: from
                              # one viewpoint a shorter rectangle often fits a few mm better; a measured
                              # side, more: centre.STRETCH_WEIGHT)
    # Typical horizontal footprints [m] (length >= width) of COCO classes, from common furniture and
    # anthropometric dimensions (e.g. Neufert; dining table 4-6 seats 1.2-1.8 x 0.75-1.0 m).
    default_prior: {length: 0.4, width: 0.4}
    priors:
      person: {length: 0.5, width: 0.3}       # shoulder breadth ~0.45, chest depth ~0.25-0.3
      chair: {length: 0.55, width: 0.5}       # dining chair: seat 0.45-0.5 wide, 0.5-0.55 deep
      couch: {length: 2.0, width: 0.9}        # 3-seat sofa
      bed: {length: 2.05, width: 1.5}         # double bed
      dining table: {length: 1.5, width: 0.85}
      toilet: {length: 0.7, width: 0.4}
      tv: {length: 1.0, width: 0.2}           # 40-50 inch screen on a stand
      potted plant: {length: 0.4, width: 0.4, round: true} # pot 0.25-0.5 m
      bench: {length: 1.5, width: 0.45}
      refrigerator: {length: 0.75, width: 0.7, box: true}  # box: flat faces, placed as a rectangle
      oven: {length: 0.6, width: 0.6, box: true}
      sink: {length: 0.6, width: 0.5}
      suitcase: {length: 0.7, width: 0.45}
      backpack: {length: 0.35, width: 0.25}
      laptop: {length: 0.35, width: 0.25}
      bicycle: {length: 1.75, width: 0.6}
      dog: {length: 0.8, width: 0.3}
      cat: {length: 0.45, width: 0.2}
      bottle: {length: 0.08, width: 0.08, round: true}
      cup: {length: 0.09, width: 0.09, round: true}
      vase: {length: 0.2, width: 0.2, round: true}
  lidar:                      # LiDAR range correction of the visible surface (semantic/lidar.py)
    enabled: null             # null = by mode
    gate_m: 0.3               # a return is fused when |lidar - depth| <= max(gate_m, gate_sigma x sigma)
    gate_sigma: 3.0
    depth_sigma_per_m2: 0.002 # D435 RMS error ~ 0.002 z^2 (datasheet: <= 2 % at 2 m)
    depth_scale_sigma: 0.01   # absolute (scale) accuracy of the depth: 1 % of z (1 sigma)
    lidar_sigma_m: 0.02       # 2D LiDAR range noise (RPLidar-class: ~1-2 cm)
    beams: 1                  # beams on each side of the bearing considered
    min_agree_fraction: 0.5   # fused only where this fraction of the outline agrees (the plane passing over a
                              # low object, the wall behind it agrees at a few points near it)
  evidence:                   # negative evidence (semantic/evidence.py)
    enabled: null             # null = by mode
    dynamic_horizon_s: 2.0    # dynamic class, in view, not occluded, not detected this long: removed
    static_horizon_s: 30.0    # the same for static classes
    max_range_m: 5.0          # expected visible only up to this range (and the depth gate)
    edge_margin_px: 20.0      # projected centre at least this far inside the image
    occlusion_margin_m: 0.3   # measured depth this much nearer than the expected surface: occluded
    max_frame_gap_s: 0.2      # a gap between frames counts at most this much unseen time
    moving_m: 1.0             # a dynamic object whose estimate moved this far is tracked, not mapped:
    moving_unseen_s: 2.0      # ... then removed when not detected this long, in view or not
    moving_speed_mps: 0.3     # ... as is one whose sightings drifted this fast before promotion (walking)
  confusion_ratio: null       # null = by mode (graphmap 3, paper 0 = off): a candidate within the reuse radius
                              # of another class's confirmed object with this many times its hits is that
                              # object misclassified (e.g. chair <-> dining table) and is not promoted
  footprint_merge: null       # null = by mode (graphmap on, paper off): a candidate whose mean lies closer than its
                              # class prior's width to a confirmed same-class object is that object (two
                              # footprints cannot overlap), not a second copy of a large object
  distinct_in_frame: null     # null = by mode (graphmap on, paper off): two same-class detections of a frame
                              # farther apart than the class prior's length are two objects: a confirmed
                              # object takes only the nearer; the other feeds a candidate never merged into it
                              # (lone sightings beyond that length wait aside until a frame shows both)
  body_attitude: true         # the camera turned by base_link's roll and pitch from the odometry at the
                              # image stamp (a VIO's odom frame is gravity-aligned; a walking body sways);
                              # false: the static transform alone
  revisit:                    # promotion over several visits (graphmap): hits of earlier visits count
    enabled: null             # null = by mode
    min_hits_per_visit: 5     # a candidate with this many hits is kept for keep_s (else candidate_expiry_s)
    min_hits_this_visit: 3    # ... and promoted when its total hits pass the gate, this many in the window
    keep_s: 300.0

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
  odometry_scale:             # the odometry's distance scale, calibrated online against scan matches
    enabled: true
    window_m: 100.0
    min_distance_m: 10.0
    min_step_m: 0.2
    max_std_m: 0.05
    max_ratio_error: 0.2
    rescale_batch: true       # the final batch uses the final estimate for every odometry factor
                              # (10 m LiDAR: 2-5x lower ATE; 360 deg: worse on 3 of 8 floors: BENCHMARKS.md)
    min_scale: 0.8
    max_scale: 1.25
    prior_std: 0.2            # until calibrated, an odometry distance d has a std of prior_std x d along the
                              # motion (else the scan factors of the first metres absorb its scale error)
  scan_matching:              # every scan against a local map of the last keyframes
    resolution_m: 0.05
    voxel_m: 0.05             # one matching point per cell, drawn at random (not the first in beam order)
    local_map_keyframes: 10
    linear_window_m: 0.3
    angular_window_rad: 0.26
    min_std_m: 0.015          # noise floor of every scan match, sequential and loop closures alike (one
    min_std_rad: 0.003        # matcher, one sensor: a closure is weighed against the chain by geometry)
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
    max_std_m: 0.08           # along a direction the match leaves this uncertain (a corridor's axis) the
                              # closure keeps the graph's estimate and constrains nothing
    kernel: cauchy            # none | huber | cauchy | dcs
    kernel_width: 3.0         # in standard deviations of the closure
  occupancy:
    log_odds_hit: 0.85
    log_odds_miss: -0.4
    occupied_thresh: 0.65
    free_thresh: 0.196
    missing_ray_m: 5.0        # no-return beams clear this far (0: not at all)
  batch_optimize: true        # a final Levenberg-Marquardt pass over the whole graph
  deskew: true                # a sweeping LiDAR's beams (time_increment) moved to the scan's stamp (odometry)

run:
  progress: true              # progress bar when stderr is a terminal
  reorder_window_s: 0.5       # bag records are re-sorted by header stamp within this window, or longer
  max_reorder_window_s: 5.0   # ... where a topic is logged later behind its stamps (io/bag.py), up to this
  gap_factor: 3.0             # a gap is a period longer than gap_factor x the median period
