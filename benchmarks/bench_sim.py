"""Speed of the simulator on one core: one whole scene of the demo, stage by stage.

The simulator issue asks that "a 20-second scene at 10 Hz simulates in well under a minute on
one core". This script simulates every frame of a scenario (default: the demo's ``urban``,
seed 0, 20 s at 10 Hz) the way ``fusionmot demo`` does, and times each stage:

* ``truth``: the world snapshot and ground truth of each frame (:meth:`Scenario.frame`);
* ``lidar <preset>``: the ray-cast scan (:meth:`LidarSimulator.scan`) with the demo's sensor
  (the paper's two Robosense M1) and with KITTI's HDL-64E;
* ``render <preset>``: the image the CNN sees (:func:`fusionmot.sim.render.render_image`);
* ``noise camera``: the detection-noise model (:meth:`CameraNoiseModel.detect_world`).

The baselines, measured in the same run on ``--baseline-frames`` frames spread over the scene
(each the fastest of 3 runs, but the slow no-culling LiDAR once), are

* the same ray caster without its beam culling (every beam tested against every object,
  which is what ``_UnitGrid.beams_for`` returning ``None`` means);
* the same renderer without its view culling (``_outside_view`` always False) and with its
  per-pixel rays rebuilt for every frame (the cache cleared), as before both existed.

Thread pools are limited to one thread before numpy is imported, and ``main`` pins the
process to one CPU. Timings are wall-clock (``time.perf_counter``), summed over the frames;
other users of a shared machine add to them. Run::

    .venv/bin/python benchmarks/bench_sim.py              # ~2 min on a quiet core
    .venv/bin/python benchmarks/bench_sim.py --json out.json
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
             "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):  # fmt: skip
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any  # noqa: E402
from unittest import mock  # noqa: E402

import numpy as np  # noqa: E402

from fusionmot.apps.demo import DemoConfig, _load_sections  # noqa: E402
from fusionmot.config import from_dict  # noqa: E402
from fusionmot.sim import lidar as sim_lidar  # noqa: E402
from fusionmot.sim import render as sim_render  # noqa: E402
from fusionmot.sim.camera import CameraNoiseConfig, CameraNoiseModel, camera_preset  # noqa: E402
from fusionmot.sim.render import render_image  # noqa: E402
from fusionmot.sim.scenario import Scenario, scenario_path  # noqa: E402

#: The issue's budget for one 20 s scene at 10 Hz [s] ("well under a minute").
BUDGET_S = 60.0


def _timed(fn: Callable[[Any], Any], worlds: list[Any], repeats: int = 1) -> float:
    """Seconds for ``fn`` over ``worlds``: the sum over frames of the fastest of ``repeats``
    runs (min-of-N filters out other users of a shared machine)."""
    total = 0.0
    for w in worlds:
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(w)
            best = min(best, time.perf_counter() - t0)
        total += best
    return total


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline-frames", type=int, default=20,
                        help="frames for the baselines, spread over the scene (default 20)")
    parser.add_argument("--json", help="also write the figures here")
    args = parser.parse_args(argv)
    if args.baseline_frames < 1:
        raise SystemExit(f"--baseline-frames must be >= 1, got {args.baseline_frames}")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    data = _load_sections(scenario_path(args.scenario))
    demo = from_dict(DemoConfig, data.get("demo") or {}, "demo")
    t0 = time.perf_counter()
    scenario = Scenario.from_mapping(data, seed=args.seed)
    frames = [scenario.frame(k) for k in range(len(scenario))]
    t_truth = time.perf_counter() - t0
    worlds = [f.world for f in frames]
    n = len(worlds)
    duration = frames[-1].t - frames[0].t + (frames[1].t - frames[0].t if n > 1 else 0.0)

    rows: list[tuple[str, float]] = [("truth", t_truth)]
    lidar_presets = [demo.lidar_sensor] + [p for p in ("HDL-64E",) if p != demo.lidar_sensor]
    sims = {p: sim_lidar.LidarSimulator(p) for p in lidar_presets}
    for p, sim in sims.items():
        rng = np.random.default_rng([args.seed, 1])
        rows.append((f"lidar {p}", _timed(lambda w, s=sim, r=rng: s.scan(w, rng=r), worlds)))
    calib = camera_preset(demo.cnn_camera)
    rng_r = np.random.default_rng([args.seed, 3])
    rows.append((f"render {demo.cnn_camera}",
                 _timed(lambda w: render_image(w, calib, rng=rng_r), worlds)))  # fmt: skip
    noise = CameraNoiseModel(
        camera_preset(demo.camera),
        from_dict(CameraNoiseConfig, data.get("camera_noise") or {}, "camera_noise"),
        rng=np.random.default_rng([args.seed, 2]),
    )
    rows.append(("noise camera", _timed(noise.detect_world, worlds)))
    times = dict(rows)
    total_cnn = t_truth + times[f"lidar {demo.lidar_sensor}"] + times[f"render {demo.cnn_camera}"]
    total_noise = t_truth + times[f"lidar {demo.lidar_sensor}"] + times["noise camera"]

    # baseline: the demo's LiDAR without beam culling, on the first frames
    k = min(args.baseline_frames, n)
    sim = sims[demo.lidar_sensor]
    base = worlds[:: max(1, n // k)][:k]  # spread over the scene
    culled = _timed(lambda w: sim.scan(w, rng=np.random.default_rng(0)), base, 3)
    with mock.patch.object(sim_lidar._UnitGrid, "beams_for", lambda self, box, margin: None):
        brute = _timed(lambda w: sim.scan(w, rng=np.random.default_rng(0)), base)
    r_fast = _timed(lambda w: render_image(w, calib, rng=0), base, 3)

    def render_uncached(w: Any) -> Any:
        sim_render._RAY_CACHE.clear()
        return render_image(w, calib, rng=0)

    with mock.patch.object(sim_render, "_outside_view", lambda *args, **kw: False):
        r_slow = _timed(render_uncached, base, 3)

    print(f"simulator speed: scenario {args.scenario}, seed {args.seed}, {n} frames "
          f"({duration:.1f} s of scene), one core")
    print("| stage | s per scene | ms per frame |")
    print("|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {t:.2f} | {1e3 * t / n:.1f} |")
    print(f"| **scene with images** (truth + lidar {demo.lidar_sensor} + render) | "
          f"**{total_cnn:.2f}** | {1e3 * total_cnn / n:.1f} |")
    print(f"| scene with the noise camera (truth + lidar {demo.lidar_sensor} + noise camera) | "
          f"{total_noise:.2f} | {1e3 * total_noise / n:.1f} |")
    print(f"budget (issue): {BUDGET_S:.0f} s per 20 s scene; scene with images: "
          f"{total_cnn / BUDGET_S:.2f} x budget")
    print(f"\nbaselines, {len(base)} frames spread over the scene (fastest of 3 runs each; "
          "the slow no-culling LiDAR once):")
    print("| stage | ms per frame | ratio |")
    print("|---|---|---|")
    print(f"| lidar {demo.lidar_sensor}, no beam culling (baseline) | {1e3 * brute / k:.1f} "
          "| 1.00 |")
    print(f"| lidar {demo.lidar_sensor}, beam culling (shipped) | {1e3 * culled / k:.1f} | "
          f"{brute / culled:.2f}x faster |")
    print(f"| render {demo.cnn_camera}, no view culling, rays per frame (baseline) | "
          f"{1e3 * r_slow / k:.1f} | 1.00 |")
    print(f"| render {demo.cnn_camera}, shipped | {1e3 * r_fast / k:.1f} | "
          f"{r_slow / r_fast:.2f}x faster |")
    if args.json:
        out = {"scenario": args.scenario, "seed": args.seed, "frames": n,
               "scene_s": duration, "stages_s": times, "scene_with_images_s": total_cnn,
               "scene_with_noise_camera_s": total_noise, "budget_s": BUDGET_S,
               "baseline": {"frames": k, "lidar_no_culling_ms": 1e3 * brute / k,
                            "lidar_culled_ms": 1e3 * culled / k,
                            "render_no_culling_ms": 1e3 * r_slow / k,
                            "render_ms": 1e3 * r_fast / k}}  # fmt: skip
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
