"""The tracking core of the paper (sections II-C to II-E).

One module per role:

* :mod:`.motion` -- ego-frame CTRV ``f(x)``, its Jacobians and the process noise ``Q``;
* :mod:`.ekf` -- pure predict / update functions (Joseph form, angle residuals);
* :mod:`.measurement` -- ``H`` matrices, sensor noise ``R``, heading flips, the LiDAR
  visible-surface offset and the face fits of a cluster;
* :mod:`.config` -- :class:`TrackerConfig` and per-class :class:`ClassParams`;
  :mod:`.classtable` -- the same per-class settings as arrays;
* :mod:`.inputs` -- input checks: measurements to validated arrays;
* :mod:`.trackset` -- the tracker's state, one array per track attribute;
* :mod:`.association` -- gated assignment and the three stages; :mod:`.gating` -- one
  frame's costs and gates;
* :mod:`.anchor` -- what a LiDAR cluster measures of a box (offsets, noise, anchoring);
* :mod:`.heading` -- flip votes, turning a track round, the LiDAR axis;
* :mod:`.updater` -- predict and update all tracks;
* :mod:`.attributes` -- class votes and smoothed box attributes;
* :mod:`.management` -- M/N confirmation and deletion, per-frame bookkeeping;
* :mod:`.births` -- new tracks, one function per mode;
* :mod:`.tracker` -- :class:`Tracker`, which runs them in order each frame;
* :mod:`.odometry` -- the ego's motion between two stamps from odometry samples;
* :mod:`.stream` -- :class:`StreamTracker`, the same pieces for unsynchronised sensors.
"""

from .config import ClassParams, TrackerConfig
from .stream import StreamFrame, StreamStats, StreamTracker
from .tracker import FrameReport, Tracker

__all__ = [
    "Tracker",
    "StreamTracker",
    "TrackerConfig",
    "ClassParams",
    "FrameReport",
    "StreamFrame",
    "StreamStats",
]
