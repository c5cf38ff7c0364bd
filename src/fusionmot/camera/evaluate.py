"""Scoring a camera detector on labelled frames (``fusionmot eval-detector``,
:mod:`fusionmot.apps.eval_detector`).

Protocol (:func:`evaluate`)
---------------------------
* Frames: ``(image, calib, camera-frame labels[, ground])``; ``eval-detector`` renders them
  (:func:`fusionmot.sim.scenes.render_sample` at :func:`fusionmot.sim.scenes.training_calib`,
  level camera 1.65 m above the ground), frame ``i`` seeded by ``(seed, i)``; the default
  seed (1000) is disjoint from the training renders (``sim_seed`` = 1).
* Ground truth: road users with occlusion level <= 1 (at least 30 % of their projected hull
  visible) and truncation <= 0.3. Others are *ignore* objects: a detection matched to one is
  neither a true nor a false positive.
* Matching in the ego ground plane (BEV), class-agnostic, greedy by detection score: each
  detection takes the nearest unmatched object within ``match_dist`` (default 2 m, one of the
  nuScenes centre-distance thresholds).
* Reported: recall per class and range bin (a true positive needs the right class),
  precision per class, position error against range (absolute and relative to range),
  heading error with front/back flips (error > 90 deg) counted separately, and the class
  confusion matrix (rows ground truth, columns detected class or ``missed``).
* :func:`describe_real` runs the detector on real images (e.g. KITTI ``image_02/<seq>/``)
  and lists what it finds, to show the sim-to-real gap honestly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..classes import CLASS_NAMES, from_kitti_type
from ..datasets.kitti import (
    ObjectLabel,
    box_from_label,
    kitti_p2_calib,
    read_calib,
    read_image,
    read_tracking_labels,
)
from ..geometry import CameraCalib, wrap_angle
from ..types import CameraMeasurement
from .detector import CameraDetector, MonoDetector

__all__ = ["greedy_match", "EvalConfig", "evaluate", "format_report", "describe_real"]


def greedy_match(
    det: np.ndarray, gt: np.ndarray, gate: np.ndarray | float
) -> tuple[list[tuple[int, int]], list[int]]:
    """Greedy nearest-neighbour matching of detections (in priority order) to ground truth.

    Parameters
    ----------
    det : ndarray, shape (N, 2)
        Detection positions, highest priority (score) first.
    gt : ndarray, shape (M, 2)
        Ground-truth positions.
    gate : float or ndarray of shape (M,)
        Maximum distance to each ground truth.

    Returns
    -------
    pairs : list of (det index, gt index)
    unmatched : list of int
        Detections without a match.
    """
    det = np.asarray(det, dtype=float).reshape(-1, 2)
    gt = np.asarray(gt, dtype=float).reshape(-1, 2)
    gate = np.broadcast_to(np.asarray(gate, dtype=float), (len(gt),))
    taken = np.zeros(len(gt), dtype=bool)
    pairs, unmatched = [], []
    for d in range(len(det)):
        if len(gt) == 0:
            unmatched.append(d)
            continue
        dist = np.hypot(*(gt - det[d]).T)
        dist[taken | ~(dist <= gate)] = np.inf  # a NaN gate admits nothing
        g = int(np.argmin(dist))
        if np.isfinite(dist[g]):
            taken[g] = True
            pairs.append((d, g))
        else:
            unmatched.append(d)
    return pairs, unmatched


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation protocol (see the module docstring).

    Attributes
    ----------
    frames, seed : int
        Number of rendered frames and their seed.
    match_dist : float
        BEV centre-distance threshold [m].
    max_occlusion : int
        Highest occlusion level scored.
    max_truncation : float
        Highest truncation scored.
    range_bins : tuple of float
        Edges of the range bins [m].
    class_ranges : mapping of str to float
        The headline recall per class is taken within this range [m].
    ground_bins : tuple of float
        Edges [m] of the ``recall_by_ground`` bins of ``|z_bottom|``, the height of an
        object's bottom in the ego frame. With the renders' calibration (ego origin on the
        ground under the camera) it is how far the ground under the object rises or falls
        from the plane the ego stands on: a monocular detector that reads depth from where an
        object touches the ground is biased there.
    """

    frames: int = 300
    seed: int = 1000
    match_dist: float = 2.0
    max_occlusion: int = 1
    max_truncation: float = 0.3
    range_bins: tuple[float, ...] = (0.0, 10.0, 20.0, 30.0, 40.0, 60.0)
    class_ranges: dict[str, float] = field(
        default_factory=lambda: {"car": 40.0, "pedestrian": 25.0, "cyclist": 30.0}
    )
    ground_bins: tuple[float, ...] = (0.2, 0.5)

    def __post_init__(self) -> None:
        if self.frames < 1:
            raise ValueError(f"EvalConfig.frames must be >= 1, got {self.frames}")
        if not (math.isfinite(self.match_dist) and self.match_dist > 0):
            raise ValueError(
                f"EvalConfig.match_dist must be finite and > 0 [m], got {self.match_dist}"
            )
        if list(self.range_bins) != sorted(self.range_bins) or len(self.range_bins) < 2:
            raise ValueError(f"EvalConfig.range_bins must be increasing, got {self.range_bins}")
        try:
            g = [float(v) for v in self.ground_bins]
        except (TypeError, ValueError):
            g = [math.nan]
        if g != sorted(set(g)) or not all(math.isfinite(v) and v > 0 for v in g):
            raise ValueError(
                f"EvalConfig.ground_bins must be increasing, finite and > 0 [m], "
                f"got {self.ground_bins}"
            )


