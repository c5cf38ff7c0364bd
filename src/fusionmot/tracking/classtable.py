"""Per-class settings as arrays indexed by class number, for vectorised lookups.

Every field of :class:`~fusionmot.tracking.config.ClassParams` becomes one column of a
:class:`ClassTable`, in the order of ``TrackerConfig.classes``: ``table.camera_gate[k]`` is the
camera gate of class ``k`` and ``table.camera_gate[track_classes]`` that of every track. The
columns are built from the dataclass fields, so a new ``ClassParams`` field is a new column
with no code to copy. A few derived columns are added (the chi-square LiDAR gate, ...).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from scipy.stats import chi2

from .config import ClassParams, TrackerConfig

__all__ = ["ClassTable"]

#: Column dtype by the field's annotation; every other field (float, tuples of float) is float.
_DTYPES = {"bool": bool, "int": int}


class ClassTable:
    """Arrays of per-class settings, one entry per class of a :class:`TrackerConfig`.

    Attributes
    ----------
    names : tuple of str
        Class names; index ``k`` in every column is ``names[k]``.
    index : dict of str to int
        Class name to its index.
    <field> : ndarray, shape (K,) or (K, d)
        One column per :class:`ClassParams` field (bool, int or float; tuples give a second
        axis, e.g. ``default_dims`` is (K, 3)).
    lidar_gate : ndarray, shape (K,)
        Squared-Mahalanobis LiDAR-track gate, ``chi2.ppf(lidar_gate_prob, 2)``.
    vote_max_var : ndarray, shape (K,)
        ``heading_vote_max_std ** 2`` [rad^2].
    init_sigma : ndarray, shape (K, 3)
        ``(init_sigma_psi, init_sigma_v, init_sigma_omega)``.
    mn : ndarray of int, shape (K, 4)
        ``(M_c, N_c, M_e, N_e)``: confirm hits / window, delete hits / window.
    any_yaw_rate_prior : bool
        Whether any class has a ``yaw_rate_prior_sigma`` (the prior update runs at all).
    any_camera_max_distance : bool
        Whether any class caps its camera-track distance (``camera_max_distance``).
    history_length : int
        The longest M/N window over all classes, ``max(N_c, N_e)``: how much of a track's
        hit/miss history the rules can ever read.
    default_dims_tuples : list of tuple
        ``default_dims`` as Python tuples (what a track reports until a detection gives dims).
    """

    def __init__(self, config: TrackerConfig) -> None:
        self.names: tuple[str, ...] = tuple(config.classes)
        self.index: dict[str, int] = {c: k for k, c in enumerate(self.names)}
        params = [config.params(c) for c in self.names]
        for f in dataclasses.fields(ClassParams):
            dtype = _DTYPES.get(str(f.type), float)
            setattr(self, f.name, np.array([getattr(p, f.name) for p in params], dtype=dtype))
        self.lidar_gate = chi2.ppf(self.lidar_gate_prob, df=2)
        self.vote_max_var = self.heading_vote_max_std**2
        self.init_sigma = np.stack(
            [self.init_sigma_psi, self.init_sigma_v, self.init_sigma_omega], axis=1
        )
        self.mn = np.stack(
            [self.confirm_hits, self.confirm_window, self.delete_hits, self.delete_window],
            axis=1,
        )
        self.history_length = int(self.mn[:, [1, 3]].max())
        self.any_yaw_rate_prior = bool(np.any(self.yaw_rate_prior_sigma > 0))
        self.any_camera_max_distance = bool(np.any(self.camera_max_distance > 0))
        self.default_dims_tuples = [tuple(p.default_dims) for p in params]

    def __getattr__(self, name: str) -> Any:  # only reached for a missing column
        raise AttributeError(f"ClassTable has no column {name!r} (not a ClassParams field)")

