"""StreamTracker: unsynchronised sensors, late and out-of-order messages, odometry."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from tracking_scenario import generate

from fusionmot import (
    CameraMeasurement,
    EgoMotion,
    LidarMeasurement,
    StreamTracker,
    Tracker,
    TrackerConfig,
)
from fusionmot.tracking.odometry import Odometry

# ----------------------------------------------------------------------------- odometry


def test_odometry_constant_speeds_give_the_exact_arc():
    odo = Odometry()
    v, w = 8.0, 0.5
    for k in range(11):
        odo.add(0.02 * k, v, w)
    ego, quality = odo.motion(0.03, 0.17)
    T = 0.14
    dx, dy = v * math.sin(w * T) / w, v * (1 - math.cos(w * T)) / w
    assert ego.v == pytest.approx(dx / T, abs=1e-12)
    assert ego.vy == pytest.approx(dy / T, abs=1e-12)
    assert ego.omega == pytest.approx(w, abs=1e-12)
    assert quality.extrapolated == 0.0 and quality.longest_gap == pytest.approx(0.02)


def test_odometry_ramps_match_a_fine_numerical_integration():
    odo = Odometry()
    ts = np.array([0.0, 0.05, 0.11, 0.2])
    vs, ws, vys = np.array([2.0, 5.0, 4.0, 9.0]), np.array([0.0, 0.8, -0.3, 0.4]), np.zeros(4)
    vys[2] = 0.2
    for t, v, w, vy in zip(ts, vs, ws, vys, strict=True):
        odo.add(float(t), float(v), float(w), float(vy))
    t0, t1 = 0.02, 0.19
    tt = np.linspace(t0, t1, 200001)
    v, w, vy = (np.interp(tt, ts, a) for a in (vs, ws, vys))
    h = tt[1] - tt[0]
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * h)])
    fx, fy = v * np.cos(theta) - vy * np.sin(theta), v * np.sin(theta) + vy * np.cos(theta)
    x = np.sum(0.5 * (fx[1:] + fx[:-1]) * h)
    y = np.sum(0.5 * (fy[1:] + fy[:-1]) * h)
    pose, _ = odo.pose_change(t0, t1)
    assert pose.x == pytest.approx(x, abs=1e-8)
    assert pose.y == pytest.approx(y, abs=1e-8)
    assert pose.theta == pytest.approx(theta[-1], abs=1e-10)


def test_odometry_holds_speeds_outside_the_samples_and_says_so():
    odo = Odometry(max_gap=0.1)
    odo.add(0.0, 5.0, 0.0)
    odo.add(0.5, 5.0, 0.0)
    ego, quality = odo.motion(0.4, 0.7)
    assert ego.v == pytest.approx(5.0) and quality.extrapolated == pytest.approx(0.2)
    assert quality.longest_gap == pytest.approx(0.5)
    assert odo.add(0.5, 1.0, 0.0) is False  # a repeated stamp is refused
    with pytest.raises(ValueError, match="odometry v must be finite"):
        odo.add(0.6, math.nan, 0.0)


# ----------------------------------------------------------------------------- equivalence


def _reference(frames, config):
    """Tracker.step on the frames, with the ego motion the odometry integration gives."""
    odo = Odometry()
    for f in frames:
        odo.add(f.t, f.ego.v, f.ego.omega, f.ego.vy)
    tracker, out, prev = Tracker(config), [], None
    for f in frames:
        ego = EgoMotion(0.0, 0.0) if prev is None else odo.motion(prev, f.t)[0]
        out.append(tracker.step(f.t, ego, f.lidar, f.camera))
        prev = f.t
    return out


def _messages(frames):
    """(stamp, kind, payload) in stamp order: odometry, LiDAR and camera at every frame."""
    msgs = []
    for f in frames:
        msgs += [(f.t, "ego", f.ego), (f.t, "lidar", f.lidar), (f.t, "camera", f.camera)]
    return msgs


def _feed(st, msgs):
    out = []
    for t, kind, payload in msgs:
        if kind == "ego":
            out += st.add_ego(t, payload.v, payload.omega, payload.vy)
        elif kind == "lidar":
            out += st.add_lidar(t, payload)
        else:
            out += st.add_camera(t, payload)
    return out + st.flush()


def _assert_same(a, b):
    assert [t.id for t in a] == [t.id for t in b]
    for s, t in zip(a, b, strict=True):
        np.testing.assert_allclose(s.state, t.state, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.covariance, t.covariance, rtol=0, atol=1e-9)
        assert (s.cls, s.status, s.history, s.hits) == (t.cls, t.status, t.history, t.hits)


@pytest.mark.parametrize("mode", ["fused", "camera", "lidar"])
def test_synchronous_input_gives_the_tracks_of_tracker_step(mode):
    config = TrackerConfig(mode=mode)
    frames = generate(seed=1, duration=8.0, config=config)
    ref = _reference(frames, config)
    st = StreamTracker(config, max_delay=0.2)
    got = _feed(st, _messages(frames))
    assert len(got) == len(frames) and all(len(g.sensors) == (2 if mode == "fused" else 1)
                                           for g in got)  # fmt: skip
    assert sum(len(r) for r in ref) > 2 * len(frames)  # tracks were confirmed all along
    for g, r in zip(got, ref, strict=True):
        _assert_same(g.tracks, r)
    assert st.stats.synchronous == (len(frames) if mode == "fused" else 0)
    assert st.stats.cross_births == 0


def test_out_of_order_delivery_within_max_delay_gives_the_in_order_tracks():
    frames = generate(seed=2, duration=6.0)
    msgs = _messages(frames)
    in_order = _feed(StreamTracker(max_delay=0.25), msgs)
    rng = np.random.default_rng(0)
    arrival = [t + rng.uniform(0.0, 0.2) for t, _, _ in msgs]  # each up to 0.2 s late
    shuffled = [msgs[i] for i in np.argsort(arrival, kind="stable")]
    assert shuffled != msgs
    st = StreamTracker(max_delay=0.25)
    out = _feed(st, shuffled)
    assert st.stats.late == {"lidar": 0, "camera": 0}
    assert [f.t for f in out] == [f.t for f in in_order]
    for a, b in zip(out, in_order, strict=True):
        _assert_same(a.tracks, b.tracks)



@pytest.mark.parametrize("steps", [1, 4])
def test_process_noise_per_second_does_not_depend_on_the_frame_rate(steps):
    """A car born at t = 0, predicted to t = 0.1 s through ``steps`` empty LiDAR frames: its
    speed and yaw-rate variances grow by sigma^2 * noise_period * 0.1 s however the interval is
    split (the per-step Q of Tracker.step would give 1 / steps of that)."""
    config = TrackerConfig.from_mapping(
        {"tracker": {"per_class": {"car": {"yaw_rate_prior_sigma": 0.0}}}})  # no pseudo-update
    st = StreamTracker(config, max_delay=1.0)
    st.add_ego(0.0, 0.0, 0.0)
    st.add_ego(0.5, 0.0, 0.0)
    st.add_lidar(0.0, [LidarMeasurement(10.0, 1.0, reference="centre")])
    st.add_camera(0.0, [CameraMeasurement(10.0, 1.0, 0.3, "car", 0.9)])
    st.flush()
    (born,) = st.tracks(include_tentative=True)
    for k in range(1, steps):
        st.add_lidar(0.1 * k / steps, [])
    st.flush()
    (after,) = st.tracks(0.1, include_tentative=True)
    gain = np.diag(after.covariance - born.covariance)
    car = config.params("car")
    np.testing.assert_allclose(gain[3], car.sigma_accel**2 * 0.1 * 0.1, rtol=1e-9)
    np.testing.assert_allclose(gain[4], car.sigma_yaw_accel**2 * 0.1 * 0.1, rtol=1e-9)
    # at exactly noise_period the step is Tracker.step's; noise_period = 0 is the per-step Q
    plain = StreamTracker(config, max_delay=1.0, noise_period=0.0)
    for m in (plain.add_ego(0.0, 0.0, 0.0), plain.add_ego(0.5, 0.0, 0.0)):
        assert m == []
    plain.add_lidar(0.0, [LidarMeasurement(10.0, 1.0, reference="centre")])
    plain.add_camera(0.0, [CameraMeasurement(10.0, 1.0, 0.3, "car", 0.9)])
    for k in range(1, steps):
        plain.add_lidar(0.1 * k / steps, [])
    plain.flush()
    (coarse,) = plain.tracks(0.1, include_tentative=True)
    np.testing.assert_allclose(coarse.covariance[3, 3] - born.covariance[3, 3],
                               car.sigma_accel**2 * 0.1 * 0.1 / steps, rtol=1e-9)



def _camera_after_lidar(camera_x, camera_t, group_window=0.1):
    """A car moving at 5 m/s along x, in three synchronous frames (0, 0.1, 0.2 s), seen by the
    LiDAR alone at 0.3 s and then by the camera alone at ``camera_t`` at ``x = camera_x``; its
    state after."""
    st = StreamTracker(max_delay=1.0, group_window=group_window)
    for k in range(6):
        st.add_ego(0.1 * k, 0.0, 0.0)
    for k in range(3):
        t = 0.1 * k
        st.add_lidar(t, [LidarMeasurement(10.0 + 5.0 * t, 1.0, reference="centre")])
        st.add_camera(t, [CameraMeasurement(10.0 + 5.0 * t, 1.0, 0.0, "car", 0.9)])
    st.add_lidar(0.3, [LidarMeasurement(11.5, 1.0, reference="centre")])
    st.add_camera(camera_t, [CameraMeasurement(camera_x, 1.2, 0.05, "car", 0.9)])
    frames = st.flush()
    assert frames[-1].sensors == ("camera",) and frames[-1].report.association.camera_track
    (track,) = st.tracks(include_tentative=True)
    return track.state


def test_a_camera_frame_after_a_lidar_update_gives_the_heading_only():
    """The paper's group across stamps: within group_window of the track's LiDAR update the
    camera's position is not used (the state does not depend on it), its heading is."""
    a, b = _camera_after_lidar(11.65, 0.33), _camera_after_lidar(12.15, 0.33)
    np.testing.assert_array_equal(a, b)
    assert a[2] > 1e-3  # the camera heading (0.05 rad) was used
    # past the window, or with group_window = 0, the camera's position counts
    far = _camera_after_lidar(12.7, 0.45) - _camera_after_lidar(12.2, 0.45)
    off = (_camera_after_lidar(12.15, 0.33, group_window=0.0)
           - _camera_after_lidar(11.65, 0.33, group_window=0.0))
    assert far[0] > 0.01 and off[0] > 0.01


