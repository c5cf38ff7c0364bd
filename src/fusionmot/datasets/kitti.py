"""KITTI: readers, writers, frame transforms and conventions (tracking and object layouts).

This is the only module in the package that knows about KITTI's coordinate frames and
conventions: the ``P2`` camera (:func:`kitti_p2_calib`), the label types (:data:`KITTI_TYPES`,
from the class registry :mod:`fusionmot.classes`), the observation angle ``alpha``
(:func:`ry_to_alpha`) and the camera-rect <-> ego transforms of boxes. Everything it returns
to the rest of the library is in the **ego frame**, except the object-layout labels
(:class:`ObjectLabel`), which the detector trains on in the camera frame.

Frames
------
``velo``
    Velodyne HDL-64E: x forward, y left, z up, origin at the sensor (about 1.73 m above the road).
``cam`` (camera-rect)
    The rectified reference camera 0: x right, y down, z forward. KITTI labels and the published
    detections are in this frame; ``P2`` projects it into the left colour image (``image_02``).
    ``p_cam = R_rect @ Tr_velo_cam @ p_velo``.
``ego`` (chosen here) = the **IMU / OXTS frame**: x forward, y left, z up, origin at the OXTS
    RT3003 unit (about 0.80 m below and 0.81 m behind the Velodyne, about 0.93 m above the road;
    ``p_velo = Tr_imu_velo @ p_imu``).

Why the IMU frame: the tracker's motion model (paper eq. 7-8) subtracts the ego velocity of the
*origin of the ego frame*. OXTS ``vf``, ``vl`` and ``wu`` (1-based columns 9, 10, 23) are the
velocity and yaw rate of the IMU itself, in its own axes, so in the IMU frame they are exactly
``EgoMotion(v=vf, vy=vl, omega=wu)`` with no lever-arm correction (with the Velodyne as origin,
``omega x r`` would add a sideways error; ``docs/decisions.md#kitti-ego-frame``). ``vf``/``vl``
are "parallel to the earth surface", so they equal the body-frame speeds up to the small pitch
and roll, which is ignored.

Only the ego *speeds* are used, never the GPS position or global yaw: the paper's point is that no
global pose is needed.

Boxes
-----
KITTI boxes are ``(h, w, l)`` with ``location`` the *bottom centre* in camera-rect and
``rotation_y`` the yaw about camera +y (pointing down): the box's length axis is
``(cos ry, 0, -sin ry)`` in camera coordinates, so ``ry = 0`` faces camera +x (right) and
``ry = -pi/2`` faces forward. :func:`kitti_box_to_ego` returns a :class:`~fusionmot.geometry.Box3D`
whose ``z`` is the *centre* height in the ego frame and whose ``psi`` is counter-clockwise from
ego x. The conversion is exact both ways (the small tilt between camera and IMU axes is handled
by solving for the heading in the 2x2 block of the rotation rather than by dropping components).

Object layout
-------------
The KITTI *object* benchmark stores one frame per file: ``image_2/NNNNNN.png``,
``label_2/NNNNNN.txt`` (15 or 16 columns: type, truncated, occluded, alpha, 2D box, h w l,
bottom centre, rotation_y[, score]) and ``calib/NNNNNN.txt`` (``P2`` and friends).
:class:`KittiObjectFolder` reads such a folder (the real benchmark, or renders written by
:func:`fusionmot.sim.scenes.write_sim_dataset`) into :class:`ObjectLabel` lists, which are
camera-frame boxes of any :class:`~fusionmot.geometry.CameraCalib`
(:func:`label_from_box`, :func:`box_from_label`).

Files
-----
Every reader checks the number of columns and parses every number; a malformed or truncated
file raises :class:`ValueError` naming the file, the 1-based line and the 1-based column. Nothing is
silently skipped.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..classes import CLASSES
from ..geometry import (
    Box3D,
    CameraCalib,
    check_rigid,
    invert_transform,
    make_transform,
    wrap_angle,
)
from ..types import EgoMotion

__all__ = [
    "KittiCalib",
    "KittiObject",
    "KittiDetection",
    "Detection2D",
    "read_calib",
    "read_tracking_labels",
    "read_oxts",
    "read_detections",
    "read_rrc2d",
    "read_image",
    "read_velodyne",
    "read_seqmap",
    "write_seqmap",
    "kitti_box_to_ego",
    "ego_box_to_kitti",
    "write_tracking_results",
    "KittiResult",
    "observation_angle",
    "ry_to_alpha",
    "alpha_to_ry",
    "KITTI_P2",
    "KITTI_CAMERA_HEIGHT",
    "KITTI_CAMERA_AHEAD_OF_VELODYNE",
    "kitti_p2_calib",
    "KITTI_TYPES",
    "ObjectLabel",
    "label_from_box",
    "box_from_label",
    "read_object_labels",
    "write_object_labels",
    "read_object_p2",
    "write_object_calib",
    "KittiFrame",
    "KittiObjectFolder",
    "group_by_frame",
    "sigmoid",
    "DETECTORS",
    "KITTI_DT",
    "IMAGE_WIDTH",
    "IMAGE_HEIGHT",
    "TRACKING_IMAGE_SIZE",
    "image_size",
]

#: Time between KITTI frames [s] (10 Hz Velodyne).
KITTI_DT = 0.1
#: Size of KITTI tracking ``image_02`` frames [px] (most sequences; see :func:`image_size`).
IMAGE_WIDTH = 1242
IMAGE_HEIGHT = 375
#: ``image_02`` size (width, height) [px] of the training sequences that differ from 1242x375.
#: Read off the clipping bounds of the label boxes and of the published PointRCNN / PV-RCNN
#: 2D boxes (clipped to ``[0, W-1] x [0, H-1]``), and confirmed by the PNGs of 0000, 0001 and
#: 0016 in the shared data.
TRACKING_IMAGE_SIZE: dict[str, tuple[int, int]] = {
    "0014": (1224, 370), "0015": (1224, 370), "0016": (1224, 370), "0017": (1224, 370),
    "0018": (1238, 374), "0019": (1238, 374), "0020": (1241, 376),
}


def image_size(seq: str) -> tuple[int, int]:
    """``(width, height)`` [px] of KITTI tracking training sequence ``seq``'s ``image_02``."""
    return TRACKING_IMAGE_SIZE.get(seq, (IMAGE_WIDTH, IMAGE_HEIGHT))


