"""Scenario test with known ground truth (see tracking_scenario.py for the scene).

A turning ego, a turning car, a cyclist and a pedestrian; noisy LiDAR and camera with misses,
an occlusion, over-clustering fragments, heading flips and false alarms. Three seeds are run
in each mode. The main scene's LiDAR returns box centres plus noise (so the tracker's
visible-surface correction is switched off there); :func:`test_visible_surface_correction`
runs the same scene with centroids of face hits. Errors are taken over the frames after the
first second (the warm-up in which speed and yaw rate converge from their zero initialisation).

Thresholds are derived from the simulated noise, never tuned to the results: the filter must
beat the raw sensor it relies on for position and heading, and naive estimators that difference
raw measurements: speed and yaw rate over ``TAU_RATE = 1 s``, the LiDAR-only heading as the
direction of a ``TAU_HEADING = 0.3 s`` displacement. For a measurement noise of std ``s`` a
difference over ``tau`` has error std ``sqrt(2) s / tau`` (a heading from a displacement:
that over the distance travelled, ``speed * tau``). The naive estimators' lag errors during
manoeuvres are not counted, which only makes the thresholds stricter.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tracking_scenario import generate

from fusionmot import Tracker, TrackerConfig
from fusionmot.config import CONFIG_DIR

SEEDS = (0, 1, 2)
WARMUP = 1.0
TAU_RATE = 1.0
TAU_HEADING = 0.3
MATCH_RADIUS = 2.0
CONFIGS = {
    "fused": CONFIG_DIR / "default.yaml",
    "lidar": CONFIG_DIR / "lidar_only.yaml",
    "camera": CONFIG_DIR / "camera_only.yaml",
}


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


@dataclasses.dataclass
class RunResult:
    errors: dict[str, list[np.ndarray]]  # object -> state errors after the warm-up
    ids: dict[str, set[int]]  # object -> confirmed track ids that followed it
    frames_after_warmup: int
    confirmed_ids: set[int]
    raw_lidar: dict[str, list[np.ndarray]]
    raw_camera: dict[str, list[np.ndarray]]
    speed: dict[str, list[float]]


def no_surface(config: TrackerConfig) -> TrackerConfig:
    """The config with the LiDAR visible-surface correction off for every class."""
    return config.replace(
        per_class={
            c: dataclasses.replace(p, lidar_surface_offset=0.0) for c, p in config.per_class.items()
        }
    )


def run(config: TrackerConfig, seed: int, lidar_surface: bool = False) -> RunResult:
    frames = generate(seed, lidar_surface=lidar_surface)
    names = list(frames[0].truth)
    tracker = Tracker(config)
    res = RunResult({n: [] for n in names}, {n: set() for n in names}, 0, set(),
                    {n: [] for n in names}, {n: [] for n in names}, {n: [] for n in names})
    for fr in frames:
        out = tracker.step(fr.t, fr.ego, fr.lidar, fr.camera)
        res.confirmed_ids |= {trk.id for trk in out}
        for n in names:
            if n in fr.lidar_err:
                res.raw_lidar[n].append(fr.lidar_err[n])
            if n in fr.camera_err:
                res.raw_camera[n].append(fr.camera_err[n])
        if fr.t < WARMUP - 1e-9:
            continue
        res.frames_after_warmup += 1
        for n, gt in fr.truth.items():
            res.speed[n].append(gt[3])
            if not out:
                continue
            d = [np.hypot(*(trk.state[:2] - gt[:2])) for trk in out]
            k = int(np.argmin(d))
            if d[k] < MATCH_RADIUS:
                err = out[k].state - gt
                err[2] = _wrap(err[2])
                res.errors[n].append(err)
                res.ids[n].add(out[k].id)
    return res


def rmse(errors: list[np.ndarray]) -> dict[str, float]:
    e = np.asarray(errors)
    return {
        "pos": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2))),
        "psi": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "v": float(np.sqrt(np.mean(e[:, 3] ** 2))),
        "omega": float(np.sqrt(np.mean(e[:, 4] ** 2))),
    }


@pytest.fixture(scope="module")
def results() -> dict[str, list[RunResult]]:
    return {
        mode: [run(no_surface(TrackerConfig.from_yaml(path)), seed) for seed in SEEDS]
        for mode, path in CONFIGS.items()
    }


def _pooled(runs: list[RunResult], attr: str, name: str) -> list:
    return [x for r in runs for x in getattr(r, attr)[name]]


@pytest.mark.parametrize("mode", list(CONFIGS))
def test_one_confirmed_track_per_object_keeps_its_id(results, mode):
    for r in results[mode]:
        for name, ids in r.ids.items():
            assert len(ids) == 1, f"{mode}: {name} followed by tracks {sorted(ids)}"
            # followed on (almost) every frame after the warm-up, the occlusion included
            assert len(r.errors[name]) >= 0.95 * r.frames_after_warmup, (mode, name)
        followers = set().union(*r.ids.values())
        false_tracks = r.confirmed_ids - followers
        # fused births need a camera-LiDAR pair: clutter never makes a confirmed track.
        # A single sensor cannot vouch for its births that way: allow one false track.
        assert len(false_tracks) <= (0 if mode == "fused" else 1), (mode, false_tracks)


@pytest.mark.parametrize("mode", list(CONFIGS))
def test_rmse_below_noise_derived_thresholds(results, mode):
    runs = results[mode]
    for name in runs[0].errors:
        got = rmse(_pooled(runs, "errors", name))
        limits = _limits(runs, name, mode)
        for key, limit in limits.items():
            assert got[key] < limit, f"{mode} {name} {key}: RMSE {got[key]:.4f} >= {limit:.4f}"


def test_fused_beats_single_modalities_on_position(results):
    pos = {
        mode: rmse([e for r in runs for errs in r.errors.values() for e in errs])["pos"]
        for mode, runs in results.items()
    }
    assert pos["fused"] < pos["lidar"], pos
    assert pos["fused"] < pos["camera"], pos


def test_heading_flip_handling_matters():
    """With flips ignored, flipped camera headings drag the heading estimates off."""
    base = no_surface(TrackerConfig())
    no_flip = base.replace(
        per_class={c: dataclasses.replace(p, heading_flip=False) for c, p in base.per_class.items()}
    )
    with_flip = rmse([e for s in SEEDS for e in run(base, s).errors["car"]])
    without = rmse([e for s in SEEDS for e in run(no_flip, s).errors["car"]])
    assert with_flip["psi"] < 0.75 * without["psi"], (with_flip, without)


def test_visible_surface_correction():
    """LiDAR centroids on the visible faces: the correction removes most of the bias."""
    on = [run(TrackerConfig(), s, lidar_surface=True) for s in SEEDS]
    off = [run(no_surface(TrackerConfig()), s, lidar_surface=True) for s in SEEDS]
    for name in ("car", "cyclist"):
        raw = np.asarray(_pooled(on, "raw_lidar", name))
        raw_pos = np.sqrt(np.mean(np.sum(raw**2, axis=1)))  # bias + noise of the raw centroids
        got_on = rmse(_pooled(on, "errors", name))["pos"]
        got_off = rmse(_pooled(off, "errors", name))["pos"]
        assert got_on < 0.5 * got_off, (name, got_on, got_off)
        assert got_on < 0.5 * raw_pos, (name, got_on, raw_pos)
        for r in on:
            assert len(r.ids[name]) == 1


def _limits(runs: list[RunResult], name: str, mode: str) -> dict[str, float]:
    """RMSE thresholds from the simulated noise (see the module docstring)."""
    lidar_raw = np.asarray(_pooled(runs, "raw_lidar", name))
    cam_raw = np.asarray(_pooled(runs, "raw_camera", name))
    pos_raw = (
        np.sqrt(np.mean(np.sum(cam_raw[:, :2] ** 2, axis=1)))
        if mode == "camera"
        else np.sqrt(np.mean(np.sum(lidar_raw**2, axis=1)))
    )
    cam_psi = np.sqrt(np.mean(cam_raw[:, 2] ** 2))
    speed = np.mean(_pooled(runs, "speed", name))
    out = {"pos": pos_raw, "v": np.sqrt(2) * pos_raw / TAU_RATE}
    if mode == "lidar":
        out["psi"] = np.sqrt(2) * pos_raw / (speed * TAU_HEADING)
        out["omega"] = np.sqrt(2) * out["psi"] / TAU_RATE
    else:
        out["psi"] = cam_psi
        out["omega"] = np.sqrt(2) * cam_psi / TAU_RATE
    return out


if __name__ == "__main__":  # print the RMSE table: .venv/bin/python tests/tracking/test_...py
    print("RMSE over seeds", SEEDS, "after", WARMUP, "s  (threshold in brackets)")
    print(f"{'mode':7s} {'object':11s} {'pos [m]':>16s} {'psi [deg]':>16s} {'v [m/s]':>16s} "
          f"{'omega [deg/s]':>16s}")
    for mode, path in CONFIGS.items():
        runs = [run(no_surface(TrackerConfig.from_yaml(path)), s) for s in SEEDS]
        for name in runs[0].errors:
            got, lim = rmse(_pooled(runs, "errors", name)), _limits(runs, name, mode)
            deg = {"psi": np.degrees(1.0), "omega": np.degrees(1.0)}
            cells = [f"{got[k] * deg.get(k, 1):7.3f} ({lim[k] * deg.get(k, 1):6.3f})"
                     for k in ("pos", "psi", "v", "omega")]
            print(f"{mode:7s} {name:11s} " + " ".join(f"{c:>16s}" for c in cells))
    for label, cfg in (("on", TrackerConfig()), ("off", no_surface(TrackerConfig()))):
        runs = [run(cfg, s, lidar_surface=True) for s in SEEDS]
        print(f"face-hit LiDAR, surface correction {label}: " + ", ".join(
            f"{n} pos {rmse(_pooled(runs, 'errors', n))['pos']:.3f} m" for n in runs[0].errors))