def _lidar_after_camera(lidar_t, group_window=0.1):
    """A car turning (yaw rate 0.3 rad/s in its camera headings), in three synchronous frames
    (0, 0.1, 0.2 s), then seen by the camera alone at 0.25 s and by the LiDAR alone at
    ``lidar_t``: its yaw-rate estimate and variance after the LiDAR frame."""
    st = StreamTracker(max_delay=1.0, group_window=group_window)
    for k in range(6):
        st.add_ego(0.1 * k, 0.0, 0.0)
    for k in range(3):
        t = 0.1 * k
        st.add_lidar(t, [LidarMeasurement(10.0 + 5.0 * t, 1.0, reference="centre")])
        st.add_camera(t, [CameraMeasurement(10.0 + 5.0 * t, 1.0, 0.3 * t, "car", 0.9)])
    st.add_camera(0.25, [CameraMeasurement(11.25, 1.0, 0.075, "car", 0.9)])
    st.add_lidar(lidar_t, [LidarMeasurement(10.0 + 5.0 * lidar_t, 1.0, reference="centre")])
    frames = st.flush()
    assert frames[-1].sensors == ("lidar",) and frames[-1].report.association.lidar_track
    (track,) = st.tracks(include_tentative=True)
    return track.state[4], track.covariance[4, 4]


