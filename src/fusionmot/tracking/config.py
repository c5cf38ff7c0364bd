"""Tracker configuration: frozen, validated dataclasses loaded from YAML.

Per-class values (noise, gates, M/N logic, ...) live in the ``per_class`` mapping of
:class:`TrackerConfig`, one :class:`ClassParams` per class name, never in code branches. The
built-in defaults below are written out in ``configs/default.yaml`` too.

Default noise values and why (10 Hz data, urban scene)
------------------------------------------------------
* ``sigma_accel`` (longitudinal acceleration): 2.0 m/s^2 for cars (a firm brake is ~4, normal
  driving changes speed at 1-2), 1.0 for pedestrians (walk/stop), 1.5 for cyclists.
* ``sigma_yaw_accel``: cars reach ~0.5 rad/s in a 90-degree turn within ~1 s, so 0.6 rad/s^2;
  cyclists 1.0; pedestrians turn quickly, 2.0.
* LiDAR centroid noise ``lidar_sigma``: cluster centroids are biased towards the visible side
  of an object, so larger for cars (0.15 m) than for pedestrians (0.08 m).
* Camera position noise grows with range (monocular depth is the weak direction): along the
  line of sight ``sigma = a + b * range``, across it ``sigma = a' + b' * range``.
  Cars: depth 0.1 m + 3 %, lateral 0.05 m + 0.5 %; pedestrians and cyclists a bit worse.
* Camera heading ``camera_sigma_psi``: 0.1 rad (cars), 0.3 (pedestrians), 0.2 (cyclists).

The process noise model: ``docs/decisions.md#process_noise``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import bool_flag, finite_float, nonneg_float, positive_float, prob_float
from ..classes import CLASS_NAMES, class_info
from ..config import from_dict, load_yaml, to_dict
from .measurement import UNKNOWN_HEADING_STD

__all__ = ["ClassParams", "TrackerConfig", "MODES", "DEFAULT_PER_CLASS"]

MODES = ("fused", "camera", "lidar")


def _int_at_least(where: str, value: Any, low: int) -> int:
    """``value`` as a Python int >= ``low`` (numpy integers accepted)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{where} must be an int, got {value!r}")
    if value < low:
        raise ValueError(f"{where} must be >= {low}, got {value!r}")
    return int(value)


MAX_SETTING = 1e4
"""Upper bound on the tracker's standard deviations, gates and distances (SI units).

Larger values are not physical, and squared (1e200**2 overflows to inf) they would give a
birth an infinite covariance: every later frame would then be refused."""


def _bounded(where: str, value: float) -> float:
    if value > MAX_SETTING:
        raise ValueError(
            f"{where} must be <= {MAX_SETTING:g} (SI units; larger overflows the covariance "
            f"arithmetic), got {value!r}"
        )
    return value


