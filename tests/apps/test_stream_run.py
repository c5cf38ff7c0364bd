"""``StreamRun``: the loop of ``fusionmot track`` and ``fusionmot demo --async`` processes what a
plain ``StreamTracker`` processes, and outputs the tracks at the LiDAR (or rate) stamps."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot import CameraMeasurement, LidarMeasurement
from fusionmot.apps.demo import label_measurements
from fusionmot.apps.stream_run import Output, StreamRun, StreamSettings
from fusionmot.config import load_yaml
from fusionmot.sim.camera import camera_preset
from fusionmot.sim.scenario import Scenario, scenario_path
from fusionmot.sim.timing import SensorStream, TimingConfig
from fusionmot.tracking import StreamFrame, StreamTracker, TrackerConfig

#: Latencies wide enough, against max_delay 0.1 s, for late LiDAR and camera frames.
LATE = {"lidar": {"rate": 10.0, "latency": {"mean": 0.05, "std": 0.04, "min": 0.0}},
        "camera": {"rate": 15.0, "phase": 0.013,
                   "latency": {"mean": 0.08, "std": 0.05, "min": 0.0}}}


def _messages(timing: TimingConfig, seed: int = 1, duration: float = 4.0) -> list[tuple]:
    """A simulated drive's messages in arrival order: (sensor, stamp, payload)."""
    data = load_yaml(scenario_path("urban"))
    scen = Scenario.from_mapping(data, seed=seed)
    out = []
    for m in SensorStream(scen, timing, seed=seed, lidar="RS-M1x2-fast",
                          camera=camera_preset("zed2i"), duration=duration, visibility=False):
        if m.sensor == "lidar":
            out.append(("lidar", m.stamp, label_measurements(m.scan)))
        elif m.sensor == "camera":
            out.append(("camera", m.stamp, m.detections))
        else:
            out.append(("odometry", m.stamp, (m.event.ego.v, m.event.ego.omega)))
    return out


@pytest.fixture(scope="module")
def config() -> TrackerConfig:
    return TrackerConfig.from_mapping({"tracker": load_yaml(scenario_path("urban"))["tracker"]})


@pytest.fixture(scope="module")
def late_messages() -> list[tuple]:
    return _messages(TimingConfig.from_mapping(LATE))


def _feed(target, messages):
    out = []
    for kind, t, payload in messages:
        if kind == "odometry":
            out += target.add_ego(t, *payload)
        else:
            out += getattr(target, f"add_{kind}")(t, payload)
    return out + (target.finish() if isinstance(target, StreamRun) else target.flush())


def _same_tracks(a, b) -> None:
    assert [t.id for t in a] == [t.id for t in b]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.state, y.state)
        np.testing.assert_array_equal(x.covariance, y.covariance)


@pytest.mark.parametrize("mode", ["fused", "camera", "lidar"])
def test_processes_what_the_tracker_processes(config, late_messages, mode) -> None:
    """Fed the same messages in arrival order, StreamRun's tracker processes the same frames
    with the same results as a StreamTracker releasing them itself, drops included."""
    cfg = config.replace(mode=mode)
    plain = _feed(StreamTracker(cfg, max_delay=0.1), late_messages)
    run = StreamRun(cfg, StreamSettings(max_delay=0.1))
    items = _feed(run, late_messages)
    frames = [f for f in items if isinstance(f, StreamFrame)]
    assert [(f.t, f.sensors) for f in frames] == [(f.t, f.sensors) for f in plain]
    for f, g in zip(plain, frames, strict=True):
        _same_tracks(f.tracks, g.tracks)
    plain_st = StreamTracker(cfg, max_delay=0.1)
    _feed(plain_st, late_messages)
    assert run.tracker.stats == plain_st.stats
    stats = run.tracker.stats
    if mode != "lidar":
        assert stats.late["camera"] > 0  # the latencies made some frames too late
    if mode == "fused":
        assert stats.late["lidar"] > 0 and stats.cross_births > 0
    # an output follows every LiDAR stamp the tracker processed, with that frame's tracks
    outputs = [o for o in items if isinstance(o, Output)]
    lidar = {f.t: f.tracks for f in frames if "lidar" in f.sensors}
    if mode != "camera":
        assert sorted(lidar) == [o.t for o in outputs]
        for o in outputs:
            _same_tracks(lidar[o.t], o.tracks)
    n_scans = sum(k == "lidar" for k, _, _ in late_messages)
    assert len(outputs) + run.missed_outputs == n_scans
    assert [o.t for o in outputs] == sorted(o.t for o in outputs)


def test_camera_only_outputs_at_the_lidar_stamps(config) -> None:
    """A camera-only tracker processes no LiDAR frame; its outputs at the LiDAR stamps are the
    tracks after every camera frame up to the stamp, predicted to it: what a StreamTracker fed
    in stamp order gives when flushed at each LiDAR stamp (no frame is late here)."""
    messages = _messages(TimingConfig(), seed=2, duration=3.0)
    cfg = config.replace(mode="camera")
    run = StreamRun(cfg, StreamSettings(max_delay=0.2))
    outputs = [o for o in _feed(run, messages) if isinstance(o, Output)]
    ref = StreamTracker(cfg, max_delay=0.2)
    expected = []
    for kind, t, payload in sorted(messages, key=lambda m: (m[1], m[0] == "lidar")):
        if kind == "odometry":
            ref.add_ego(t, *payload)
        elif kind == "camera":
            ref.add_camera(t, payload)
        else:
            ref.flush()
            expected.append((t, ref.tracks(t)))
    assert run.tracker.stats.late == {"lidar": 0, "camera": 0}
    assert run.tracker.stats.processed == {"lidar": 0, "camera": 45}
    assert [o.t for o in outputs] == [t for t, _ in expected]
    assert sum(len(o.tracks) for o in outputs) > 10  # the camera tracks are confirmed
    for o, (_, tracks) in zip(outputs, expected, strict=True):
        assert [t.id for t in o.tracks] == [t.id for t in tracks]
        for x, y in zip(o.tracks, tracks, strict=True):
            np.testing.assert_allclose(x.state, y.state, rtol=0, atol=1e-9)


def test_rate_outputs_and_future_drops() -> None:
    run = StreamRun(TrackerConfig(mode="fused"), StreamSettings(max_delay=0.1), rate=4.0)
    out = []
    for k in range(21):  # 0 .. 1 s, a car 20 m ahead
        t = 0.05 * k
        out += run.add_ego(t, 5.0, 0.0)
        out += run.add_lidar(t, [LidarMeasurement(20.0, 0.0)])
        out += run.add_camera(t, [CameraMeasurement(21.0, 0.0, 0.0, "car", 0.9)])
    out += run.add_lidar(50.0, [])  # a bad stamp, 49 s in the future
    out += run.finish()
    assert [o.t for o in out if isinstance(o, Output)] == [0.0, 0.25, 0.5, 0.75, 1.0]
    stats = run.tracker.stats
    assert stats.future["lidar"] == 1 and stats.received["lidar"] == 22
    assert stats.processed == {"lidar": 21, "camera": 21} and stats.synchronous == 21
    with pytest.raises(ValueError, match="rate"):
        StreamRun(rate=0.0)
    with pytest.raises(ValueError, match="stamp"):
        run.add_lidar(float("nan"), [])
