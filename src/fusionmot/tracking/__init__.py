"""The tracking core of the paper (sections II-C to II-E).

One module per role:

* :mod:`.motion` -- ego-frame CTRV ``f(x)``, its Jacobians and the process noise ``Q``;
* :mod:`.ekf` -- pure predict / update functions (Joseph form, angle residuals);
* :mod:`.measurement` -- ``H`` matrices, sensor noise ``R``, heading-flip handling, the LiDAR
  visible-surface offset and the box anchoring on cluster faces;
* :mod:`.association` -- gated assignment and the three association stages;
* :mod:`.management` -- M/N confirmation and deletion;
* :mod:`.config` -- :class:`TrackerConfig` and per-class :class:`ClassParams`;
* :mod:`.tracker` -- :class:`Tracker`, which runs them in order each frame.
"""

from .config import ClassParams, TrackerConfig
from .tracker import FrameReport, Tracker

__all__ = ["Tracker", "TrackerConfig", "ClassParams", "FrameReport"]
