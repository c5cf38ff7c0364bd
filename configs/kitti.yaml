# fusionmot on KITTI tracking with published 3D detections (`fusionmot kitti`).
# `tracker:` is a fusionmot.TrackerConfig; `kitti:` is fusionmot.apps.kitti.KittiRunConfig.
# Every tracker value that matters here is pinned (not left to the library defaults, which may
# change). Tuned on the 10-sequence train split only (the val labels are held back); what was
# measured: docs/results.md#kitti-tracking and docs/decisions.md#kitti-application.
tracker:
  mode: camera              # the 3D detections enter as camera measurements (x, y, psi)
  classes: [car, pedestrian]
  ego_sigma_v: 0.05
  ego_sigma_vy: 0.05
  ego_sigma_omega: 0.005
  attribute_smoothing: 0.3
  reverse_speed_threshold: 0.5
  class_aware_association: true  # a detection updates tracks of its class only (always on here)
  per_class:
    car:
      sigma_accel: 2.0
      sigma_yaw_accel: 0.6
      max_yaw_rate: 1.0       # |omega| bound [rad/s]
      yaw_rate_prior_sigma: 1.0
      camera_sigma_depth: [0.15, 0.005]    # LiDAR-detector boxes: ~0.15 m + 0.5 % of range
      camera_sigma_lateral: [0.1, 0.003]
      camera_sigma_psi: 0.2
      camera_gate: 20.0
      init_sigma_v: 6.0
      init_sigma_omega: 0.5
      birth_min_score: 0.95   # = sigmoid(2.94): only confident PointRCNN boxes start tracks
      birth_exclusion_radius: 2.5
      confirm_hits: 1         # ... and confirm at once (the birth score is the evidence)
      confirm_window: 3
      delete_hits: 1          # keep a track while it had a hit in the last 12 frames (1.2 s)
      delete_window: 12
      heading_flip: true
    pedestrian:
      sigma_accel: 1.0
      sigma_yaw_accel: 2.0
      max_yaw_rate: 2.0
      yaw_rate_prior_sigma: 1.0
      camera_sigma_depth: [0.1, 0.005]
      camera_sigma_lateral: [0.1, 0.003]
      camera_sigma_psi: 0.5
      camera_gate: 20.0
      init_sigma_v: 1.5
      init_sigma_omega: 1.0
      birth_min_score: 0.95
      birth_exclusion_radius: 0.4
      confirm_hits: 2
      confirm_window: 3
      delete_hits: 1
      delete_window: 12
      heading_flip: true
kitti:
  classes: [car, pedestrian]
  box2d: blend              # detection | projection | blend (blend scores best: docs/decisions.md#box2d)
  blend_weight: 0.5         # weight of the detection's 2D box in the blend
  output_max_age: 0         # also write tracks coasting for up to this many frames
  detectors:
    pointrcnn:              # raw scores are logits; low ones may update, not start, a track
      min_score: {car: 0.0, pedestrian: 1.0}
      box2d_width_scale: {pedestrian: 0.66}   # labelled / detected width, train median
      birth_min_score: {car: 0.95, pedestrian: 0.95}  # sigmoid(2.94): confident boxes only
      output_min_score: {car: 0.85, pedestrian: 0.9}  # write tracks with smoothed score >= this
      suppressed_by: {pedestrian: [cyclist]}  # most cyclists are also reported as pedestrians
      suppress_iou: 0.5       # image IoU at which a stronger cyclist box is the same object
    pvrcnn:                 # raw scores are probabilities
      min_score: {car: 0.3, pedestrian: 0.3}
      box2d_width_scale: {pedestrian: 0.75}
      birth_min_score: {car: 0.7, pedestrian: 0.7}
  rrc2d:                    # only with --use-2d
    min_score: {car: 0.5, pedestrian: 0.7}
    min_iou: 0.5
    refine_classes: [car]     # write the RRC box of matched car tracks (pedestrians: worse)
    keep_alive: false         # mark_seen on RRC-confirmed tracks (docs/decisions.md#rrc2d)
    image_classes: [car, pedestrian]  # RRC boxes no 3D track explains: image-only tracks
    image_min_score: {car: 0.5, pedestrian: 0.8}  # RRC score to start an image-only track
    image_min_iou: 0.3        # IoU of a continuing box with the track's predicted box
    image_max_age: 10         # frames (1 s) an output identity waits to be continued