#: KITTI label type -> class name (:mod:`fusionmot.classes`); the types not listed (Van,
#: Truck, Tram, Misc, Person_sitting, DontCare) are no class of the package.
KITTI_TYPES: dict[str, str] = {c.kitti_type: c.name for c in CLASSES}
_KITTI_NAME = {v: k for k, v in KITTI_TYPES.items()}

#: KITTI tracking ``P2`` (left colour camera, rectified), e.g. ``training/calib/0000.txt``.
KITTI_P2 = np.array(
    [
        [721.5377, 0.0, 609.5593, 44.85728],
        [0.0, 721.5377, 172.854, 0.2163791],
        [0.0, 0.0, 1.0, 0.002745884],
    ]
)
KITTI_P2.setflags(write=False)
#: Height of KITTI's rectified camera-0 frame above the road [m] (the KITTI sensor setup).
KITTI_CAMERA_HEIGHT = 1.65
#: How far the camera-0 frame sits ahead of the Velodyne on the KITTI car [m].
KITTI_CAMERA_AHEAD_OF_VELODYNE = 0.27


def kitti_p2_calib(
    mount_height: float = KITTI_CAMERA_HEIGHT,
    mount_x: float = 0.0,
    width: int = IMAGE_WIDTH,
    height: int = IMAGE_HEIGHT,
) -> CameraCalib:
    """KITTI's left colour camera (``P2``, f = 721.5 px) on a level mount, as a
    :class:`~fusionmot.geometry.CameraCalib`.

    The camera-rect frame sits ``mount_height`` above the ground and ``mount_x`` ahead of the
    ego origin, which is on the ground (``P2`` itself holds the 0.06 m offset of camera 2).
    With the default ``mount_x = 0`` the ego origin is under the camera: the geometry at which
    the shipped detector was trained and is evaluated. ``mount_x =``
    :data:`KITTI_CAMERA_AHEAD_OF_VELODYNE` puts the ego origin under the Velodyne, as on the
    KITTI car (:func:`fusionmot.sim.camera.kitti_p2_calib`, the simulator's preset).
    Neither is the ego frame of the real recordings (the IMU, :class:`KittiCalib`).
    """
    T = CameraCalib.level_extrinsics(mount_height=mount_height, mount_x=mount_x)
    return CameraCalib(P=KITTI_P2.copy(), T_cam_ego=T, width=width, height=height)

#: Detector name -> class id used in column 2 of the published CSVs.
_DET_TYPE_ID = {"pedestrian": 1, "car": 2, "cyclist": 3}
_DET_ID_TYPE = {v: k for k, v in _DET_TYPE_ID.items()}
#: Detectors whose CSVs :func:`read_detections` reads, with whether the score is a logit.
DETECTORS: dict[str, bool] = {"pointrcnn": True, "pvrcnn": False}


# --------------------------------------------------------------------------------------------
# Parsing helpers
# --------------------------------------------------------------------------------------------


def _where(path: Path, line: int, col: int | None = None) -> str:
    if col is None:
        return f"{path}: line {line}"
    return f"{path}: line {line}, column {col}"


