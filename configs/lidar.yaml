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
