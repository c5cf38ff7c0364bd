"""KITTI tracking evaluation through TrackEval (the official HOTA code).

:func:`evaluate_kitti` scores a folder of KITTI tracking result files (``DIR/data/SSSS.txt``, as
written by :func:`fusionmot.datasets.kitti.write_tracking_results`) against ``label_02`` ground
truth with TrackEval's ``Kitti2DBox`` dataset and its ``HOTA``, ``CLEAR`` and ``Identity``
metrics, on any list of sequences (written as a temporary seqmap). The KITTI evaluation is 2D:
boxes are compared by image-plane IoU, ``Van`` / ``Person_sitting`` are distractors for Car /
Pedestrian, GT with truncation > 0 or occlusion > 2 is ignored, and unmatched tracker boxes no
taller than 25 px or mostly inside DontCare regions are dropped (all of that is TrackEval's code,
not ours).

TrackEval expects a fixed folder layout; we build it in a temporary directory out of symbolic
links (copies where links are not allowed), so neither the data folder nor the result folder
needs to follow it.

NumPy 2: TrackEval 1.3.0 (the version installed) no longer uses the aliases removed in NumPy 2
(``np.float``, ``np.int``, ``np.bool``); older releases did. :func:`_numpy_compat` restores those
aliases on the ``numpy`` module *only if* they are missing and only for the duration of the
evaluation, so older TrackEval releases also work without editing site-packages.

Reported numbers are percentages: HOTA, DetA, AssA, LocA are TrackEval's averages over the 19
localisation thresholds alpha = 0.05 ... 0.95; MOTA, MOTP from CLEAR at IoU 0.5; IDSW is a count;
IDF1 from Identity.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..classes import KITTI_TRACKING_CLASSES
from ..datasets.kitti import write_seqmap

__all__ = [
    "KITTI_CLASSES",
    "METRIC_KEYS",
    "evaluate_kitti",
    "format_table",
    "write_metrics",
]

log = logging.getLogger(__name__)

#: Classes the KITTI tracking benchmark evaluates (:mod:`fusionmot.classes`).
KITTI_CLASSES = KITTI_TRACKING_CLASSES
#: Columns of the results table, in order.
METRIC_KEYS = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "MOTP", "IDF1", "IDSW", "FP", "FN",
               "GT_IDs", "IDs")

_ALIASES = {"float": float, "int": int, "bool": bool, "object": object, "str": str}


@contextlib.contextmanager
def _numpy_compat() -> Iterator[None]:
    """Temporarily restore ``np.float`` etc. when missing (NumPy >= 1.24) for old TrackEval."""
    added = []
    for name, value in _ALIASES.items():
        if name not in np.__dict__:
            setattr(np, name, value)
            added.append(name)
    try:
        yield
    finally:
        for name in added:
            delattr(np, name)


def _link(src: Path, dst: Path) -> None:
    try:
        os.symlink(src.resolve(), dst)
    except OSError:  # pragma: no cover - filesystems without symlinks
        if src.is_dir():
            shutil.copytree(src, dst)
        else:
            shutil.copy2(src, dst)


def evaluate_kitti(
    results_dir: str | Path,
    label_dir: str | Path,
    seqs: Sequence[tuple[str, int]],
    classes: Sequence[str] = KITTI_CLASSES,
    per_sequence: dict[str, dict[str, dict[str, float]]] | None = None,
) -> dict[str, dict[str, float]]:
    """Evaluate KITTI tracking results with TrackEval's ``Kitti2DBox``.

    Parameters
    ----------
    results_dir : path
        Folder holding ``data/SSSS.txt`` for every sequence in ``seqs`` (KITTI tracking format).
    label_dir : path
        The ``label_02`` folder with ``SSSS.txt`` ground truth.
    seqs : sequence of (str, int)
        Sequence names and frame counts (e.g. from :func:`~fusionmot.datasets.kitti.read_seqmap`).
    classes : sequence of str
        Subset of ``("car", "pedestrian")``.
    per_sequence : dict, optional
        When given, filled with ``{sequence: {class: {metric: value}}}``.

    Returns
    -------
    dict
        ``{class: {metric: value}}`` for the combined sequences with the keys of
        :data:`METRIC_KEYS` (percentages, except the integer counts IDSW, FP, FN, GT_IDs, IDs).

    Raises
    ------
    ValueError
        If a class is not evaluable, a GT or result file is missing, or TrackEval rejects the
        input (its message is passed on).
    """
    import trackeval  # lazy: the ``eval`` extra

    classes = [c.lower() for c in classes]
    bad = [c for c in classes if c not in KITTI_CLASSES]
    if bad or not classes:
        raise ValueError(f"classes must be a non-empty subset of {KITTI_CLASSES}, got {classes}")
    if not seqs:
        raise ValueError("seqs is empty: nothing to evaluate")
    results_dir, label_dir = Path(results_dir), Path(label_dir)
    for seq, _ in seqs:
        for f, what in ((label_dir / f"{seq}.txt", "ground-truth"),
                        (results_dir / "data" / f"{seq}.txt", "result")):
            if not f.is_file():
                raise ValueError(f"{what} file {str(f)!r} for sequence {seq} does not exist")

    with tempfile.TemporaryDirectory(prefix="fusionmot_trackeval_") as tmp:
        tmp = Path(tmp)
        gt = tmp / "gt"
        (gt / "label_02").mkdir(parents=True)
        for seq, _ in seqs:
            _link(label_dir / f"{seq}.txt", gt / "label_02" / f"{seq}.txt")
        write_seqmap(gt / "evaluate_tracking.seqmap.fusionmot", seqs)
        trackers = tmp / "trackers"
        (trackers / "tracker" / "data").mkdir(parents=True)
        for seq, _ in seqs:
            _link(results_dir / "data" / f"{seq}.txt", trackers / "tracker" / "data" / f"{seq}.txt")

        eval_config = {
            "USE_PARALLEL": False, "BREAK_ON_ERROR": True, "LOG_ON_ERROR": None,
            "PRINT_RESULTS": False, "PRINT_ONLY_COMBINED": True, "PRINT_CONFIG": False,
            "TIME_PROGRESS": False, "DISPLAY_LESS_PROGRESS": True, "OUTPUT_SUMMARY": False,
            "OUTPUT_EMPTY_CLASSES": False, "OUTPUT_DETAILED": False, "PLOT_CURVES": False,
        }
        dataset_config = {
            "GT_FOLDER": str(gt), "TRACKERS_FOLDER": str(trackers),
            "OUTPUT_FOLDER": str(tmp / "out"), "TRACKERS_TO_EVAL": ["tracker"],
            "CLASSES_TO_EVAL": list(classes), "SPLIT_TO_EVAL": "fusionmot",
            "PRINT_CONFIG": False,
        }
        captured = io.StringIO()
        with _numpy_compat(), contextlib.redirect_stdout(captured):
            try:
                evaluator = trackeval.Evaluator(eval_config)
                dataset = trackeval.datasets.Kitti2DBox(dataset_config)
                metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(),
                           trackeval.metrics.Identity()]  # Count() is always added
                output, _ = evaluator.evaluate([dataset], metrics)
            except trackeval.utils.TrackEvalException as exc:
                raise ValueError(f"TrackEval rejected the input: {exc}") from exc
        log.debug("trackeval output:\n%s", captured.getvalue())

    res = output["Kitti2DBox"]["tracker"]
    if not isinstance(res, dict) or "COMBINED_SEQ" not in res:  # pragma: no cover
        raise ValueError(f"TrackEval failed: {res!r}")
    table = {cls: _summarise(res["COMBINED_SEQ"][cls]) for cls in classes}
    if per_sequence is not None:
        for seq, _ in seqs:
            per_sequence[seq] = {cls: _summarise(res[seq][cls]) for cls in classes}
    return table


def _summarise(r: dict[str, Any]) -> dict[str, float]:
    """TrackEval's per-class result dict -> the :data:`METRIC_KEYS` row (percentages)."""
    h, c, i, n = r["HOTA"], r["CLEAR"], r["Identity"], r["Count"]
    return {
        "HOTA": 100.0 * float(np.mean(h["HOTA"])),
        "DetA": 100.0 * float(np.mean(h["DetA"])),
        "AssA": 100.0 * float(np.mean(h["AssA"])),
        "LocA": 100.0 * float(np.mean(h["LocA"])),
        "MOTA": 100.0 * float(c["MOTA"]),
        "MOTP": 100.0 * float(c["MOTP"]),
        "IDF1": 100.0 * float(i["IDF1"]),
        "IDSW": int(c["IDSW"]),
        "FP": int(c["CLR_FP"]),
        "FN": int(c["CLR_FN"]),
        "GT_IDs": int(n["GT_IDs"]),
        "IDs": int(n["IDs"]),
    }


def _fmt(key: str, value: Any) -> str:
    if isinstance(value, int):
        return str(value)
    return f"{value:.2f}"


def format_table(table: dict[str, dict[str, float]], keys: Sequence[str] = METRIC_KEYS) -> str:
    """Render ``{class: {metric: value}}`` as a GitHub markdown table."""
    keys = [k for k in keys if any(k in row for row in table.values())]
    lines = ["| class | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for cls, row in table.items():
        cells = [_fmt(k, row[k]) if k in row else "" for k in keys]
        lines.append(f"| {cls.capitalize()} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_metrics(path: str | Path, table: dict[str, Any], **extra: Any) -> None:
    """Write the table (and any extra JSON-serialisable fields) to ``path`` as JSON."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"metrics": table, **extra}
    path.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")
