"""Geometry shared by every module: angles, rigid transforms, boxes, pinhole projection.

Conventions (used everywhere in the package)
--------------------------------------------
* **Ego frame**: x forward, y left, z up, right-handed. Yaw ``psi`` is counter-clockwise
  (about +z) from the ego x axis, in radians.
* **Camera frame** (KITTI "camera-rect" convention): x right, y down, z forward.
* Transforms are 4x4 homogeneous matrices named ``T_<to>_<from>``, so that
  ``p_to = T_to_from @ p_from``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validate import finite_array, finite_float, positive_float

__all__ = [
    "wrap_angle",
    "rot2d",
    "make_transform",
    "check_rigid",
    "invert_transform",
    "transform_points",
    "Box3D",
    "CameraCalib",
    "scale_calib",
]

TWO_PI = 2.0 * np.pi


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to the half-open interval (-pi, pi].

    Parameters
    ----------
    angle : float or ndarray
        Angle(s) in radians.

    Returns
    -------
    float or ndarray
        ``angle + 2 k pi`` for the integer ``k`` that puts it in (-pi, pi].
    """
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), TWO_PI)
    if wrapped.ndim == 0:  # a numpy scalar
        return float(wrapped)
    return wrapped


def rot2d(theta: float) -> np.ndarray:
    """Return the 2x2 counter-clockwise rotation matrix for ``theta`` radians."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Build a 4x4 homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=float).reshape(3, 3)
    T[:3, 3] = np.asarray(translation, dtype=float).reshape(3)
    return T


RIGID_TOLERANCE = 1e-2
"""Largest ``|R^T R - I|`` entry (and last-row deviation) of a transform accepted as rigid.

Loose enough for a rotation written to three decimals (a 5 deg pitch as 0.996 / 0.087 is off
by 4e-4), tight enough to refuse a zero, scaled (x1000: mm for m) or sheared matrix."""


def check_rigid(name: str, T: np.ndarray, tol: float = RIGID_TOLERANCE) -> np.ndarray:
    """Check that a 4x4 ``T`` is a rigid transform ``[R t; 0 0 0 1]``; return it exactly rigid.

    Parameters
    ----------
    name : str
        Field name for the error message.
    T : ndarray, shape (4, 4)
        The transform.
    tol : float, optional
        Largest accepted entry of ``|R^T R - I|`` and of the last row's deviation from
        ``(0, 0, 0, 1)``.

    Returns
    -------
    ndarray, shape (4, 4)
        ``T`` with ``R`` replaced by the nearest rotation (SVD), so that
        :func:`invert_transform` (``R^T, -R^T t``) is its exact inverse.

    Raises
    ------
    ValueError
        If ``R`` is not a proper rotation within ``tol`` (scaled, sheared, singular or a
        reflection) or the last row is not ``(0, 0, 0, 1)``: the rigid inverse would silently
        be wrong for such a matrix.
    """
    T = np.asarray(T, dtype=float)
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    row = float(np.max(np.abs(T[3] - (0.0, 0.0, 0.0, 1.0))))
    if not (err <= tol and row <= tol and np.linalg.det(R) > 0):
        raise ValueError(
            f"{name} must be a rigid transform [R t; 0 0 0 1] with R a rotation: "
            f"max |R^T R - I| = {err:.3g}, last row {T[3].tolist()}, det R = "
            f"{np.linalg.det(R):.3g}"
        )
    U, _, Vt = np.linalg.svd(R)
    return make_transform(U @ Vt, T[:3, 3])


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Invert a rigid 4x4 transform exactly (R^T, -R^T t), without a general inverse."""
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points (extra columns are ignored and dropped).

    Returns
    -------
    ndarray, shape (N, 3)
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3), got {pts.shape}")
    T = np.asarray(T, dtype=float)
    return pts[:, :3] @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class Box3D:
    """An oriented 3D box in the ego frame.

    Attributes
    ----------
    x, y, z : float
        Centre of the box [m]; ``z`` is the height of the geometric centre.
    l, w, h : float
        Length (along heading), width and height [m].
    psi : float
        Yaw, counter-clockwise from ego x [rad].
    """

    x: float
    y: float
    z: float
    l: float
    w: float
    h: float
    psi: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "z", "psi"):
            finite_float(f"Box3D.{name}", getattr(self, name))
        for name in ("l", "w", "h"):
            positive_float(f"Box3D.{name}", getattr(self, name))

    def footprint(self) -> np.ndarray:
        """Return the (4, 2) ground-plane corners, counter-clockwise from front-left."""
        half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * [
            self.l / 2,
            self.w / 2,
        ]
        return half @ rot2d(self.psi).T + [self.x, self.y]

    def corners(self) -> np.ndarray:
        """Return the (8, 3) corners: the 4 bottom ones, then the 4 top ones."""
        fp = self.footprint()
        bottom = np.column_stack([fp, np.full(4, self.z - self.h / 2)])
        top = np.column_stack([fp, np.full(4, self.z + self.h / 2)])
        return np.vstack([bottom, top])


