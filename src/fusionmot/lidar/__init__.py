"""LiDAR processing (paper section II-B): ground removal and Euclidean clustering.

::

    from fusionmot.lidar import LidarProcessor, LidarConfig
    clusters = LidarProcessor(LidarConfig()).process(points)   # (N, 3) / (N, 4), ego frame
    measurements = [c.to_measurement() for c in clusters]      # LidarMeasurement(x, y)

Modules: :mod:`~fusionmot.lidar.config` (``LidarConfig``), :mod:`~fusionmot.lidar.ground`
(local-plane polar-grid ground removal; Patchwork++ and RANSAC baselines),
:mod:`~fusionmot.lidar.cluster` (exact grid-accelerated Euclidean clustering; open3d DBSCAN
baseline; convex hull and L-shape fit), :mod:`~fusionmot.lidar.processor` (the pipeline) and
:mod:`~fusionmot.lidar.io` (KITTI ``.bin``, ``.pcd``/``.ply``). open3d and pypatchworkpp are
imported only when a function that needs them is called.
"""

from .config import LidarConfig
from .processor import Cluster, LidarProcessor

__all__ = ["LidarConfig", "LidarProcessor", "Cluster"]
