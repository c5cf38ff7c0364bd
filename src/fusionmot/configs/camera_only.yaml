# Single-modality run with the camera alone (Table III, "camera" column).
# Tracks are born from unmatched camera detections; LiDAR input is ignored.
# per_class entries not given here keep the built-in defaults (configs/default.yaml).
tracker:
  mode: camera
