"""Calibrate the camera CNN's per-detection uncertainty on a simulated scene.

The demo's ``cnn_sigma_scale`` (``configs/sim/urban.yaml``) scales the position and heading
standard deviations that :class:`fusionmot.camera.MonoDetector` attaches to each detection, so
that the EKF's noise model matches the errors the detector really makes. This script measures
those factors by moment matching on a scenario run that is *not* the demo's (noise seed 1 by
default; the demo scores seed 0):

* every frame is rendered at the CNN camera's geometry and detected;
* each detection is matched to the nearest visible agent of the same class within 2 m
  (ego ground plane, greedy by score);
* position: ``k_pos = sqrt(E[d_M^2] / 2)`` with ``d_M^2 = e^T S^-1 e``, ``S`` the detection's
  2x2 (x, y) covariance (``E[d_M^2] = 2`` for a calibrated 2-D Gaussian);
* heading: ``k_psi = sqrt(E[(e_psi / sigma_psi)^2])`` over the matched detections whose heading
  error is below 90 deg (front/back flips are handled by the tracker's flip logic, not by the
  variance); the robust (MAD) standard deviation of ``e_psi / sigma_psi`` is printed too, to
  show how much of ``k_psi`` is heavy tails;
* time correlation: a detector's errors on one object persist from frame to frame (it sees
  nearly the same image), so the filter, which assumes white noise, would average them away
  and trust the camera too much. As for the detection-noise model's AR(1) errors
  (``configs/sim/urban.yaml``, ``tracker:``), each factor is multiplied by
  ``sqrt((1 + rho) / (1 - rho))``, the variance inflation that makes an AR(1) error with
  lag-1 correlation ``rho`` weigh like white noise in a steady-state filter; ``rho`` is measured
  on the whitened errors of the same agent in consecutive frames.

The printed ``cnn_sigma_scale`` (per class, correlation included) is what the demo config takes.

Run (about a minute)::

    .venv/bin/python benchmarks/cnn_sigma_calibration.py [--seed 1] [--weights PATH] [--flip-test]
        [--refine-depth]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from fusionmot.apps.demo import DemoConfig, _load_sections
from fusionmot.camera import DetectorConfig, MonoDetector
from fusionmot.camera.evaluate import greedy_match
from fusionmot.camera.refine import DepthRefiner
from fusionmot.config import from_dict
from fusionmot.geometry import wrap_angle
from fusionmot.sim.camera import camera_preset
from fusionmot.sim.render import render_image
from fusionmot.sim.scenario import Scenario, scenario_path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="urban")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--weights", help="checkpoint (default: the shipped weights)")
    parser.add_argument("--gate", type=float, default=2.0, help="matching gate [m]")
    parser.add_argument("--flip-test", action="store_true",
                        help="detect with DetectorConfig(flip_test=True) (default: the "
                             "scenario's demo.cnn_flip_test)")
    parser.add_argument("--refine-depth", action="store_true",
                        help="detect with DetectorConfig(refine_depth=True) (default: the "
                             "scenario's demo.cnn_refine_depth)")
    args = parser.parse_args()

    data = _load_sections(scenario_path(args.scenario))
    scen = Scenario.from_mapping(data, seed=args.seed)
    demo_cfg = from_dict(DemoConfig, data.get("demo") or {}, "demo")
    calib = camera_preset(demo_cfg.cnn_camera)
    # the demo's own setting, so that its factors are measured on the detections it will scale
    flip_test = args.flip_test or demo_cfg.cnn_flip_test
    refine_depth = args.refine_depth or demo_cfg.cnn_refine_depth
    det_cfg = DetectorConfig(flip_test=flip_test, refine_depth=refine_depth)
    det = (MonoDetector.from_checkpoint(args.weights, det_cfg, DepthRefiner.pretrained())
           if args.weights else MonoDetector.pretrained(det_cfg))
    rng = np.random.default_rng([args.seed, 3])

    d2: dict[str, list[float]] = {}
    zpsi: dict[str, list[float]] = {}
    flips: dict[str, list[bool]] = {}
    # whitened errors per agent and frame, for the lag-1 correlation
    white: dict[str, dict[str, dict[int, tuple[np.ndarray, float | None]]]] = {}
    for k in range(len(scen)):
        f = scen.frame(k)
        dets = sorted(det.detect(render_image(f.world, calib, rng=rng), calib),
                      key=lambda m: -m.score)  # fmt: skip
        for cls in sorted({m.cls for m in dets}):
            mine = [m for m in dets if m.cls == cls]
            truth = [a for a in f.truth if a.cls == cls]
            pairs, _ = greedy_match([(m.x, m.y) for m in mine], [(a.x, a.y) for a in truth],
                                    args.gate)  # fmt: skip
            for d_i, g_i in pairs:
                m, best = mine[d_i], truth[g_i]
                if m.covariance is None:
                    continue
                e = np.array([m.x - best.x, m.y - best.y])
                w = np.linalg.solve(np.linalg.cholesky(m.covariance[:2, :2]), e)  # whitened
                d2.setdefault(cls, []).append(float(w @ w))
                epsi = float(wrap_angle(m.psi - best.psi))
                flipped = abs(epsi) > np.pi / 2
                flips.setdefault(cls, []).append(flipped)
                zp = None
                if not flipped:
                    zp = epsi / float(np.sqrt(m.covariance[2, 2]))
                    zpsi.setdefault(cls, []).append(zp)
                white.setdefault(cls, {}).setdefault(best.name, {})[k] = (w, zp)

    def lag1(cls: str) -> tuple[float, float]:
        """Lag-1 correlation of the whitened position and heading errors of one class."""
        num_p = den_p = num_h = den_h = 0.0
        for series in white.get(cls, {}).values():
            for k, (w, zp) in series.items():
                if k - 1 in series:
                    w0, zp0 = series[k - 1]
                    num_p += float(w @ w0)
                    den_p += 0.5 * float(w @ w + w0 @ w0)
                    if zp is not None and zp0 is not None:
                        num_h += zp * zp0
                        den_h += 0.5 * (zp * zp + zp0 * zp0)
        return (num_p / den_p if den_p else 0.0), (num_h / den_h if den_h else 0.0)

    def inflation(rho: float) -> float:
        rho = min(max(rho, 0.0), 0.95)
        return float(np.sqrt((1 + rho) / (1 - rho)))

    all_d2 = np.concatenate([np.asarray(v) for v in d2.values()])
    all_z = np.concatenate([np.asarray(v) for v in zpsi.values()])
    out = {
        "scenario": args.scenario, "seed": args.seed, "flip_test": flip_test,
        "matched": int(len(all_d2)),
        "k_pos": float(np.sqrt(all_d2.mean() / 2.0)),
        "k_psi": float(np.sqrt(np.mean(all_z**2))),
        "psi_robust_std": float(1.4826 * np.median(np.abs(all_z))),
        "per_class": {
            c: {
                "matched": len(d2[c]),
                "k_pos": float(np.sqrt(np.mean(d2[c]) / 2.0)),
                "k_psi": float(np.sqrt(np.mean(np.square(zpsi[c])))) if zpsi.get(c) else None,
                "flip_rate": float(np.mean(flips[c])),
                **dict(zip(("rho_pos", "rho_psi"), lag1(c), strict=True)),
            }
            for c in sorted(d2)
        },
    }  # fmt: skip
    print(json.dumps(out, indent=2))
    print("cnn_sigma_scale:")
    for c, st in out["per_class"].items():
        k_pos = st["k_pos"] * inflation(st["rho_pos"])
        k_psi = (st["k_psi"] or 1.0) * inflation(st["rho_psi"])
        print(f"  {c}: [{k_pos:.2f}, {k_psi:.2f}]")


if __name__ == "__main__":
    main()