def test_a_lidar_frame_after_a_camera_heading_gets_no_yaw_rate_prior():
    """The group across stamps, the other way round: a track whose camera heading came within
    group_window gets no omega = 0 pseudo-measurement in a LiDAR frame alone (a synchronous
    frame with that heading would get none); past the window it does, which shrinks the
    yaw-rate variance and pulls the estimate towards 0."""
    w_in, var_in = _lidar_after_camera(0.3)
    w_off, var_off = _lidar_after_camera(0.3, group_window=0.0)
    w_far, var_far = _lidar_after_camera(0.4)
    assert var_off < var_in and abs(w_off) < abs(w_in)
    # the prior's gain var / (var + sigma^2) is what the window spares the track
    assert var_far < _lidar_after_camera(0.4, group_window=0.5)[1]


# ----------------------------------------------------------------------------- async births


def _async_drive(duration=3.0, lidar_hz=10.0, camera_hz=15.0, phase=0.013, seed=0):
    """Three cars ahead of a turning ego; LiDAR box centres at lidar_hz, camera detections at
    camera_hz shifted by ``phase``, odometry at 50 Hz. Truth in the world frame."""
    rng = np.random.default_rng(seed)
    cars = [(np.array([15.0, 3.0]), 0.0, 6.0), (np.array([25.0, -3.0]), 0.2, 9.0),
            (np.array([40.0, 1.0]), math.pi, 4.0)]  # (start, heading, speed)
    v_ego, w_ego = 7.0, 0.15

    def ego_pose(t):  # exact CTRV arc from the origin
        th = w_ego * t
        return np.array([v_ego * math.sin(th) / w_ego, v_ego * (1 - math.cos(th)) / w_ego]), th

    def truth(t):
        p, th = ego_pose(t)
        c, s = math.cos(th), math.sin(th)
        out = []
        for start, psi, v in cars:
            w = start + v * t * np.array([math.cos(psi), math.sin(psi)])
            d = w - p
            out.append(np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]]))
        return out

    msgs = [(k / 50.0, "ego", EgoMotion(v_ego, w_ego)) for k in range(int(duration * 50) + 1)]
    for k in range(int(duration * lidar_hz) + 1):
        t = k / lidar_hz
        msgs.append((t, "lidar", [LidarMeasurement(*(q + rng.normal(0, 0.05, 2)),
                                                   reference="centre") for q in truth(t)]))
    for k in range(int(duration * camera_hz)):
        t = phase + k / camera_hz
        dets = []
        for (_, psi, _v), q in zip(cars, truth(t), strict=True):
            _, th = ego_pose(t)
            dets.append(CameraMeasurement(*(q + rng.normal(0, 0.3, 2)), psi - th, "car", 0.9,
                                          dims=(4.5, 1.8, 1.6)))  # fmt: skip
        msgs.append((t, "camera", dets))
    msgs.sort(key=lambda m: m[0])
    return msgs, truth


