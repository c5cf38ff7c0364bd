# fusionmot default configuration.
# The `tracker:` section is read by fusionmot.TrackerConfig.from_yaml(); other top-level
# sections (lidar, camera, sim, pipeline) belong to other modules' configs.
# Units: SI and radians. Values equal the built-in defaults of fusionmot.tracking.config
# (see its module docstring for why each was chosen).
tracker:
  mode: fused                 # fused | camera | lidar (single-modality runs of Table III)
  classes: [car, pedestrian, cyclist]
  default_class: car          # class of tracks born in lidar mode (no camera class there)
  ego_sigma_v: 0.05           # ego speed error [m/s], propagated into Q (0 disables)
  ego_sigma_vy: 0.05          # ego side-slip speed error [m/s]
  ego_sigma_omega: 0.005      # ego yaw-rate error [rad/s]
  attribute_smoothing: 0.3    # weight of a new detection in dims / z / score smoothing
  reverse_speed_threshold: 0.5  # v < -this [m/s] -> use (psi + pi, -v)
  class_aware_association: false  # true: a camera detection only updates tracks of its class
  class_mismatch_cost: 0.0     # soft version: extra camera-track cost across classes (0 = paper)
  lidar_origin: [0.0, 0.0]    # LiDAR position (x, y) in the ego frame [m] (surface correction)
  lidar_mode_surface_correction: false  # lidar mode: correct with default_class's box
  per_class:
    car:
      sigma_accel: 2.0              # process noise: longitudinal acceleration std [m/s^2]
      sigma_yaw_accel: 0.6          # process noise: yaw acceleration std [rad/s^2]
      lidar_sigma: 0.15             # LiDAR centroid std along x and y [m]
      camera_sigma_depth: [0.1, 0.03]     # camera std along line of sight: a + b*range [m]
      camera_sigma_lateral: [0.05, 0.005] # camera std across line of sight: a + b*range [m]
      camera_sigma_psi: 0.1         # camera heading std [rad]
      lidar_gate_prob: 0.999        # LiDAR-track chi-square (2 dof) gate probability
      camera_gate: 20.0             # camera-track gate on squared Mahalanobis distance
      camera_max_distance: 0.0      # > 0: also gate camera-track pairs on distance [m]
      camera_lidar_gate: 4.0        # camera-LiDAR gate on squared Euclidean distance [m^2]
      init_sigma_psi: 1.5707963267948966  # initial heading std without a camera [rad]
      init_sigma_v: 6.0             # initial speed std [m/s] (speed starts at 0)
      init_sigma_omega: 0.5         # initial yaw-rate std [rad/s] (starts at 0)
      confirm_hits: 2               # M_c (birth counts as a hit)
      confirm_window: 3             # N_c
      delete_hits: 2                # M_e
      delete_window: 10             # N_e
      birth_min_score: 0.3          # weaker detections never start a track
      birth_min_extent: 0.0         # > 0: cluster extent >= this x min(l, w) to start a track
      birth_exclusion_radius: 2.5   # no birth this close [m] to an existing track
      heading_flip: true            # correct front/back flips of the camera heading
      heading_flip_threshold: 1.5707963267948966  # flip when |wrapped innovation| > this [rad]
      heading_flip_votes: 3         # after this many flips in a row, flip the track instead
      heading_vote_max_std: 0.6     # only camera headings with std <= this [rad] vote
      default_dims: [4.5, 1.8, 1.6]   # (l, w, h) [m] until a camera detection gives dims
      lidar_surface_offset: 1.0     # LiDAR centroid on visible faces: 1 = box faces, 0 = off
      lidar_surface_sigma: 0.15     # shape-model error, fraction of that offset
      lidar_face_anchor: true       # with cluster points: place the box on the faces they show
      lidar_axis_sigma: 0.0         # > 0: faces' axis as a heading measurement, std floor [rad]
      birth_axis_sigma: 0.0         # > 0: unknown camera heading at birth -> cluster axis, std [rad]
      max_yaw_rate: 1.0             # |omega| bound [rad/s] (slow tracks drift otherwise)
      yaw_rate_prior_sigma: 1.0     # pseudo-measurement omega = 0 [rad/s] without camera psi
    pedestrian:
      sigma_accel: 1.0
      sigma_yaw_accel: 2.0
      lidar_sigma: 0.08
      camera_sigma_depth: [0.1, 0.04]
      camera_sigma_lateral: [0.05, 0.006]
      camera_sigma_psi: 0.3
      lidar_gate_prob: 0.999
      camera_gate: 20.0
      camera_max_distance: 0.0
      camera_lidar_gate: 2.0
      init_sigma_psi: 1.5707963267948966
      init_sigma_v: 1.5
      init_sigma_omega: 1.0
      confirm_hits: 2
      confirm_window: 3
      delete_hits: 2
      delete_window: 8
      birth_min_score: 0.3
      birth_min_extent: 0.0
      birth_exclusion_radius: 0.4
      heading_flip: true
      heading_flip_threshold: 1.5707963267948966
      heading_flip_votes: 3
      heading_vote_max_std: 0.6
      default_dims: [0.6, 0.6, 1.75]
      lidar_surface_offset: 0.64    # about 2/pi: round objects
      lidar_surface_sigma: 0.15
      lidar_face_anchor: false      # no faces
      lidar_axis_sigma: 0.0
      birth_axis_sigma: 0.0
      max_yaw_rate: 2.0
      yaw_rate_prior_sigma: 1.0
    cyclist:
      sigma_accel: 1.5
      sigma_yaw_accel: 1.0
      lidar_sigma: 0.1
      camera_sigma_depth: [0.1, 0.035]
      camera_sigma_lateral: [0.05, 0.006]
      camera_sigma_psi: 0.2
      lidar_gate_prob: 0.999
      camera_gate: 20.0
      camera_max_distance: 0.0
      camera_lidar_gate: 3.0
      init_sigma_psi: 1.5707963267948966
      init_sigma_v: 4.0
      init_sigma_omega: 0.8
      confirm_hits: 2
      confirm_window: 3
      delete_hits: 2
      delete_window: 10
      birth_min_score: 0.3
      birth_min_extent: 0.0
      birth_exclusion_radius: 1.2
      heading_flip: true
      heading_flip_threshold: 1.5707963267948966
      heading_flip_votes: 3
      heading_vote_max_std: 0.6
      default_dims: [1.8, 0.6, 1.7]
      lidar_surface_offset: 1.0
      lidar_surface_sigma: 0.15
      lidar_face_anchor: true
      lidar_axis_sigma: 0.0
      birth_axis_sigma: 0.5
      max_yaw_rate: 1.5
      yaw_rate_prior_sigma: 1.0

