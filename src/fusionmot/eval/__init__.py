"""Evaluation: KITTI tracking metrics (trackeval) and state-estimation errors."""
