"""Simulate the urban scene, run LiDAR processing + a simulated camera + the tracker, score it.

Run (from any directory: ``urban`` is the scenario shipped in the package, the same file as
the repository's ``configs/sim/urban.yaml``)::

    python examples/simulation.py            # ~40 s on one core

This is the demo's loop in 40 lines, for a user who wants to plug in their own detector or
tracker settings. ``fusionmot demo`` does the same for three tracker modes and writes plots.
"""

from __future__ import annotations

import numpy as np

from fusionmot import Tracker, TrackerConfig
from fusionmot.eval.state import StateEvaluator, paper_comparison_markdown
from fusionmot.lidar import LidarConfig, LidarProcessor
from fusionmot.pipeline import Pipeline
from fusionmot.sim.camera import CameraNoiseModel, zed2i_calib
from fusionmot.sim.lidar import LidarSimulator
from fusionmot.sim.scenario import Scenario, scenario_path


def main() -> None:
    scenario = Scenario.load("urban", seed=0)
    lidar_sim = LidarSimulator("RS-M1x2-fast")  # the paper's two Robosense M1, 0.4 deg grid
    camera = CameraNoiseModel(zed2i_calib(), rng=1)  # detection-noise model (no rendering)
    tracker = Tracker(TrackerConfig.from_yaml(scenario_path("urban")))  # its `tracker:` section
    pipe = Pipeline(LidarProcessor(LidarConfig()), None, tracker)
    evaluator = StateEvaluator(gate=2.0)
    rng = np.random.default_rng(0)
    for frame in scenario.frames():
        scan = lidar_sim.scan(frame.world, rng=rng)  # (N, 4) points + per-point labels
        detections = camera.detect_world(frame.world)  # list[CameraMeasurement]
        tracks = pipe.step(frame.t, frame.ego, points=scan.points, camera=detections)
        counts = scan.counts()
        visible = {a.name for a in frame.truth if counts.get(a.id, 0) >= 10}
        evaluator.add_frame(frame.t, frame.truth, tracks, visible)
    print(paper_comparison_markdown(evaluator.result()))


if __name__ == "__main__":
    main()