def test_cameras_and_lidars_at_their_own_rates_start_and_hold_every_track():
    msgs, truth = _async_drive()
    st = StreamTracker(max_delay=0.1)
    out = _feed(st, msgs)
    assert st.stats.synchronous == 0 and st.stats.cross_births == 3
    last = [f for f in out if f.sensors == ("lidar",)][-1]
    assert len(last.tracks) == 3  # one confirmed track per car, no duplicates
    for q in truth(last.t):
        err = min(np.hypot(*(trk.state[:2] - q)) for trk in last.tracks)
        assert err < 0.3
    speeds = sorted(trk.state[3] for trk in last.tracks)
    np.testing.assert_allclose(speeds, [4.0, 6.0, 9.0], atol=0.6)
    # queried between frames: predicted with the odometry, nothing changes
    mid = last.t + 0.05
    ahead = st.tracks(mid)
    assert [t.id for t in ahead] == [t.id for t in last.tracks] and st.time == last.t
    for q in truth(mid):
        assert min(np.hypot(*(trk.state[:2] - q)) for trk in ahead) < 0.35


def test_the_same_unsynchronised_data_in_separate_steps_start_nothing_and_warn(caplog):
    msgs, _ = _async_drive(duration=2.0)
    tracker, prev = Tracker(), None
    with caplog.at_level(logging.WARNING, logger="fusionmot.tracking.tracker"):
        for t, kind, payload in msgs:
            if kind == "ego":
                continue
            ego = EgoMotion(7.0, 0.15)
            lidar, camera = (payload, []) if kind == "lidar" else ([], payload)
            tracker.step(t, ego, lidar, camera)
            prev = t
    assert prev is not None and tracker.tracks == []
    assert "never both" in caplog.text and "StreamTracker" in caplog.text
    assert caplog.text.count("fused mode") == 1  # logged once


def test_pairs_that_never_pass_the_gate_are_warned_about(caplog):
    msgs, _ = _async_drive(duration=3.0)
    shifted = []
    for t, kind, payload in msgs:  # a camera extrinsic 15 m off to the side
        if kind == "camera":
            payload = [CameraMeasurement(d.x, d.y + 15.0, d.psi, d.cls, d.score) for d in payload]
        shifted.append((t, kind, payload))
    st = StreamTracker(max_delay=0.1)
    with caplog.at_level(logging.WARNING, logger="fusionmot.tracking.stream"):
        _feed(st, shifted)
    assert st.tracks() == []
    assert "no camera-LiDAR pair passed the gate" in caplog.text


def test_lidar_box_centres_are_not_moved_by_the_surface_correction():
    """Box centres marked as such track where they are. Taken for surface centroids (the
    default), the expected offset of the rear face (l/2 = 2.25 m) puts every camera-LiDAR pair
    outside the birth gate: no track at all, the failure users met with a LiDAR detector."""
    def run(reference):
        tracker = Tracker()
        for k in range(15):
            x = 20.0 + 0.5 * k
            tracks = tracker.step(0.1 * k, EgoMotion(0.0, 0.0),
                                  [LidarMeasurement(x, 0.0, reference=reference)],
                                  [CameraMeasurement(x, 0.0, 0.0, "car", 0.9,
                                                     dims=(4.5, 1.8, 1.6))])  # fmt: skip
        return tracks[0].state[0] - x if tracks else None

    assert abs(run("centre")) < 0.05
    assert run("surface") is None


