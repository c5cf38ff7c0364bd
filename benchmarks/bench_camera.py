"""Speed of the monocular detector on one core: the deployed input, the flip test, baselines.

One fixed rendered KITTI-geometry frame (1242 x 375, ``P2``) is detected end to end with
:meth:`fusionmot.camera.MonoDetector.detect` (resize + normalise, network, decode, ego
conversion). Rows (same weights, same process, same core):

(a) ``deployed``: the shipped network focal length ``f_net`` (KITTI / 2: a 640 x 192 input);
(b) ``1/3 res``: the same network fed a 416 x 128 input (``f_net`` = 721.5 / 3, the input size
    of the first shipped weights);
(c) ``full res``: the same network on the full-resolution 1248 x 384 input (``f_net`` = 721.5);
(d) ``unfused``: the deployed input through the plain eval-mode network, NCHW, BatchNorm kept:
    the baseline of the detector's inference copy (:meth:`fusionmot.camera.model.MonoNet.
    inference_copy`, BatchNorm folded, channels-last), which rows (a)-(c) and (e) use;
(e) ``flip test``: the deployed input with ``DetectorConfig(flip_test=True)``, the image and
    its mirror image in one batch of two, outputs averaged (:func:`fusionmot.camera.targets.
    merge_flipped`);
(f) ``bf16`` and (g) ``flip bf16``: rows (a) and (e) with ``DetectorConfig(precision=
    "bfloat16")``, the backbone and neck in bfloat16 (fast only on a CPU with AMX or
    AVX512-BF16; the header says whether this one has them);
(h) ``refined`` and (i) ``flip bf16 r``: rows (a) and (g) with ``DetectorConfig(refine_depth=
    True)``, the second stage (:class:`fusionmot.camera.refine.DepthRefiner`, float32) on a crop
    of the full-resolution frame for each detection (its cost grows with their number, given
    in the header).

(b) and (c) only time the network at other input sizes (their detections are meaningless: the
weights were trained at ``f_net``). ``torch.set_num_threads(1)``, every BLAS/OpenMP pool is
limited to one thread before torch is imported, and the process is pinned to one CPU.
Timings are ``time.perf_counter`` wall-clock: the table shows the minimum and the median
over ``--repeats`` runs (the machine is shared; min-of-N filters the other users), plus
``time.thread_time`` (CPU time of this thread). Run::

    .venv/bin/python benchmarks/bench_camera.py
    .venv/bin/python benchmarks/bench_camera.py --repeats 50 --weights runs/mono/best.pt
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from fusionmot.camera import MonoDetector  # noqa: E402
from fusionmot.camera.detector import native_bfloat16  # noqa: E402
from fusionmot.camera.preprocess import prepare_image  # noqa: E402
from fusionmot.camera.refine import DepthRefiner  # noqa: E402
from fusionmot.datasets.kitti import kitti_p2_calib  # noqa: E402
from fusionmot.sim.scenes import render_sample  # noqa: E402


def _time(fn, repeats: int) -> tuple[float, float, float]:
    # warm-up: at least 3 calls and 1 s (with 2 calls, the first row, the deployed network,
    # measured 28-29 ms in two of three runs where the slower unfused one measured 22-23 ms)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--weights", help="checkpoint (default: the shipped weights)")
    parser.add_argument("--json", help="write the table as JSON here")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)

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
    ):
        # swapped in place (one detector, one set of weights); _net_precision follows the
        # config so that the detector does not rebuild the swapped-in network
        det.f_net, det._net, det.config, det._net_precision = f, net, cfg, cfg.precision
        chw, _ = prepare_image(image, calib.P, f)
        best, med, cpu = _time(lambda: det.detect(image, calib), args.repeats)
        rows.append(
            {"input": name, "size": f"{chw.shape[2]}x{chw.shape[1]}", "min_ms": best,
             "median_ms": med, "cpu_ms": cpu}
        )  # fmt: skip
    det.f_net, det._net, det.config = f_deployed, fused, config
    det._net_precision = config.precision
    n = len(det.detect(image, calib))
    base = rows[0]["min_ms"]
    print(
        f"torch {torch.__version__}, torch.get_num_threads() = {torch.get_num_threads()}, "
        f"pinned to 1 CPU; {args.repeats} runs each; frame 1242x375 ({n} detections); "
        f"native bfloat16 (AMX / AVX512-BF16): {'yes' if native_bfloat16() else 'no'}"
    )
    print(
        f"{'input':<12}{'net size':>10}{'min ms':>10}{'median ms':>11}{'CPU ms':>9}"
        f"{'x deployed':>12}"
    )
    for r in rows:
        print(
            f"{r['input']:<12}{r['size']:>10}{r['min_ms']:>10.1f}{r['median_ms']:>11.1f}"
            f"{r['cpu_ms']:>9.1f}{r['min_ms'] / base:>12.2f}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"threads": torch.get_num_threads(), "native_bfloat16": native_bfloat16(),
                       "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