@dataclass(frozen=True)
class CameraCalib:
    """A pinhole camera: projection matrix, its pose in the ego frame and image size.

    Attributes
    ----------
    P : ndarray, shape (3, 4)
        Projection from the (rectified) camera frame to pixels, ``[u w, v w, w]^T = P [X; 1]``.
        For KITTI this is ``P2``.
    T_cam_ego : ndarray, shape (4, 4)
        Transform from the ego frame to the camera frame (x right, y down, z forward).
    width, height : int
        Image size [px].
    """

    P: np.ndarray
    T_cam_ego: np.ndarray
    width: int
    height: int
    T_ego_cam: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "P", finite_array("CameraCalib.P", self.P, (3, 4)))
        T = check_rigid(
            "CameraCalib.T_cam_ego", finite_array("CameraCalib.T_cam_ego", self.T_cam_ego, (4, 4))
        )
        fx, fy = self.P[0, 0], self.P[1, 1]
        if not (fx > 0 and fy > 0 and self.P[2, 2] > 0):
            raise ValueError(
                "CameraCalib.P must have positive focal lengths P[0,0], P[1,1] and P[2,2] > 0 "
                f"(a pinhole camera looking along +z), got fx={fx!r}, fy={fy!r}, "
                f"P[2,2]={self.P[2, 2]!r}"
            )
        object.__setattr__(self, "T_cam_ego", T)
        object.__setattr__(self, "T_ego_cam", invert_transform(T))
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"CameraCalib.{name} must be a positive int, got {value!r}")

    @property
    def K(self) -> np.ndarray:
        """The (3, 3) intrinsic part of ``P``."""
        return self.P[:, :3]

    @classmethod
    def from_fov(
        cls,
        width: int,
        height: int,
        hfov: float,
        T_cam_ego: np.ndarray | None = None,
        mount_height: float = 1.65,
        mount_x: float = 0.0,
    ) -> CameraCalib:
        """Build a forward-looking pinhole camera from its horizontal field of view.

        Parameters
        ----------
        width, height : int
            Image size [px].
        hfov : float
            Horizontal field of view [rad], in (0, pi).
        T_cam_ego : ndarray (4, 4), optional
            Extrinsics; by default a level camera at ``(mount_x, 0, mount_height)`` in the ego
            frame looking along ego +x.
        """
        if not 0.0 < hfov < np.pi:
            raise ValueError(f"hfov must be in (0, pi) rad, got {hfov!r}")
        f = (width / 2.0) / np.tan(hfov / 2.0)
        P = np.array([[f, 0, width / 2.0, 0], [0, f, height / 2.0, 0], [0, 0, 1, 0]])
        if T_cam_ego is None:
            T_cam_ego = cls.level_extrinsics(mount_height, mount_x)
        return cls(P=P, T_cam_ego=T_cam_ego, width=width, height=height)

    @staticmethod
    def level_extrinsics(mount_height: float = 1.65, mount_x: float = 0.0) -> np.ndarray:
        """Extrinsics of a level camera at ``(mount_x, 0, mount_height)`` looking along ego +x.

        Returns ``T_cam_ego`` mapping ego (x fwd, y left, z up) to camera (x right, y down,
        z forward).
        """
        R_cam_ego = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
        t_ego_cam = np.array([mount_x, 0.0, mount_height])
        return make_transform(R_cam_ego, -R_cam_ego @ t_ego_cam)

    def ego_to_cam(self, points: np.ndarray) -> np.ndarray:
        """Transform (N, 3) ego-frame points into the camera frame."""
        return transform_points(self.T_cam_ego, points)

    def cam_to_ego(self, points: np.ndarray) -> np.ndarray:
        """Transform (N, 3) camera-frame points into the ego frame."""
        return transform_points(self.T_ego_cam, points)

    def project(self, points_ego: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) ego-frame points to pixels.

        Returns
        -------
        uv : ndarray, shape (N, 2)
            Pixel coordinates (meaningless where ``depth <= 0``).
        depth : ndarray, shape (N,)
            Depth along the camera z axis [m].
        """
        cam = self.ego_to_cam(points_ego)
        uvw = cam @ self.P[:, :3].T + self.P[:, 3]
        depth = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[:, :2] / uvw[:, 2:3]
        return uv, depth

    def box_to_image(self, box: Box3D, min_depth: float = 0.1) -> np.ndarray | None:
        """Project a 3D box and return its 2D bounding box clipped to the image.

        Returns
        -------
        ndarray of shape (4,) as ``(x1, y1, x2, y2)`` [px], or ``None`` when the box is
        behind the camera or entirely outside the image.
        """
        uv, depth = self.project(box.corners())
        if np.any(depth < min_depth):
            return None
        x1, y1 = np.clip(uv.min(axis=0), 0, [self.width - 1, self.height - 1])
        x2, y2 = np.clip(uv.max(axis=0), 0, [self.width - 1, self.height - 1])
        if x2 - x1 < 1.0 or y2 - y1 < 1.0:
            return None
        return np.array([x1, y1, x2, y2])


def scale_calib(calib: CameraCalib, scale: float) -> CameraCalib:
    """The calibration of the same camera after resizing its image by ``scale``.

    Pixel coordinates of the resized image are ``u' = s u`` (OpenCV's area/linear resize maps
    pixel centres as ``u' + 0.5 = s (u + 0.5)``; the half-pixel term is below the label
    precision and ignored), so the first two rows of ``P`` are multiplied by ``s``; the size
    is rounded to whole pixels.
    """
    positive_float("scale", scale)
    P = calib.P.copy()
    P[:2] *= scale
    return CameraCalib(
        P=P,
        T_cam_ego=calib.T_cam_ego,
        width=max(1, round(calib.width * scale)),
        height=max(1, round(calib.height * scale)),
    )
