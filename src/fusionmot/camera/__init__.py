"""Camera processing (section II-A of the paper): a monocular 3D detector.

The paper runs each frame through a CNN 3D detector and hands the tracker
``z_cam = (x, y, psi, class)`` in the vehicle frame. This package provides:

* :class:`MonoDetector`: a small single-stage CenterNet/SMOKE-style network (torch) with
  shipped weights trained on the simulator's renders (:meth:`MonoDetector.pretrained`);
* :class:`DepthRefiner`: a second stage that corrects each detection's depth from a crop of
  the image at its own resolution (``DetectorConfig(refine_depth=True)``; shipped weights,
  ``fusionmot train-refiner``);
* :class:`CameraDetector`: the protocol any detector implements
  (``detect(image, calib) -> list[CameraMeasurement]``), so other networks or KITTI
  detection files plug into the same pipeline;
* training (:mod:`fusionmot.camera.train`, :mod:`fusionmot.camera.train_refine`, one loop in
  :mod:`fusionmot.camera.fit`) and scoring (:mod:`fusionmot.camera.evaluate`) on labelled
  frames, behind ``fusionmot train-detector``, ``fusionmot train-refiner`` and ``fusionmot
  eval-detector`` (:mod:`fusionmot.apps`).

The package does not import the simulator: rendered training and evaluation frames come
from :mod:`fusionmot.sim.scenes`, KITTI files from :mod:`fusionmot.datasets.kitti`.
Inside, :mod:`~fusionmot.camera.preprocess` (image normalisation and resizing) and
:mod:`~fusionmot.camera.model` are leaves; :mod:`~fusionmot.camera.targets` builds on them,
:mod:`~fusionmot.camera.refine` on those, :mod:`~fusionmot.camera.detector` on all of them.

Example::

    from fusionmot.camera import MonoDetector
    detector = MonoDetector.pretrained()
    measurements = detector.detect(image, calib)   # (H, W, 3) uint8 RGB, CameraCalib
"""

from .detector import CameraDetector, DetectorConfig, MonoDetector
from .refine import DepthRefiner

__all__ = ["CameraDetector", "DepthRefiner", "DetectorConfig", "MonoDetector"]
