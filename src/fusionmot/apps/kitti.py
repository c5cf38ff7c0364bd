"""``fusionmot kitti``: track KITTI published detections and evaluate them with TrackEval.

Pipeline per sequence (tracking-by-detection, as AB3DMOT / PC3T / EagerMOT do on KITTI)::

    calib/SSSS.txt ─► KittiCalib (camera-rect <-> velodyne <-> ego = IMU frame)
    oxts/SSSS.txt  ─► EgoMotion(v=vf, vy=vl, omega=wu) per frame            (no global pose)
    detections     ─► score filter ─► Box3D in ego ─► CameraMeasurement(x, y, psi, cls, score,
                                                      dims, z, box2d)
                   ─► Tracker.step(t, ego, lidar=[], camera=[...])        (timed: tracker FPS)
                   ─► confirmed tracks ─► KITTI box + 2D box ─► DIR/data/SSSS.txt
    label_02       ─► TrackEval Kitti2DBox (HOTA, DetA, AssA, LocA, MOTA, IDSW) ─► metrics.json

Why the 3D detections go in as *camera* measurements: a PointRCNN / PV-RCNN detection is exactly
what the paper's camera branch produces, ``(x, y, psi, class)`` plus dims, z and score. Feeding
the same box also as a LiDAR centroid would count one observation twice; the tracker's
``camera`` mode uses it once, with the full ``(x, y, psi)`` update and camera-born tracks.

PointRCNN scores are logits (about -1 ... 16) and are mapped to [0, 1] with a sigmoid; PV-RCNN
scores already are probabilities. The per-class ``min_score`` filters of ``configs/kitti.yaml``
are in the detector's *raw* units. ``suppressed_by`` drops a detection that a more confident one
of another class of the same detector covers in the image (PointRCNN reports most cyclists also
as pedestrians; KITTI labels them once).

The official KITTI evaluation is in the image plane, so each output row needs a 2D box. A
track that was updated this frame has two estimates of it: the 2D box of its associated
detection (``box2d: detection``) and its filtered 3D box (EKF state, smoothed dims and height)
projected through ``P2`` and clipped to the image (``box2d: projection``). ``box2d: blend``
writes ``w * detection + (1 - w) * projection`` (the two errors are only partly correlated;
``docs/decisions.md#box2d``). A coasting track always reports its projection. KITTI's 2D
*pedestrian* labels are much narrower than the published boxes, so written boxes are narrowed
per detector and class by ``box2d_width_scale`` (``docs/decisions.md#box2d_width_scale``).

All classes are tracked by one :class:`fusionmot.Tracker` with ``class_aware_association``
(:func:`kitti_tracker_config`), so a detection can only update a track of its own class, as in
AB3DMOT's one tracker per class.

``--workers N`` tracks N sequences at once in spawned processes (one numeric-library thread
each); each sequence has its own tracker either way, so the files are the same, and the FPS it
prints counts the time inside the trackers, summed over the workers.

Optional RRC 2D fusion (``--use-2d``; beyond the paper, in the spirit of EagerMOT): after the
tracker step, the confirmed tracks of each class are matched to that class's RRC 2D boxes by
image IoU with the track's 2D box (Hungarian, IoU >= ``rrc2d.min_iou``). A matched track that no
3D detection updated this frame is written with the RRC box (the camera still sees the object the
LiDAR detector missed) and, with ``rrc2d.keep_alive``, reported to the tracker with
``Tracker.mark_seen`` so that the frame counts as a hit for deletion. Matched tracks of the
``rrc2d.refine_classes`` are written with the RRC box even when a 3D detection updated them. The
2D box has no depth, so it never corrects the filter state. The RRC boxes of the
``rrc2d.image_classes`` that no written track explains are tracked in the image
(:class:`ImageTracks`) and written as image-only rows (KITTI's unknown 3D fields), under one
numbering of output ids shared with the 3D tracks, so that an identity passes between the two.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..classes import CLASSES, KITTI_TRACKING_CLASSES
from ..config import from_dict, load_yaml, packaged_config, to_dict
from ..datasets.kitti import (
    DETECTORS,
    KITTI_DT,
    Detection2D,
    KittiCalib,
    KittiDetection,
    KittiResult,
    ego_box_to_kitti,
    group_by_frame,
    image_size,
    read_calib,
    read_detections,
    read_oxts,
    read_rrc2d,
    read_seqmap,
    sigmoid,
    write_tracking_results,
)
from ..geometry import Box3D, CameraCalib
from ..types import CameraMeasurement, EgoMotion, Track

if TYPE_CHECKING:
    from ..tracking import TrackerConfig

__all__ = [
    "DetectorSettings",
    "Rrc2dSettings",
    "KittiRunConfig",
    "SequenceInput",
    "SequenceOutput",
    "config_from_mapping",
    "kitti_tracker_config",
    "load_config",
    "load_sequence",
    "run_kitti",
    "track_sequence",
    "sequence_frames",
    "FrameOutput",
    "write_kitti_viewers",
    "tracks_to_rows",
    "frame_rows",
    "ImageTracks",
    "track_split",
    "resolve_split",
    "kitti_data_dir",
    "KITTI_DATA_ENV",
    "add_arguments",
    "run",
]

log = logging.getLogger(__name__)

#: The packaged ``kitti.yaml`` (the same file as the repository's ``configs/kitti.yaml``).
DEFAULT_CONFIG = packaged_config("kitti.yaml")
#: Environment variable naming the KITTI folder when ``--data`` is not given.
KITTI_DATA_ENV = "FUSIONMOT_KITTI_DATA"
_SPLITS = ("train", "val", "all")
_BOX2D_MODES = ("detection", "projection", "blend")
_KITTI_TYPE = {c.name: c.kitti_type for c in CLASSES}


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------


def _check_class_map(where: str, mapping: dict[str, Any], classes: tuple[str, ...]) -> None:
    missing = [c for c in classes if c not in mapping]
    if missing:
        raise ValueError(f"{where} has no value for class(es) {missing}; it has {sorted(mapping)}")
    for k, v in mapping.items():
        if k not in _KITTI_TYPE:
            raise ValueError(f"{where}: unknown class {k!r}; expected one of {sorted(_KITTI_TYPE)}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ValueError(f"{where}.{k} must be a finite number, got {v!r}")


def _check_class_range(
    where: str, mapping: dict[str, Any], low: float, high: float, low_open: bool = False
) -> None:
    """Every key a known class, every value a number in ``[low, high]`` (``(low, high]``)."""
    for c, v in mapping.items():
        if c not in _KITTI_TYPE or isinstance(v, bool) or not isinstance(v, (int, float)) \
                or not (low < v if low_open else low <= v) or not v <= high:
            interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
            raise ValueError(f"{where}.{c} must be in {interval}, got {v!r}")


@dataclass(frozen=True)
class DetectorSettings:
    """Per-detector input filter.

    Attributes
    ----------
    min_score : dict
        Class -> minimum raw detector score kept (logit for PointRCNN, probability for PV-RCNN).
    box2d_width_scale : dict
        Class -> factor applied about the centre to the width of the 2D boxes written for this
        detector's tracks (missing classes: 1). KITTI's 2D pedestrian labels are much narrower
        than the published boxes: the factor is the median labelled / detected width of
        matched boxes on the train split (``docs/decisions.md#box2d_width_scale``).
    birth_min_score : dict
        Class -> the tracker's ``birth_min_score`` for this detector (scores mapped to [0, 1]:
        sigmoid of the PointRCNN logit, PV-RCNN as is); missing classes keep the tracker's.
    output_min_score : dict
        Class -> minimum smoothed track score (same [0, 1] units) for a track to be written;
        missing classes: 0. The track keeps running below it, it is only not reported.
    suppressed_by : dict
        Class -> classes of this detector whose detections suppress it: a detection of the key
        class is dropped when a detection of a listed class in the same frame overlaps its 2D
        box with IoU >= ``suppress_iou`` and has a higher score (raw units of this detector,
        one network's scores). A detector labels an ambiguous object twice (PointRCNN reports
        most cyclists also as pedestrians, with a lower logit), KITTI labels it once. The
        listed classes need not be tracked; their files are read for this only.
    suppress_iou : float
        The image IoU in (0, 1] above which two detections of different classes are the same
        object, for ``suppressed_by``.
    """

    min_score: dict[str, float] = field(default_factory=dict)
    box2d_width_scale: dict[str, float] = field(default_factory=dict)
    birth_min_score: dict[str, float] = field(default_factory=dict)
    output_min_score: dict[str, float] = field(default_factory=dict)
    suppressed_by: dict[str, tuple[str, ...]] = field(default_factory=dict)
    suppress_iou: float = 0.5

    def __post_init__(self) -> None:
        _check_class_range("output_min_score", self.output_min_score, 0.0, 1.0)
        for c, others in self.suppressed_by.items():
            for name in (c, *others):
                if name not in _KITTI_TYPE:
                    raise ValueError(f"suppressed_by: unknown class {name!r}; expected one of "
                                     f"{sorted(_KITTI_TYPE)}")
            if c in others:
                raise ValueError(f"suppressed_by.{c} lists the class itself")
        if not 0.0 < self.suppress_iou <= 1.0:
            raise ValueError(f"suppress_iou must be in (0, 1], got {self.suppress_iou!r}")
        _check_class_range("birth_min_score", self.birth_min_score, 0.0, 1.0)
        _check_class_range("box2d_width_scale", self.box2d_width_scale, 0.0, 2.0, low_open=True)


@dataclass(frozen=True)
class Rrc2dSettings:
    """The optional RRC 2D stream.

    Attributes
    ----------
    min_score : dict
        Class -> minimum RRC score kept (RRC scores are in [0, 1]).
    min_iou : float
        Minimum IoU between a track's projected box and an RRC box to associate them.
    refine_classes : tuple of str
        Classes whose written 2D box is replaced by the associated RRC box even when the track
        was updated by a 3D detection (image detectors localise in the image better than a
        projected 3D box for non-box-shaped objects).
    keep_alive : bool
        Report coasting tracks confirmed by an RRC box to the tracker as seen
        (:meth:`fusionmot.Tracker.mark_seen`), so the M/N deletion rule counts the frame as a
        hit; the filter state is not updated (a 2D box has no depth).
    image_classes : tuple of str
        Classes whose RRC boxes that no 3D track explains are tracked in the image
        (:class:`ImageTracks`) and written as image-only rows: the camera sees objects the
        LiDAR detector misses (far, few points, occluded), and KITTI scores in the image.
    image_min_score : dict
        Class -> minimum RRC score for an unexplained box to start an image-only track (a box
        continuing a track needs only ``min_score``).
    image_min_iou : float
        Minimum IoU between an output track's predicted image box and a box continuing it.
    image_max_age : int
        Frames an output track may go unseen and still be continued by an image box (or
        handed to a new 3D track), >= 1.
    """

    min_score: dict[str, float] = field(
        default_factory=lambda: {"car": 0.5, "pedestrian": 0.5}
    )
    min_iou: float = 0.5
    refine_classes: tuple[str, ...] = ()
    keep_alive: bool = True
    image_classes: tuple[str, ...] = ()
    image_min_score: dict[str, float] = field(default_factory=dict)
    image_min_iou: float = 0.3
    image_max_age: int = 3

    def __post_init__(self) -> None:
        if not 0.0 < self.min_iou <= 1.0:
            raise ValueError(f"rrc2d.min_iou must be in (0, 1], got {self.min_iou!r}")
        if not 0.0 < self.image_min_iou <= 1.0:
            raise ValueError(
                f"rrc2d.image_min_iou must be in (0, 1], got {self.image_min_iou!r}"
            )
        if isinstance(self.image_max_age, bool) or not isinstance(self.image_max_age, int) \
                or self.image_max_age < 1:
            raise ValueError(
                f"rrc2d.image_max_age must be an int >= 1, got {self.image_max_age!r}"
            )
        for c in self.image_classes:
            if c not in _KITTI_TYPE:
                raise ValueError(f"rrc2d.image_classes: unknown class {c!r}")
        _check_class_range("rrc2d.image_min_score", self.image_min_score, 0.0, 1.0)
        for c in self.refine_classes:
            if c not in _KITTI_TYPE:
                raise ValueError(f"rrc2d.refine_classes: unknown class {c!r}")


@dataclass(frozen=True)
class KittiRunConfig:
    """The ``kitti:`` section of ``configs/kitti.yaml`` (the ``tracker:`` section is the
    :class:`fusionmot.TrackerConfig`).

    Attributes
    ----------
    classes : tuple of str
        Detection classes fed to the tracker (and written out).
    detectors : dict
        Detector name -> :class:`DetectorSettings`.
    box2d : str
        ``"detection"``, ``"projection"`` or ``"blend"`` (see the module docstring).
    blend_weight : float
        Weight of the detection's box in ``"blend"`` mode, in [0, 1].
    output_max_age : int
        Also write confirmed tracks that were not updated for up to this many frames (their
        predicted box, projected); 0 writes only tracks updated this frame.
    default_dims : dict
        Class -> ``(l, w, h)`` [m] used when a track carries no dims.
    rrc2d : Rrc2dSettings
        Settings of the ``--use-2d`` stream.
    """

    classes: tuple[str, ...] = KITTI_TRACKING_CLASSES
    detectors: dict[str, DetectorSettings] = field(default_factory=dict)
    box2d: str = "blend"
    blend_weight: float = 0.5
    output_max_age: int = 0
    default_dims: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: {"car": (3.9, 1.6, 1.5), "pedestrian": (0.8, 0.6, 1.75),
                                 "cyclist": (1.8, 0.6, 1.7)}
    )
    rrc2d: Rrc2dSettings = field(default_factory=Rrc2dSettings)

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError("kitti.classes must not be empty")
        for c in self.classes:
            if c not in _KITTI_TYPE:
                raise ValueError(
                    f"kitti.classes: unknown class {c!r}; expected {sorted(_KITTI_TYPE)}"
                )
        for name, settings in self.detectors.items():
            if name not in DETECTORS:
                raise ValueError(f"kitti.detectors: unknown detector {name!r}; "
                                 f"expected {sorted(DETECTORS)}")
            _check_class_map(f"kitti.detectors.{name}.min_score", settings.min_score, self.classes)
        if self.box2d not in _BOX2D_MODES:
            raise ValueError(f"kitti.box2d must be one of {_BOX2D_MODES}, got {self.box2d!r}")
        if not 0.0 <= self.blend_weight <= 1.0:
            raise ValueError(f"kitti.blend_weight must be in [0, 1], got {self.blend_weight!r}")
        if isinstance(self.output_max_age, bool) or not isinstance(self.output_max_age, int) \
                or self.output_max_age < 0:
            raise ValueError(
                f"kitti.output_max_age must be an int >= 0, got {self.output_max_age!r}"
            )
        for c in self.classes:
            dims = self.default_dims.get(c)
            if dims is None or len(dims) != 3 or min(dims) <= 0:
                raise ValueError(
                    f"kitti.default_dims.{c} must be three positive (l, w, h), got {dims!r}"
                )


def load_config(path: str | Path | None = None) -> tuple[TrackerConfig, KittiRunConfig]:
    """Load ``(TrackerConfig, KittiRunConfig)`` from a YAML file with ``tracker:`` and ``kitti:``
    (the packaged ``kitti.yaml`` when ``path`` is None).

    Raises
    ------
    ValueError
        On unknown top-level sections or keys, or invalid values.
    """
    path = Path(path) if path is not None else DEFAULT_CONFIG
    return config_from_mapping(load_yaml(path), f"config file {str(path)!r}")


def config_from_mapping(data: Any, where: str = "config") -> tuple[TrackerConfig, KittiRunConfig]:
    """:func:`load_config` for plain data already read (``{"tracker": ..., "kitti": ...}``);
    ``where`` names the source in error messages."""
    from ..tracking import TrackerConfig

    data = data or {}
    if not isinstance(data, dict):
        raise ValueError(f"{where} must hold a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - {"tracker", "kitti"})
    if unknown:
        raise ValueError(f"{where}: unknown section(s) {unknown}; expected 'tracker' and 'kitti'")
    tracker_cfg = TrackerConfig.from_mapping(data.get("tracker") or {})
    run_cfg = from_dict(KittiRunConfig, data.get("kitti") or {}, "kitti")
    return tracker_cfg, run_cfg


# --------------------------------------------------------------------------------------------
# Inputs and outputs of one sequence
# --------------------------------------------------------------------------------------------


@dataclass
class SequenceInput:
    """Everything the tracker needs for one sequence, read and converted up front (so that the
    timed loop contains only the tracker)."""

    name: str
    n_frames: int
    calib: KittiCalib
    camera: CameraCalib
    ego: list[EgoMotion]
    measurements: list[list[CameraMeasurement]]
    detections2d: list[list[Detection2D]] | None = None
    width_scale: dict[str, float] = field(default_factory=dict)
    birth_min_score: dict[str, float] = field(default_factory=dict)
    output_min_score: dict[str, float] = field(default_factory=dict)


@dataclass
class SequenceOutput:
    """Rows written for one sequence and the time spent inside ``Tracker.step`` [s]."""

    name: str
    rows: list[KittiResult]
    step_seconds: float
    n_frames: int


def _detection_to_measurement(
    det: KittiDetection, calib: KittiCalib, logit: bool
) -> CameraMeasurement:
    box = det.to_ego(calib)
    score = sigmoid(det.score) if logit else min(max(det.score, 0.0), 1.0)
    return CameraMeasurement(
        x=box.x, y=box.y, psi=box.psi, cls=det.cls, score=score,
        dims=(box.l, box.w, box.h), z=box.z, box2d=det.bbox,
    )


def _suppressed(det: KittiDetection, rivals: list[KittiDetection], min_iou: float) -> bool:
    """Whether a more confident detection of another class covers ``det`` (image IoU >=
    ``min_iou``): the same object, labelled twice by the detector."""
    stronger = [r.bbox for r in rivals if r.score > det.score]
    if not stronger:
        return False
    iou = _iou_matrix(np.asarray([det.bbox], float), np.asarray(stronger, float))
    return bool(iou.max() >= min_iou)


def load_sequence(
    data: str | Path,
    seq: str,
    n_frames: int,
    detector: str,
    run_cfg: KittiRunConfig,
    use_2d: bool = False,
) -> SequenceInput:
    """Read calib, oxts and detections of one sequence and convert them to tracker inputs.

    Parameters
    ----------
    data : path
        The ``kitti`` folder (with ``tracking/training`` and ``detections``).
    seq : str
        Sequence name, e.g. ``"0000"``.
    n_frames : int
        Frame count (from the seqmap); the oxts file must have exactly this many lines.
    detector : str
        ``"pointrcnn"`` or ``"pvrcnn"``.
    run_cfg : KittiRunConfig
    use_2d : bool
        Also read the RRC 2D detections.

    Raises
    ------
    ValueError
        On missing/malformed files, an oxts length that differs from ``n_frames`` or a detection
        outside the sequence.
    """
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {sorted(DETECTORS)}, got {detector!r}")
    if detector not in run_cfg.detectors:
        raise ValueError(f"config has no kitti.detectors.{detector} section")
    data = Path(data)
    root = data / "tracking" / "training"
    calib = read_calib(root / "calib" / f"{seq}.txt")
    ego = read_oxts(root / "oxts" / f"{seq}.txt")
    if len(ego) != n_frames:
        raise ValueError(
            f"{root / 'oxts' / f'{seq}.txt'}: {len(ego)} frames, but the seqmap says {n_frames}"
        )
    settings = run_cfg.detectors[detector]
    logit = DETECTORS[detector]
    by_class: dict[str, list[list[KittiDetection]]] = {}
    for cls in dict.fromkeys((*run_cfg.classes, *(c for v in settings.suppressed_by.values()
                                                    for c in v))):
        path = data / "detections" / detector / cls.capitalize() / f"{seq}.txt"
        by_class[cls] = group_by_frame(read_detections(path), n_frames, path)
    measurements: list[list[CameraMeasurement]] = [[] for _ in range(n_frames)]
    for cls in run_cfg.classes:
        others = settings.suppressed_by.get(cls, ())
        for frame, frame_dets in enumerate(by_class[cls]):
            rivals = [d for c in others for d in by_class[c][frame]]
            kept = [d for d in frame_dets if d.score >= settings.min_score[cls]
                    and not _suppressed(d, rivals, settings.suppress_iou)]
            measurements[frame] += [_detection_to_measurement(d, calib, logit) for d in kept]
    det2d: list[list[Detection2D]] | None = None
    if use_2d:
        det2d = [[] for _ in range(n_frames)]
        for cls in run_cfg.classes:
            path = data / "detections" / "rrc2d" / cls.capitalize() / f"{seq}.txt"
            if cls not in run_cfg.rrc2d.min_score:
                continue
            if not path.is_file():
                raise ValueError(f"RRC 2D detection file {str(path)!r} does not exist")
            thr = run_cfg.rrc2d.min_score[cls]
            boxes = [d for d in read_rrc2d(path, cls) if d.score >= thr]
            for frame, frame_boxes in enumerate(group_by_frame(boxes, n_frames, path)):
                det2d[frame] += frame_boxes
    camera = calib.camera_calib(*image_size(seq))
    return SequenceInput(seq, n_frames, calib, camera, ego, measurements, det2d,
                         dict(run_cfg.detectors[detector].box2d_width_scale),
                         dict(run_cfg.detectors[detector].birth_min_score),
                         dict(run_cfg.detectors[detector].output_min_score))


# --------------------------------------------------------------------------------------------
# Tracks -> KITTI rows
# --------------------------------------------------------------------------------------------


def _misses(track: Track) -> int:
    """Frames since the track was last updated (trailing misses of its history)."""
    n = 0
    for hit in reversed(track.history):
        if hit:
            break
        n += 1
    return n


def track_box(track: Track, run_cfg: KittiRunConfig) -> Box3D:
    """The track's ego-frame box: state (x, y, psi), smoothed dims and centre height."""
    l, w, h = track.dims if track.dims is not None else run_cfg.default_dims[track.cls]
    z = track.z if track.z is not None else h / 2.0
    x, y, psi = (float(v) for v in track.state[:3])
    return Box3D(x=x, y=y, z=float(z), l=float(l), w=float(w), h=float(h), psi=psi)


