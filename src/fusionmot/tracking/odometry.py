"""The ego's motion between any two stamps, integrated from odometry samples.

A sample gives the ego's instantaneous forward speed ``v`` [m/s], leftward speed ``vy`` [m/s]
and yaw rate ``omega`` [rad/s] at a stamp ``t`` [s]. Between samples the speeds are linear in
time; the pose is integrated exactly in heading (``theta`` is then quadratic in time) and by
5-point Gauss-Legendre quadrature in position, which for pieces of a few tens of milliseconds
is exact to round-off. :meth:`Odometry.motion` returns what :meth:`fusionmot.Tracker.step`
takes as ``ego``: the displacement over the interval in the start pose's axes divided by its
length, and the heading change divided by it (:class:`~fusionmot.types.EgoMotion`).

Outside the samples the speeds are held (the last sample's after it, the first one's before
it); such a motion, and one across a gap between samples longer than ``max_gap``, is flagged
(:class:`MotionQuality`) so that the caller can warn: it is an extrapolation.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .._validate import finite_float, positive_float
from ..types import EgoMotion
from . import ekf

__all__ = ["Odometry", "MotionQuality", "Pose2D", "compose_motion"]

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)
_GL_NODES = 0.5 * (_GL_NODES + 1.0)  # on [0, 1]
_GL_WEIGHTS = 0.5 * _GL_WEIGHTS
_ZERO = np.zeros((1, 1))
_ZERO.flags.writeable = False


@dataclass(frozen=True)
class Pose2D:
    """A planar rigid motion: translation ``(x, y)`` [m] in the start axes, then a turn by
    ``theta`` [rad] (counter-clockwise)."""

    x: float
    y: float
    theta: float

    def to_end_frame(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) points given in the start frame, expressed in the end frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        dx = points[:, 0] - self.x
        dy = points[:, 1] - self.y
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy])

    def rotation_to_end(self) -> np.ndarray:
        """(2, 2) rotation taking start-frame vectors to end-frame vectors."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, s], [-s, c]])


@dataclass(frozen=True)
class MotionQuality:
    """How a :meth:`Odometry.motion` was obtained.

    Attributes
    ----------
    extrapolated : float
        Seconds of the interval outside the samples (speeds held) [s]; 0 when covered.
    longest_gap : float
        Longest gap between consecutive samples used [s].
    """

    extrapolated: float
    longest_gap: float