def _is_scored(lab: ObjectLabel, cfg: EvalConfig) -> bool:
    return (
        lab.cls in CLASS_NAMES
        and lab.occluded <= cfg.max_occlusion
        and lab.truncated <= cfg.max_truncation
    )


def evaluate(
    detector: CameraDetector,
    frames: Iterable[tuple[Any, ...]],
    config: EvalConfig | None = None,
) -> dict[str, Any]:
    """Score ``detector`` on frames of ``(image, calib, camera-frame labels)``.

    A frame may carry a fourth item, a ground model ``ground(x, y) -> z`` (see
    :meth:`MonoDetector.detect <fusionmot.camera.detector.MonoDetector.detect>`), which is
    then passed to ``detector.detect`` as ``ground=``.

    Returns
    -------
    dict
        ``recall`` / ``precision`` per class, ``recall_by_range``, ``recall_by_ground``
        (within the class range, by ``|z_bottom|`` bin: see :class:`EvalConfig`), ``position``
        (per range bin: n, median absolute and relative error), ``heading`` (cars and
        cyclists: median error without flips, flip rate), ``confusion``, ``ms_per_frame``, and
        the counts.
    """
    cfg = EvalConfig() if config is None else config
    bins = np.asarray(cfg.range_bins)
    names = list(CLASS_NAMES)
    confusion = {g: {d: 0 for d in [*names, "missed"]} for g in names}
    fp = dict.fromkeys(names, 0)
    matched: list[dict[str, Any]] = []
    # (cls, range, |z_bottom|, detected with the right class)
    gts_all: list[tuple[str, float, float, bool]] = []
    times = []
    n_frames = 0
    for frame in frames:
        image, calib, labels = frame[:3]
        ground = frame[3] if len(frame) > 3 else None
        n_frames += 1
        t0 = time.perf_counter()
        dets: list[CameraMeasurement] = (
            detector.detect(image, calib) if ground is None
            else detector.detect(image, calib, ground=ground)  # type: ignore[call-arg]
        )  # fmt: skip
        times.append(time.perf_counter() - t0)
        dets = sorted(dets, key=lambda m: -m.score)
        boxes = [box_from_label(lab, calib) for lab in labels]
        scored = [i for i, lab in enumerate(labels) if _is_scored(lab, cfg)]
        ignored = [i for i in range(len(labels)) if i not in scored]
        origin = calib.T_ego_cam[:2, 3]
        gt_xy = np.array([[boxes[i].x, boxes[i].y] for i in scored]).reshape(-1, 2)
        det_xy = np.array([[m.x, m.y] for m in dets]).reshape(-1, 2)
        pairs, unmatched = greedy_match(det_xy, gt_xy, cfg.match_dist)
        # unmatched detections near an ignored object are not false positives
        ign_xy = np.array([[boxes[i].x, boxes[i].y] for i in ignored]).reshape(-1, 2)
        _, still = greedy_match(det_xy[unmatched], ign_xy, cfg.match_dist)
        for k in still:
            m = dets[unmatched[k]]
            if m.cls in fp:
                fp[m.cls] += 1
        hit = {g: d for d, g in pairs}
        for g_local, i in enumerate(scored):
            lab, box = labels[i], boxes[i]
            rng_gt = float(np.hypot(box.x - origin[0], box.y - origin[1]))
            dz = abs(box.z - box.h / 2)
            if g_local in hit:
                m = dets[hit[g_local]]
                confusion[lab.cls][m.cls if m.cls in names else "missed"] += 1
                err = float(np.hypot(m.x - box.x, m.y - box.y))
                head = abs(float(wrap_angle(m.psi - box.psi)))
                matched.append(
                    {"cls": lab.cls, "det_cls": m.cls, "range": rng_gt, "err": err,
                     "heading": head}
                )  # fmt: skip
                gts_all.append((lab.cls, rng_gt, dz, m.cls == lab.cls))
            else:
                confusion[lab.cls]["missed"] += 1
                gts_all.append((lab.cls, rng_gt, dz, False))

    def recall(
        cls: str, lo: float, hi: float, dz_lo: float = 0.0, dz_hi: float = math.inf
    ) -> tuple[float, int]:
        sel = [
            ok for c, r, dz, ok in gts_all if c == cls and lo <= r < hi and dz_lo <= dz < dz_hi
        ]
        return (float(np.mean(sel)) if sel else float("nan")), len(sel)

    report: dict[str, Any] = {"frames": n_frames, "match_dist_m": cfg.match_dist}
    report["recall"] = {}
    for c in names:
        r, n = recall(c, 0.0, cfg.class_ranges.get(c, bins[-1]))
        report["recall"][c] = {"within_m": cfg.class_ranges.get(c, bins[-1]), "recall": r, "n": n}
    report["recall_by_range"] = {
        c: {f"{lo:g}-{hi:g}": recall(c, lo, hi) for lo, hi in zip(bins[:-1], bins[1:], strict=True)}
        for c in names
    }
    edges = [0.0, *cfg.ground_bins, math.inf]
    report["recall_by_ground"] = {
        c: {
            f"{lo:g}-{hi:g}": recall(c, 0.0, cfg.class_ranges.get(c, bins[-1]), lo, hi)
            for lo, hi in zip(edges[:-1], edges[1:], strict=True)
        }
        for c in names
    }
    report["precision"] = {}
    for c in names:
        tp = sum(1 for m in matched if m["det_cls"] == c and m["cls"] == c)
        n_det = sum(1 for m in matched if m["det_cls"] == c) + fp[c]
        report["precision"][c] = {
            "precision": tp / n_det if n_det else float("nan"),
            "detections": n_det,
            "false_positives": fp[c],
        }
    pos = {}
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        sel = [m for m in matched if lo <= m["range"] < hi]
        pos[f"{lo:g}-{hi:g}"] = {
            "n": len(sel),
            "median_err_m": float(np.median([m["err"] for m in sel])) if sel else float("nan"),
            "median_rel_err": (
                float(np.median([m["err"] / m["range"] for m in sel])) if sel else float("nan")
            ),
        }
    allm = [m for m in matched if m["range"] < bins[-1]]
    pos["all"] = {
        "n": len(allm),
        "median_err_m": float(np.median([m["err"] for m in allm])) if allm else float("nan"),
        "median_rel_err": (
            float(np.median([m["err"] / m["range"] for m in allm])) if allm else float("nan")
        ),
    }
    report["position"] = pos
    heading = {}
    for c in names:
        errs = np.array([m["heading"] for m in matched if m["cls"] == c])
        if len(errs) == 0:
            heading[c] = {"n": 0}
            continue
        flips = errs > math.pi / 2
        rest = errs[~flips]
        heading[c] = {
            "n": int(len(errs)),
            "flip_rate": float(flips.mean()),
            "median_err_deg_no_flips": (
                float(np.degrees(np.median(rest))) if len(rest) else float("nan")
            ),
            "p90_err_deg_no_flips": (
                float(np.degrees(np.percentile(rest, 90))) if len(rest) else float("nan")
            ),
        }
    report["heading"] = heading
    report["confusion"] = confusion
    report["false_positives"] = fp
    report["ms_per_frame"] = {
        "median": float(np.median(times)) * 1e3 if times else float("nan"),
        "min": float(np.min(times)) * 1e3 if times else float("nan"),
    }
    return report


