"""LiDAR processing (paper section II-B): ground removal and Euclidean clustering.

::

    from fusionmot.lidar import LidarProcessor, LidarConfig
    clusters = LidarProcessor(LidarConfig()).process(points)   # (N, 3) / (N, 4), ego frame
    measurements = [c.to_measurement() for c in clusters]      # LidarMeasurement(x, y)

Modules: :mod:`~fusionmot.lidar.config` (``LidarConfig``), :mod:`~fusionmot.lidar.ground`
(local-plane polar-grid ground removal; Patchwork++ and RANSAC baselines),
:mod:`~fusionmot.lidar.cluster` (exact grid-accelerated Euclidean clustering; open3d DBSCAN
baseline; convex hull and L-shape fit), :mod:`~fusionmot.lidar.processor` (the pipeline),
:mod:`~fusionmot.lidar.io` (KITTI ``.bin``, ``.pcd``/``.ply``) and
:mod:`~fusionmot.lidar.surface` (``GroundSurface``: the ground height ``z(x, y)`` from ground
points, for the camera). open3d and pypatchworkpp are imported only when a function that needs
them is called; numba only when the processor is first used (so ``fusionmot.lidar.io`` and
``LidarConfig`` need neither). The numba kernels are cached on disk: in ``__pycache__`` next
to the sources, or, for a read-only installation, in ``~/.cache/numba`` (``$NUMBA_CACHE_DIR``
overrides both; see :mod:`fusionmot._jit`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .config import LidarConfig

if TYPE_CHECKING:  # pragma: no cover
    from .processor import Cluster, LidarProcessor

__all__ = ["LidarConfig", "LidarProcessor", "Cluster"]


def __getattr__(name: str) -> Any:
    # The processor needs numba (the ``lidar`` extra); importing it lazily keeps
    # ``fusionmot.lidar.io`` and ``LidarConfig`` usable without it.
    if name in ("LidarProcessor", "Cluster"):
        from . import processor

        return getattr(processor, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
