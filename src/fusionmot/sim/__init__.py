"""A small driving simulator with exact ground truth.

* :mod:`fusionmot.sim.world` -- a snapshot of the world in the ego frame (objects, ground);
* :mod:`fusionmot.sim.scenario` -- YAML scenarios: ego and agent motion, clutter, ground truth;
* :mod:`fusionmot.sim.raycast` -- vectorised ray casting (boxes, cylinders, ellipsoids, ground);
* :mod:`fusionmot.sim.lidar` -- LiDAR presets (HDL-64E, 2x Robosense M1) and labelled scans;
* :mod:`fusionmot.sim.camera` -- camera presets and the fast detection-noise model;
* :mod:`fusionmot.sim.render` -- image rendering for the CNN;
* :mod:`fusionmot.sim.scenes` -- random labelled scenes and rendered datasets for training
  and evaluating the camera detector.

Submodules are imported explicitly (``from fusionmot.sim.lidar import LidarSimulator``).
"""