def format_report(rep: dict[str, Any]) -> str:
    """A plain-text summary of :func:`evaluate`'s report."""
    lines = [f"frames: {rep['frames']}, BEV match distance {rep['match_dist_m']} m"]
    lines.append("recall (right class, scored objects):")
    for c, r in rep["recall"].items():
        lines.append(f"  {c:<10} within {r['within_m']:>4g} m: {r['recall']:.3f}  (n={r['n']})")
    for key, title in (
        ("recall_by_range", "recall by range:"),
        ("recall_by_ground", "recall within the class range by |ground height| under the "
                             "object [m]:"),
    ):  # fmt: skip
        lines.append(title)
        for c, bins in rep[key].items():
            cells = "  ".join(f"{k}: {v[0]:.2f} ({v[1]})" for k, v in bins.items())
            lines.append(f"  {c:<10} {cells}")
    lines.append("precision:")
    for c, p in rep["precision"].items():
        lines.append(
            f"  {c:<10} {p['precision']:.3f}  ({p['detections']} detections, "
            f"{p['false_positives']} false positives)"
        )
    lines.append("position error vs range (median abs [m], median rel to range):")
    for k, v in rep["position"].items():
        lines.append(
            f"  {k:>6}: n={v['n']:<5} {v['median_err_m']:.2f} m  {100 * v['median_rel_err']:.2f} %"
        )
    lines.append("heading (flip = error > 90 deg):")
    for c, h in rep["heading"].items():
        if h["n"]:
            lines.append(
                f"  {c:<10} n={h['n']:<5} median {h['median_err_deg_no_flips']:.2f} deg "
                f"(p90 {h['p90_err_deg_no_flips']:.1f}) without flips; flip rate "
                f"{100 * h['flip_rate']:.1f} %"
            )
    lines.append("confusion (rows ground truth, columns detected):")
    cols = [*CLASS_NAMES, "missed"]
    lines.append("  " + " " * 11 + "".join(f"{c:>11}" for c in cols))
    for g, row in rep["confusion"].items():
        lines.append(f"  {g:<11}" + "".join(f"{row[c]:>11}" for c in cols))
    ms = rep["ms_per_frame"]
    lines.append(f"detector time: median {ms['median']:.1f} ms/frame (min {ms['min']:.1f})")
    return "\n".join(lines)


