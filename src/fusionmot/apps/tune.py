"""``fusionmot tune``: evaluate a grid of ``fusionmot kitti`` settings on the train split, on Ray.

::

    fusionmot tune --config configs/kitti.yaml --grid sweep.yaml --split train --out DIR

The grid file maps dotted keys into the config YAML to the values to try::

    tracker.per_class.car.camera_gate: [10, 20, 40]
    kitti.detectors.pointrcnn.birth_min_score.car: [0.9, 0.95]

Every point of the grid (their Cartesian product, or ``--samples K`` of its points drawn without
replacement with ``--seed``) is a copy of the config with those values set, built through the
same validated loaders as ``fusionmot kitti --config`` (:func:`fusionmot.apps.kitti.
config_from_mapping`): an unknown key or a bad value is an error naming the grid key. Each
point is one Ray task (``@ray.remote``, one CPU) that runs :func:`fusionmot.apps.kitti.run_kitti`
-- what ``fusionmot kitti`` runs, TrackEval included -- into a temporary folder and returns its
table. Ray runs on this machine (``ray.init(num_cpus=N)``) unless ``--address`` names a cluster,
whose workers must have fusionmot installed and see ``--data`` at the same path.

Outputs in ``--out``: ``results.csv`` and ``results.md`` (one row per point, best first by the
objective: ``mean.HOTA``, the mean of Car and Pedestrian HOTA, by default), ``best.yaml`` (the
best point's full config, for ``fusionmot kitti --config``) and ``tune.json`` (the settings and
every point's table).

Tuning reads the train split only: ``--split`` is ``train`` or a seqmap of train sequences, and
``val`` / ``all`` (whose labels are the held-out test) are refused before anything is read.

Ray is the ``tune`` extra (``pip install 'fusionmot[tune]'``), imported only here.
"""

from __future__ import annotations

import argparse
import copy
import csv
import itertools
import json
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import load_yaml
from .kitti import (
    DEFAULT_CONFIG,
    KITTI_DATA_ENV,
    config_from_mapping,
    kitti_data_dir,
    resolve_split,
    run_kitti,
)

__all__ = [
    "Grid",
    "Objective",
    "apply_overrides",
    "evaluate_point",
    "load_grid",
    "train_sequences",
    "add_arguments",
    "run",
    "run_tune",
]

log = logging.getLogger(__name__)

#: Metrics an objective may name, and whether higher is better.
OBJECTIVE_METRICS = {"HOTA": True, "DetA": True, "AssA": True, "LocA": True, "MOTA": True,
                     "MOTP": True, "IDF1": True, "IDSW": False, "FP": False, "FN": False}
#: The held-out splits, which tuning must never read.
_HELD_OUT = ("val", "all")
#: The per-class metrics of the markdown table (the CSV has them all).
_MD_METRICS = ("HOTA", "DetA", "AssA", "MOTA", "IDSW")


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "fusionmot tune runs on Ray, which is not installed: pip install 'fusionmot[tune]' "
            f"(the tune extra; {exc})"
        ) from exc
    return ray