# ----------------------------------------------------------------------------- bad input


def test_bad_stamps_and_late_frames():
    st = StreamTracker(max_delay=0.1, future_horizon=5.0)
    with pytest.raises(ValueError, match="stamp must be finite"):
        st.add_lidar(math.nan, [])
    with pytest.raises(ValueError, match="stamp must be a real number"):
        st.add_camera("0.1", [])
    with pytest.raises(ValueError, match=r"lidar\[0\] must be a LidarMeasurement"):
        st.add_lidar(0.0, [CameraMeasurement(1.0, 1.0, 0.0, "car")])
    for k in range(5):
        st.add_ego(0.1 * k, 5.0, 0.0)
        st.add_lidar(0.1 * k, [LidarMeasurement(20.0 - 0.5 * k, 1.0)])
    processed = st.time
    assert processed is not None and processed > 0
    assert st.add_lidar(processed - 0.05, [LidarMeasurement(1.0, 1.0)]) == []  # late: dropped
    assert st.stats.late["lidar"] == 1
    assert st.add_lidar(1000.0, []) == [] and st.stats.future["lidar"] == 1
    assert st.add_ego(processed - 0.3, 5.0, 0.0) == [] and st.stats.odometry_dropped == 1
    assert st.add_lidar(0.4, []) == [] and st.stats.duplicate["lidar"] == 1
    # the tracker still works: an empty frame is a frame
    st.add_ego(0.5, 5.0, 0.0)
    st.add_lidar(0.5, [])
    out = st.flush()
    assert [f.t for f in out][-1] == pytest.approx(0.5) and st.stats.empty["lidar"] == 1
    with pytest.raises(ValueError, match="before the last processed frame"):
        st.tracks(0.1)


def test_odometry_out_of_order_within_max_delay_is_used():
    a, b = StreamTracker(max_delay=0.2), StreamTracker(max_delay=0.2)
    for st, order in ((a, [0.0, 0.05, 0.1, 0.15]), (b, [0.05, 0.0, 0.15, 0.1])):
        for t in order:
            st.add_ego(t, 4.0 + t, 0.1)
        st.add_lidar(0.0, [LidarMeasurement(10.0, 1.0)])
        st.add_camera(0.0, [CameraMeasurement(10.0, 1.0, 0.0, "car", 0.9)])
        st.add_lidar(0.15, [LidarMeasurement(9.6, 1.0)])
        st.add_camera(0.15, [CameraMeasurement(9.6, 1.0, 0.0, "car", 0.9)])
        st.flush()
    _assert_same(a.tracks(include_tentative=True), b.tracks(include_tentative=True))
    assert a.stats.odometry_dropped == b.stats.odometry_dropped == 0


def test_without_odometry_processing_is_refused_unless_the_ego_is_static():
    st = StreamTracker(max_delay=0.0)
    st.add_lidar(0.0, [LidarMeasurement(10.0, 1.0)])  # the first frame needs no ego motion
    with pytest.raises(ValueError, match="no odometry"):
        st.add_lidar(0.1, [LidarMeasurement(10.0, 1.0)])
    assert st.pending == 1 and st.time == 0.0  # nothing lost, nothing changed
    static = StreamTracker(max_delay=0.0, assume_static_ego=True)
    static.add_lidar(0.0, [LidarMeasurement(10.0, 1.0)])
    assert len(static.add_lidar(0.1, [LidarMeasurement(10.0, 1.0)])) == 1


def test_odometry_that_stops_is_extrapolated_with_a_warning(caplog):
    st = StreamTracker(max_delay=0.0)
    st.add_ego(0.0, 5.0, 0.0)
    with caplog.at_level(logging.WARNING, logger="fusionmot.tracking.stream"):
        st.add_lidar(0.0, [LidarMeasurement(10.0, 1.0)])
        st.add_lidar(0.1, [LidarMeasurement(9.5, 1.0)])
        st.add_lidar(0.2, [LidarMeasurement(9.0, 1.0)])
    assert st.stats.ego_extrapolated == 2
    assert caplog.text.count("odometry ends before") == 1