def _linear_sigma(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ValueError(f"{where} must be a pair (a [m], b [m/m]), got {value!r}")
    a = _bounded(f"{where}[0]", positive_float(f"{where}[0]", value[0]))
    b = _bounded(f"{where}[1]", nonneg_float(f"{where}[1]", value[1]))
    return (a, b)


@dataclass(frozen=True)
class ClassParams:
    """Settings for one object class.

    Attributes
    ----------
    sigma_accel : float
        Std of the object's longitudinal acceleration [m/s^2] (process noise).
    sigma_yaw_accel : float
        Std of the object's yaw acceleration [rad/s^2] (process noise).
    lidar_sigma : float
        Std of a LiDAR centroid along x and along y [m] (used when a measurement has no
        covariance of its own).
    camera_sigma_depth : (float, float)
        ``(a, b)``: camera position std along the line of sight is ``a + b * range`` [m].
    camera_sigma_lateral : (float, float)
        ``(a, b)``: camera position std across the line of sight is ``a + b * range`` [m].
    camera_sigma_psi : float
        Std of the camera heading [rad].
    lidar_gate_prob : float
        LiDAR-track gate: a pair is allowed when its squared Mahalanobis distance is below the
        chi-square (2 dof) quantile of this probability, in (0, 1).
    camera_gate : float
        Camera-track gate on the squared Mahalanobis distance of ``(x, y)``, chosen by the
        camera detection's class. For Gaussian errors it is chi-square with 2 dof (9.21 is the
        99 % quantile); the default 20 (99.995 %) allows for the heavier tails of monocular
        depth errors, which otherwise cut close pedestrians loose from their tracks.
    camera_max_distance : float
        Also gate camera-track pairs on the plain distance [m] between the detection and the
        track's predicted position, chosen by the detection's class; 0 disables (the paper:
        Mahalanobis only). A far monocular detection's covariance can be tens of metres deep,
        so the Mahalanobis gate alone admits it for any track on its ray; each such update
        weighs little but counts as a hit, and can keep a lost track alive. Set it beyond the
        detector's depth errors (the urban demo: 5 m; ``docs/decisions.md#camera_max_distance``).
    camera_lidar_gate : float
        Camera-LiDAR gate on the squared Euclidean distance [m^2], chosen by the camera
        detection's class.
    init_sigma_psi : float
        Initial heading std [rad] when the birth measurement has no heading (LiDAR-only mode).
    init_sigma_v : float
        Initial speed std [m/s] (speed is initialised to 0).
    init_sigma_omega : float
        Initial yaw-rate std [rad/s] (yaw rate is initialised to 0).
    confirm_hits, confirm_window : int
        ``M_c`` and ``N_c``: a tentative track is confirmed once it has ``M_c`` hits among its
        first ``N_c`` frames (the birth frame counts as the first hit), else it is deleted.
    delete_hits, delete_window : int
        ``M_e`` and ``N_e``: a confirmed track is deleted when it has fewer than ``M_e`` hits in
        its last ``N_e`` frames.
    birth_min_score : float
        Camera detections of this class below this score never start a track, and never vote
        for this class in a track's class (they still update its state); the same holds for a
        score of this class in a detection's ``other_scores``. Cross-class confusions of a CNN
        are mostly weak detections, so a weak one must not relabel a track either: a
        pedestrian's track relabelled as a cyclist gets a cyclist's box, and the LiDAR surface
        correction then puts its centre up to ``l / 2`` behind the pedestrian's points
        (``docs/decisions.md#birth_min_score``).
    birth_min_extent : float
        A camera-LiDAR pair starts a track only if the cluster, where it carries its points,
        extends over at least this fraction of the detection's smaller horizontal dimension
        (``min(l, w)`` of its dims, else of ``default_dims``) along x or y; 0 disables (the
        paper: any pair). A monocular CNN's far detection is metres off in depth, so the
        camera-LiDAR gate pairs it with whatever cluster lies on its ray: a pedestrian's, or a
        sliver of the car's rear face split off by the clusterer. Such a track is born with the
        wrong class or in the wrong place and misleads the association until it dies. A small
        fraction still admits partly occluded objects (0.3: 0.54 m of a car, 0.18 m of a
        pedestrian); their track is born a few frames later, when more of them shows
        (``docs/decisions.md#birth_min_extent``).
    birth_exclusion_radius : float
        No track is started within this distance [m] of an existing track's predicted
        position (of any class): a second cluster of an over-segmented object, or a duplicate
        detection, must not become a second track. 0 disables.
    heading_flip : bool
        Treat camera headings as ambiguous by pi (front/back flips of the detector): when the
        wrapped heading innovation exceeds ``heading_flip_threshold`` in magnitude, the
        measurement is turned by pi before the update.
    heading_flip_threshold : float
        Threshold for ``heading_flip`` [rad], in (0, pi]; pi/2 means "use whichever of
        ``psi`` and ``psi + pi`` is closer to the prediction".
    heading_flip_votes : int
        When this many consecutive camera headings of a track all needed the pi turn, the
        *track* is the one that is flipped (``psi + pi``, ``-v``) and the measurement is used as
        it is: a detector flips rarely and independently, so a run of flips means the track
        was born from a flipped detection (while slow, the speed cannot reveal that). A
        shorter run suffices while few camera headings back the track's own: the run needed
        is ``min(heading_flip_votes, agreeing headings + 1)`` (see
        :func:`fusionmot.tracking.heading.flip_votes`; ``docs/decisions.md#heading_flip_votes``).
        0 disables.
    heading_vote_max_std : float
        Only a camera heading whose std (``sqrt(R[2, 2])``) is at most this [rad] counts for
        or against the track's heading in ``heading_flip_votes``; a vaguer one is still
        flip-corrected and used in the update, but leaves the run and the count of agreeing
        headings as they are. A heading known to +-60 deg says little about front and back,
        yet two such votes can turn a correct track round
        (``docs/decisions.md#heading_vote_max_std``). A birth heading counts for itself only
        if it is precise enough, so a track born from a vague one turns on the first precise
        contradiction. The default is :data:`fusionmot.tracking.measurement.
        UNKNOWN_HEADING_STD` (0.6 rad, 34 deg), the std above which the birth also treats the
        camera's heading as unknown; ``inf`` lets every heading vote.
    default_dims : (float, float, float)
        Box ``(l, w, h)`` [m] assumed for a track of this class until a camera detection gives
        its dims.
    lidar_surface_offset : float
        Scale in [0, 1] of the visible-surface correction of LiDAR centroids (see
        :func:`fusionmot.tracking.measurement.visible_surface_offset`): 1 when the points lie
        on the box faces (cars, cyclists), about 2/pi for round objects (pedestrians), 0 to
        use centroids as box centres (e.g. a LiDAR front end that already fits boxes).
        Applied only where the box is known from the camera (class and dims), so never in
        ``lidar`` mode.
    lidar_surface_sigma : float
        Shape-model error of that correction, as a fraction of the offset (>= 0).
    lidar_face_anchor : bool
        Where a LiDAR measurement carries its points (``points_xy``) and the track's heading
        is known, place the track's box on the faces the points show
        (:func:`fusionmot.tracking.measurement.anchored_surface_offset`) instead of using the
        heading-based offset, which is biased short for boxes seen square-on. For box-shaped
        classes (on for cars and cyclists; a pedestrian has no faces).
    lidar_axis_sigma : float
        Std floor [rad] of the LiDAR faces' axis as a heading measurement, 0 to disable (the
        paper's LiDAR measures ``(x, y)`` only). Where ``lidar_face_anchor`` places a track's
        box on its cluster's faces, the faces' direction (total least squares, see
        :func:`fusionmot.tracking.measurement.anchored_surface_fit`) also updates the
        heading, modulo pi, with the fit's variance plus this floor squared (the box model's
        error: rounded corners, mirrors). At 40 m a monocular camera's heading is good to
        5-15 deg; a car's seen side fixes its axis to a fraction of a degree. Off by default
        (the paper); on for cars in the urban demo, together with ``camera_max_distance``
        (without it a better-held track can be captured by a far, deep-covariance detection;
        ``docs/decisions.md#lidar_axis_sigma``).
    birth_axis_sigma : float
        Heading std [rad] of a birth whose camera heading is unknown, 0 to disable (on for
        cyclists by default). Where the camera's heading std at birth exceeds 0.6 rad (a
        monocular CNN hedging on an object seen broadside far away) and the LiDAR cluster is
        elongated along a box length (:func:`fusionmot.tracking.measurement.cluster_axis`), the
        track is born with the cluster's axis as heading, the one of ``axis, axis + pi`` nearer
        the camera's, with this std; below 0.6 rad the faces then anchor the box from the first
        frame (``lidar_face_anchor``). It must stay loose: the principal axis of an L-shaped
        cluster leans towards the box diagonal, and front and back are still the camera's
        guess (0.1 is too tight). Off for cars, whose heading ``lidar_axis_sigma`` fixes from
        the faces (``docs/decisions.md#birth_axis_sigma``). It never acts where the camera's
        heading std is below 0.6 rad.
    max_yaw_rate : float
        Bound on ``|omega|`` [rad/s]: after every predict and update the estimate is projected
        back into ``[-max_yaw_rate, max_yaw_rate]``. When the heading is barely observable (a
        slow object updated by position only) the yaw rate otherwise random-walks to values no
        road user reaches, dragging the heading round with it.
    yaw_rate_prior_sigma : float
        In frames where a track gets no camera heading (LiDAR-only update or coasting), also
        apply the pseudo-measurement ``omega = 0`` with this std [rad/s] (0 disables). Without a
        heading measurement a slow object's heading and yaw rate are barely observable from
        positions (``d(position)/d(psi) = T v``), so LiDAR noise is read as turning; the weak
        prior makes the yaw rate decay instead of random-walking. It biases sustained turns
        only while the camera is missing (a gain of ``P_ww / (P_ww + sigma^2)`` per frame).
    """

    sigma_accel: float = 2.0
    sigma_yaw_accel: float = 0.6
    lidar_sigma: float = 0.15
    camera_sigma_depth: tuple[float, float] = (0.1, 0.03)
    camera_sigma_lateral: tuple[float, float] = (0.05, 0.005)
    camera_sigma_psi: float = 0.1
    lidar_gate_prob: float = 0.999
    camera_gate: float = 20.0
    camera_max_distance: float = 0.0
    camera_lidar_gate: float = 4.0
    init_sigma_psi: float = math.pi / 2
    init_sigma_v: float = 6.0
    init_sigma_omega: float = 0.5
    confirm_hits: int = 2
    confirm_window: int = 3
    delete_hits: int = 2
    delete_window: int = 10
    birth_min_score: float = 0.3
    birth_min_extent: float = 0.0
    birth_exclusion_radius: float = 2.5
    heading_flip: bool = True
    heading_flip_threshold: float = math.pi / 2
    heading_flip_votes: int = 3
    heading_vote_max_std: float = UNKNOWN_HEADING_STD
    default_dims: tuple[float, float, float] = class_info("car").track_dims
    lidar_surface_offset: float = 1.0
    lidar_surface_sigma: float = 0.15
    lidar_face_anchor: bool = True
    lidar_axis_sigma: float = 0.0
    birth_axis_sigma: float = 0.0
    max_yaw_rate: float = 1.0
    yaw_rate_prior_sigma: float = 1.0

    def __post_init__(self) -> None:
        w = "ClassParams"
        for name in (
            "sigma_accel",
            "sigma_yaw_accel",
            "lidar_sigma",
            "camera_sigma_psi",
            "camera_gate",
            "camera_lidar_gate",
            "init_sigma_psi",
            "init_sigma_v",
            "init_sigma_omega",
            "max_yaw_rate",
        ):
            value = _bounded(f"{w}.{name}", positive_float(f"{w}.{name}", getattr(self, name)))
            object.__setattr__(self, name, value)
        std = self.heading_vote_max_std
        if isinstance(std, (bool, np.bool_)) or not isinstance(
            std, (int, float, np.integer, np.floating)
        ):
            raise ValueError(
                f"{w}.heading_vote_max_std must be a real number [rad], got {std!r}"
            )
        if not std > 0:
            raise ValueError(
                f"{w}.heading_vote_max_std must be > 0 [rad] (inf allowed), got {std!r}"
            )
        object.__setattr__(self, "heading_vote_max_std", float(std))
        for name in ("camera_sigma_depth", "camera_sigma_lateral"):
            object.__setattr__(self, name, _linear_sigma(f"{w}.{name}", getattr(self, name)))
        p = finite_float(f"{w}.lidar_gate_prob", self.lidar_gate_prob)
        if not 0.0 < p < 1.0:
            raise ValueError(f"{w}.lidar_gate_prob must be in (0, 1), got {p!r}")
        object.__setattr__(self, "lidar_gate_prob", p)
        object.__setattr__(
            self, "birth_min_score", prob_float(f"{w}.birth_min_score", self.birth_min_score)
        )
        object.__setattr__(
            self,
            "birth_exclusion_radius",
            nonneg_float(f"{w}.birth_exclusion_radius", self.birth_exclusion_radius),
        )
        for name in ("confirm_hits", "confirm_window", "delete_hits", "delete_window"):
            object.__setattr__(self, name, _int_at_least(f"{w}.{name}", getattr(self, name), 1))
        votes = _int_at_least(f"{w}.heading_flip_votes", self.heading_flip_votes, 0)
        object.__setattr__(self, "heading_flip_votes", votes)
        if self.confirm_hits > self.confirm_window:
            raise ValueError(
                f"{w}.confirm_hits (M_c={self.confirm_hits}) must be <= confirm_window "
                f"(N_c={self.confirm_window})"
            )
        if self.delete_hits > self.delete_window:
            raise ValueError(
                f"{w}.delete_hits (M_e={self.delete_hits}) must be <= delete_window "
                f"(N_e={self.delete_window})"
            )
        for name in ("heading_flip", "lidar_face_anchor"):
            bool_flag(f"{w}.{name}", getattr(self, name))
        thr = finite_float(f"{w}.heading_flip_threshold", self.heading_flip_threshold)
        if not 0.0 < thr <= math.pi:
            raise ValueError(f"{w}.heading_flip_threshold must be in (0, pi], got {thr!r}")
        object.__setattr__(self, "heading_flip_threshold", thr)
        dims = self.default_dims
        if not isinstance(dims, (tuple, list)) or len(dims) != 3:
            raise ValueError(f"{w}.default_dims must be (l, w, h) [m], got {dims!r}")
        object.__setattr__(
            self,
            "default_dims",
            tuple(_bounded(f"{w}.default_dims[{i}]", positive_float(f"{w}.default_dims[{i}]", d))
                  for i, d in enumerate(dims)),
        )
        object.__setattr__(
            self,
            "lidar_surface_offset",
            prob_float(f"{w}.lidar_surface_offset", self.lidar_surface_offset),
        )
        for name in (
            "lidar_surface_sigma", "yaw_rate_prior_sigma", "lidar_axis_sigma", "birth_axis_sigma",
            "birth_min_extent", "camera_max_distance",
        ):
            value = _bounded(f"{w}.{name}", nonneg_float(f"{w}.{name}", getattr(self, name)))
            object.__setattr__(self, name, value)


#: Built-in per-class defaults (also spelled out in configs/default.yaml).
DEFAULT_PER_CLASS: dict[str, ClassParams] = {
    "car": ClassParams(),
    "pedestrian": ClassParams(
        sigma_accel=1.0,
        sigma_yaw_accel=2.0,
        lidar_sigma=0.08,
        camera_sigma_depth=(0.1, 0.04),
        camera_sigma_lateral=(0.05, 0.006),
        camera_sigma_psi=0.3,
        camera_lidar_gate=2.0,
        init_sigma_v=1.5,
        init_sigma_omega=1.0,
        delete_window=8,
        birth_exclusion_radius=0.4,
        default_dims=class_info("pedestrian").track_dims,
        lidar_surface_offset=0.64,
        lidar_face_anchor=False,
        max_yaw_rate=2.0,
    ),
    "cyclist": ClassParams(
        sigma_accel=1.5,
        sigma_yaw_accel=1.0,
        lidar_sigma=0.1,
        camera_sigma_depth=(0.1, 0.035),
        camera_sigma_lateral=(0.05, 0.006),
        camera_sigma_psi=0.2,
        camera_lidar_gate=3.0,
        init_sigma_v=4.0,
        init_sigma_omega=0.8,
        birth_exclusion_radius=1.2,
        default_dims=class_info("cyclist").track_dims,
        birth_axis_sigma=0.5,
        max_yaw_rate=1.5,
    ),
}


def _default_per_class() -> dict[str, ClassParams]:
    return dict(DEFAULT_PER_CLASS)


@dataclass(frozen=True)
class TrackerConfig:
    """Configuration of :class:`fusionmot.Tracker`.

    Attributes
    ----------
    mode : {"fused", "camera", "lidar"}
        ``fused``: the paper's three-stage association, births from camera-LiDAR pairs only.
        ``camera`` / ``lidar``: single-modality runs (Table III of the paper); only that
        sensor's measurements are used (the other list is ignored) and births come from it
        alone.
    classes : tuple of str
        Lower-case class names accepted in camera detections.
    default_class : str
        Class given to tracks born in ``lidar`` mode (no camera class available).
    per_class : dict of str to ClassParams
        Settings of every class in ``classes`` (exactly those keys).
    ego_sigma_v, ego_sigma_vy, ego_sigma_omega : float
        Std of the errors of the measured ego speeds [m/s, m/s, rad/s], propagated into Q
        through the input Jacobian (0 disables).
    attribute_smoothing : float
        Weight of a new detection in the exponential smoothing of ``dims``, ``z`` and
        ``score``, in (0, 1] (1 = keep the latest).
    reverse_speed_threshold : float
        When a track's estimated speed drops below ``-reverse_speed_threshold`` [m/s], the
        equivalent state ``(psi + pi, -v)`` is used instead, so ``psi`` is the direction of
        travel (a heading born flipped heals itself).
    class_aware_association : bool
        When True, a camera detection may only update a track of its own class (the paper's
        association is class-agnostic: False).
    class_mismatch_cost : float
        Soft version of the above (>= 0, used when ``class_aware_association`` is False):
        added to the camera-track cost of a detection whose class differs from the track's,
        so that a detection of the track's own class wins a contest within the gate. It is
        ``-2 ln`` of the odds of a detector's class confusion: 6 says one detection in 20 of
        an object comes with another class (``docs/decisions.md#class_mismatch_cost``). The
        gate itself still applies to the Mahalanobis distance alone (a mismatched pair stays
        admissible), and the camera-LiDAR stage is unchanged. 0 (the default) is the paper's
        class-agnostic association.
    lidar_origin : (float, float)
        Where the LiDAR sits in the ego frame ``(x, y)`` [m]; sets the viewing direction of the
        visible-surface correction (measurements themselves are in the ego frame already).
    lidar_mode_surface_correction : bool
        In ``lidar`` mode no camera gives a class or box, so the visible-surface correction is
        off by default. True applies it with ``default_class``'s ``default_dims`` to every
        track -- right for scenes holding only that class (e.g. the paper's single-vehicle
        Table III), wrong by up to ``l/2`` for smaller objects.
    pair_warning_frames : int
        In fused mode, warn (once) when this many frames with both sensors' measurements gave
        no camera-LiDAR pair that passes the gate, or when this many frames came with only
        one sensor's measurements each: no track can be born then. 0 disables.
    """

    mode: str = "fused"
    classes: tuple[str, ...] = CLASS_NAMES
    default_class: str = "car"
    per_class: dict[str, ClassParams] = field(default_factory=_default_per_class)
    ego_sigma_v: float = 0.05
    ego_sigma_vy: float = 0.05
    ego_sigma_omega: float = 0.005
    attribute_smoothing: float = 0.3
    reverse_speed_threshold: float = 0.5
    class_aware_association: bool = False
    class_mismatch_cost: float = 0.0
    lidar_origin: tuple[float, float] = (0.0, 0.0)
    lidar_mode_surface_correction: bool = False
    pair_warning_frames: int = 20

    def __post_init__(self) -> None:
        w = "TrackerConfig"
        if self.mode not in MODES:
            raise ValueError(f"{w}.mode must be one of {MODES}, got {self.mode!r}")
        if not isinstance(self.classes, (tuple, list)) or not self.classes:
            raise ValueError(f"{w}.classes must be a non-empty sequence, got {self.classes!r}")
        for c in self.classes:
            if not isinstance(c, str) or not c or c != c.lower():
                raise ValueError(f"{w}.classes entries must be lower-case names, got {c!r}")
        if len(set(self.classes)) != len(self.classes):
            raise ValueError(f"{w}.classes has duplicates: {self.classes!r}")
        object.__setattr__(self, "classes", tuple(self.classes))
        if self.default_class not in self.classes:
            raise ValueError(
                f"{w}.default_class must be one of {self.classes}, got {self.default_class!r}"
            )
        if not isinstance(self.per_class, dict):
            raise ValueError(f"{w}.per_class must be a mapping, got {self.per_class!r}")
        not_names = [k for k in self.per_class if not isinstance(k, str)]
        if not_names:
            raise ValueError(f"{w}.per_class keys must be class names, got {not_names[0]!r}")
        missing = [c for c in self.classes if c not in self.per_class]
        extra = sorted(set(self.per_class) - set(self.classes))
        if missing or extra:
            raise ValueError(
                f"{w}.per_class must have exactly the classes {self.classes}; "
                f"missing {missing}, unknown {extra}"
            )
        for name, params in self.per_class.items():
            if not isinstance(params, ClassParams):
                raise ValueError(f"{w}.per_class[{name!r}] must be ClassParams, got {params!r}")
        for name in ("ego_sigma_v", "ego_sigma_vy", "ego_sigma_omega", "reverse_speed_threshold",
                     "class_mismatch_cost"):
            value = _bounded(f"{w}.{name}", nonneg_float(f"{w}.{name}", getattr(self, name)))
            object.__setattr__(self, name, value)
        a = finite_float(f"{w}.attribute_smoothing", self.attribute_smoothing)
        if not 0.0 < a <= 1.0:
            raise ValueError(f"{w}.attribute_smoothing must be in (0, 1], got {a!r}")
        object.__setattr__(self, "attribute_smoothing", a)
        origin = self.lidar_origin
        if not isinstance(origin, (tuple, list)) or len(origin) != 2:
            raise ValueError(f"{w}.lidar_origin must be (x, y) [m], got {origin!r}")
        object.__setattr__(
            self,
            "lidar_origin",
            tuple(finite_float(f"{w}.lidar_origin[{i}]", v) for i, v in enumerate(origin)),
        )
        bool_flag(f"{w}.lidar_mode_surface_correction", self.lidar_mode_surface_correction)
        object.__setattr__(self, "pair_warning_frames", _int_at_least(
            f"{w}.pair_warning_frames", self.pair_warning_frames, 0))
        bool_flag(f"{w}.class_aware_association", self.class_aware_association)

    def params(self, cls: str) -> ClassParams:
        """The :class:`ClassParams` of class ``cls`` (ValueError if unknown)."""
        try:
            return self.per_class[cls]
        except KeyError:
            raise ValueError(
                f"unknown class {cls!r}; configured classes are {self.classes}"
            ) from None

    def replace(self, **changes: Any) -> TrackerConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, data: Any) -> TrackerConfig:
        """Build a config from plain data (as read from YAML).

        If ``data`` has a top-level ``tracker`` key, only that section is read (other sections
        such as ``lidar`` or ``camera`` belong to other configs); otherwise the whole mapping
        is the tracker config. Each ``per_class`` entry may be partial: its keys override the
        built-in defaults of that class (:data:`DEFAULT_PER_CLASS`, or :class:`ClassParams`'
        defaults for a new class). A class listed in ``classes`` but absent from ``per_class``
        gets those defaults too. Unknown keys are a ValueError.
        """
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ValueError(f"tracker config must be a mapping, got {data!r}")
        if "tracker" in data:
            data = {} if data["tracker"] is None else data["tracker"]  # "tracker:" left empty
            if not isinstance(data, dict):
                raise ValueError(f"tracker config section must be a mapping, got {data!r}")
        data = dict(data)
        classes = data.get("classes", TrackerConfig.classes)
        given = {} if data.get("per_class") is None else data["per_class"]
        if not isinstance(given, dict):
            raise ValueError(f"TrackerConfig.per_class must be a mapping, got {given!r}")
        merged: dict[str, Any] = {}
        names = list(classes) if isinstance(classes, (list, tuple)) else []
        for name in names + [n for n in given if n not in names]:
            base = to_dict(DEFAULT_PER_CLASS.get(name, ClassParams()))
            override = {} if given.get(name) is None else given[name]
            if not isinstance(override, dict):
                raise ValueError(
                    f"TrackerConfig.per_class.{name} must be a mapping, got {override!r}"
                )
            base.update(override)
            merged[name] = base
        data["per_class"] = merged
        return from_dict(cls, data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrackerConfig:
        """Load a config from a YAML file (see :meth:`from_mapping` for the layout)."""
        return cls.from_mapping(load_yaml(path))

    def to_mapping(self) -> dict[str, Any]:
        """Plain-data form (round-trips through :meth:`from_mapping`)."""
        return to_dict(self)
