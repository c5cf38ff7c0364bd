"""Speed of the monocular detector on one core: each backend against eager torch, same run.

Part 1, backends (the default): :meth:`fusionmot.camera.MonoDetector.detect` end to end
(resize + normalise, network, decode, ego conversion) on the real KITTI frames of
``kitti/tracking/training/image_02`` of the shared data (``--data``, or
``$FUSIONMOT_SHARED_DATA``; 7 frames, 1242 x 375, each with its
sequence's ``calib``), shipped weights, default config except for what the row changes:

* ``torch``: eager torch (the detector's inference copy: BatchNorm folded, channels-last),
  the baseline every ratio refers to;
* ``onnx``: ``DetectorConfig(backend="onnx")``, ONNX Runtime's CPU provider, one intra-op
  thread (exported once into the cache: the export time is printed when it happens);
* ``torch bf16``: ``DetectorConfig(precision="bfloat16")``, the backbone in bfloat16 (fast
  only with AMX or AVX512-BF16; the header says whether this CPU has them);
* ``torch jit``: the inference copy traced, frozen and ``optimize_for_inference``-d;
* ``torch compile`` (``--compile``): ``torch.compile`` of the inference copy (the compile
  time is printed);
* with ``--flip``, the ``torch`` and ``onnx`` rows again with the flip test.

The backends are interleaved: each of ``--rounds`` rounds runs every backend on every frame
``--repeats`` times, so a burst of load from the machine's other users hits all of them.
The table gives the minimum and median over all those runs (frames pooled), the median
thread CPU time (``time.thread_time``: it leaves out the time the process waits for the CPU,
though not the cache misses other processes cause) and the ratio of each to the torch
row's. A second table splits the time into the stages of ``detect`` per
backend (medians of the per-stage minima over the frames): pre-processing
(:func:`~fusionmot.camera.preprocess.prepare_image`), network (``forward`` less the
pre-processing: ray channels, the network and the copy in and out), decoding
(:func:`~fusionmot.camera.targets.decode`) and ego conversion (``to_measurements``).

Part 2, ``--variants``: the older table on one rendered frame (the deployed input, the
network fed 1/3 and full resolution, the unfused network, flip test, bfloat16, the depth
refiner), see the rows printed.

Part 3, ``--recall N``: car / pedestrian / cyclist recall (within 40 / 25 / 30 m), car
precision and median car heading error of the ``torch``, ``onnx`` and ``torch bf16``
detectors on the same ``N`` held-out renders, by ``fusionmot eval-detector``'s protocol
(``--seed``, default 1000 as there).

``torch.set_num_threads(1)``, every BLAS/OpenMP pool limited to one thread before torch is
imported, the process pinned to one CPU. Wall-clock ``time.perf_counter``; the load average
(``os.getloadavg``) is printed before and after. Run::

    .venv/bin/python benchmarks/bench_camera.py --data ../shared/data
    .venv/bin/python benchmarks/bench_camera.py --data ../shared/data --flip --compile --variants
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from fusionmot.camera import DetectorConfig, MonoDetector  # noqa: E402
from fusionmot.camera.detector import native_bfloat16  # noqa: E402
from fusionmot.camera.preprocess import prepare_image  # noqa: E402
from fusionmot.camera.refine import DepthRefiner  # noqa: E402
from fusionmot.camera.targets import decode  # noqa: E402
from fusionmot.datasets.kitti import kitti_p2_calib, read_calib, read_image  # noqa: E402
from fusionmot.sim.scenes import render_sample  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("FUSIONMOT_SHARED_DATA", REPO.parent / "shared" / "data"))
KITTI = DEFAULT_DATA / "kitti" / "tracking" / "training"


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} CPUs"


def kitti_frames(root: Path) -> list[tuple[str, np.ndarray, Any]]:
    """``(name, image, CameraCalib)`` of every ``image_02/SSSS/FFFFFF.png`` under ``root``."""
    frames = []
    for path in sorted((root / "image_02").glob("*/*.png")):
        seq = path.parent.name
        image = read_image(path)
        calib = read_calib(root / "calib" / f"{seq}.txt").camera_calib(
            image.shape[1], image.shape[0]
        )
        frames.append((f"{seq}/{path.stem}", image, calib))
    return frames


def _runs(fn: Any, repeats: int, cpu: list[float] | None = None) -> list[float]:
    """Wall-clock seconds of ``repeats`` calls of ``fn``; their thread CPU times are appended
    to ``cpu`` if given."""
    out = []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        out.append(time.perf_counter() - t0)
        if cpu is not None:
            cpu.append(time.thread_time() - c0)
    return out


def _swap_net(det: MonoDetector, net: Any) -> MonoDetector:
    """``det`` running ``net`` (a callable like the inference copy) through the torch path."""
    det._net, det._net_backend, det._net_precision = net, "torch", det.config.precision
    return det


def build_backends(args: argparse.Namespace, frames: list[Any]) -> dict[str, MonoDetector]:
    """The detectors of part 1, one per row (see the module docstring)."""
    config = DetectorConfig()
    rows: dict[str, MonoDetector] = {"torch": MonoDetector.pretrained(config)}
    t0 = time.perf_counter()
    rows["onnx"] = MonoDetector.pretrained(dataclasses.replace(config, backend="onnx"))
    print(f"onnx backend ready in {time.perf_counter() - t0:.1f} s (export + session; cached "
          "after the first run)")  # fmt: skip
    rows["torch bf16"] = MonoDetector.pretrained(dataclasses.replace(config, precision="bfloat16"))
    jit = MonoDetector.pretrained(config)
    example = (torch.zeros(1, 3, 192, 640).contiguous(memory_format=torch.channels_last),
               torch.zeros(1, 2, 48, 160))  # fmt: skip
    with torch.inference_mode(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.optimize_for_inference(
            torch.jit.freeze(torch.jit.trace(jit._net, example))
        )
    rows["torch jit"] = _swap_net(jit, traced)
    if args.compile:
        comp = MonoDetector.pretrained(config)
        compiled = torch.compile(comp._net)
        _swap_net(comp, compiled)
        _, image, calib = frames[0]
        t0 = time.perf_counter()
        comp.detect(image, calib)
        print(f"torch.compile: first call (compilation) {time.perf_counter() - t0:.1f} s")
        rows["torch compile"] = comp
    if args.flip:
        for name in ("torch", "onnx"):
            det = rows[name]
            rows[f"{name} flip"] = MonoDetector.pretrained(
                dataclasses.replace(det.config, flip_test=True)
            )
    return rows


def _stage_times(det: MonoDetector, image: np.ndarray, calib: Any, repeats: int) -> dict:
    """Minimum time [s] of each stage of ``det.detect(image, calib)`` over ``repeats`` runs."""
    cfg, layout, dims = det.config, det.model.layout, det._dim_array
    prep = min(_runs(lambda: prepare_image(image, calib.P, det.f_net), repeats))
    fwd = min(_runs(lambda: det.forward(image, calib.P), repeats))
    out, P_net = det.forward(image, calib.P)
    dec_t = min(_runs(lambda: decode(out, P_net, layout, dims, cfg.threshold, cfg.top_k), repeats))
    dec = decode(out, P_net, layout, dims, cfg.threshold, cfg.top_k)
    ego = min(_runs(lambda: det.to_measurements(dec, calib), repeats))
    return {"prep": prep, "network": fwd - prep, "decode": dec_t, "ego": ego}


def bench_backends(args: argparse.Namespace) -> dict[str, Any]:
    """Part 1: the interleaved end-to-end table and the stage split."""
    frames = kitti_frames(KITTI)
    if not frames:
        raise SystemExit(f"no KITTI images under {KITTI / 'image_02'}")
    rows = build_backends(args, frames)
    print(f"{len(frames)} KITTI frames ({', '.join(n for n, _, _ in frames)}); {_load()}")
    for det in rows.values():  # warm-up: 1 s of each
        t_end = time.perf_counter() + 1.0
        while time.perf_counter() < t_end:
            for _, image, calib in frames:
                det.detect(image, calib)
    times: dict[str, list[float]] = {name: [] for name in rows}
    cpus: dict[str, list[float]] = {name: [] for name in rows}
    for _ in range(args.rounds):
        for name, det in rows.items():
            for _, image, calib in frames:
                times[name] += _runs(
                    lambda d=det, i=image, c=calib: d.detect(i, c), args.repeats, cpus[name]
                )
    # stage split: minimum over the repeats of each stage on each frame, median over frames
    stages: dict[str, dict[str, float]] = {}
    for name, det in rows.items():
        per = [_stage_times(det, image, calib, args.repeats) for _, image, calib in frames]
        stages[name] = {k: 1e3 * float(np.median([p[k] for p in per])) for k in per[0]}
    n_det = [len(rows["torch"].detect(image, calib)) for _, image, calib in frames]
    base_min, base_med = 1e3 * min(times["torch"]), 1e3 * float(np.median(times["torch"]))
    print(
        f"torch {torch.__version__}, torch.get_num_threads() = {torch.get_num_threads()}, "
        f"pinned to 1 CPU; {args.rounds} rounds x {args.repeats} runs x {len(frames)} frames "
        f"per row, interleaved; detections per frame {min(n_det)}-{max(n_det)}; native "
        f"bfloat16 (AMX / AVX512-BF16): {'yes' if native_bfloat16() else 'no'}; {_load()}"
    )
    base_cpu = 1e3 * float(np.median(cpus["torch"]))
    print(f"{'backend':<15}{'min ms':>8}{'median ms':>11}{'CPU ms':>8}{'x torch: min':>14}"
          f"{'median':>8}{'CPU':>6}  | stages (ms): prep / network / decode / ego")  # fmt: skip
    table = []
    for name in rows:
        lo, med = 1e3 * min(times[name]), 1e3 * float(np.median(times[name]))
        cpu = 1e3 * float(np.median(cpus[name]))
        s = stages[name]
        print(f"{name:<15}{lo:>8.1f}{med:>11.1f}{cpu:>8.1f}{lo / base_min:>14.2f}"
              f"{med / base_med:>8.2f}{cpu / base_cpu:>6.2f}  | {s['prep']:.1f} / "
              f"{s['network']:.1f} / {s['decode']:.2f} / {s['ego']:.2f}")  # fmt: skip
        table.append({"backend": name, "min_ms": lo, "median_ms": med, "cpu_median_ms": cpu,
                      "stages_ms": s})  # fmt: skip
    return {"frames": [n for n, _, _ in frames], "rows": table,
            "native_bfloat16": native_bfloat16(), "load_after": os.getloadavg()}  # fmt: skip


def _time(fn: Any, repeats: int) -> tuple[float, float, float]:
    # warm-up: at least 3 calls and 1 s
    t_end, n = time.perf_counter() + 1.0, 0
    while n < 3 or time.perf_counter() < t_end:
        fn()
        n += 1
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
    return 1e3 * min(walls), 1e3 * float(np.median(walls)), 1e3 * float(np.median(cpus))


def bench_variants(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Part 2: the input sizes, the unfused network, flip test, bfloat16 and the refiner, on
    one rendered KITTI-geometry frame (torch backend)."""
    if args.weights:
        det = MonoDetector.from_checkpoint(args.weights, refiner=DepthRefiner.pretrained())
    else:
        det = MonoDetector.pretrained()
    calib = kitti_p2_calib()
    image, _, _ = render_sample(calib, np.random.default_rng([1000, 0]))
    rows = []
    f_deployed = det.f_net
    fused = det._net
    plain = det.model.eval()
    config = det.config
    bf16 = dataclasses.replace(config, precision="bfloat16")
    fused_bf16 = det.model.inference_copy(torch.bfloat16)
    for name, f, net, cfg in (
        ("deployed", f_deployed, fused, config),
        ("1/3 res", calib.K[0, 0] / 3, fused, config),
        ("full res", calib.K[0, 0], fused, config),
        ("unfused", f_deployed, lambda image_t, rays: plain(image_t.contiguous(), rays), config),
        ("flip test", f_deployed, fused, dataclasses.replace(config, flip_test=True)),
        ("bf16", f_deployed, fused_bf16, bf16),
        ("flip bf16", f_deployed, fused_bf16, dataclasses.replace(bf16, flip_test=True)),
        ("refined", f_deployed, fused, dataclasses.replace(config, refine_depth=True)),
        ("flip bf16 r", f_deployed, fused_bf16,
         dataclasses.replace(bf16, flip_test=True, refine_depth=True)),
    ):  # fmt: skip
        # swapped in place (one detector, one set of weights); _net_precision follows the
        # config so that the detector does not rebuild the swapped-in network
        det.f_net, det.config = f, cfg
        _swap_net(det, net)
        chw, _ = prepare_image(image, calib.P, f)
        best, med, cpu = _time(lambda: det.detect(image, calib), args.repeats * 10)
        rows.append(
            {"input": name, "size": f"{chw.shape[2]}x{chw.shape[1]}", "min_ms": best,
             "median_ms": med, "cpu_ms": cpu}
        )  # fmt: skip
    det.f_net, det.config = f_deployed, config
    _swap_net(det, fused)
    n = len(det.detect(image, calib))
    base = rows[0]["min_ms"]
    print(f"\nvariants, torch backend, one rendered frame 1242x375 ({n} detections); "
          f"{args.repeats * 10} runs each; {_load()}")  # fmt: skip
    print(
        f"{'input':<12}{'net size':>10}{'min ms':>10}{'median ms':>11}{'CPU ms':>9}"
        f"{'x deployed':>12}"
    )
    for r in rows:
        print(
            f"{r['input']:<12}{r['size']:>10}{r['min_ms']:>10.1f}{r['median_ms']:>11.1f}"
            f"{r['cpu_ms']:>9.1f}{r['min_ms'] / base:>12.2f}"
        )
    return rows


