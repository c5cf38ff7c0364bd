# Single-modality run with the LiDAR alone (Table III, "LiDAR" column).
# Tracks are born from LiDAR clusters outside every track's gate; camera input is ignored,
# so every track gets `default_class` and its heading is learned from its motion only.
# per_class entries not given here keep the built-in defaults (configs/default.yaml).
tracker:
  mode: lidar
  default_class: car
