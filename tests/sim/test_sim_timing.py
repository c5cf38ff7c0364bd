"""Sensor timing: the scenario at any time, latency draws, the arrival-ordered event stream."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import truncnorm

from fusionmot.config import from_dict, load_yaml, packaged_config
from fusionmot.sim.camera import CameraNoiseModel, camera_preset
from fusionmot.sim.lidar import LidarSimulator
from fusionmot.sim.scenario import (
    AgentConfig,
    ClutterConfig,
    EgoConfig,
    Keyframe,
    Scenario,
    ScenarioConfig,
)
from fusionmot.sim.timing import (
    DEFAULT_TIMING,
    SENSORS,
    LatencyConfig,
    SensorStream,
    SensorTiming,
    TimingConfig,
    load_timing,
    schedule,
    sensor_events,
)


@pytest.fixture(scope="module")
def urban() -> Scenario:
    return Scenario.load("urban")


def _small(duration: float = 1.0) -> Scenario:
    """One ego, one car ahead, one parked car, for the sensor-stream tests."""
    return Scenario(ScenarioConfig(
        name="small", duration=duration, rate=10.0,
        ego=EgoConfig(profile=(Keyframe(t=0.0, v=5.0), Keyframe(t=1.0, v=6.0, omega_deg=5.0))),
        agents=(AgentConfig(name="car_1", kind="car", start=(14.0, 0.5), heading_deg=0.0,
                            profile=(Keyframe(t=0.0, v=4.0),)),),
        clutter=(ClutterConfig(kind="car", position=(10.0, -3.0)),),
    ))


# ----------------------------------------------------------------------------- any time


def test_frame_at_is_frame_k_at_frame_times(urban: Scenario) -> None:
    for k in (0, 1, 37, 100, 143, 200):
        a, b = urban.frame(k), urban.frame_at(k / 10.0)
        assert b.index == k and b.t == a.t
        for x, y in zip(a.truth, b.truth, strict=True):
            assert x.name == y.name
            np.testing.assert_allclose(y.state, x.state, atol=1e-9)
            assert (y.map_x, y.map_y) == pytest.approx((x.map_x, x.map_y), abs=1e-9)
        for o, p in zip(a.world.objects, b.world.objects, strict=True):
            assert o.id == p.id
            assert (p.box.x, p.box.y, p.box.z, p.box.psi) == pytest.approx(
                (o.box.x, o.box.y, o.box.z, o.box.psi), abs=1e-9)
        assert np.allclose([b.ego.v, b.ego.vy, b.ego.omega], [a.ego.v, a.ego.vy, a.ego.omega],
                           atol=1e-9)
        assert b.ego_pose == pytest.approx(a.ego_pose, abs=1e-9)
        assert b.ego_instant == a.ego_instant
    assert urban.frame_at(3.333).index == -1


def test_state_at_any_time_is_exact_for_constant_controls() -> None:
    """A constant turn is a circle, a speed ramp a parabola: exact at any time, on the grid
    or between its points."""
    v, w, a = 5.0, math.radians(20.0), 1.5
    scen = Scenario(ScenarioConfig(
        duration=3.0, rate=10.0,
        ego=EgoConfig(profile=(Keyframe(t=0.0, v=2.0), Keyframe(t=3.0, v=2.0 + a * 3.0))),
        agents=(AgentConfig(name="car_1", kind="car", start=(0.0, 0.0), heading_deg=0.0,
                            profile=(Keyframe(t=0.0, v=v, omega_deg=20.0),)),),
    ))
    R = v / w
    for t in (0.0, 0.0123, 0.5, 1.23456, 2.9999, 3.0):
        x, y, psi, vt, wt = scen.agent_state_at("car_1", t)
        assert (x, y, psi) == pytest.approx((R * math.sin(w * t), R * (1 - math.cos(w * t)),
                                             w * t), abs=1e-9)
        assert (vt, wt) == pytest.approx((v, w))
        ex, ey, _ = scen.ego_pose_at(t)
        assert (ex, ey) == pytest.approx((2.0 * t + 0.5 * a * t * t, 0.0), abs=1e-9)
        assert scen.ego_instant_at(t).v == pytest.approx(2.0 + a * t)
    with pytest.raises(ValueError, match="duration"):
        scen.frame_at(3.1)
    with pytest.raises(ValueError, match="unknown agent"):
        scen.agent_state_at("car_9", 1.0)


def _ctrv_static(p: np.ndarray, v: float, vy: float, w: float, T: float) -> np.ndarray:
    """The paper's ego-frame model for a static point (written out here)."""
    f1, f2 = p[0] - T * v, p[1] - T * vy
    c, s = math.cos(w * T), math.sin(w * T)
    return np.array([f1 * c + f2 * s, -f1 * s + f2 * c])