def _float(token: str, path: Path, line: int, col: int, name: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise ValueError(
            f"{_where(path, line, col)} ({name}): expected a number, got {token!r}"
        ) from None
    if not math.isfinite(value):
        raise ValueError(
            f"{_where(path, line, col)} ({name}): expected a finite number, got {token!r}"
        )
    return value


def _int(token: str, path: Path, line: int, col: int, name: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise ValueError(
            f"{_where(path, line, col)} ({name}): expected an integer, got {token!r}"
        ) from None


def _frame(token: str, path: Path, line: int) -> int:
    """The frame number in column 1: an integer >= 0."""
    frame = _int(token, path, line, 1, "frame")
    if frame < 0:
        raise ValueError(f"{_where(path, line, 1)} (frame): must be >= 0, got {frame}")
    return frame


def _lines(path: str | Path, what: str) -> tuple[Path, list[tuple[int, str]]]:
    """Return the path and the non-blank lines of a text file with their 1-based numbers."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI {what} file {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise ValueError(f"KITTI {what} file {str(path)!r} is not UTF-8 text: {exc}") from None
    out = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    return path, out


def _check_ncols(tokens: Sequence[str], want: int, path: Path, line: int, what: str) -> None:
    if len(tokens) != want:
        raise ValueError(
            f"{_where(path, line, min(len(tokens), want) + 1)}: {what} lines need {want} "
            f"columns, got {len(tokens)} (truncated or malformed line)"
        )


def sigmoid(x: float) -> float:
    """Logistic function ``1 / (1 + exp(-x))``, used to map PointRCNN logits into [0, 1]."""
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


# --------------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KittiCalib:
    """One KITTI tracking calibration file and the transforms derived from it.

    Attributes
    ----------
    P0, P1, P2, P3 : ndarray, shape (3, 4)
        Projection matrices of the four cameras from camera-rect (reference camera 0) to pixels.
        ``P2`` is the left colour camera (``image_02``).
    R_rect : ndarray, shape (3, 3)
        Rectifying rotation of camera 0.
    Tr_velo_cam : ndarray, shape (3, 4)
        Velodyne -> (unrectified) camera 0.
    Tr_imu_velo : ndarray, shape (3, 4)
        IMU -> Velodyne.
    T_cam_velo, T_velo_ego, T_cam_ego : ndarray, shape (4, 4)
        Derived rigid transforms (``T_to_from``), the ego frame being the IMU frame:
        ``T_cam_velo = [R_rect 0; 0 1] @ [Tr_velo_cam; 0 0 0 1]``, ``T_velo_ego = Tr_imu_velo``,
        ``T_cam_ego = T_cam_velo @ T_velo_ego``; the ``T_ego_*`` / ``T_velo_cam`` are their
        inverses.
    """

    P0: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    R_rect: np.ndarray
    Tr_velo_cam: np.ndarray
    Tr_imu_velo: np.ndarray
    T_cam_velo: np.ndarray = field(init=False, repr=False, compare=False)
    T_velo_cam: np.ndarray = field(init=False, repr=False, compare=False)
    T_velo_ego: np.ndarray = field(init=False, repr=False, compare=False)
    T_ego_velo: np.ndarray = field(init=False, repr=False, compare=False)
    T_cam_ego: np.ndarray = field(init=False, repr=False, compare=False)
    T_ego_cam: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        shapes = {"P0": (3, 4), "P1": (3, 4), "P2": (3, 4), "P3": (3, 4), "R_rect": (3, 3),
                  "Tr_velo_cam": (3, 4), "Tr_imu_velo": (3, 4)}
        for name, shape in shapes.items():
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"KittiCalib.{name} must be a finite {shape} array, got {arr!r}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # The files store rotations to ~1e-7: each must be a rotation to
        # geometry.RIGID_TOLERANCE, and is then re-orthonormalised (SVD) so that the exact
        # rigid inverse holds; the change is below 1e-6 everywhere on KITTI's files.
        _rigid(np.column_stack([self.R_rect, np.zeros(3)]), "R_rect")
        _rigid(self.Tr_velo_cam, "Tr_velo_cam")
        T_cv = _rigid(self.R_rect @ self.Tr_velo_cam, "R_rect @ Tr_velo_cam")
        T_ve = _rigid(self.Tr_imu_velo, "Tr_imu_velo")
        T_ce = T_cv @ T_ve
        derived = {
            "T_cam_velo": T_cv,
            "T_velo_cam": invert_transform(T_cv),
            "T_velo_ego": T_ve,
            "T_ego_velo": invert_transform(T_ve),
            "T_cam_ego": T_ce,
            "T_ego_cam": invert_transform(T_ce),
        }
        for name, arr in derived.items():
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def camera_calib(self, width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT) -> CameraCalib:
        """The left colour camera (``P2``) as a :class:`~fusionmot.geometry.CameraCalib`."""
        return CameraCalib(P=self.P2, T_cam_ego=self.T_cam_ego, width=width, height=height)

    def velo_to_ego(self, points: np.ndarray) -> np.ndarray:
        """Transform (N, >=3) Velodyne points into the ego frame; extra columns are kept."""
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] < 3:
            raise ValueError(f"points must have shape (N, >=3), got {pts.shape}")
        out = pts.astype(np.float64, copy=True)
        out[:, :3] = pts[:, :3] @ self.T_ego_velo[:3, :3].T + self.T_ego_velo[:3, 3]
        return out.astype(pts.dtype, copy=False)


def _rigid(Tr: np.ndarray, name: str) -> np.ndarray:
    """A (3, 4) ``[R | t]`` as a 4x4 rigid transform (:func:`~fusionmot.geometry.check_rigid`:
    R is projected onto SO(3) to remove rounding, and a matrix that is not a rotation, such as
    an all-zero or a scaled one, which the projection would silently replace, is refused)."""
    return check_rigid(f"KittiCalib.{name}", make_transform(Tr[:, :3], Tr[:, 3]))


_CALIB_KEYS = {"P0": 12, "P1": 12, "P2": 12, "P3": 12, "R_rect": 9, "Tr_velo_cam": 12,
               "Tr_imu_velo": 12}


def read_calib(path: str | Path) -> KittiCalib:
    """Read a KITTI *tracking* calibration file (``calib/SSSS.txt``).

    The format is one matrix per line, row-major: ``P0: ...`` to ``P3: ...`` (12 numbers each),
    then ``R_rect`` (9), ``Tr_velo_cam`` (12) and ``Tr_imu_velo`` (12), the last three without a
    colon. The object-benchmark spelling (``R0_rect:``, ``Tr_velo_to_cam:``,
    ``Tr_imu_to_velo:``) is accepted too.

    Raises
    ------
    ValueError
        If the file is missing, a key is missing or repeated, a line has the wrong number of
        values or a non-number (the message names the file, line and column), or ``R_rect``,
        ``Tr_velo_cam`` or ``Tr_imu_velo`` is not a rotation (zero, scaled or singular).
    """
    aliases = {"R0_rect": "R_rect", "Tr_velo_to_cam": "Tr_velo_cam",
               "Tr_imu_to_velo": "Tr_imu_velo"}
    path, lines = _lines(path, "calibration")
    values: dict[str, np.ndarray] = {}
    for line_no, text in lines:
        tokens = text.split()
        key = tokens[0].rstrip(":")
        key = aliases.get(key, key)
        if key not in _CALIB_KEYS:
            raise ValueError(
                f"{_where(path, line_no, 1)}: unknown calibration key {tokens[0]!r}; "
                f"expected one of {sorted(_CALIB_KEYS)}"
            )
        if key in values:
            raise ValueError(f"{_where(path, line_no, 1)}: calibration key {key!r} repeated")
        want = _CALIB_KEYS[key]
        if len(tokens) - 1 != want:
            raise ValueError(
                f"{_where(path, line_no, min(len(tokens), want + 1) + 1)}: {key} needs {want} "
                f"numbers, got {len(tokens) - 1}"
            )
        nums = [_float(t, path, line_no, i + 2, key) for i, t in enumerate(tokens[1:])]
        values[key] = np.array(nums).reshape(3, -1)
    missing = sorted(set(_CALIB_KEYS) - set(values))
    if missing:
        raise ValueError(f"{path}: calibration is missing {missing}")
    try:
        return KittiCalib(**values)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


# --------------------------------------------------------------------------------------------
# Boxes
# --------------------------------------------------------------------------------------------


def _heading_block(calib: KittiCalib) -> np.ndarray:
    """The 2x2 map from camera ``(cos ry, -sin ry)`` (x, z) to the ego-plane heading vector."""
    R = calib.T_ego_cam[:3, :3]
    return R[:2][:, [0, 2]]


def kitti_box_to_ego(
    h: float, w: float, l: float, x: float, y: float, z: float, rotation_y: float,
    calib: KittiCalib,
) -> Box3D:
    """Convert a KITTI camera-rect box into an ego-frame :class:`~fusionmot.geometry.Box3D`.

    The centre is the bottom centre lifted by half the height along camera -y,
    ``c_cam = (x, y - h/2, z)``, then ``c_ego = T_ego_cam c_cam``. The heading is the direction
    of the box's length axis ``d_cam = (cos ry, 0, -sin ry)`` expressed in the ego frame,
    ``psi = atan2(d_ego,y, d_ego,x)``.

    Parameters
    ----------
    h, w, l : float
        Height, width, length [m].
    x, y, z : float
        Bottom centre in camera-rect [m].
    rotation_y : float
        Yaw about camera +y [rad] (any value; it is wrapped).
    calib : KittiCalib

    Returns
    -------
    Box3D
        In the ego (IMU) frame, ``z`` the centre height, ``psi`` in (-pi, pi].
    """
    centre = calib.T_ego_cam[:3, :3] @ np.array([x, y - h / 2.0, z]) + calib.T_ego_cam[:3, 3]
    d = _heading_block(calib) @ np.array([math.cos(rotation_y), -math.sin(rotation_y)])
    psi = math.atan2(d[1], d[0])
    return Box3D(x=float(centre[0]), y=float(centre[1]), z=float(centre[2]),
                 l=float(l), w=float(w), h=float(h), psi=float(psi))


def ego_box_to_kitti(
    box: Box3D, calib: KittiCalib
) -> tuple[float, float, float, float, float, float, float]:
    """Inverse of :func:`kitti_box_to_ego`.

    Returns
    -------
    tuple
        ``(h, w, l, x, y, z, rotation_y)``: dims [m], camera-rect bottom centre [m] and
        ``rotation_y`` in (-pi, pi]. ``rotation_y`` solves
        ``A (cos ry, -sin ry)^T || (cos psi, sin psi)^T`` exactly, where ``A`` is the heading block
        of ``R_ego_cam``.
    """
    c = calib.T_cam_ego[:3, :3] @ np.array([box.x, box.y, box.z]) + calib.T_cam_ego[:3, 3]
    cs = np.linalg.solve(_heading_block(calib), np.array([math.cos(box.psi), math.sin(box.psi)]))
    ry = math.atan2(-cs[1], cs[0])
    return (float(box.h), float(box.w), float(box.l), float(c[0]), float(c[1] + box.h / 2.0),
            float(c[2]), float(wrap_angle(ry)))


def ry_to_alpha(ry: float | np.ndarray, x: float | np.ndarray, z: float | np.ndarray):
    """KITTI's observation angle ``alpha = ry - atan2(x, z)``, wrapped to (-pi, pi] [rad].

    ``alpha`` is how the object looks from the camera: it is what an image patch determines;
    ``ry`` (``rotation_y``, the yaw about camera +y) additionally depends on the bearing
    ``atan2(x, z)`` of the object's camera-frame position. Scalars give a float (through
    :func:`math.atan2`), arrays an array (through :func:`numpy.arctan2`; the two can differ in
    the last bit).
    """
    if np.ndim(ry) == 0 and np.ndim(x) == 0 and np.ndim(z) == 0:
        return float(wrap_angle(float(ry) - math.atan2(float(x), float(z))))
    return wrap_angle(np.asarray(ry) - np.arctan2(x, z))


def alpha_to_ry(alpha: float | np.ndarray, x: float | np.ndarray, z: float | np.ndarray):
    """Inverse of :func:`ry_to_alpha`: ``ry = alpha + atan2(x, z)``, wrapped [rad]."""
    if np.ndim(alpha) == 0 and np.ndim(x) == 0 and np.ndim(z) == 0:
        return float(wrap_angle(float(alpha) + math.atan2(float(x), float(z))))
    return wrap_angle(np.asarray(alpha) + np.arctan2(x, z))


def observation_angle(x: float, z: float, rotation_y: float) -> float:
    """KITTI ``alpha`` of a camera-rect position ``(x, z)``: :func:`ry_to_alpha` [rad]."""
    return float(ry_to_alpha(rotation_y, x, z))


# --------------------------------------------------------------------------------------------
# Labels
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KittiObject:
    """One line of a KITTI tracking label (``label_02``) or result file.

    Attributes
    ----------
    frame : int
        Frame index (0-based).
    track_id : int
        Track id; -1 for ``DontCare``.
    type : str
        KITTI class as written (``Car``, ``Van``, ``Pedestrian``, ``DontCare``, ...).
    truncated : float
        0 (not) ... 2 (heavily); tracking labels use the integers 0, 1, 2 (-1 for DontCare).
    occluded : int
        0 (visible) ... 3 (unknown); -1 for DontCare.
    alpha : float
        Observation angle [rad].
    bbox : tuple of float
        ``(x1, y1, x2, y2)`` in ``image_02`` [px].
    h, w, l : float
        Dimensions [m] (-1 for DontCare).
    x, y, z : float
        Bottom centre in camera-rect [m] (-1000 for DontCare).
    rotation_y : float
        Yaw about camera +y [rad].
    score : float, optional
        Confidence (result files only).
    """

    frame: int
    track_id: int
    type: str
    truncated: float
    occluded: int
    alpha: float
    bbox: tuple[float, float, float, float]
    h: float
    w: float
    l: float
    x: float
    y: float
    z: float
    rotation_y: float
    score: float | None = None

    @property
    def is_dontcare(self) -> bool:
        return self.type == "DontCare"

    def to_ego(self, calib: KittiCalib) -> Box3D:
        """This object's box in the ego frame (see :func:`kitti_box_to_ego`)."""
        return kitti_box_to_ego(self.h, self.w, self.l, self.x, self.y, self.z, self.rotation_y,
                                calib)


_LABEL_FIELDS = ("frame", "track_id", "type", "truncated", "occluded", "alpha", "x1", "y1", "x2",
                 "y2", "h", "w", "l", "x", "y", "z", "rotation_y", "score")


def read_tracking_labels(path: str | Path) -> list[KittiObject]:
    """Read a KITTI tracking label file (17 columns) or result file (18, with a score).

    Returns
    -------
    list of KittiObject
        In file order, DontCare regions included (filter with ``obj.is_dontcare``).

    Raises
    ------
    ValueError
        On a missing file, a line with another column count, a token that does not parse, or
        a truncation or occlusion level outside KITTI's ranges, naming the file, line and
        column.
    """
    path, lines = _lines(path, "label")
    out: list[KittiObject] = []
    for line_no, text in lines:
        tok = text.split()
        if len(tok) not in (17, 18):
            raise ValueError(
                f"{_where(path, line_no, min(len(tok), 17) + 1)}: label lines need 17 columns "
                f"(18 with a score), got {len(tok)} (truncated or malformed line)"
            )
        frame = _frame(tok[0], path, line_no)
        nums = [_float(tok[i], path, line_no, i + 1, _LABEL_FIELDS[i]) for i in range(3, len(tok))]
        occluded = _int(tok[4], path, line_no, 5, "occluded")
        if not (nums[0] == -1 or 0 <= nums[0] <= 2):
            raise ValueError(
                f"{_where(path, line_no, 4)} (truncated): must be 0, 1, 2 (or a fraction in "
                f"[0, 1]) or -1 for DontCare, got {tok[3]!r}"
            )
        if occluded not in (-1, 0, 1, 2, 3):
            raise ValueError(
                f"{_where(path, line_no, 5)} (occluded): must be 0-3 or -1 for DontCare, "
                f"got {tok[4]!r}"
            )
        out.append(
            KittiObject(
                frame=frame,
                track_id=_int(tok[1], path, line_no, 2, "track_id"),
                type=tok[2],
                truncated=nums[0],
                occluded=occluded,
                alpha=nums[2],
                bbox=(nums[3], nums[4], nums[5], nums[6]),
                h=nums[7], w=nums[8], l=nums[9],
                x=nums[10], y=nums[11], z=nums[12],
                rotation_y=nums[13],
                score=nums[14] if len(nums) > 14 else None,
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# OXTS
# --------------------------------------------------------------------------------------------

_OXTS_COLS = 30
_OXTS_VF, _OXTS_VL, _OXTS_WU = 8, 9, 22  # 0-based indices of 1-based columns 9, 10, 23
#: Column names of the OXTS format (KITTI raw-data devkit ``dataformat.txt``).
_OXTS_NAMES = ("lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu", "ax",
               "ay", "az", "af", "al", "au", "wx", "wy", "wz", "wf", "wl", "wu", "pos_accuracy",
               "vel_accuracy", "navstat", "numsats", "posmode", "velmode", "orimode")


def read_oxts(path: str | Path) -> list[EgoMotion]:
    """Read a KITTI OXTS file as one :class:`~fusionmot.types.EgoMotion` per frame.

    ``EgoMotion(v=vf, omega=wu, vy=vl)`` (1-based columns 9, 23, 10) in the IMU = ego frame; no
    lever arm is needed (see the module docstring). The GPS position and global yaw are never
    read (they are still parsed, so that a malformed line is never accepted).

    Raises
    ------
    ValueError
        On a missing file, a line without 30 columns or a non-numeric or non-finite value in
        any column (naming file, line, column).
    """
    path, lines = _lines(path, "oxts")
    out: list[EgoMotion] = []
    for line_no, text in lines:
        tok = text.split()
        _check_ncols(tok, _OXTS_COLS, path, line_no, "oxts")
        vals = [_float(t, path, line_no, i + 1, _OXTS_NAMES[i]) for i, t in enumerate(tok)]
        out.append(EgoMotion(v=vals[_OXTS_VF], omega=vals[_OXTS_WU], vy=vals[_OXTS_VL]))
    return out


# --------------------------------------------------------------------------------------------
# Published detections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KittiDetection:
    """One published 3D detection (PointRCNN / PV-RCNN CSV line), in camera-rect.

    Attributes
    ----------
    frame : int
    cls : str
        ``"car"``, ``"pedestrian"`` or ``"cyclist"``.
    bbox : tuple of float
        2D box ``(x1, y1, x2, y2)`` in ``image_02`` [px].
    score : float
        The detector's raw score (a logit for PointRCNN, a probability for PV-RCNN).
    h, w, l, x, y, z : float
        Dims and camera-rect bottom centre [m].
    rotation_y, alpha : float
        Wrapped to (-pi, pi] on reading (PV-RCNN's are offset by about -2 pi in the files).
    """

    frame: int
    cls: str
    bbox: tuple[float, float, float, float]
    score: float
    h: float
    w: float
    l: float
    x: float
    y: float
    z: float
    rotation_y: float
    alpha: float

    def to_ego(self, calib: KittiCalib) -> Box3D:
        """This detection's box in the ego frame."""
        return kitti_box_to_ego(self.h, self.w, self.l, self.x, self.y, self.z, self.rotation_y,
                                calib)


@dataclass(frozen=True)
class Detection2D:
    """One 2D image detection (RRC CSV line): frame, class, box [px] and score."""

    frame: int
    cls: str
    bbox: tuple[float, float, float, float]
    score: float


_DET_FIELDS = ("frame", "type", "x1", "y1", "x2", "y2", "score", "h", "w", "l", "x", "y", "z",
               "rotation_y", "alpha")


def read_detections(path: str | Path) -> list[KittiDetection]:
    """Read one PointRCNN / PV-RCNN CSV (AB3DMOT layout, 15 comma-separated columns).

    Columns: frame, type (1 Pedestrian, 2 Car, 3 Cyclist), x1, y1, x2, y2, score, h, w, l, x, y,
    z, rotation_y, alpha. Angles are wrapped to (-pi, pi]. Scores are returned raw; map them with
    :func:`sigmoid` for PointRCNN logits.

    Raises
    ------
    ValueError
        On a missing file, a wrong column count, an unknown type, non-positive dims or a
        non-number (naming file, line and column). An empty file is valid (no detections).
    """
    path, lines = _lines(path, "detection")
    out: list[KittiDetection] = []
    for line_no, text in lines:
        tok = [t.strip() for t in text.split(",")]
        _check_ncols(tok, len(_DET_FIELDS), path, line_no, "detection CSV")
        frame = _frame(tok[0], path, line_no)
        type_id = _int(tok[1], path, line_no, 2, "type")
        if type_id not in _DET_ID_TYPE:
            raise ValueError(
                f"{_where(path, line_no, 2)} (type): expected one of {sorted(_DET_ID_TYPE)}, "
                f"got {type_id}"
            )
        n = [_float(tok[i], path, line_no, i + 1, _DET_FIELDS[i]) for i in range(2, 15)]
        for i in (5, 6, 7):
            if n[i] <= 0:
                raise ValueError(
                    f"{_where(path, line_no, i + 3)} ({_DET_FIELDS[i + 2]}): must be > 0, "
                    f"got {n[i]}"
                )
        out.append(
            KittiDetection(
                frame=frame, cls=_DET_ID_TYPE[type_id], bbox=(n[0], n[1], n[2], n[3]), score=n[4],
                h=n[5], w=n[6], l=n[7], x=n[8], y=n[9], z=n[10],
                rotation_y=float(wrap_angle(n[11])), alpha=float(wrap_angle(n[12])),
            )
        )
    return out


def read_rrc2d(path: str | Path, cls: str) -> list[Detection2D]:
    """Read an RRC 2D detection CSV (``frame, x1, y1, x2, y2, score``) for class ``cls``.

    Raises
    ------
    ValueError
        As :func:`read_detections`.
    """
    path, lines = _lines(path, "2D detection")
    names = ("frame", "x1", "y1", "x2", "y2", "score")
    out: list[Detection2D] = []
    for line_no, text in lines:
        tok = [t.strip() for t in text.split(",")]
        _check_ncols(tok, 6, path, line_no, "2D detection CSV")
        frame = _frame(tok[0], path, line_no)
        n = [_float(tok[i], path, line_no, i + 1, names[i]) for i in range(1, 6)]
        out.append(Detection2D(frame=frame, cls=cls, bbox=(n[0], n[1], n[2], n[3]), score=n[4]))
    return out


def group_by_frame(items: Iterable, n_frames: int, source: str | Path | None = None) -> list[list]:
    """Group objects with a ``frame`` attribute into ``n_frames`` per-frame lists.

    Raises
    ------
    ValueError
        If an item's frame is outside ``[0, n_frames)`` (naming ``source`` when given).
    """
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 0:
        raise ValueError(f"n_frames must be an int >= 0, got {n_frames!r}")
    out: list[list] = [[] for _ in range(n_frames)]
    for item in items:
        if not 0 <= item.frame < n_frames:
            where = f"{source}: " if source is not None else ""
            raise ValueError(
                f"{where}frame {item.frame} outside the sequence's [0, {n_frames}) frames"
            )
        out[item.frame].append(item)
    return out


# --------------------------------------------------------------------------------------------
# Images, scans, seqmaps
# --------------------------------------------------------------------------------------------


def read_image(path: str | Path) -> np.ndarray:
    """Read an ``image_02`` PNG as an (H, W, 3) RGB uint8 array (through OpenCV).

    Raises
    ------
    ValueError
        If the file is missing or OpenCV cannot decode it.
    """
    import cv2  # lazy: the ``camera`` extra

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI image {str(path)!r} does not exist")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"KITTI image {str(path)!r} could not be decoded (corrupt or not image)")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def read_velodyne(path: str | Path, calib: KittiCalib | None = None) -> np.ndarray:
    """Read a Velodyne ``.bin`` (via :func:`fusionmot.lidar.io.read_kitti_bin`).

    Returns (N, 4) float32 ``(x, y, z, reflectance)`` in the Velodyne frame, or in the ego frame
    when ``calib`` is given.
    """
    from ..lidar.io import read_kitti_bin

    pts = read_kitti_bin(path)
    return pts if calib is None else calib.velo_to_ego(pts)


def read_seqmap(path: str | Path) -> list[tuple[str, int]]:
    """Read a TrackEval ``evaluate_tracking.seqmap`` (``SSSS empty 000000 NNNNNN``).

    Returns
    -------
    list of (sequence, n_frames)
    """
    path, lines = _lines(path, "seqmap")
    out: list[tuple[str, int]] = []
    for line_no, text in lines:
        tok = text.split()
        _check_ncols(tok, 4, path, line_no, "seqmap")
        start = _int(tok[2], path, line_no, 3, "start frame")
        n = _int(tok[3], path, line_no, 4, "frame count")
        if start != 0 or n <= 0:
            raise ValueError(
                f"{_where(path, line_no, 3)}: expected start 0 and a positive frame count, "
                f"got {start} and {n}"
            )
        out.append((tok[0], n))
    return out


def write_seqmap(path: str | Path, seqs: Sequence[tuple[str, int]]) -> None:
    """Write a seqmap in TrackEval's ``SSSS empty 000000 NNNNNN`` format."""
    Path(path).write_text("".join(f"{s} empty 000000 {n:06d}\n" for s, n in seqs))


# --------------------------------------------------------------------------------------------
# Results writer
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KittiResult:
    """One output row: a tracked object at a frame, in KITTI camera-rect conventions."""

    frame: int
    track_id: int
    type: str
    bbox: tuple[float, float, float, float]
    h: float
    w: float
    l: float
    x: float
    y: float
    z: float
    rotation_y: float
    score: float

    def line(self) -> str:
        alpha = observation_angle(self.x, self.z, self.rotation_y)
        x1, y1, x2, y2 = self.bbox
        return (
            f"{self.frame} {self.track_id} {self.type} 0 0 {alpha:.6f} {x1:.4f} {y1:.4f} "
            f"{x2:.4f} {y2:.4f} {self.h:.6f} {self.w:.6f} {self.l:.6f} {self.x:.6f} "
            f"{self.y:.6f} {self.z:.6f} {self.rotation_y:.6f} {self.score:.6f}"
        )


def write_tracking_results(path: str | Path, rows: Iterable[KittiResult]) -> int:
    """Write rows in the KITTI tracking result format (18 columns, score last).

    The file is what TrackEval's ``Kitti2DBox`` reads (``<tracker>/data/SSSS.txt``): frame, id,
    type, truncated (0), occluded (0), alpha, bbox, h w l, x y z, rotation_y, score. Rows are
    sorted by frame then id. An empty iterable writes an empty file (a sequence without tracks).

    Returns
    -------
    int
        Number of rows written.
    """
    rows = sorted(rows, key=lambda r: (r.frame, r.track_id))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(r.line() + "\n" for r in rows))
    return len(rows)


# --------------------------------------------------------------------------------------------
# Object layout: camera-frame labels, label_2 / calib files, folders
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectLabel:
    """One object in a camera frame (KITTI camera-rect convention: x right, y down, z forward).

    Attributes
    ----------
    cls : str
        A class name (:data:`fusionmot.classes.CLASS_NAMES`), or ``"ignore"`` for a region
        the detector's loss must not punish (KITTI DontCare / Van / ..., or a heavily
        occluded or truncated simulated object).
    centre : tuple of float
        Centre of the 3D box (not KITTI's bottom centre) [m].
    dims : tuple of float
        ``(l, w, h)`` [m].
    ry : float
        KITTI ``rotation_y``: yaw about the camera +y axis, 0 = heading along camera +x [rad].
    box2d : tuple of float
        ``(x1, y1, x2, y2)`` image box [px].
    truncated : float
        Fraction of the projected box outside the image, in [0, 1].
    occluded : int
        KITTI occlusion level: 0 fully visible, 1 partly, 2 largely occluded, 3 unknown.
    """

    cls: str
    centre: tuple[float, float, float]
    dims: tuple[float, float, float]
    ry: float
    box2d: tuple[float, float, float, float]
    truncated: float = 0.0
    occluded: int = 0

    @property
    def alpha(self) -> float:
        """Observation angle (:func:`ry_to_alpha`) [rad]."""
        return float(ry_to_alpha(self.ry, self.centre[0], self.centre[2]))


def label_from_box(
    cls: str, box: Box3D, calib: CameraCalib, truncated: float = 0.0, occluded: int = 0
) -> ObjectLabel | None:
    """Express an ego-frame box as an :class:`ObjectLabel` of ``calib``'s camera; ``None`` if
    its centre or a corner is behind the camera (depth <= 0.1 m).

    The heading vector ``(cos psi, sin psi, 0)`` is rotated into the camera frame, where
    ``rotation_y = atan2(-h_z, h_x)`` (KITTI: heading ``(cos ry, 0, -sin ry)``).
    """
    centre = calib.ego_to_cam(np.array([[box.x, box.y, box.z]]))[0]
    if centre[2] <= 0.1:
        return None
    heading = calib.T_cam_ego[:3, :3] @ np.array([math.cos(box.psi), math.sin(box.psi), 0.0])
    ry = math.atan2(-heading[2], heading[0])
    uv, depth = calib.project(box.corners())
    if np.any(depth <= 0.1):
        return None
    x1, y1 = uv.min(axis=0)
    x2, y2 = uv.max(axis=0)
    return ObjectLabel(
        cls=cls,
        centre=(float(centre[0]), float(centre[1]), float(centre[2])),
        dims=(box.l, box.w, box.h),
        ry=float(wrap_angle(ry)),
        box2d=(float(x1), float(y1), float(x2), float(y2)),
        truncated=truncated,
        occluded=occluded,
    )


def box_from_label(label: ObjectLabel, calib: CameraCalib) -> Box3D:
    """Inverse of :func:`label_from_box`: the ego-frame box of a camera-frame label."""
    c = calib.cam_to_ego(np.array([label.centre]))[0]
    h_cam = np.array([math.cos(label.ry), 0.0, -math.sin(label.ry)])
    h_ego = calib.T_ego_cam[:3, :3] @ h_cam
    l, w, h = label.dims
    return Box3D(float(c[0]), float(c[1]), float(c[2]), l, w, h, math.atan2(h_ego[1], h_ego[0]))


def write_object_labels(path: str | Path, labels: Sequence[ObjectLabel]) -> None:
    """Write labels as a KITTI object ``label_2`` file (location = *bottom* centre; a class
    without a KITTI type, e.g. ``"ignore"``, is written as ``DontCare``)."""
    lines = []
    for lab in labels:
        name = _KITTI_NAME.get(lab.cls, "DontCare")
        l, w, h = lab.dims
        x, y, z = lab.centre
        lines.append(
            f"{name} {lab.truncated:.3f} {lab.occluded:d} {lab.alpha:.5f} "
            + " ".join(f"{b:.2f}" for b in lab.box2d)
            + f" {h:.4f} {w:.4f} {l:.4f} {x:.4f} {y + h / 2:.4f} {z:.4f} {lab.ry:.5f}"
        )
    Path(path).write_text("\n".join(lines) + ("\n" if lines else ""))


def read_object_labels(path: str | Path) -> list[ObjectLabel]:
    """Read a KITTI object ``label_2`` file (15 or 16 columns per line).

    Types outside :data:`KITTI_TYPES` become ``"ignore"`` labels (DontCare regions and
    Van/Truck/... boxes that the detector's loss must not punish).

    Raises
    ------
    ValueError
        If the file is missing or a line is malformed (names file and line).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI label file not found: {path}")
    out = []
    for no, text in enumerate(path.read_text().splitlines(), start=1):
        tok = text.split()
        if not tok:
            continue
        if len(tok) not in (15, 16):
            raise ValueError(f"{path}:{no}: expected 15 or 16 columns, got {len(tok)}")
        try:
            vals = [float(t) for t in tok[1:15]]
        except ValueError as err:
            raise ValueError(f"{path}:{no}: non-numeric field ({err})") from None
        trunc, occ, _alpha, x1, y1, x2, y2, h, w, l, x, y, z, ry = vals
        cls = KITTI_TYPES.get(tok[0], "ignore")
        if cls == "ignore" or min(h, w, l) <= 0:
            cls, h, w, l, x, y, z, ry = "ignore", 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0
        out.append(
            ObjectLabel(
                cls=cls,
                centre=(x, y - h / 2.0, z),
                dims=(l, w, h),
                ry=float(wrap_angle(ry)),
                box2d=(x1, y1, x2, y2),
                truncated=float(np.clip(trunc, 0.0, 1.0)),
                occluded=int(occ),
            )
        )
    return out


def read_object_p2(path: str | Path) -> np.ndarray:
    """Read the ``P2`` (3, 4) matrix from a KITTI object or tracking calibration file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI calibration file not found: {path}")
    for text in path.read_text().splitlines():
        tok = text.split()
        if tok and tok[0].rstrip(":") == "P2":
            if len(tok) != 13:
                raise ValueError(f"{path}: P2 needs 12 numbers, got {len(tok) - 1}")
            return np.array([float(t) for t in tok[1:]]).reshape(3, 4)
    raise ValueError(f"{path}: no P2 line")


def write_object_calib(path: str | Path, P2: np.ndarray) -> None:
    """Write a KITTI object ``calib`` file for a single camera ``P2`` (3, 4).

    ``P0`` is ``P2`` without its translation column, ``P3 = P2``, and the rectification and
    the Velodyne / IMU transforms are identities (a frame that has only this camera).
    """
    P2 = np.asarray(P2, dtype=float)
    if P2.shape != (3, 4) or not np.all(np.isfinite(P2)):
        raise ValueError(f"P2 must be a finite (3, 4) array, got {P2!r}")
    P0 = P2.copy()
    P0[:, 3] = 0.0
    row = " ".join(f"{v:.12e}" for v in P2.ravel())
    eye = " ".join(f"{v:.12e}" for v in np.eye(3).ravel())
    tr = " ".join(f"{v:.12e}" for v in np.hstack([np.eye(3), np.zeros((3, 1))]).ravel())
    p0 = " ".join(f"{v:.12e}" for v in P0.ravel())
    Path(path).write_text(
        f"P0: {p0}\nP1: {p0}\nP2: {row}\nP3: {row}\nR0_rect: {eye}\n"
        f"Tr_velo_to_cam: {tr}\nTr_imu_to_velo: {tr}\n"
    )


@dataclass(frozen=True)
class KittiFrame:
    """One frame of an object-layout folder: RGB ``image`` (H, W, 3) uint8, ``P2`` (3, 4)
    and the camera-frame ``labels``."""

    name: str
    image: np.ndarray
    P2: np.ndarray
    labels: list[ObjectLabel]


class KittiObjectFolder:
    """A folder in the KITTI object layout: ``image_2/*.png``, ``label_2/*.txt``, ``calib/*.txt``.

    Works for the real KITTI object benchmark (``training/``) and for folders of renders
    (:func:`fusionmot.sim.scenes.write_sim_dataset`).

    Parameters
    ----------
    root : path
        The folder that holds ``image_2``, ``label_2`` and ``calib``.
    names : sequence of str, optional
        Frame names (file stems) to use, e.g. a train/val split; default all labelled frames.
    """

    def __init__(self, root: str | Path, names: Sequence[str] | None = None) -> None:
        self.root = Path(root)
        for sub in ("image_2", "label_2", "calib"):
            if not (self.root / sub).is_dir():
                raise ValueError(
                    f"{self.root} is not in the KITTI object layout: missing {sub}/ "
                    "(expected image_2/, label_2/, calib/)"
                )
        if names is None:
            names = sorted(p.stem for p in (self.root / "label_2").glob("*.txt"))
        self.names = list(names)
        if not self.names:
            raise ValueError(f"no labelled frames in {self.root / 'label_2'}")

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> KittiFrame:
        import cv2  # lazy: the ``camera`` extra

        name = self.names[index]
        img_path = self.root / "image_2" / f"{name}.png"
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"cannot read image {img_path}")
        return KittiFrame(
            name=name,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            P2=read_object_p2(self.root / "calib" / f"{name}.txt"),
            labels=read_object_labels(self.root / "label_2" / f"{name}.txt"),
        )
