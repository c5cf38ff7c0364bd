# Single-modality run with the LiDAR alone (Table III, "LiDAR" column).
# Tracks are born from LiDAR clusters away from every existing track; camera input is ignored,
# so every track gets `default_class` (its per_class settings apply) and its heading is learned
# from its motion only. Without the camera's class to vouch for a birth, clutter starts more
# tracks, so confirmation is stricter (3 hits in the first 4 frames instead of 2 in 3).
# per_class entries not given here keep the built-in defaults (configs/default.yaml).
tracker:
  mode: lidar
  default_class: car
  # No camera, so no box for the LiDAR visible-surface correction. Set true only for scenes
  # holding just default_class objects (e.g. the paper's single-vehicle Table III run): it then
  # assumes every object has default_class's default_dims.
  lidar_mode_surface_correction: false
  per_class:
    car: {confirm_hits: 3, confirm_window: 4}