# --------------------------------------------------------------------------------------------
# The grid
# --------------------------------------------------------------------------------------------


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of the config ``data`` with each dotted key of ``overrides`` set.

    Missing mappings on the way are created (a key the YAML leaves to the defaults); a key
    through a value that is not a mapping is a ValueError naming it.
    """
    out = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        *path, leaf = key.split(".")
        node = out
        for depth, name in enumerate(path):
            child = node.get(name)
            if child is None:
                child = node[name] = {}
            if not isinstance(child, dict):
                where = ".".join(path[: depth + 1])
                raise ValueError(f"grid key {key!r}: {where!r} is {child!r}, not a mapping")
            node = child
        node[leaf] = copy.deepcopy(value)
    return out


@dataclass(frozen=True)
class Grid:
    """The values to try per dotted key, in the grid file's order.

    Attributes
    ----------
    keys : tuple of str
    values : tuple of tuple
        ``values[i]`` are the values of ``keys[i]``.
    """

    keys: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]

    @property
    def size(self) -> int:
        """Number of points of the full grid."""
        return math.prod(len(v) for v in self.values)

    def points(self, samples: int | None = None, seed: int = 0) -> list[dict[str, Any]]:
        """Every point (``{key: value}``) in product order, or ``samples`` of them drawn
        without replacement with ``seed`` (kept in product order; all when ``samples``
        reaches the grid's size)."""
        if samples is None or samples >= self.size:
            return [dict(zip(self.keys, combo, strict=True))
                    for combo in itertools.product(*self.values)]
        if samples < 1:
            raise ValueError(f"--samples must be >= 1, got {samples}")
        rng = np.random.default_rng(seed)
        shape = [len(v) for v in self.values]
        flat = sorted(int(i) for i in rng.choice(self.size, size=samples, replace=False))
        return [
            {k: v[int(j)] for k, v, j in zip(self.keys, self.values,
                                             np.unravel_index(i, shape), strict=True)}
            for i in flat
        ]


def load_grid(path: str | Path, base: Mapping[str, Any]) -> Grid:
    """Read a grid file and check every value of every key against the config ``base``.

    Raises
    ------
    ValueError
        If the file is not a mapping of dotted keys to non-empty lists, or a key is unknown
        or a value invalid (the message names the key and the value).
    """
    data = load_yaml(path)
    if not isinstance(data, dict) or not data:
        raise ValueError(f"grid file {str(path)!r} must map dotted config keys to lists of "
                         "values, e.g. 'tracker.per_class.car.camera_gate: [10, 20]'")
    keys, values = [], []
    for key, vals in data.items():
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            raise ValueError(f"grid file {str(path)!r}: key {key!r} is not a dotted config key")
        if not isinstance(vals, list) or not vals:
            raise ValueError(f"grid key {key!r} must list the values to try, got {vals!r}")
        if key.split(".")[0] not in ("tracker", "kitti"):
            raise ValueError(f"grid key {key!r}: unknown section {key.split('.')[0]!r}; "
                             "keys start with 'tracker.' or 'kitti.'")
        for value in vals:
            try:
                config_from_mapping(apply_overrides(base, {key: value}), "config")
            except ValueError as exc:
                raise ValueError(f"grid key {key!r} = {value!r}: {exc}") from None
        keys.append(key)
        values.append(tuple(vals))
    return Grid(tuple(keys), tuple(values))


# --------------------------------------------------------------------------------------------
# The objective and the split
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Objective:
    """What the points are ranked by: ``CLASS.METRIC`` or ``mean.METRIC`` (the mean over the
    evaluated classes); a bare ``METRIC`` is ``mean.METRIC``."""

    cls: str
    metric: str

    @classmethod
    def parse(cls, text: str) -> Objective:
        """Parse ``--objective`` (ValueError naming the choices)."""
        from ..eval.kitti import KITTI_CLASSES

        where, _, metric = text.rpartition(".")
        where = where or "mean"
        if metric not in OBJECTIVE_METRICS or where not in ("mean", *KITTI_CLASSES):
            raise ValueError(
                f"--objective must be CLASS.METRIC with CLASS one of {('mean', *KITTI_CLASSES)} "
                f"and METRIC one of {tuple(OBJECTIVE_METRICS)}, got {text!r}"
            )
        return cls(where, metric)

    @property
    def name(self) -> str:
        return f"{self.cls}.{self.metric}"

    @property
    def higher_is_better(self) -> bool:
        return OBJECTIVE_METRICS[self.metric]

    def value(self, table: Mapping[str, Mapping[str, float]]) -> float:
        """The objective of one point's ``{class: {metric: value}}`` table."""
        if self.cls == "mean":
            if not table:
                raise ValueError("no evaluated class to average")
            return float(np.mean([row[self.metric] for row in table.values()]))
        if self.cls not in table:
            raise ValueError(f"objective {self.name!r}: class {self.cls!r} was not evaluated "
                             f"(evaluated: {sorted(table)})")
        return float(table[self.cls][self.metric])


def train_sequences(data: Path, split: str) -> tuple[list[tuple[str, int]], str]:
    """The sequences of ``split``: ``train`` or a seqmap file of train sequences only.

    Raises
    ------
    ValueError
        For ``val`` or ``all`` (held out from tuning) and for a seqmap with a sequence outside
        the train split (named).
    """
    if split in _HELD_OUT:
        raise ValueError(
            f"--split {split!r} is refused: tuning reads the train split only (the labels of "
            "val are the held-out test); use --split train or a seqmap of train sequences"
        )
    train = resolve_split(data, "train")[0]
    if split == "train":
        return train, "train"
    seqs, name = resolve_split(data, split)
    outside = [s for s, _ in seqs if s not in dict(train)]
    if outside:
        raise ValueError(f"--split {split!r} has sequences outside the train split: {outside}; "
                         "tuning reads the train split only")
    return seqs, name


# --------------------------------------------------------------------------------------------
# One point, and all of them on Ray
# --------------------------------------------------------------------------------------------


def evaluate_point(
    config: Mapping[str, Any],
    data: str,
    seqs: list[tuple[str, int]],
    split_name: str,
    detector: str,
    use_2d: bool,
) -> dict[str, Any]:
    """Run ``fusionmot kitti`` (:func:`~fusionmot.apps.kitti.run_kitti`) with the config
    ``config`` (plain data) in a temporary folder; its ``{class: {metric: value}}`` table and
    the seconds spent inside the tracker."""
    tracker_cfg, run_cfg = config_from_mapping(config, "grid point")
    with tempfile.TemporaryDirectory(prefix="fusionmot_tune_") as tmp:
        info = run_kitti(data, seqs, split_name, detector, tracker_cfg, run_cfg, Path(tmp),
                         use_2d=use_2d)
    return {"metrics": info["metrics"], "tracker_seconds": info["tracker_seconds"]}


def _ray_points(
    ray: Any, configs: list[dict[str, Any]], args: tuple[Any, ...], progress: bool
) -> list[dict[str, Any]]:
    """:func:`evaluate_point` of every config as Ray tasks (one CPU each), in config order;
    a tqdm bar counts the finished points."""
    from tqdm import tqdm

    task = ray.remote(num_cpus=1)(evaluate_point)
    pending = {task.remote(cfg, *args): k for k, cfg in enumerate(configs)}
    results: list[dict[str, Any] | None] = [None] * len(configs)
    with tqdm(total=len(configs), desc="tune", unit="point", disable=not progress) as bar:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                results[pending.pop(ref)] = ray.get(ref)
                bar.update(1)
    return [r for r in results if r is not None]


def run_tune(
    config_path: str | Path | None,
    grid_path: str | Path,
    data: str | Path,
    split: str,
    out: str | Path,
    detector: str = "pointrcnn",
    use_2d: bool = False,
    samples: int | None = None,
    seed: int = 0,
    objective: str = "mean.HOTA",
    num_cpus: int | None = None,
    address: str | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Evaluate the grid (module docstring) and write the outputs; the rows, best first.

    Every input is checked (split, config, grid, objective) before Ray starts.
    """
    seqs, split_name = train_sequences(Path(data), split)
    data = Path(data).resolve()  # the Ray workers' working directory may differ
    target = Objective.parse(objective)
    config_path = Path(config_path) if config_path is not None else DEFAULT_CONFIG
    base = load_yaml(config_path)
    config_from_mapping(base, f"config file {str(config_path)!r}")
    grid = load_grid(grid_path, base)
    points = grid.points(samples, seed)
    configs = []
    for point in points:
        cfg = apply_overrides(base, point)
        try:
            config_from_mapping(cfg, "config")
        except ValueError as exc:  # values valid one by one, not together
            raise ValueError(f"grid point {point}: {exc}") from None
        configs.append(cfg)
    if num_cpus is not None and num_cpus < 1:
        raise ValueError(f"--num-cpus must be >= 1, got {num_cpus}")

    ray = _import_ray()
    started = not ray.is_initialized()
    if started:
        if address is not None:
            ray.init(address=address, logging_level=logging.WARNING)
        else:
            ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False,
                     logging_level=logging.WARNING)
    t0 = time.perf_counter()
    try:
        results = _ray_points(ray, configs, (str(data), seqs, split_name, detector, use_2d),
                              progress)
    finally:
        if started:
            ray.shutdown()
    seconds = time.perf_counter() - t0

    rows = []
    for k, (point, result) in enumerate(zip(points, results, strict=True)):
        rows.append({"point": k, "objective": target.value(result["metrics"]),
                     "params": point, "metrics": result["metrics"],
                     "tracker_seconds": result["tracker_seconds"]})
    sign = -1.0 if target.higher_is_better else 1.0
    rows.sort(key=lambda r: (sign * r["objective"], r["point"]))
    _write_outputs(Path(out), rows, grid, configs, target, {
        "config": str(config_path), "grid": str(grid_path), "data": str(data),
        "split": split_name, "sequences": [s for s, _ in seqs], "detector": detector,
        "use_2d": bool(use_2d), "grid_size": grid.size, "samples": samples, "seed": seed,
        "objective": target.name, "ray": address or f"local, {num_cpus or os.cpu_count()} CPUs",
        "seconds": seconds,
    })
    return rows


# --------------------------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------------------------


def _write_outputs(
    out: Path, rows: list[dict[str, Any]], grid: Grid, configs: list[dict[str, Any]],
    target: Objective, settings: dict[str, Any],
) -> None:
    """``results.csv``, ``results.md``, ``best.yaml`` and ``tune.json`` (module docstring)."""
    import yaml

    from ..eval.kitti import METRIC_KEYS

    out.mkdir(parents=True, exist_ok=True)
    classes = list(rows[0]["metrics"]) if rows else []
    with (out / "results.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["rank", "point", target.name, *grid.keys,
                         *(f"{c}.{m}" for c in classes for m in METRIC_KEYS)])
        for rank, r in enumerate(rows, 1):
            writer.writerow([rank, r["point"], r["objective"],
                             *(json.dumps(r["params"][k]) for k in grid.keys),
                             *(r["metrics"].get(c, {}).get(m, "") for c in classes
                               for m in METRIC_KEYS)])
    (out / "results.md").write_text(_markdown(rows, grid, classes, target, settings))
    best = rows[0]
    header = (f"# fusionmot tune: the best of {len(rows)} points by {target.name} = "
              f"{best['objective']:.4f} on {settings['split']} ({settings['detector']}"
              f"{', --use-2d' if settings['use_2d'] else ''});\n"
              f"# {settings['config']} with {json.dumps(best['params'])}\n")
    (out / "best.yaml").write_text(
        header + yaml.safe_dump(configs[best["point"]], sort_keys=False)
    )
    (out / "tune.json").write_text(json.dumps({**settings, "rows": rows}, indent=2) + "\n")


def _markdown(
    rows: list[dict[str, Any]], grid: Grid, classes: Sequence[str], target: Objective,
    settings: Mapping[str, Any],
) -> str:
    def cell(v: Any) -> str:
        return f"{v:.2f}" if isinstance(v, float) else str(v)

    cols = ["rank", target.name, *grid.keys,
            *(f"{c.capitalize()} {m}" for c in classes for m in _MD_METRICS)]
    lines = [
        f"# fusionmot tune: {len(rows)} points on {settings['split']} "
        f"({settings['detector']}), best first by {target.name}",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    for rank, r in enumerate(rows, 1):
        cells = [str(rank), f"{r['objective']:.3f}", *(json.dumps(r["params"][k])
                                                        for k in grid.keys)]
        cells += [cell(r["metrics"].get(c, {}).get(m, "")) for c in classes for m in _MD_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Define the ``fusionmot tune`` options (the CLI's help formatter appends defaults)."""
    parser.add_argument("--config", default=None,
                        help="the base YAML with 'tracker:' and 'kitti:' (default: the packaged "
                             "kitti.yaml)")
    parser.add_argument("--grid", required=True,
                        help="YAML mapping dotted config keys to the lists of values to try")
    parser.add_argument("--data", default=None,
                        help=f"KITTI folder (default: the {KITTI_DATA_ENV} environment variable)")
    parser.add_argument("--split", default="train",
                        help="train or a seqmap of train sequences (val and all are refused)")
    parser.add_argument("--out", default="runs/tune",
                        help="output folder: results.csv, results.md, best.yaml, tune.json")
    parser.add_argument("--detector", choices=("pointrcnn", "pvrcnn"), default="pointrcnn",
                        help="which published 3D detections to track")
    parser.add_argument("--use-2d", action="store_true",
                        help="also associate the RRC 2D detections (as fusionmot kitti --use-2d)")
    parser.add_argument("--samples", type=int, default=None,
                        help="evaluate this many random points of the grid instead of all")
    parser.add_argument("--seed", type=int, default=0, help="seed of --samples")
    parser.add_argument("--objective", default="mean.HOTA",
                        help="CLASS.METRIC to rank by (mean = over the evaluated classes)")
    parser.add_argument("--num-cpus", type=int, default=None,
                        help="CPUs of the local Ray instance (default: all of this machine's)")
    parser.add_argument("--address", default=None,
                        help="address of a running Ray cluster (default: start one locally)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot tune``: 0, or 2 with the reason on bad input or no Ray."""
    try:
        if args.split in _HELD_OUT:  # before anything is read
            train_sequences(Path("."), args.split)
        rows = run_tune(
            args.config, args.grid, kitti_data_dir(args.data), args.split, args.out,
            detector=args.detector, use_2d=args.use_2d, samples=args.samples, seed=args.seed,
            objective=args.objective, num_cpus=args.num_cpus, address=args.address,
            progress=not args.no_progress,
        )
    except (ValueError, ImportError) as exc:
        print(f"fusionmot tune: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    print((out / "results.md").read_text())
    best = rows[0]
    print(f"best point {best['point']} ({best['objective']:.3f}): {json.dumps(best['params'])}; "
          f"config {out / 'best.yaml'}")
    return 0