def test_ego_motion_between_any_stamps_compensates_static_objects(urban: Scenario) -> None:
    """A parked object, moved by ``ego_motion(t0, t1)``, lands where ``frame_at(t1)`` has it,
    for stamps of different sensors (inside the urban turn, where the yaw rate ramps)."""
    for t0, t1 in ((0.013, 0.1), (8.9, 9.013), (9.28, 9.3467), (12.0, 12.02)):
        a, b = urban.frame_at(t0), urban.frame_at(t1, since=t0)
        e = urban.ego_motion(t0, t1)
        assert (b.ego.v, b.ego.vy, b.ego.omega) == (e.v, e.vy, e.omega)
        for o, p in zip(a.world.objects, b.world.objects, strict=True):
            if o.moving:
                continue
            moved = _ctrv_static(np.array([o.box.x, o.box.y]), e.v, e.vy, e.omega, t1 - t0)
            assert moved == pytest.approx([p.box.x, p.box.y], abs=1e-9)
    assert urban.ego_motion(4.0, 4.0) == urban.ego_instant_at(4.0)
    with pytest.raises(ValueError, match="t1 >= t0"):
        urban.ego_motion(2.0, 1.0)


# ----------------------------------------------------------------------------- config


def test_default_timing_is_the_packaged_preset() -> None:
    data = load_yaml(packaged_config("async_timing"))
    assert TimingConfig.from_mapping(data["timing"]) == DEFAULT_TIMING
    assert load_timing(None) == DEFAULT_TIMING
    assert load_timing("urban") == DEFAULT_TIMING  # the urban scene has no timing: section
    t = DEFAULT_TIMING
    assert (t.lidar.rate, t.camera.rate, t.odometry.rate) == (10.0, 15.0, 50.0)
    assert (t.lidar.latency.mean, t.lidar.latency.std) == (0.05, 0.02)
    assert (t.camera.phase, t.camera.latency.mean, t.camera.latency.std) == (0.013, 0.1, 0.03)