class Odometry:
    """A time-ordered buffer of ego speed samples on one clock.

    Parameters
    ----------
    max_gap : float, optional
        Gaps between samples longer than this [s] are reported by :meth:`motion` (the speeds
        are still interpolated across them).
    """

    def __init__(self, max_gap: float = 0.5) -> None:
        self.max_gap = positive_float("max_gap", max_gap)
        self._t: list[float] = []
        self._v: list[tuple[float, float, float]] = []  # (v, vy, omega)

    def __len__(self) -> int:
        return len(self._t)

    @property
    def span(self) -> tuple[float, float] | None:
        """First and last sample stamps [s], ``None`` when empty."""
        return (self._t[0], self._t[-1]) if self._t else None

    def add(self, t: float, v: float, omega: float, vy: float = 0.0) -> bool:
        """Insert a sample (out of order allowed). Returns False, and stores nothing, for a
        second sample at the same stamp. ValueError for non-finite values."""
        t = finite_float("odometry t", t)
        sample = (finite_float("odometry v", v), finite_float("odometry vy", vy),
                  finite_float("odometry omega", omega))  # fmt: skip
        k = bisect.bisect_left(self._t, t)
        if k < len(self._t) and self._t[k] == t:
            return False
        self._t.insert(k, t)
        self._v.insert(k, sample)
        return True

    def forget_before(self, t: float) -> None:
        """Drop the samples not needed for motions starting at or after ``t`` (the last one at
        or before ``t`` is kept)."""
        k = bisect.bisect_right(self._t, t) - 1
        if k > 0:
            del self._t[:k]
            del self._v[:k]

    def speeds(self, t: float) -> tuple[float, float, float]:
        """``(v, vy, omega)`` at ``t``: interpolated, held outside the samples."""
        if not self._t:
            raise ValueError("no odometry samples")
        ts = self._t
        if t <= ts[0]:
            return self._v[0]
        if t >= ts[-1]:
            return self._v[-1]
        k = bisect.bisect_right(ts, t)
        a, b = ts[k - 1], ts[k]
        f = (t - a) / (b - a)
        va, vb = self._v[k - 1], self._v[k]
        return tuple(x + f * (y - x) for x, y in zip(va, vb, strict=True))  # type: ignore[return-value]

    def pose_change(self, t0: float, t1: float) -> tuple[Pose2D, MotionQuality]:
        """The ego's rigid motion from ``t0`` to ``t1`` (``t1 >= t0``), in the axes at ``t0``."""
        if not self._t:
            raise ValueError("no odometry samples: add_ego() speeds, or assume a static ego")
        if t1 < t0:
            raise ValueError(f"pose_change needs t1 >= t0, got t0={t0!r}, t1={t1!r}")
        if t1 == t0:
            return Pose2D(0.0, 0.0, 0.0), MotionQuality(0.0, 0.0)
        ts = self._t
        first, last = bisect.bisect_right(ts, t0), bisect.bisect_left(ts, t1)
        knots_list = [t0, *ts[first:last], t1]
        knots = np.array(knots_list)
        vals = np.array([self.speeds(t) for t in knots_list])  # (K, 3): v, vy, omega
        extra = min(max(0.0, ts[0] - t0) + max(0.0, t1 - ts[-1]), t1 - t0)
        lo = max(first - 1, 0)  # the samples that bracket [t0, t1]
        hi = min(last, len(ts) - 1)
        gap = max((ts[k + 1] - ts[k] for k in range(lo, hi)), default=0.0)
        quality = MotionQuality(extra, gap)
        k = ekf.compiled()
        if k is not None:  # the same integral, compiled (the numpy form below is its reference)
            x, y, theta = k.pose_pieces(knots, vals, _GL_NODES, _GL_WEIGHTS)
            return Pose2D(x, y, theta), quality
        return Pose2D(*_pose_pieces(knots, vals)), quality

    def motion(self, t0: float, t1: float) -> tuple[EgoMotion, MotionQuality]:
        """The ego's motion over ``[t0, t1]`` as :class:`~fusionmot.types.EgoMotion`
        (displacement and heading change divided by ``t1 - t0``, ``t1 > t0``)."""
        pose, quality = self.pose_change(t0, t1)
        T = t1 - t0
        return EgoMotion(v=pose.x / T, omega=pose.theta / T, vy=pose.y / T), quality


def compose_motion(ego: EgoMotion, dt: float) -> Pose2D:
    """The :class:`Pose2D` that ``ego`` over ``dt`` [s] stands for (translation, then turn)."""
    return Pose2D(ego.v * dt, ego.vy * dt, ego.omega * dt)


def _pose_pieces(knots: np.ndarray, vals: np.ndarray) -> tuple[float, float, float]:
    """:func:`.kernels.pose_pieces` in numpy: ``(x, y, theta)`` over the pieces between
    ``knots`` (K,) with the speeds ``vals`` (K, 3) at them."""
    h = knots[1:] - knots[:-1]
    start, dv = vals[:-1], vals[1:] - vals[:-1]  # (P, 3) each piece's start and change
    w0 = start[:, 2]
    dtheta = 0.5 * (w0 + vals[1:, 2]) * h
    # (P, 1) heading at each piece's start
    theta0 = _ZERO if h.size == 1 else np.concatenate([[0.0], np.cumsum(dtheta)[:-1]])[:, None]
    tau = h[:, None] * _GL_NODES  # (P, 5) time into each piece
    theta = theta0 + w0[:, None] * tau + 0.5 * (dv[:, 2] / h)[:, None] * tau**2
    v = start[:, 0, None] + _GL_NODES * dv[:, 0, None]
    vy = start[:, 1, None] + _GL_NODES * dv[:, 1, None]
    c, s = np.cos(theta), np.sin(theta)
    wts = h[:, None] * _GL_WEIGHTS
    x = float(np.sum(wts * (v * c - vy * s)))
    y = float(np.sum(wts * (v * s + vy * c)))
    return x, y, float(np.sum(dtheta))