def _iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of (N, 4) and (M, 4) ``x1 y1 x2 y2`` boxes, shape (N, M)."""
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def match_2d(
    track_boxes: np.ndarray, det_boxes: np.ndarray, min_iou: float
) -> list[tuple[int, int]]:
    """Hungarian matching of image boxes maximising IoU, keeping pairs with IoU >= ``min_iou``."""
    from scipy.optimize import linear_sum_assignment

    if len(track_boxes) == 0 or len(det_boxes) == 0:
        return []
    iou = _iou_matrix(np.asarray(track_boxes, float), np.asarray(det_boxes, float))
    rows, cols = linear_sum_assignment(-iou)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if iou[r, c] >= min_iou]


def tracks_to_rows(
    frame: int,
    tracks: list[Track],
    seq: SequenceInput,
    run_cfg: KittiRunConfig,
    seen: list[Track] | None = None,
) -> list[KittiResult]:
    """Turn the tracker's confirmed tracks of one frame into KITTI result rows.

    Rows are written for tracks updated this frame and for coasting tracks up to
    ``output_max_age`` frames. With RRC 2D detections loaded, every candidate track of a class
    is matched to that class's RRC boxes by image IoU (Hungarian); a matched coasting track is
    written with the RRC box (the image still sees it), and a matched track of a class in
    ``rrc2d.refine_classes`` has its 2D box replaced by the RRC box. Tracks whose box does not
    project into the image are not written (KITTI evaluates in the image only).

    Coasting tracks confirmed by an RRC box are appended to ``seen`` when it is given (the caller
    reports them to the tracker with :meth:`fusionmot.Tracker.mark_seen`).
    """
    return frame_rows(frame, tracks, seq, run_cfg, seen)[0]


def frame_rows(
    frame: int,
    tracks: list[Track],
    seq: SequenceInput,
    run_cfg: KittiRunConfig,
    seen: list[Track] | None = None,
) -> tuple[list[KittiResult], list[Detection2D]]:
    """:func:`tracks_to_rows`, and the frame's RRC boxes that no candidate track matched (in
    ``seq.detections2d`` order; empty without the RRC stream)."""
    rows: list[KittiResult] = []
    free: list[Detection2D] = []
    cands: list[tuple[Track, Box3D, np.ndarray, bool]] = []  # (track, box, box2d, write)
    for track in tracks:
        if not track.is_confirmed or track.cls not in run_cfg.classes:
            continue
        if track.score < seq.output_min_score.get(track.cls, 0.0):
            continue
        box = track_box(track, run_cfg)
        updated = track.last_update != "none"
        projected = seq.camera.box_to_image(box) if run_cfg.box2d != "detection" else None
        if updated and run_cfg.box2d != "projection" and track.box2d is not None:
            box2d = np.asarray(track.box2d, dtype=float)
            if projected is not None:  # "blend"
                w = run_cfg.blend_weight
                box2d = w * box2d + (1.0 - w) * projected
        else:
            box2d = projected if projected is not None else seq.camera.box_to_image(box)
            if box2d is None:
                continue
        box2d = _scale_width(box2d, seq.width_scale.get(track.cls, 1.0))
        write = updated or _misses(track) <= run_cfg.output_max_age
        cands.append((track, box, box2d, write))
    if seq.detections2d is not None:
        for cls in run_cfg.classes:
            idx = [k for k, c in enumerate(cands) if c[0].cls == cls]
            dets = [d for d in seq.detections2d[frame] if d.cls == cls]
            pairs = match_2d(np.array([cands[k][2] for k in idx]).reshape(-1, 4),
                             np.array([d.bbox for d in dets]).reshape(-1, 4),
                             run_cfg.rrc2d.min_iou)
            refine = cls in run_cfg.rrc2d.refine_classes
            for i, j in pairs:
                track, box, box2d, write = cands[idx[i]]
                if not write or refine:
                    box2d = np.asarray(dets[j].bbox, dtype=float)
                if track.last_update == "none" and seen is not None:
                    seen.append(track)
                cands[idx[i]] = (track, box, box2d, True)
            matched = {j for _, j in pairs}
            free += [d for j, d in enumerate(dets) if j not in matched]
    for track, box, box2d, write in cands:
        if write:
            rows.append(_row(frame, track, box, box2d, seq.calib))
    return rows, free


#: 3D fields of an image-only row (KITTI's "unknown": dims -1 m, location -1000 m, rotation -10).
_NO_3D = {"h": -1.0, "w": -1.0, "l": -1.0, "x": -1000.0, "y": -1000.0, "z": -1000.0,
          "rotation_y": -10.0}


def yaw_warp(box2d: np.ndarray, dtheta: float, camera: CameraCalib) -> np.ndarray:
    """Image boxes ``(..., 4)`` ``(x1, y1, x2, y2)`` [px] moved as a turn of the ego by
    ``dtheta`` [rad, CCW, about the vertical] moves them.

    The turn is taken as a pure rotation about the camera's vertical axis: the bearing
    ``b = atan((cx - u) / fx)`` of each edge drops by ``dtheta`` and ``u = cx - fx tan(b)``
    again (bearings clipped to +-1.5 rad); ``y1, y2`` are kept (their change is second order in
    ``dtheta``), the ego's translation and ``P[0, 3]`` are ignored. Why: a turning ego sweeps
    every box sideways by tens of pixels per frame, far more than the objects' own motion.
    """
    if not np.isfinite(dtheta):
        raise ValueError(f"yaw_warp: dtheta must be finite, got {dtheta!r}")
    box = np.array(box2d, dtype=float)
    if box.shape[-1:] != (4,):
        raise ValueError(f"yaw_warp: box2d must have shape (..., 4), got {box.shape}")
    if dtheta == 0.0:
        return box
    fx, cx = camera.P[0, 0], camera.P[0, 2]
    for k in (0, 2):
        bearing = np.arctan((cx - box[..., k]) / fx)
        box[..., k] = cx - fx * np.tan(np.clip(bearing - dtheta, -1.5, 1.5))
    return box


@dataclass
class _OutputTrack:
    """One written identity of :class:`ImageTracks`: its last row, the frame and ego heading
    [rad] it was written at, and its own image motion [px / frame] with the ego's turn
    removed."""

    row: KittiResult
    frame: int
    heading: float
    velocity: np.ndarray  # (4,): (x1, y1, x2, y2) change per frame [px]

    def predict(self, frame: int, heading: float, camera: CameraCalib) -> np.ndarray:
        """The box ``(4,)`` [px] expected at ``frame`` with the ego at ``heading`` [rad]."""
        box = yaw_warp(np.asarray(self.row.bbox, float), heading - self.heading, camera)
        return box + (frame - self.frame) * self.velocity


class ImageTracks:
    """Output identities across the 3D tracks and the RRC boxes no 3D track explains.

    The 3D tracker only knows objects the LiDAR detector found; the 2D detector also sees
    far and occluded ones, and KITTI scores in the image. Per frame and class of
    ``settings.image_classes``:

    1. rows of 3D tracks already written keep their output id; a 3D track written for the
       first time takes over the id of an output track (an image-only one, or an ended 3D
       one) last written within ``image_max_age`` frames whose predicted box overlaps its box
       with IoU >= ``image_min_iou`` (Hungarian), else gets a new id;
    2. the free RRC boxes (those overlapping no row written this frame by ``min_iou``)
       continue the remaining such output tracks the same way (written with the RRC box and
       the track's last 3D fields), and a free box with score >= ``image_min_score`` that
       continues none starts an image-only track (written with KITTI's "unknown" 3D fields).

    A predicted box is the last box turned with the ego's heading change since
    (:func:`yaw_warp`) plus the box's own last motion per frame. Rows of other classes pass
    through, their tracker ids mapped to new output ids the same way (one each).

    Parameters
    ----------
    settings : Rrc2dSettings
        ``image_classes``, ``image_min_score``, ``image_min_iou``, ``image_max_age`` and
        ``min_iou`` are used.
    camera : CameraCalib
        The camera of the boxes (``P``'s ``fx`` and ``cx`` [px] for :func:`yaw_warp`).
    """

    def __init__(self, settings: Rrc2dSettings, camera: CameraCalib) -> None:
        self.settings = settings
        self.camera = camera
        self._out_id: dict[int, int] = {}  # 3D tracker id -> output id
        self._owner: dict[int, int] = {}  # output id -> the 3D tracker id that holds it
        self._tracks: dict[int, _OutputTrack] = {}  # output id -> last written state
        self._next = 1
        self._frame = -1

    def _new_id(self) -> int:
        oid = self._next
        self._next += 1
        return oid

    def step(self, frame: int, rows: list[KittiResult], free: list[Detection2D],
             heading: float = 0.0, alive: set[int] | frozenset[int] = frozenset()
             ) -> list[KittiResult]:
        """The frame's rows with output ids, plus the image-only rows.

        Parameters
        ----------
        frame : int
            Frame index, increasing from call to call.
        rows : list of KittiResult
            The rows of 3D tracks written this frame (:func:`frame_rows`), with tracker ids.
        free : list of Detection2D
            The frame's RRC boxes that no 3D track matched (:func:`frame_rows`).
        heading : float
            The ego's heading [rad, CCW] integrated since the start; only its changes matter.
        alive : set of int
            Ids of the 3D tracks the tracker still holds: their output tracks stay open while
            it does, however long ago they were written.
        """
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) \
                or frame <= self._frame:
            raise ValueError(f"ImageTracks.step: frame must be an int > {self._frame} (the "
                             f"previous one), got {frame!r}")
        if not np.isfinite(heading):
            raise ValueError(f"ImageTracks.step: heading must be finite, got {heading!r}")
        self._frame = frame
        out: list[KittiResult] = []
        taken: set[int] = set()
        fresh: list[KittiResult] = []
        for row in rows:
            oid = self._out_id.get(row.track_id)
            if oid is None or self._owner.get(oid) != row.track_id or oid in taken:
                fresh.append(row)  # new, or its id was handed to a newer 3D track
            else:
                out.append(dataclasses.replace(row, track_id=oid))
                taken.add(oid)
        max_age = self.settings.image_max_age
        classes = {r.type for r in fresh} | {_KITTI_TYPE[d.cls] for d in free}
        for ktype in sorted(classes):
            cls = next(c for c, t in _KITTI_TYPE.items() if t == ktype)
            image = cls in self.settings.image_classes
            new3d = [r for r in fresh if r.type == ktype]
            open_ids = [oid for oid, t in self._tracks.items() if image and oid not in taken
                        and t.row.type == ktype
                        and (frame - t.frame <= max_age or self._owner.get(oid) in alive)]
            pairs = self._match(frame, heading, open_ids, [r.bbox for r in new3d])
            for i, row in enumerate(new3d):
                oid = open_ids[pairs[i]] if i in pairs else self._new_id()
                self._out_id[row.track_id] = oid
                self._owner[oid] = row.track_id
                out.append(dataclasses.replace(row, track_id=oid))
                taken.add(oid)
            if not image:
                continue
            written = np.array([r.bbox for r in out if r.type == ktype], float).reshape(-1, 4)
            boxes = [d for d in free if d.cls == cls and not (
                len(written) and _iou_matrix(np.asarray([d.bbox], float), written).max()
                >= self.settings.min_iou)]
            open_ids = [oid for oid in open_ids if oid not in taken]
            pairs = self._match(frame, heading, open_ids, [d.bbox for d in boxes])
            for i, det in enumerate(boxes):
                bbox = tuple(float(v) for v in det.bbox)
                if i in pairs:  # the track's last 3D fields: the best guess the image has
                    oid = open_ids[pairs[i]]
                    out.append(dataclasses.replace(self._tracks[oid].row, frame=frame,
                                                   track_id=oid, bbox=bbox,
                                                   score=float(det.score)))
                elif det.score >= self.settings.image_min_score.get(cls, 0.0):
                    oid = self._new_id()
                    out.append(KittiResult(frame, oid, ktype, bbox, score=float(det.score),
                                           **_NO_3D))
                else:
                    continue
                taken.add(oid)
        for row in out:
            prev = self._tracks.get(row.track_id)
            box = np.asarray(row.bbox, float)
            vel = np.zeros(4) if prev is None else (
                box - yaw_warp(np.asarray(prev.row.bbox, float), heading - prev.heading,
                               self.camera)) / max(frame - prev.frame, 1)
            self._tracks[row.track_id] = _OutputTrack(row, frame, heading, vel)
        self._tracks = {k: t for k, t in self._tracks.items()
                        if frame - t.frame <= max_age or self._owner.get(k) in alive}
        return out

    def _match(self, frame: int, heading: float, ids: list[int], boxes: list[Any]
               ) -> dict[int, int]:
        """Hungarian match (IoU >= ``image_min_iou``) of ``boxes`` to the predicted boxes of
        the output tracks ``ids``: box index -> index into ``ids``."""
        if not ids or not boxes:
            return {}
        pred = np.array([self._tracks[oid].predict(frame, heading, self.camera) for oid in ids])
        pairs = match_2d(np.asarray(boxes, float).reshape(-1, 4), pred,
                         self.settings.image_min_iou)
        return dict(pairs)


def _scale_width(box2d: np.ndarray, scale: float) -> np.ndarray:
    """Scale an image box's width about its centre (``scale`` 1 returns it unchanged)."""
    if scale == 1.0:
        return box2d
    cx, half = 0.5 * (box2d[0] + box2d[2]), 0.5 * scale * (box2d[2] - box2d[0])
    return np.array([cx - half, box2d[1], cx + half, box2d[3]])


def _row(frame: int, track: Track, box: Box3D, box2d: np.ndarray, calib: KittiCalib) -> KittiResult:
    h, w, l, x, y, z, ry = ego_box_to_kitti(box, calib)
    x1, y1, x2, y2 = (float(v) for v in box2d)
    return KittiResult(frame=frame, track_id=int(track.id), type=_KITTI_TYPE[track.cls],
                       bbox=(x1, y1, x2, y2), h=h, w=w, l=l, x=x, y=y, z=z, rotation_y=ry,
                       score=float(track.score))


def kitti_tracker_config(
    tracker_cfg: TrackerConfig, classes: tuple[str, ...],
    birth_min_score: dict[str, float] | None = None,
) -> TrackerConfig:
    """The one :class:`fusionmot.TrackerConfig` that tracks every class of ``classes`` on KITTI.

    ``class_aware_association`` is on, so a detection only ever updates a track of its own
    class (as AB3DMOT tracks the classes independently; the paper's association is
    class-agnostic). ``birth_min_score`` (class -> score in [0, 1]) overrides the per-class
    birth threshold, so that one tracker config serves detectors whose scores mean different
    things. Unlike one tracker per class, ``birth_exclusion_radius`` applies to tracks of any
    class (``docs/decisions.md#one-tracker-for-all-classes`` says what that changes).
    """
    per_class = {}
    for cls in classes:
        params = tracker_cfg.params(cls)
        if birth_min_score and cls in birth_min_score:
            params = dataclasses.replace(params, birth_min_score=birth_min_score[cls])
        per_class[cls] = params
    default = tracker_cfg.default_class if tracker_cfg.default_class in classes else classes[0]
    return tracker_cfg.replace(classes=tuple(classes), default_class=default,
                               per_class=per_class, class_aware_association=True)


@dataclass(frozen=True)
class FrameOutput:
    """One frame of :func:`sequence_frames`: the tracker's tracks after the step, the ones
    written (3D rows), the rows written (output ids) and the time inside the tracker [s]."""

    frame: int
    tracks: list[Track]
    written: list[Track]
    rows: list[KittiResult]
    step_seconds: float


def sequence_frames(
    seq: SequenceInput, tracker_cfg: TrackerConfig, run_cfg: KittiRunConfig
) -> Iterator[FrameOutput]:
    """Step a fresh :class:`fusionmot.Tracker` (:func:`kitti_tracker_config`) over one
    sequence, frame by frame: the loop of :func:`track_sequence` and of the viewers.

    With the RRC stream and ``rrc2d.image_classes`` the rows go through
    :class:`ImageTracks` (output ids, image-only rows). Only ``Tracker.step`` and
    ``Tracker.mark_seen`` are timed (``time.perf_counter``).
    """
    from ..tracking import Tracker

    tracker = Tracker(kitti_tracker_config(tracker_cfg, run_cfg.classes, seq.birth_min_score))
    image = ImageTracks(run_cfg.rrc2d, seq.camera) if seq.detections2d is not None \
        and run_cfg.rrc2d.image_classes else None
    heading = 0.0  # [rad], integrated OXTS yaw rate
    for frame in range(seq.n_frames):
        # OXTS gives instantaneous speeds and Tracker.step wants the motion over the
        # interval; the frame's own sample is used
        # (docs/decisions.md#ego-motion-over-the-interval).
        t0 = time.perf_counter()
        tracks = tracker.step(frame * KITTI_DT, ego=seq.ego[frame], lidar=[],
                              camera=seq.measurements[frame])
        seconds = time.perf_counter() - t0
        seen: list[Track] = []
        rows, free = frame_rows(frame, tracks, seq, run_cfg, seen)
        ids = {r.track_id for r in rows}
        written = [t for t in tracks if t.id in ids]
        heading += seq.ego[frame].omega * KITTI_DT
        if image is not None:
            rows = image.step(frame, rows, free, heading, {t.id for t in tracks})
        if seen and run_cfg.rrc2d.keep_alive:
            t0 = time.perf_counter()
            tracker.mark_seen([trk.id for trk in seen])
            seconds += time.perf_counter() - t0
        yield FrameOutput(frame, tracks, written, rows, seconds)


def track_sequence(
    seq: SequenceInput, tracker_cfg: TrackerConfig, run_cfg: KittiRunConfig, progress: Any = None
) -> SequenceOutput:
    """Run a fresh :class:`fusionmot.Tracker` (:func:`kitti_tracker_config`) over one sequence
    (:func:`sequence_frames`).

    ``n_frames / step_seconds`` is the tracker's own throughput, excluding file I/O,
    conversion and output. ``progress`` (a tqdm bar) advances one per frame.
    """
    rows: list[KittiResult] = []
    step_seconds = 0.0
    for out in sequence_frames(seq, tracker_cfg, run_cfg):
        rows += out.rows
        step_seconds += out.step_seconds
        if progress is not None:
            progress.update(1)
    return SequenceOutput(seq.name, rows, step_seconds, seq.n_frames)


def write_kitti_viewers(
    data: str | Path,
    seqs: list[tuple[str, int]],
    detector: str,
    tracker_cfg: TrackerConfig,
    run_cfg: KittiRunConfig,
    out: str | Path,
    *,
    mcap: bool = False,
    rerun: bool = False,
    use_2d: bool = False,
) -> list[Path]:
    """Write ``OUT/SSSS/tracks.mcap`` and / or ``OUT/SSSS/run.rrd`` of every sequence
    (:mod:`fusionmot.apps.viewers`): per frame the 3D tracks written (:func:`sequence_frames`,
    the command's own loop; image-only rows have no 3D box to show), the detections, the
    ``image_02`` frame where the data has it, the dead-reckoned OXTS pose. Returns the files."""
    from ..datasets.kitti import read_image
    from .viewers import ViewerWriters, integrate_poses

    data, out = Path(data), Path(out)
    files: list[Path] = []
    for name, n in seqs:
        seq = load_sequence(data, name, n, detector, run_cfg, use_2d)
        images = data / "tracking" / "training" / "image_02" / name
        poses = integrate_poses(seq.ego, KITTI_DT)
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        with contextlib.ExitStack() as stack:
            writers = ViewerWriters(stack, folder, mcap=mcap, rerun=rerun, calib=seq.camera)
            for frame in sequence_frames(seq, tracker_cfg, run_cfg):
                png = images / f"{frame.frame:06d}.png"
                writers.write(frame.frame * KITTI_DT, frame.written,
                              detections=seq.measurements[frame.frame],
                              image=read_image(png) if rerun and png.is_file() else None,
                              calib=seq.camera, pose=poses[frame.frame])
            files += writers.files
    return files


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def resolve_split(data: str | Path, split: str) -> tuple[list[tuple[str, int]], str]:
    """Return the ``(sequence, n_frames)`` list of a split name or seqmap path, and its name."""
    data = Path(data)
    if split in _SPLITS:
        return read_seqmap(data / "seqmaps" / f"{split}.seqmap"), split
    path = Path(split)
    if not path.is_file():
        raise ValueError(f"--split must be one of {_SPLITS} or a seqmap file, got {split!r}")
    return read_seqmap(path), path.stem


def kitti_data_dir(data: str | Path | None = None) -> Path:
    """The KITTI folder: ``data`` when given, else the ``FUSIONMOT_KITTI_DATA`` variable.

    There is no default location: a path relative to the working directory would only work
    from one directory, so the folder is named explicitly, once per shell if preferred.

    Raises
    ------
    ValueError
        If neither is given (the message names both), or the folder does not exist.
    """
    source = "--data"
    if data is None or str(data) == "":
        data = os.environ.get(KITTI_DATA_ENV) or None
        source = KITTI_DATA_ENV
    if data is None:
        raise ValueError(
            f"no KITTI data folder: pass --data DIR or set the environment variable "
            f"{KITTI_DATA_ENV}=DIR (DIR holds tracking/training, detections and seqmaps)"
        )
    path = Path(data).expanduser()
    if not path.is_dir():
        raise ValueError(f"KITTI data folder {str(path)!r} (from {source}) does not exist")
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Define the ``fusionmot kitti`` options (the CLI's help formatter appends defaults)."""
    parser.add_argument("--data", default=None,
                        help="KITTI folder with tracking/training, detections and seqmaps "
                             f"(default: the {KITTI_DATA_ENV} environment variable)")
    parser.add_argument("--detector", choices=sorted(DETECTORS), default="pointrcnn",
                        help="which published 3D detections to track")
    parser.add_argument("--split", default="train",
                        help="train, val, all or the path of a seqmap file")
    parser.add_argument("--out", default="runs/kitti",
                        help="output folder: OUT/data/SSSS.txt and OUT/metrics.json")
    parser.add_argument("--config", default=None,
                        help="YAML with 'tracker:' and 'kitti:' sections (default: the packaged "
                             "kitti.yaml, a copy of the repository's configs/kitti.yaml)")
    parser.add_argument("--use-2d", action="store_true",
                        help="also associate the RRC 2D detections in the image plane")
    parser.add_argument("--box2d", choices=_BOX2D_MODES, default=None,
                        help="override kitti.box2d: the detection's 2D box, the projection of "
                             "the track's 3D box, or their blend")
    parser.add_argument("--workers", type=int, default=1,
                        help="track this many sequences at once, in separate processes (the "
                             "results are the same; the tracker FPS is summed over them)")
    parser.add_argument("--mcap", action="store_true",
                        help="also write OUT/SSSS/tracks.mcap per sequence (Foxglove: the "
                             "written tracks and the detections, in the ego frame)")
    parser.add_argument("--rerun", action="store_true",
                        help="also write OUT/SSSS/run.rrd per sequence (rerun: the same, and "
                             "the image_02 frames the data has, with the tracks projected)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run the tracker on every sequence of the split, write results, evaluate and report.

    Returns 0 on success and 2 (after printing the reason) on bad input: a missing or malformed
    file, an invalid config or split.
    """
    try:
        return _run(args)
    except ValueError as exc:
        print(f"fusionmot kitti: error: {exc}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from ..eval.kitti import format_table

    data = kitti_data_dir(args.data)
    tracker_cfg, run_cfg = load_config(args.config)
    if args.box2d is not None:
        run_cfg = dataclasses.replace(run_cfg, box2d=args.box2d)
    seqs, split_name = resolve_split(data, args.split)
    out = Path(args.out)
    info = run_kitti(data, seqs, split_name, args.detector, tracker_cfg, run_cfg, out,
                     use_2d=args.use_2d, workers=args.workers, progress=not args.no_progress)
    print(f"wrote {info['rows']} rows for {len(seqs)} sequences to {out / 'data'}")
    if args.mcap or args.rerun:
        files = write_kitti_viewers(data, seqs, args.detector, tracker_cfg, run_cfg, out,
                                    mcap=args.mcap, rerun=args.rerun, use_2d=args.use_2d)
        print(f"wrote {len(files)} viewer files to {out}/SSSS/ ("
              + ", ".join(sorted({f.name for f in files})) + ")")
    if info["tracker_fps"] is not None:
        where = "" if info["workers"] == 1 else f", summed over {info['workers']} workers"
        print(f"tracker only (no I/O{where}): {info['frames']} frames in "
              f"{info['tracker_seconds']:.3f} s = {info['tracker_fps']:.1f} FPS (the compiled "
              f"kernels' one-off load before it: {info['kernel_load_seconds']:.2f} s)")
    if "evaluation" in info:
        print(f"evaluation {info['evaluation']}")
        return 0
    unlabelled = [s for s in info["sequences"] if s not in info["evaluated_sequences"]]
    if unlabelled:
        print(f"evaluating the {len(info['evaluated_sequences'])} labelled sequences only; "
              f"no labels for {', '.join(unlabelled)}")
    print(format_table(info["metrics"]))
    return 0


def run_kitti(
    data: str | Path,
    seqs: list[tuple[str, int]],
    split_name: str,
    detector: str,
    tracker_cfg: TrackerConfig,
    run_cfg: KittiRunConfig,
    out: str | Path,
    use_2d: bool = False,
    workers: int = 1,
    progress: bool = False,
) -> dict[str, Any]:
    """What ``fusionmot kitti`` does once its options are read: track every sequence of
    ``seqs`` (:func:`track_split`), evaluate the labelled ones with TrackEval and write
    ``OUT/data/SSSS.txt``, ``OUT/metrics.json`` and (when evaluated) ``OUT/metrics.md``.

    Returns
    -------
    dict
        The content of ``metrics.json``: ``metrics`` (``{class: {metric: value}}``, empty when
        not evaluated; then ``evaluation`` says why), the run's settings, ``rows``, ``frames``,
        ``tracker_seconds`` (inside the tracker, summed over sequences and workers),
        ``tracker_fps`` and ``evaluated_sequences``.
    """
    from ..eval.kitti import KITTI_CLASSES, evaluate_kitti, format_table, write_metrics
    from ..tracking import ekf

    data, out = Path(data), Path(out)
    load_seconds = ekf.warm_up()  # once per process; each worker pays its own, untimed
    n_rows, step_seconds = track_split(data, seqs, detector, tracker_cfg, run_cfg, out,
                                       use_2d=use_2d, workers=workers, progress=progress,
                                       desc=f"kitti {detector} {split_name}")
    total_frames = sum(n for _, n in seqs)
    label_dir = data / "tracking" / "training" / "label_02"
    labelled = [(s, n) for s, n in seqs if (label_dir / f"{s}.txt").is_file()]
    unlabelled = [s for s, _ in seqs if not (label_dir / f"{s}.txt").is_file()]
    classes = [c for c in KITTI_CLASSES if c in run_cfg.classes]
    info: dict[str, Any] = {
        "detector": detector, "split": split_name, "use_2d": bool(use_2d),
        "box2d": run_cfg.box2d, "sequences": [s for s, _ in seqs], "frames": total_frames,
        "rows": n_rows, "tracker_seconds": step_seconds,
        "tracker_fps": total_frames / step_seconds if step_seconds > 0 else None,
        "kernel_load_seconds": load_seconds, "workers": workers,
        "config": {"tracker": to_dict(tracker_cfg), "kitti": to_dict(run_cfg)},
    }
    reason = None
    if not labelled:
        reason = (f"no ground-truth labels for split {split_name!r} "
                  f"(labels of {', '.join(unlabelled)} are not available)")
    elif not classes:
        reason = f"none of the tracked classes {run_cfg.classes} is evaluated by KITTI"
    if reason is not None:
        info.update(evaluated_sequences=[], evaluation=f"skipped: {reason}")
        write_metrics(out / "metrics.json", {}, **info)
        return {"metrics": {}, **info}
    table = evaluate_kitti(out, label_dir, labelled, classes)
    info["evaluated_sequences"] = [s for s, _ in labelled]
    write_metrics(out / "metrics.json", table, **info)
    (out / "metrics.md").write_text(format_table(table) + "\n")
    return {"metrics": table, **info}


def track_split(
    data: str | Path,
    seqs: list[tuple[str, int]],
    detector: str,
    tracker_cfg: TrackerConfig,
    run_cfg: KittiRunConfig,
    out: str | Path,
    use_2d: bool = False,
    workers: int = 1,
    progress: bool = False,
    desc: str = "kitti",
) -> tuple[int, float]:
    """Track every sequence (:func:`load_sequence`, :func:`track_sequence`) and write
    ``OUT/data/SSSS.txt``; returns the rows written and the seconds inside the tracker,
    summed over the sequences.

    With ``workers > 1`` the sequences run in a pool of that many processes (spawned, one
    BLAS / numba / torch thread each); every sequence gets a fresh tracker either way, so the
    files are the same. Spawned workers import the calling script again, so a script that asks
    for workers must call this under ``if __name__ == "__main__":``.
    """
    from tqdm import tqdm

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    (Path(out) / "data").mkdir(parents=True, exist_ok=True)
    job = _SequenceJob(Path(data), detector, tracker_cfg, run_cfg, use_2d)
    n_rows, step_seconds = 0, 0.0
    with tqdm(total=sum(n for _, n in seqs), desc=desc, unit="frame",
              disable=not progress) as bar:
        for result in _run_jobs(job, seqs, min(workers, len(seqs)), bar):
            n_rows += write_tracking_results(Path(out) / "data" / f"{result.name}.txt",
                                             result.rows)
            step_seconds += result.step_seconds
    return n_rows, step_seconds


@dataclass(frozen=True)
class _SequenceJob:
    """Load and track one sequence: the picklable unit of work of :func:`track_split`."""

    data: Path
    detector: str
    tracker_cfg: Any
    run_cfg: KittiRunConfig
    use_2d: bool

    def __call__(self, name: str, n_frames: int, progress: Any = None) -> SequenceOutput:
        seq = load_sequence(self.data, name, n_frames, self.detector, self.run_cfg, self.use_2d)
        return track_sequence(seq, self.tracker_cfg, self.run_cfg, progress=progress)


#: Environment of the worker processes: one thread for every numeric library (read at import).
_WORKER_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                      "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}


def _run_jobs(
    job: _SequenceJob, seqs: list[tuple[str, int]], workers: int, bar: Any
) -> Iterator[SequenceOutput]:
    """``job`` on every sequence, in ``seqs`` order; in a process pool when ``workers > 1``."""
    if workers <= 1:
        for name, n in seqs:
            bar.set_postfix_str(name)
            yield job(name, n, progress=bar)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    saved = {k: os.environ.get(k) for k in _WORKER_ENV}
    os.environ.update(_WORKER_ENV)  # spawned workers copy the environment as they start
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_limit_threads) as pool:
            futures = [pool.submit(job, name, n) for name, n in seqs]
            for (_, n), future in zip(seqs, futures, strict=True):
                result = future.result()
                bar.update(n)
                yield result
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _limit_threads() -> None:
    """Worker initializer: one thread in numba and torch, if a worker has imported them
    (``_WORKER_ENV`` covers what the worker imports later)."""
    os.environ.update(_WORKER_ENV)
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
