"""Replay the demo's sensor data through tracker variants: Table II misses per setting.

``fusionmot demo`` spends almost all of its time simulating and processing sensors (rendering
and the CNN, ray casting, clustering); the tracker takes about 1 %. To compare tracker settings
on many seeds, this script simulates each seed once with the demo's own random streams
(:class:`fusionmot.apps.demo.DemoSensors`), caches the fused tracker's inputs, and then runs
the fused tracker of every variant on them. The baseline is the scenario's own ``tracker:``
section, so its row reproduces ``fusionmot demo --seed N`` exactly.

A variant is a comma-separated list of ``key=value`` overrides of that section, with dotted
keys for nested entries (values are YAML)::

    .venv/bin/python benchmarks/tracker_replay.py --camera noise --seeds 0-9 \\
        --variant "per_class.car.lidar_axis_sigma=0.02" --variant "class_mismatch_cost=0"

It prints, per variant, the Table II cells missed (fused RMSE not below the paper's) per seed
and in total, and the mean fused RMSE (pos / psi / v / omega) of each agent over the seeds
(``--cells`` adds the misses of each agent and quantity).

The cache (``--cache``, default ``runs/replay_cache``) holds the sensor data only, keyed by
scenario, camera and seed: rebuild it (``--rebuild``) after changing the sensor models, the
LiDAR front end, the detector or the scenario's agents. The scenario's ``tracker:`` section is
read afresh on every run.
"""

from __future__ import annotations

import argparse
import copy
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fusionmot import Tracker, TrackerConfig
from fusionmot.apps.demo import DemoSensors
from fusionmot.config import load_yaml
from fusionmot.eval.state import PAPER_TABLE_II, QUANTITIES, StateEvaluator, beats_paper
from fusionmot.sim.scenario import scenario_path

CACHE_VERSION = 2  # 2: CNN detections carry other_scores (co-located peaks of other classes)


def parse_seeds(text: str) -> list[int]:
    """``"0-4,7"`` -> ``[0, 1, 2, 3, 4, 7]``."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    return out


def apply_overrides(section: dict[str, Any], spec: str) -> dict[str, Any]:
    """Copy of ``section`` with ``key.sub=value,...`` applied (values parsed as YAML)."""
    out = copy.deepcopy(section)
    for item in filter(None, (p.strip() for p in spec.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"variant item {item!r} is not key=value")
        node = out
        *path, leaf = key.strip().split(".")
        for name in path:
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise ValueError(f"variant key {key!r}: {name!r} is not a mapping")
        node[leaf] = yaml.safe_load(value)
    return out


def sensor_frames(scenario: str, camera: str, seed: int, cache: Path,
                  rebuild: bool) -> tuple[list[tuple[Any, ...]], dict[str, Any], float]:
    """The fused tracker's inputs per frame ``(t, ego, truth, lidar, camera, visible)``, the
    scenario's ``tracker:`` section and the demo's match gate.

    The sensor data comes from the cache if there; the ``tracker:`` section is always read
    from the scenario file as it is now, so that editing it needs no ``--rebuild``."""
    path = cache / f"{Path(scenario).stem}_{camera}_{seed}_v{CACHE_VERSION}.pkl"
    if path.exists() and not rebuild:
        with path.open("rb") as fh:
            frames, _, gate = pickle.load(fh)
    else:
        sensors = DemoSensors(scenario, seed, camera)
        frames = [(sf.frame.t, sf.frame.ego, sf.frame.truth, sf.lidar, sf.camera, sf.visible)
                  for sf in sensors.frames()]
        gate = sensors.demo_config.match_gate
        cache.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            pickle.dump((frames, {}, gate), fh)
    section = load_yaml(scenario_path(scenario)).get("tracker") or {}
    return frames, section, gate


def replay(frames: list[tuple[Any, ...]], config: TrackerConfig, gate: float) -> Any:
    """Run one fused tracker over cached frames; the state-estimation result."""
    tracker, ev = Tracker(config), StateEvaluator(gate=gate)
    for t, ego, truth, lidar, camera, visible in frames:
        ev.add_frame(t, truth, tracker.step(t, ego, lidar=lidar, camera=camera), visible)
    return ev.result()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--camera", choices=("cnn", "noise"), default="noise")
    parser.add_argument("--seeds", default="0-4", help="e.g. 0-9 or 0,2,5 (default 0-4)")
    parser.add_argument("--variant", action="append", default=[],
                        help="comma-separated key=value overrides of the tracker section")
    parser.add_argument("--cache", default="runs/replay_cache")
    parser.add_argument("--rebuild", action="store_true", help="re-simulate cached seeds")
    parser.add_argument("--cells", action="store_true",
                        help="also print, per variant, the misses of each agent and quantity")
    args = parser.parse_args(argv)

    seeds = parse_seeds(args.seeds)
    data = {s: sensor_frames(args.scenario, args.camera, s, Path(args.cache), args.rebuild)
            for s in seeds}
    section = data[seeds[0]][1]
    agents = list(PAPER_TABLE_II)
    print(f"tracker replay: scenario {args.scenario}, camera {args.camera}, seeds {args.seeds}")
    print("| variant | misses per seed | total | " + " | ".join(agents) + " |")
    print("|---|---|---|" + "---|" * len(agents))
    cell_rows: list[tuple[str, dict[str, dict[str, int]]]] = []
    for spec in ["", *args.variant]:
        cfg = TrackerConfig.from_mapping({"tracker": apply_overrides(section, spec)})
        misses, rmse = [], {a: [] for a in agents}
        cell_misses = {a: dict.fromkeys(QUANTITIES, 0) for a in agents}
        for s in seeds:
            frames, _, gate = data[s]
            res = replay(frames, cfg, gate)
            beats = beats_paper(res)
            misses.append(sum(not ok for v in beats.values() for ok in v.values()))
            for a, row in beats.items():
                for q, ok in row.items():
                    cell_misses[a][q] += not ok
            for a in agents:
                st = res.agents[a].stats if a in res.agents else None
                rmse[a].append([st[q].rmse if st else np.nan for q in QUANTITIES])
        cells = " | ".join(
            "/".join(f"{v:.3g}" for v in np.nanmean(np.array(rmse[a]), axis=0)) for a in agents
        )
        print(f"| {spec or 'baseline'} | {' '.join(map(str, misses))} | {sum(misses)} | "
              f"{cells} |", flush=True)
        if args.cells:
            cell_rows.append((spec or "baseline", cell_misses))
    print("agent cells: mean fused RMSE over the seeds, pos [m] / psi [deg] / v [m/s] / "
          "omega [deg/s]")
    for spec, cell_misses in cell_rows:
        print(f"misses per agent over {len(seeds)} seeds, {spec} (pos / psi / v / omega): "
              + ", ".join(f"{a} {'/'.join(str(cell_misses[a][q]) for q in QUANTITIES)}"
                          for a in agents if any(cell_misses[a].values())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
