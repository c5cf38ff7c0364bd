"""Hand the camera the ground the LiDAR measured: monocular depth on a hill.

Run (from any directory; it needs the ``camera`` and ``lidar`` extras)::

    python examples/camera_lidar_ground.py

A monocular detector reads an object's depth mostly from where it touches the road. Here
three cars stand 22-38 m ahead on a road that starts to climb 4 % at 10 m, so they are
0.5-1.1 m above the ego's plane. One frame is rendered and scanned by a simulated HDL-64E;
the shipped detector then runs twice:

1. camera only: the depth refiner assumes a flat road;
2. ``Pipeline(..., lidar_ground=True)``: the LiDAR's ground points become a
   :class:`fusionmot.lidar.surface.GroundSurface`, which the refiner trained for a known
   ground reads instead.

It prints each car's BEV position error for both.
"""

from __future__ import annotations

import math

from fusionmot import Tracker
from fusionmot.camera import DetectorConfig, MonoDetector
from fusionmot.datasets.kitti import kitti_p2_calib
from fusionmot.geometry import Box3D
from fusionmot.lidar import LidarProcessor
from fusionmot.pipeline import Pipeline
from fusionmot.sim.lidar import LidarSimulator
from fusionmot.sim.render import render
from fusionmot.sim.world import Ground, SceneObject, World


def hill_errors() -> tuple[tuple[SceneObject, ...], dict[str, list[float]]]:
    """The cars, and each car's BEV position error [m] per pipeline."""
    hill = Ground(breaks=(10.0,), grades=(0.0, 0.04))  # flat to 10 m, then 4 % up
    cars = tuple(
        SceneObject(k + 1, "car", Box3D(x, y, float(hill.height(x, y)) + 0.78, 4.2, 1.8, 1.56,
                                        psi), (0.7, 0.1, 0.1), True, f"car_{k + 1}")
        for k, (x, y, psi) in enumerate([(22.0, -2.0, 0.1), (32.0, 2.5, 3.0), (38.0, -9.0, 0.3)])
    )  # fmt: skip
    world = World(0.0, cars, hill)
    calib = kitti_p2_calib()
    image = render(world, calib, rng=0).image
    points = LidarSimulator("HDL-64E-fast").scan(world, rng=0).points

    refine = DetectorConfig(refine_depth=True)
    pipelines = {
        "camera only": Pipeline(LidarProcessor(), MonoDetector.pretrained(refine), Tracker()),
        "LiDAR ground": Pipeline(LidarProcessor(),
                                 MonoDetector.pretrained(refine, ground_rows=True), Tracker(),
                                 lidar_ground=True),
    }  # fmt: skip
    errors = {}
    for name, pipe in pipelines.items():
        meas = pipe.measure(points, image, calib).camera
        errors[name] = [
            min((math.hypot(m.x - c.box.x, m.y - c.box.y) for m in meas if m.cls == "car"),
                default=math.inf)
            for c in cars
        ]  # fmt: skip
    return cars, errors


def main() -> None:
    cars, errors = hill_errors()
    print(f"{'car':<8}{'x [m]':>7}{'ground [m]':>12}" + "".join(f"{n:>16}" for n in errors))
    for k, c in enumerate(cars):
        ground = c.box.z - c.box.h / 2
        row = "".join(f"{err[k]:>14.2f} m" for err in errors.values())
        print(f"{c.name:<8}{c.box.x:>7.1f}{ground:>12.2f}{row}")


if __name__ == "__main__":
    main()
