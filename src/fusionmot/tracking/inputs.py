"""Input checks: one frame's measurements turned into validated, stacked arrays.

Everything a caller hands the tracker is checked here, before any track state changes, and a
bad value gives a ``ValueError`` naming the field and the value:

* ``t`` not a finite real number, or not increasing;
* ``ego`` not an :class:`~fusionmot.types.EgoMotion` or not finite;
* ``lidar`` / ``camera`` not sequences of :class:`~fusionmot.types.LidarMeasurement` /
  :class:`~fusionmot.types.CameraMeasurement`;
* a measurement with a non-finite value (``z``, ``dims``, ``box2d``, ``points_xy`` included), a
  score outside [0, 1], or a covariance of the wrong shape, non-finite, asymmetric or not
  positive definite;
* a position farther than :data:`MAX_POSITION` from the ego (finite, but no sensor sees it;
  its range-dependent ``R`` would overflow);
* a camera class (or an ``other_scores`` class) that is not configured.

The measurement dataclasses already refuse most of this when built; the checks run again
because arrays can be mutated and objects built around their checks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import finite_float
from ..geometry import wrap_angle
from ..types import CameraMeasurement, EgoMotion, LidarMeasurement, check_points_xy
from .classtable import ClassTable
from .measurement import camera_noise

__all__ = [
    "MAX_POSITION",
    "LidarBatch",
    "CameraBatch",
    "check_time",
    "check_ego",
    "lidar_batch",
    "camera_batch",
    "empty_lidar",
    "empty_camera",
]

#: Largest accepted ``|x|`` or ``|y|`` of a measurement [m]. Far beyond any sensor's range; it
#: only keeps the range-dependent camera ``R`` and the ``Q`` terms (which grow with position)
#: finite, so an absurd but finite value is a ValueError instead of a track that overflows.
MAX_POSITION = 1.0e5


@dataclass(frozen=True)
class LidarBatch:
    """One LiDAR frame's measurements, validated and stacked.

    Attributes
    ----------
    pos : ndarray, shape (M, 2)
        Positions in the ego frame [m].
    cov : ndarray, shape (M, 2, 2)
        Own covariances [m^2], valid where ``has_cov``.
    has_cov : ndarray of bool, shape (M,)
    points : list of (ndarray (K, 2) or None)
        Each cluster's points in the ground plane [m], where given.
    surface : ndarray of bool, shape (M,)
        True where the position is a centroid of the visible surface (the tracker corrects it
        for the box), False where it is already a box centre.
    """

    pos: np.ndarray
    cov: np.ndarray
    has_cov: np.ndarray
    points: list[np.ndarray | None]
    surface: np.ndarray

    def __len__(self) -> int:
        return self.pos.shape[0]


@dataclass(frozen=True)
class CameraBatch:
    """One camera frame's detections, validated and stacked.

    Attributes
    ----------
    meas : sequence of CameraMeasurement
        The detections themselves (for their attributes: dims, z, box2d, other_scores).
    pos : ndarray, shape (W, 2)
        Positions in the ego frame [m].
    psi : ndarray, shape (W,)
        Headings, wrapped [rad].
    cls : ndarray of int, shape (W,)
        Class indices (:class:`ClassTable` order).
    score : ndarray, shape (W,)
    R : ndarray, shape (W, 3, 3)
        ``(x, y, psi)`` covariance: the detection's own, else the class's range-dependent one.
    dims : ndarray, shape (W, 3)
        Box ``(l, w, h)`` [m]: the detection's, else the class default.
    has_dims : ndarray of bool, shape (W,)
        Where the detection gave its dims.
    height : ndarray, shape (W,)
        The detection's centre height ``z`` [m], NaN where not given.
    box2d : ndarray, shape (W, 4)
        The detection's image box [px], NaN rows where not given.
    has_other : ndarray of bool, shape (W,)
        Where the detection has ``other_scores``.
    """

    meas: Sequence[CameraMeasurement]
    pos: np.ndarray
    psi: np.ndarray
    cls: np.ndarray
    score: np.ndarray
    R: np.ndarray
    dims: np.ndarray
    has_dims: np.ndarray
    height: np.ndarray
    box2d: np.ndarray
    has_other: np.ndarray

    def __len__(self) -> int:
        return self.pos.shape[0]


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for a in arrays:
        a.flags.writeable = False
    return arrays


_EMPTY_LIDAR = LidarBatch(
    *_read_only(np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, dtype=bool)), [],
    *_read_only(np.zeros(0, bool)),
)
_EMPTY_CAMERA = CameraBatch(
    (), *_read_only(
        np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3, 3)),
        np.zeros((0, 3)), np.zeros(0, dtype=bool), np.zeros(0), np.zeros((0, 4)),
        np.zeros(0, dtype=bool),
    ),
)


def empty_lidar() -> LidarBatch:
    """A LiDAR batch with no measurements (one shared, read-only instance)."""
    return _EMPTY_LIDAR


def empty_camera() -> CameraBatch:
    """A camera batch with no detections (one shared, read-only instance)."""
    return _EMPTY_CAMERA


def check_time(t: object, t_prev: float | None) -> tuple[float, float]:
    """``(t, dt)``: ``t`` as a float, and ``t - t_prev`` (0 when ``t_prev`` is None).

    Raises ValueError unless ``t`` is a finite real number greater than ``t_prev``.
    """
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise ValueError(f"t must be a real number [s], got {t!r} ({type(t).__name__})")
    t = finite_float("t", t)  # also refuses an int beyond the float range
    if t_prev is None:
        return t, 0.0
    if t <= t_prev:
        raise ValueError(f"t must be increasing: got t={t!r} after t={t_prev!r}")
    return t, t - t_prev


def check_ego(ego: object) -> EgoMotion:
    """``ego`` if it is an :class:`EgoMotion` with finite speeds, else ValueError."""
    if not isinstance(ego, EgoMotion):
        raise ValueError(f"ego must be an EgoMotion, got {ego!r} ({type(ego).__name__})")
    for name in ("v", "omega", "vy"):
        value = getattr(ego, name)
        if not _is_finite_number(value):
            raise ValueError(f"ego.{name} must be a finite number, got {value!r}")
    return ego


def lidar_batch(items: object, name: str = "lidar") -> LidarBatch:
    """Validate a sequence of :class:`LidarMeasurement` and stack it (``name`` for errors)."""
    items = check_sequence(items, LidarMeasurement, name)
    m = len(items)
    if m == 0:
        return empty_lidar()
    pos = np.array([(z.x, z.y) for z in items], dtype=float).reshape(m, 2)
    bad = ~np.isfinite(pos).all(axis=1)
    if bad.any():
        i = int(bad.nonzero()[0][0])
        raise ValueError(f"{name}[{i}] has a non-finite position {tuple(pos[i])!r}")
    _check_position_range(name, pos)
    has_cov = np.array([z.covariance is not None for z in items], dtype=bool)
    cov = np.zeros((m, 2, 2))
    for i in has_cov.nonzero()[0]:
        cov[i] = _check_cov(f"{name}[{i}].covariance", items[i].covariance, 2)
    points = [
        None if z.points_xy is None else _check_points(f"{name}[{i}].points_xy", z.points_xy)
        for i, z in enumerate(items)
    ]
    surface = np.array([z.reference == "surface" for z in items], dtype=bool)
    return LidarBatch(pos, cov, has_cov, points, surface)


_NO_DIMS = (math.nan, math.nan, math.nan)
_NO_BOX = (math.nan, math.nan, math.nan, math.nan)


def camera_batch(items: object, table: ClassTable, name: str = "camera") -> CameraBatch:
    """Validate a sequence of :class:`CameraMeasurement` and stack it.

    Detections without a covariance get the range-dependent ``R`` of their class
    (:func:`.measurement.camera_noise`), without dims the class's ``default_dims``.

    One pass reads every value into one array and checks it at once; only when something is
    wrong does :func:`_camera_batch_checked` go through the detections one by one, to name
    the first bad field.
    """
    items = check_sequence(items, CameraMeasurement, name)
    w = len(items)
    if w == 0:
        return empty_camera()
    index = table.index
    nan = math.nan
    try:
        # one pass: class, the three presence flags, whether the slow path is needed, values
        rows = [
            (index[z.cls], z.dims is not None, z.z is not None, z.box2d is not None,
             z.covariance is not None, bool(z.other_scores), z.x, z.y, z.psi, z.score,
             *(_NO_DIMS if z.dims is None else z.dims), nan if z.z is None else z.z,
             *(_NO_BOX if z.box2d is None else z.box2d))
            for z in items
        ]  # fmt: skip
        vals = np.array(rows, dtype=float)
    except (KeyError, TypeError, ValueError):
        return _camera_batch_checked(items, table, name)
    if vals.shape != (w, 18):
        return _camera_batch_checked(items, table, name)
    cls = vals[:, 0].astype(int)
    has_dims, has_z, has_box, has_cov, has_other = (vals[:, 1:6] > 0).T
    vals = vals[:, 6:]
    if has_other.any():
        for i in has_other.nonzero()[0]:
            if any(c not in index for c, _ in items[i].other_scores):
                return _camera_batch_checked(items, table, name)
    pos = vals[:, :2]
    dims = vals[:, 4:7]
    score = vals[:, 3]
    if np.isfinite(vals).all():  # every detection gave dims, z and box2d, all finite
        ok = (
            (np.abs(pos) <= MAX_POSITION).all() and (score >= 0.0).all()
            and (score <= 1.0).all() and (dims > 0).all()
        )  # fmt: skip
    else:
        ok = (
            np.isfinite(vals[:, :4]).all()
            and (np.abs(pos) <= MAX_POSITION).all()
            and ((score >= 0.0) & (score <= 1.0)).all()
            and (np.isfinite(dims[has_dims]) & (dims[has_dims] > 0)).all()
            and np.isfinite(vals[has_z, 7]).all()
            and np.isfinite(vals[has_box, 8:]).all()
        )
    if not ok:
        return _camera_batch_checked(items, table, name)
    R = camera_noise(
        pos, table.camera_sigma_depth[cls], table.camera_sigma_lateral[cls],
        table.camera_sigma_psi[cls],
    )
    if has_cov.any():
        for i in has_cov.nonzero()[0]:
            R[i] = _check_cov(f"{name}[{i}].covariance", items[i].covariance, 3)
    if not has_dims.all():
        dims = np.where(has_dims[:, None], dims, table.default_dims[cls])
    return CameraBatch(
        items, pos, wrap_angle(vals[:, 2]), cls, score, R, dims, has_dims, vals[:, 7],
        vals[:, 8:], has_other,
    )


def _camera_batch_checked(items: Sequence, table: ClassTable, name: str) -> CameraBatch:
    """:func:`camera_batch`, one detection and one field at a time (names the bad one)."""
    w = len(items)
    if w == 0:
        return empty_camera()
    vals = np.array([(z.x, z.y, z.psi, z.score) for z in items], dtype=float).reshape(w, 4)
    bad = ~np.isfinite(vals).all(axis=1)
    if bad.any():
        i = int(bad.nonzero()[0][0])
        raise ValueError(
            f"{name}[{i}] has a non-finite value in (x, y, psi, score) {tuple(vals[i])!r}"
        )
    _check_position_range(name, vals[:, :2])
    out_of_range = (vals[:, 3] < 0.0) | (vals[:, 3] > 1.0)
    if out_of_range.any():
        i = int(out_of_range.nonzero()[0][0])
        raise ValueError(f"{name}[{i}].score must be in [0, 1], got {vals[i, 3]!r}")
    index = table.index
    cls = np.empty(w, dtype=int)
    for i, z in enumerate(items):
        k = index.get(z.cls) if isinstance(z.cls, str) else None
        if k is None:
            raise ValueError(
                f"{name}[{i}].cls {z.cls!r} is not a configured class {table.names}"
            )
        cls[i] = k
        for c, _ in z.other_scores:
            if c not in index:
                raise ValueError(
                    f"{name}[{i}].other_scores class {c!r} is not a configured class "
                    f"{table.names}"
                )
    pos = vals[:, :2]
    R = camera_noise(
        pos, table.camera_sigma_depth[cls], table.camera_sigma_lateral[cls],
        table.camera_sigma_psi[cls],
    )
    dims = table.default_dims[cls]
    given = [i for i, z in enumerate(items) if z.dims is not None]
    has_dims = np.zeros(w, dtype=bool)
    has_dims[given] = True
    if given:
        try:
            d = np.array([items[i].dims for i in given], dtype=float)
        except (TypeError, ValueError):
            d = np.full((len(given), 0), np.nan)
        ok = (d.shape == (len(given), 3)) and np.isfinite(d).all(axis=1) & (d > 0).all(axis=1)
        if not np.all(ok):
            i = given[int((~np.broadcast_to(ok, len(given))).nonzero()[0][0])]
            raise ValueError(f"{name}[{i}].dims must be 3 positive numbers, got {items[i].dims!r}")
        dims[given] = d
    height = np.full(w, np.nan)
    box2d = np.full((w, 4), np.nan)
    for i, z in enumerate(items):
        if z.covariance is not None:
            R[i] = _check_cov(f"{name}[{i}].covariance", z.covariance, 3)
        if z.z is not None:
            if not _is_finite_number(z.z):
                raise ValueError(f"{name}[{i}].z must be a finite number, got {z.z!r}")
            height[i] = z.z
        if z.box2d is not None:
            box2d[i] = _check_box2d(f"{name}[{i}].box2d", z.box2d)
    has_other = np.array([bool(z.other_scores) for z in items], dtype=bool)
    return CameraBatch(
        items, pos, wrap_angle(vals[:, 2]), cls, vals[:, 3], R, dims, has_dims, height, box2d,
        has_other,
    )


def check_sequence(items: object, kind: type, name: str) -> Sequence:
    """``items`` if it is a sequence (not a string) of ``kind`` instances, else ValueError."""
    if isinstance(items, (str, bytes)) or isinstance(items, kind) or not isinstance(
        items, (Sequence, np.ndarray)
    ):
        raise ValueError(
            f"{name} must be a sequence of {kind.__name__}, got {type(items).__name__}"
        )
    for i, z in enumerate(items):
        if not isinstance(z, kind):
            raise ValueError(
                f"{name}[{i}] must be a {kind.__name__}, got {z!r} ({type(z).__name__})"
            )
    return items  # type: ignore[return-value]


# ---------------------------------------------------------------------- helpers
def _is_finite_number(value: object) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def _check_position_range(name: str, pos: np.ndarray) -> None:
    """ValueError naming the first measurement with ``|x|`` or ``|y|`` above MAX_POSITION."""
    far = (np.abs(pos) > MAX_POSITION).any(axis=1)
    if far.any():
        i = int(far.nonzero()[0][0])
        raise ValueError(
            f"{name}[{i}] position {tuple(pos[i].tolist())!r} is farther than "
            f"MAX_POSITION={MAX_POSITION:g} m from the ego"
        )


def _check_box2d(name: str, box: object) -> np.ndarray:
    try:
        arr = np.asarray(box, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 4 finite numbers (x1, y1, x2, y2), got {box!r}") from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 4 finite numbers (x1, y1, x2, y2), got {box!r}")
    return arr


def _check_points(name: str, value: object) -> np.ndarray:
    """A measurement's ``points_xy`` again (without a copy when it is still a valid array)."""
    if (
        isinstance(value, np.ndarray) and value.dtype == np.float64 and value.ndim == 2
        and value.shape[1] == 2 and value.shape[0] > 0 and np.isfinite(value).all()
    ):
        return value
    return check_points_xy(name, value)


def _check_cov(name: str, cov: object, dim: int) -> np.ndarray:
    arr = np.asarray(cov, dtype=float) if isinstance(cov, np.ndarray) else None
    if arr is None:
        try:
            arr = np.asarray(cov, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a ({dim}, {dim}) array, got {cov!r}") from None
    if arr.shape != (dim, dim):
        raise ValueError(f"{name} must have shape ({dim}, {dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    if not np.allclose(arr, arr.T, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {arr!r}")
    if dim == 2:
        # |b| < sqrt(a) sqrt(d): the determinant test without its under/overflow (1e-200 I)
        a, d = arr[0, 0], arr[1, 1]
        pd = a > 0 and d > 0 and abs(arr[0, 1]) < math.sqrt(a) * math.sqrt(d)
    else:
        pd = bool(np.all(np.linalg.eigvalsh(arr) > 0))
    if not pd:
        raise ValueError(f"{name} must be positive definite, got {arr!r}")
    return arr