def recall_check(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Part 3, ``--recall N``: ``fusionmot eval-detector --frames N --seed S``'s protocol
    (:func:`fusionmot.apps.eval_detector.sim_frames`, :func:`fusionmot.camera.evaluate.
    evaluate`) for each backend on the same rendered frames."""
    from fusionmot.apps.eval_detector import sim_frames
    from fusionmot.camera.evaluate import EvalConfig, evaluate

    cfg = EvalConfig(frames=args.recall, seed=args.seed)
    frames = list(sim_frames(cfg.frames, cfg.seed))
    configs = {"torch": DetectorConfig(), "onnx": DetectorConfig(backend="onnx"),
               "torch bf16": DetectorConfig(precision="bfloat16")}  # fmt: skip
    rows = []
    print(f"\nrecall, eval-detector protocol, {cfg.frames} renders of seed {cfg.seed}")
    print(f"{'backend':<12}{'car':>8}{'ped':>8}{'cyc':>8}{'car prec':>10}{'car head':>10}")
    for name, dcfg in configs.items():
        rep = evaluate(MonoDetector.pretrained(dcfg), frames, cfg)
        r, head = rep["recall"], rep["heading"]["car"]["median_err_deg_no_flips"]
        row = {"backend": name, **{c: r[c]["recall"] for c in ("car", "pedestrian", "cyclist")},
               "car_precision": rep["precision"]["car"]["precision"], "car_heading_deg": head}
        print(f"{name:<12}{row['car']:>8.4f}{row['pedestrian']:>8.4f}{row['cyclist']:>8.4f}"
              f"{row['car_precision']:>10.4f}{head:>10.2f}")  # fmt: skip
        rows.append(row)
    return rows


def main() -> None:
    global KITTI
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (part 1)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per frame and round")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    parser.add_argument("--flip", action="store_true", help="also the flip-test rows")
    parser.add_argument("--compile", action="store_true", help="also torch.compile (slow)")
    parser.add_argument("--variants", action="store_true", help="also part 2 (rendered frame)")
    parser.add_argument("--weights", help="checkpoint for part 2 (default: the shipped weights)")
    parser.add_argument("--recall", type=int, default=0, metavar="N",
                        help="also part 3: car recall per backend on N held-out renders")
    parser.add_argument("--seed", type=int, default=1000, help="seed of those renders")
    parser.add_argument("--json", help="write the tables as JSON here")
    args = parser.parse_args()
    KITTI = args.data / "kitti" / "tracking" / "training"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)
    print(_load())
    out: dict[str, Any] = {"threads": torch.get_num_threads(), "load_before": os.getloadavg()}
    out["backends"] = bench_backends(args)
    if args.variants:
        out["variants"] = bench_variants(args)
    if args.recall:
        out["recall"] = recall_check(args)
    print(_load())
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