def test_timing_section_of_a_scenario_file(tmp_path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("scenario: {name: s}\ntiming:\n  camera: {rate: 30.0, phase: 0.01, "
                    "latency: {mean: 0.2, std: 0.0, min: 0.1}}\n")
    t = load_timing(path)
    assert t.camera == SensorTiming(30.0, 0.01, LatencyConfig(0.2, 0.0, 0.1))
    assert t.lidar == DEFAULT_TIMING.lidar  # a sensor left out keeps its default
    assert load_timing({"timing": None}) == DEFAULT_TIMING


@pytest.mark.parametrize(("data", "match"), [
    ({"lidar": {"rate": 10.0, "jitter": 0.1}}, "jitter"),
    ({"radar": {"rate": 10.0}}, "radar"),
    ({"lidar": {"rate": 0.0}}, "rate"),
    ({"lidar": {"rate": 10.0, "phase": 0.1}}, "phase"),
    ({"camera": {"rate": 15.0, "latency": {"mean": 0.05, "min": 0.06}}}, "min"),
    ({"camera": {"rate": 15.0, "latency": {"mean": -0.1}}}, "mean"),
])
def test_bad_timing_raises(data, match) -> None:
    with pytest.raises(ValueError, match=match):
        TimingConfig.from_mapping(data)


def test_stamps() -> None:
    cam = SensorTiming(15.0, 0.013)
    s = cam.stamps(2.0)
    assert len(s) == 30 and s[0] == 0.013 and s[-1] == pytest.approx(0.013 + 29 / 15)
    assert len(SensorTiming(10.0).stamps(2.0)) == 21  # both ends in
    assert SensorTiming(10.0).stamps(0.0).tolist() == [0.0]


def test_latency_is_the_truncated_normal() -> None:
    lat = LatencyConfig(mean=0.05, std=0.02, min=0.03)
    x = lat.sample(40_000, rng=1)
    a = (0.03 - 0.05) / 0.02
    mean, std = truncnorm.mean(a, np.inf, 0.05, 0.02), truncnorm.std(a, np.inf, 0.05, 0.02)
    assert x.min() >= 0.03
    assert x.mean() == pytest.approx(mean, abs=4 * std / math.sqrt(len(x)))
    assert x.std() == pytest.approx(std, rel=0.02)
    np.testing.assert_array_equal(lat.sample(10, rng=1), lat.sample(10, rng=1))
    assert not np.array_equal(lat.sample(10, rng=1), lat.sample(10, rng=2))
    assert LatencyConfig(0.1).sample(3, 0).tolist() == [0.1, 0.1, 0.1]


def test_schedule_is_in_arrival_order_and_seeded() -> None:
    s = schedule(DEFAULT_TIMING, 20.0, rng=7)
    assert [m.key() for m in s] == sorted(m.key() for m in s)
    counts = {n: sum(m.sensor == n for m in s) for n in SENSORS}
    assert counts == {"lidar": 201, "camera": 300, "odometry": 1001}
    for name in SENSORS:
        mine = [m for m in s if m.sensor == name]
        assert sorted(m.index for m in mine) == list(range(len(mine)))
        assert min(m.latency for m in mine) >= DEFAULT_TIMING.sensor(name).latency.min
    # a shorter run's latencies are the longer one's
    short = {(m.sensor, m.index): m.latency for m in schedule(DEFAULT_TIMING, 5.0, rng=7)}
    assert all(short[(m.sensor, m.index)] == m.latency for m in s if (m.sensor, m.index) in short)
    assert s == schedule(DEFAULT_TIMING, 20.0, rng=7)
    assert s != schedule(DEFAULT_TIMING, 20.0, rng=8)
    # messages overtake each other: the camera's 100 ms latency puts frames behind later scans
    overtaken = [(a, b) for a, b in zip(s, s[1:], strict=False) if b.stamp < a.stamp]
    assert len(overtaken) > 100


def test_sensor_events_carry_the_scenario_at_their_stamps(urban: Scenario) -> None:
    events = list(sensor_events(urban, rng=3, duration=2.0))
    assert [e.sample for e in events] == schedule(DEFAULT_TIMING, 2.0, rng=3)
    for e in events:
        assert e.pose == urban.ego_pose_at(e.stamp)
        assert e.ego.v == pytest.approx(urban.ego_state_at(e.stamp)[3])
        if e.sensor == "odometry":
            assert e.frame is None
        else:
            assert e.frame.t == e.stamp and e.frame.world.t == e.stamp
            ref = urban.frame_at(e.stamp)
            assert [a.state.tolist() for a in e.frame.truth] == [
                a.state.tolist() for a in ref.truth]
    lidar = [e for e in events if e.sensor == "lidar"]
    assert [e.frame.index for e in sorted(lidar, key=lambda e: e.stamp)] == list(range(21))
    with pytest.raises(ValueError, match="duration"):
        next(sensor_events(urban, duration=25.0))


# ----------------------------------------------------------------------------- sensor data


def test_sensor_stream_computes_in_stamp_order_and_hands_out_in_arrival_order() -> None:
    scen = _small(1.0)
    timing = TimingConfig(camera=SensorTiming(15.0, 0.013, LatencyConfig(0.12, 0.06, 0.0)))
    stream = SensorStream(scen, timing, seed=5, lidar="RS-M1x2-fast", camera="zed2i")
    msgs = list(stream)
    assert [m.event.sample for m in msgs] == stream.schedule
    cams = [m for m in msgs if m.sensor == "camera"]
    assert [m.event.sample.index for m in cams] != sorted(m.event.sample.index for m in cams)
    # independently: the noise model and the LiDAR run over their frames in stamp order
    noise = CameraNoiseModel(camera_preset("zed2i"), rng=np.random.default_rng([5, 2]))
    for m in sorted(cams, key=lambda m: m.stamp):
        expected = noise.detect_world(scen.frame_at(m.stamp, since=max(m.stamp - 1 / 15, 0)).world)
        assert [(d.x, d.y, d.psi, d.cls) for d in m.detections] == [
            (d.x, d.y, d.psi, d.cls) for d in expected]
    sim, rng = LidarSimulator("RS-M1x2-fast"), np.random.default_rng([5, 1])
    lidar = sorted((m for m in msgs if m.sensor == "lidar"), key=lambda m: m.stamp)
    for m in lidar:
        scan = sim.scan(scen.frame_at(m.stamp).world, rng=rng)
        np.testing.assert_array_equal(m.scan.points, scan.points)
        assert m.lidar_points["car_1"] == int(np.sum(scan.labels == 1))
        assert 0.0 < m.camera_visible["car_1"] <= 1.0
    assert lidar[0].lidar_points["car_1"] > 50
    # the same seed gives the same drive
    again = list(stream)
    assert all(np.array_equal(a.scan.points, b.scan.points) for a, b in zip(msgs, again,
               strict=True) if a.sensor == "lidar")
    assert stream.seconds["lidar"] > 0 and stream.seconds["detections"] > 0


def test_sensor_stream_bad_input() -> None:
    scen = _small(1.0)
    with pytest.raises(ValueError, match="scenario"):
        SensorStream("urban")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="camera"):
        SensorStream(scen, camera=3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="duration"):
        SensorStream(scen, duration=2.0)
    assert from_dict(LatencyConfig, {"mean": 0.1}) == LatencyConfig(0.1, 0.0, 0.0)