# LiDAR processing (paper section II-B): fusionmot.lidar.LidarConfig.
# Load with LidarConfig.from_yaml(path) or fusionmot.config.from_dict(LidarConfig, y["lidar"]).
# Distances in metres, angles in degrees. See src/fusionmot/lidar/config.py for every field.
lidar:
  ground_method: grid          # grid (own, default) | patchworkpp | ransac
  cluster_method: euclidean    # euclidean (own, exact, default) | dbscan (open3d)
  position: centroid           # centroid (paper) | voxel_centroid | box (L-shape fit centre)
  min_range: 2.0
  max_range: 80.0
  # concentric-zone polar grid of the ground segmenter
  zone_radii: [0.0, 8.0, 24.0, 48.0, 80.0]
  zone_rings: [4, 8, 8, 4]
  zone_sectors: [16, 36, 72, 72]
  lpr_points: 10
  seed_height: 0.25
  ground_threshold: 0.15
  plane_iterations: 3
  min_bin_points: 8
  max_tilt_deg: 20.0
  max_step: 0.3
  max_grade_change: 0.1
  reference_radius: 20.0
  plane_ridge: 0.05
  min_plane_support: 0.03
  max_height_above_ground: 3.0
  # Euclidean clustering and cluster filters
  cluster_tolerance: 0.5
  min_cluster_points: 5
  max_cluster_points: 30000
  min_cluster_height: 0.2
  max_cluster_height: 4.0
  max_cluster_extent: 15.0
  box_fit_step_deg: 1.0
  # baselines
  dbscan_min_points: 3
  dbscan_voxel_size: 0.0
  ransac_distance: 0.2
  ransac_iterations: 200
  patchwork_sensor_height: null   # null: estimated per scan
  seed: 0
