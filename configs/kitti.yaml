# fusionmot on KITTI tracking with published 3D detections (`fusionmot kitti`).
# `tracker:` is a fusionmot.TrackerConfig (per_class entries override the built-in defaults of
# fusionmot.tracking.config, see configs/default.yaml); `kitti:` is
# fusionmot.apps.kitti.KittiRunConfig. Tuned on the 10-sequence train split only (the val
# labels are held back); the sweep and its numbers are in NOTE_kitti.md.
tracker:
  mode: camera              # the 3D detections enter as camera measurements (x, y, psi)
  classes: [car, pedestrian]
  per_class:
    car:
      camera_sigma_depth: [0.15, 0.005]    # LiDAR-detector boxes: ~0.15 m + 0.5 % of range
      camera_sigma_lateral: [0.1, 0.003]
      camera_sigma_psi: 0.2
      birth_min_score: 0.95   # = sigmoid(2.94): only confident PointRCNN boxes start tracks
      confirm_hits: 1         # ... and confirm at once (the birth score is the evidence)
      delete_hits: 1          # keep a track while it had a hit in the last 12 frames (1.2 s)
      delete_window: 12
    pedestrian:
      camera_sigma_depth: [0.1, 0.005]
      camera_sigma_lateral: [0.1, 0.003]
      camera_sigma_psi: 0.5
      birth_min_score: 0.95
      delete_hits: 1
      delete_window: 12
kitti:
  classes: [car, pedestrian]
  box2d: detection          # detection | projection (see NOTE_kitti.md for which scores better)
  output_max_age: 0         # also write tracks coasting for up to this many frames
  detectors:
    pointrcnn:              # raw scores are logits; low ones may update, not start, a track
      min_score: {car: 0.0, pedestrian: 1.0}
    pvrcnn:                 # raw scores are probabilities
      min_score: {car: 0.5, pedestrian: 0.5}
  rrc2d:
    min_score: {car: 0.5, pedestrian: 0.5}
    min_iou: 0.5