def describe_real(
    detector: MonoDetector, image_dir: str | Path, max_range: float = 40.0
) -> list[dict[str, Any]]:
    """Run on real images (``*.png`` under ``image_dir``) and list the detections per image.

    For the KITTI tracking layout (``.../image_02/<seq>/<frame>.png`` next to ``calib/`` and,
    where present, ``label_02/``) the real calibration is used, and each image also gets the
    number of labelled cars / pedestrians / cyclists (occlusion <= 1, depth < ``max_range``)
    and how many of them a detection of the right class lies within 2 m of (camera x-z plane).
    """
    image_dir = Path(image_dir)
    paths = sorted(image_dir.rglob("*.png"))
    if not paths:
        raise ValueError(f"no .png images under {image_dir}")
    out = []
    calibs: dict[tuple[Path, int, int], CameraCalib] = {}  # files read once per sequence
    tracks: dict[Path, list[Any]] = {}
    for p in paths:
        img = read_image(p)
        H, W = img.shape[:2]
        root, seq = p.parents[2], p.parent.name
        calib_file, label_file = root / "calib" / f"{seq}.txt", root / "label_02" / f"{seq}.txt"
        key = (calib_file, W, H)
        if key not in calibs:
            calibs[key] = (
                read_calib(calib_file).camera_calib(W, H)
                if calib_file.is_file()
                else kitti_p2_calib(width=W, height=H)
            )
        calib = calibs[key]
        dec = detector.detect_camera(img, calib)
        meas = detector.to_measurements(dec, calib)
        row: dict[str, Any] = {
            "image": str(p),
            "n": len(meas),
            "detections": [
                {"cls": m.cls, "score": round(m.score, 3), "x": round(m.x, 1),
                 "y": round(m.y, 1)}
                for m in meas
            ],
        }  # fmt: skip
        if label_file.is_file():
            if label_file not in tracks:
                tracks[label_file] = read_tracking_labels(label_file)
            gts = [
                o for o in tracks[label_file]
                if o.frame == int(p.stem) and from_kitti_type(o.type) is not None
                and o.occluded <= 1 and o.z < max_range
            ]  # fmt: skip
            order = np.argsort(-dec.score)
            gt_xz = np.array([[o.x, o.z] for o in gts]).reshape(-1, 2)
            pairs, _ = greedy_match(dec.centre[order][:, [0, 2]], gt_xz, 2.0)
            right = [
                (d, g) for d, g in pairs
                if detector.classes[dec.cls[order][d]] == from_kitti_type(gts[g].type)
            ]  # fmt: skip
            row["labelled"] = len(gts)
            row["found_right_class_2m"] = len(right)
        out.append(row)
    return out
