"""Visible-surface LiDAR correction, mark_seen, class-aware association, modes."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.tracking.config import ClassParams
from fusionmot.tracking.measurement import surface_offset_moments, visible_surface_offset
from fusionmot.types import TrackStatus

EGO0 = EgoMotion(0.0, 0.0)


@pytest.mark.parametrize(
    ("pos", "psi", "expected"),
    [
        ((20.0, 0.0), 0.0, (-2.25, 0.0)),  # seen from behind: rear face centre
        ((20.0, 0.0), np.pi, (-2.25, 0.0)),  # seen from the front: front face, also nearer
        ((20.0, 0.0), np.pi / 2, (-0.9, 0.0)),  # broadside: the side face
        ((0.0, -10.0), 0.0, (0.0, 0.9)),  # to the right, parallel: its left side
    ],
)
def test_visible_surface_offset_by_hand(pos, psi, expected):
    off = visible_surface_offset(np.array([pos]), np.array([psi]), np.array([4.5]), np.array([1.8]))
    np.testing.assert_allclose(off[0], expected, atol=1e-12)


def test_visible_surface_offset_diagonal_by_hand():
    # sensor at 45 deg behind-right in the box frame: alpha = atan2(-20,-20) = -135 deg
    off = visible_surface_offset(np.array([[20.0, 20.0]]), np.array([0.0]), np.array([4.0]),
                                 np.array([2.0]))
    c = s = np.sqrt(0.5)
    wc, ls = 2.0 * c, 4.0 * s
    expected = np.array([wc * -2.0, ls * -1.0]) / (wc + ls)
    np.testing.assert_allclose(off[0], expected, atol=1e-12)


def test_surface_moments_small_and_unknown_heading():
    pos, L, W = np.array([[20.0, 5.0]]), np.array([4.5]), np.array([1.8])
    mean, cov = surface_offset_moments(pos, np.array([0.3]), np.array([1e-12]), L, W,
                                       np.array([1.0]), np.array([0.0]))
    np.testing.assert_allclose(mean[0], visible_surface_offset(pos, np.array([0.3]), L, W)[0])
    np.testing.assert_allclose(cov[0], 0.0, atol=1e-10)
    # unknown heading: the mean still points towards the sensor, with a real spread
    mean, cov = surface_offset_moments(pos, np.array([0.0]), np.array([4.0]), L, W,
                                       np.array([1.0]), np.array([0.1]))
    assert mean[0] @ pos[0] < 0
    assert np.all(np.linalg.eigvalsh(cov[0]) > 0)
    # scale 0 switches the correction off
    mean, cov = surface_offset_moments(pos, np.array([0.0]), np.array([0.01]), L, W,
                                       np.array([0.0]), np.array([0.1]))
    np.testing.assert_allclose(mean, 0.0)
    np.testing.assert_allclose(cov, 0.0)


def test_fused_birth_puts_the_track_at_the_box_centre():
    tracker = Tracker()
    # a car 20 m ahead, heading away: its LiDAR centroid sits on the rear face
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(17.75, 0.0)],
                 camera=[CameraMeasurement(20.3, 0.0, 0.0, "car", 0.9, dims=(4.5, 1.8, 1.5))])
    trk = tracker.tracks[0]
    assert trk.state[0] == pytest.approx(20.0, abs=0.3)
    # lidar-only mode has no box to correct with: the centroid is taken as it is
    tracker = Tracker(TrackerConfig(mode="lidar"))
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(17.75, 0.0)])
    assert tracker.tracks[0].state[0] == pytest.approx(17.75)


def _static_frames(tracker, n, seen_from=0):
    for k in range(seen_from, seen_from + n):
        tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                     camera=[CameraMeasurement(10.0, 2.0, 0.0, "pedestrian", 0.9)])


def test_mark_seen_turns_a_miss_into_a_hit_and_revives():
    tracker = Tracker()
    _static_frames(tracker, 3)
    trk = tracker.tracks[0]
    assert trk.is_confirmed
    k = 3
    # pedestrians: M_e=2, N_e=8 -> the 7th consecutive miss deletes the track
    for _ in range(6):
        tracker.step(0.1 * k, EGO0)
        k += 1
    assert [t.id for t in tracker.tracks] == [trk.id]
    trk = tracker.tracks[0]
    state, hits = trk.state.copy(), trk.hits
    tracker.step(0.1 * k, EGO0)
    assert tracker.tracks == [] and trk.id in tracker.last_report.deleted
    (seen,) = tracker.mark_seen([trk.id])
    assert [t.id for t in tracker.tracks] == [trk.id]
    assert seen.status is TrackStatus.CONFIRMED and seen.last_update == "seen"
    assert seen.hits == hits + 1 and seen.history[-1] is True
    np.testing.assert_array_equal(seen.state, tracker.tracks[0].state)
    np.testing.assert_array_equal(seen.state, state)  # static scene: predicted, not updated
    assert seen.id not in tracker.last_report.deleted
    assert tracker.mark_seen([trk.id]) == []  # idempotent within a frame


def test_mark_seen_confirms_a_tentative_track():
    tracker = Tracker()
    _static_frames(tracker, 1)
    tracker.step(0.1, EGO0)
    trk = tracker.tracks[0]
    assert trk.status is TrackStatus.TENTATIVE
    (seen,) = tracker.mark_seen([trk.id])
    assert seen.status is TrackStatus.CONFIRMED is tracker.tracks[0].status


def test_mark_seen_bad_ids():
    tracker = Tracker()
    _static_frames(tracker, 2)
    with pytest.raises(ValueError, match="no track with id 99"):
        tracker.mark_seen([99])
    with pytest.raises(ValueError, match="must be ints"):
        tracker.mark_seen(["1"])
    assert tracker.mark_seen([]) == []


@pytest.mark.parametrize(("aware", "expected_tracks"), [(False, 1), (True, 2)])
def test_class_aware_association(aware, expected_tracks):
    tracker = Tracker(TrackerConfig(class_aware_association=aware))
    _static_frames(tracker, 3)
    # a car detection at the pedestrian's place, with no LiDAR
    tracker.step(0.3, EGO0, camera=[CameraMeasurement(10.0, 2.0, 0.0, "car", 0.9)])
    assert tracker.tracks[0].last_update == ("none" if aware else "camera")


@pytest.mark.parametrize(("cost", "winner"), [(0.0, 0), (7.0, 1)])
def test_class_mismatch_cost_lets_the_own_class_win(cost, winner):
    """Cyclist detection right on the pedestrian track, pedestrian one 0.6 m off in depth.

    Class-agnostic (the paper), the nearer cyclist detection updates the track; with a
    mismatch cost above the difference of their Mahalanobis distances (about 1.2 here),
    the pedestrian detection does.
    """
    tracker = Tracker(TrackerConfig(class_mismatch_cost=cost))
    _static_frames(tracker, 3)
    dets = [CameraMeasurement(10.0, 2.0, 0.0, "cyclist", 0.9),
            CameraMeasurement(10.6, 2.0, 0.0, "pedestrian", 0.9)]
    tracker.step(0.3, EGO0, camera=dets)
    trk = tracker.tracks[0]
    assert trk.last_update == "camera"
    assert trk.camera_index == winner


def test_class_mismatch_cost_is_no_gate():
    """A lone detection of another class still updates the track (class_aware would not)."""
    tracker = Tracker(TrackerConfig(class_mismatch_cost=7.0))
    _static_frames(tracker, 3)
    tracker.step(0.3, EGO0, camera=[CameraMeasurement(10.0, 2.0, 0.0, "cyclist", 0.9)])
    assert tracker.tracks[0].last_update == "camera"
    with pytest.raises(ValueError, match="class_mismatch_cost must be >= 0"):
        TrackerConfig(class_mismatch_cost=-1.0)


@pytest.mark.parametrize("mode", ["camera", "lidar"])
def test_single_modality_births(mode):
    tracker = Tracker(TrackerConfig(mode=mode, default_class="cyclist"))
    for k in range(4):
        x = 10.0 + 0.5 * k
        out = tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(x, 1.0)],
                           camera=[CameraMeasurement(x, 1.0, 0.0, "pedestrian", 0.9)])
    assert len(out) == 1
    trk = out[0]
    assert trk.last_update == mode
    assert trk.cls == ("pedestrian" if mode == "camera" else "cyclist")
    assert (trk.camera_index is None) == (mode == "lidar")
    assert (trk.lidar_index is None) == (mode == "camera")


def test_fused_mode_needs_both_sensors_to_start_a_track():
    tracker = Tracker()
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(10.0, 1.0)])
    tracker.step(0.1, EGO0, camera=[CameraMeasurement(10.0, 1.0, 0.0, "car", 0.9)])
    assert tracker.tracks == []
    # a weak detection never starts a track
    tracker.step(0.2, EGO0, lidar=[LidarMeasurement(10.0, 1.0)],
                 camera=[CameraMeasurement(10.0, 1.0, 0.0, "car", 0.1)])
    assert tracker.tracks == []


def test_reverse_speed_is_folded_into_heading():
    # camera heading says +x but the object moves towards -x: v turns negative, then flips
    tracker = Tracker()
    for k in range(15):
        x = 20.0 - 1.0 * k * 0.1 * 10
        # the LiDAR sees the face towards the sensor, l/2 = 2.25 m before the centre
        tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(x - 2.25, 0.0)],
                     camera=[CameraMeasurement(x, 0.0, 0.0, "car", 0.9)])
    (trk,) = tracker.tracks
    # 10 m/s towards -x: psi = pi with v = +10, not psi = 0 with v = -10
    assert trk.state[3] == pytest.approx(10.0, abs=0.2)
    assert abs(abs(trk.state[2]) - np.pi) < 0.05


def test_surface_offset_uses_the_estimated_heading_not_the_quadrature_mean():
    # straight behind with 0.06 rad heading std: the offset stays l/2, the spread goes into R
    pos, L, W = np.array([[20.0, 0.0]]), np.array([4.4]), np.array([1.8])
    mean, cov = surface_offset_moments(pos, np.array([0.0]), np.array([0.06**2]), L, W,
                                       np.array([1.0]), np.array([0.0]))
    np.testing.assert_allclose(mean[0], [-2.2, 0.0], atol=1e-12)
    assert cov[0, 0, 0] > 0.01  # side faces appear quickly when the car turns


def test_lidar_origin_moves_the_viewpoint():
    # a car beside the ego's origin but 4 m behind a LiDAR mounted 4 m ahead
    cfg = TrackerConfig(lidar_origin=(4.0, 0.0))
    tracker = Tracker(cfg)
    # the car is at x = 0, y = 10, heading +x: from (4, 0) the sensor sees its front-right
    cam = CameraMeasurement(0.0, 10.0, 0.0, "car", 0.9, dims=(4.5, 1.8, 1.5))
    expected = visible_surface_offset(np.array([[-4.0, 10.0]]), np.array([0.0]),
                                      np.array([4.5]), np.array([1.8]))[0]
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(*(np.array([0.0, 10.0]) + expected))],
                 camera=[cam])
    np.testing.assert_allclose(tracker.tracks[0].state[:2], [0.0, 10.0], atol=0.05)
    with pytest.raises(ValueError, match="lidar_origin"):
        TrackerConfig(lidar_origin=(1.0,))


def test_per_measurement_covariance_replaces_configured_R():
    def one_update(cov):
        cfg = TrackerConfig(mode="lidar")
        tracker = Tracker(cfg)
        tracker.step(0.0, EGO0, lidar=[LidarMeasurement(10.0, 0.0)])
        tracker.step(0.1, EGO0, lidar=[LidarMeasurement(10.5, 0.0, covariance=cov)])
        return tracker.tracks[0]

    sharp = one_update(np.eye(2) * 1e-4)
    vague = one_update(np.eye(2) * 1.0)
    assert sharp.state[0] > 10.45  # trusted: the track jumps to the measurement
    assert vague.state[0] < sharp.state[0] - 0.05
    assert sharp.covariance[0, 0] < vague.covariance[0, 0]
    # camera covariance likewise
    tracker = Tracker(TrackerConfig(mode="camera"))
    tracker.step(0.0, EGO0, camera=[CameraMeasurement(10.0, 0.0, 0.0, "car",
                                                      covariance=np.diag([1e-4, 1e-4, 1e-4]))])
    assert tracker.tracks[0].covariance[0, 0] == pytest.approx(1e-4)


def test_tracker_long_run_keeps_every_covariance_spd():
    """2000 frames, a crossing object and a coasting one: every P stays symmetric PD."""
    rng = np.random.default_rng(11)
    tracker = Tracker()
    for k in range(2000):
        t = 0.1 * k
        y = -10.0 + (t % 20.0)
        lidar = [LidarMeasurement(12.0 + rng.normal(0, 0.1), y + rng.normal(0, 0.1))]
        camera = [CameraMeasurement(12.0, y, np.pi / 2 + rng.normal(0, 0.3), "pedestrian", 0.9)]
        if k % 50 > 40:  # gaps: prediction only
            lidar, camera = [], []
        tracker.step(t, EgoMotion(0.5, 0.02 * np.sin(0.01 * k)), lidar=lidar, camera=camera)
        for trk in tracker.tracks:
            P = trk.covariance
            np.testing.assert_array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() > 0
            assert np.all(np.isfinite(trk.state))


def test_class_follows_the_score_weighted_vote():
    tracker = Tracker()
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                 camera=[CameraMeasurement(10.0, 2.0, 0.0, "cyclist", 0.5, dims=(0.6, 0.6, 1.7))])
    assert tracker.tracks[0].cls == "cyclist"
    for k, score in enumerate([0.3, 0.3]):  # 0.6 pedestrian votes overtake 0.5 cyclist
        tracker.step(0.1 * (k + 1), EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                     camera=[CameraMeasurement(10.0, 2.0, 0.0, "pedestrian", score)])
        assert tracker.tracks[0].cls == ("cyclist" if k == 0 else "pedestrian")
    assert tracker.tracks[0].class_votes == pytest.approx({"cyclist": 0.5, "pedestrian": 0.6})
    # kept from the detection that had dims
    assert tracker.tracks[0].dims == pytest.approx((0.6, 0.6, 1.7))


def test_detections_below_their_birth_score_do_not_vote_for_a_class():
    """A detection too weak to start a track of its class cannot change a track's class."""
    import dataclasses

    base = TrackerConfig()
    cfg = base.replace(per_class={**base.per_class, "cyclist": dataclasses.replace(
        base.per_class["cyclist"], birth_min_score=0.7)})
    tracker = Tracker(cfg)
    tracker.step(0.0, EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                 camera=[CameraMeasurement(10.0, 2.0, 0.0, "pedestrian", 0.4)])
    for k, score in enumerate([0.65, 0.69, 0.68]):  # each outweighs 0.4, none reaches 0.7
        tracker.step(0.1 * (k + 1), EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                     camera=[CameraMeasurement(10.0, 2.0, 0.0, "cyclist", score)])
        assert tracker.tracks[0].last_update == "fused"  # still used for the state
    assert tracker.tracks[0].cls == "pedestrian"
    assert tracker.tracks[0].class_votes == pytest.approx({"pedestrian": 0.4})
    tracker.step(0.4, EGO0, lidar=[LidarMeasurement(10.0, 2.0)],
                 camera=[CameraMeasurement(10.0, 2.0, 0.0, "cyclist", 0.75)])
    assert tracker.tracks[0].cls == "cyclist"
    assert tracker.tracks[0].class_votes == pytest.approx({"pedestrian": 0.4, "cyclist": 0.75})


def test_other_scores_vote_for_their_classes():
    """A pedestrian detection that also peaked as a cyclist votes for both (where the score
    reaches that class's birth_min_score): the track turns cyclist on the co-located votes."""
    tracker = Tracker()
    lidar = [LidarMeasurement(10.0, 2.0)]
    tracker.step(0.0, EGO0, lidar=lidar,
                 camera=[CameraMeasurement(10.0, 2.0, 0.0, "pedestrian", 0.5)])
    z = CameraMeasurement(10.0, 2.0, 0.0, "pedestrian", 0.35, other_scores=(("cyclist", 0.6),))
    tracker.step(0.1, EGO0, lidar=lidar, camera=[z])
    assert tracker.tracks[0].class_votes == pytest.approx({"pedestrian": 0.85, "cyclist": 0.6})
    assert tracker.tracks[0].cls == "pedestrian"
    tracker.step(0.2, EGO0, lidar=lidar, camera=[z])
    assert tracker.tracks[0].class_votes == pytest.approx({"pedestrian": 1.2, "cyclist": 1.2})
    assert tracker.tracks[0].cls == "pedestrian"  # a tie keeps the class
    tracker.step(0.3, EGO0, lidar=lidar, camera=[z])
    assert tracker.tracks[0].cls == "cyclist"  # 1.8 > 1.55
    weak = CameraMeasurement(10.0, 2.0, 0.0, "cyclist", 0.9, other_scores=(("pedestrian", 0.1),))
    tracker.step(0.4, EGO0, lidar=lidar, camera=[weak])  # 0.1 < birth_min_score 0.3: no vote
    assert tracker.tracks[0].class_votes["pedestrian"] == pytest.approx(1.55)
    with pytest.raises(ValueError, match=r"camera\[0\]\.other_scores class 'truck' is not a "
                                         r"configured class"):
        tracker.step(0.5, EGO0, camera=[CameraMeasurement(10.0, 2.0, 0.0, "car", 0.9,
                                                          other_scores=(("truck", 0.5),))])


def test_yaw_rate_is_bounded_per_class():
    import dataclasses

    base = TrackerConfig()
    capped = base.replace(
        per_class={**base.per_class, "car": dataclasses.replace(base.per_class["car"],
                                                                max_yaw_rate=0.1)}
    )
    rng = np.random.default_rng(2)
    for cfg, bound in ((capped, 0.1), (base, 1.0)):
        tracker = Tracker(cfg)
        x, y, psi, v, w = 15.0, 0.0, 0.0, 5.0, 0.5  # turning at 0.5 rad/s
        top = 0.0
        for k in range(40):
            x, y, psi = x + 0.1 * v * np.cos(psi), y + 0.1 * v * np.sin(psi), psi + 0.1 * w
            face = visible_surface_offset(np.array([[x, y]]), np.array([psi]), np.array([4.5]),
                                          np.array([1.8]))[0]
            centroid = np.array([x, y]) + face + rng.normal(0, 0.05, 2)
            tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(*centroid)],
                         camera=[CameraMeasurement(x, y, psi + rng.normal(0, 0.05), "car", 0.9)])
            top = max(top, abs(tracker.tracks[0].state[4]))
        assert top <= bound + 1e-12
        if bound == 1.0:
            assert tracker.tracks[0].state[4] == pytest.approx(0.5, abs=0.15)  # not binding


def _slow_pedestrian_psi_rmse(config: TrackerConfig, seed: int) -> float:
    """A pedestrian walking at 0.5 m/s, seen by the camera for 5 frames, then by LiDAR only."""
    rng = np.random.default_rng(seed)
    tracker = Tracker(config)
    x, y, psi, v = 12.0, 4.0, 0.8, 0.5
    errs = []
    for k in range(150):
        x, y = x + 0.1 * v * np.cos(psi), y + 0.1 * v * np.sin(psi)
        lidar = [LidarMeasurement(x + rng.normal(0, 0.15), y + rng.normal(0, 0.15))]
        camera = [CameraMeasurement(x, y, psi, "pedestrian", 0.9)] if k < 5 else []
        out = tracker.step(0.1 * k, EGO0, lidar=lidar, camera=camera)
        if k > 10:  # a lost track counts as the worst heading error
            e = np.pi - np.mod(np.pi - (out[0].state[2] - psi), 2 * np.pi) if out else np.pi
            errs.append(e)
    return float(np.sqrt(np.mean(np.square(errs))))


def test_yaw_rate_prior_stops_slow_lidar_only_tracks_from_spinning():
    import dataclasses

    base = TrackerConfig()
    off = base.replace(per_class={c: dataclasses.replace(p, yaw_rate_prior_sigma=0.0)
                                  for c, p in base.per_class.items()})
    with_prior = np.mean([_slow_pedestrian_psi_rmse(base, s) for s in range(3)])
    without = np.mean([_slow_pedestrian_psi_rmse(off, s) for s in range(3)])
    assert with_prior < 0.6 * without, (np.degrees(with_prior), np.degrees(without))
    assert np.degrees(with_prior) < 20.0


@pytest.mark.parametrize(("votes", "recovers"), [(3, True), (0, False)])
def test_track_born_flipped_recovers_after_a_run_of_flips(votes, recovers):
    import dataclasses

    base = TrackerConfig()
    ped = dataclasses.replace(base.per_class["pedestrian"], heading_flip_votes=votes)
    tracker = Tracker(base.replace(per_class={**base.per_class, "pedestrian": ped}))
    true_psi = 0.5
    for k in range(8):  # standing still: the speed cannot reveal the flip
        psi = true_psi + (np.pi if k == 0 else 0.0)  # born from a flipped detection
        tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(8.0, 3.0)],
                     camera=[CameraMeasurement(8.0, 3.0, psi, "pedestrian", 0.9)])
        trk = tracker.tracks[0]
        if k == 1:
            assert trk.flip_streak == 1
    err = abs(np.pi - np.mod(np.pi - (trk.state[2] - true_psi), 2 * np.pi))
    if recovers:
        assert err < 0.2 and trk.flip_streak < 3
    else:
        assert err > np.pi - 0.2


def _standing_pedestrian(headings: list[float]) -> list[float]:
    """Heading of the track after each frame of a pedestrian standing at (8, 3) [rad]."""
    tracker = Tracker()
    out = []
    for k, psi in enumerate(headings):
        tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(8.0, 3.0)],
                     camera=[CameraMeasurement(8.0, 3.0, psi, "pedestrian", 0.9)])
        out.append(float(tracker.tracks[0].state[2]))
    return out


def _heading_err(a: float, b: float) -> float:
    return abs(float(np.angle(np.exp(1j * (a - b)))))


def test_track_born_flipped_turns_once_two_headings_contradict_its_one():
    # heading_flip_votes = 3, but the birth detection is the only heading behind the track: the
    # run needed is min(3, 1 + 1) = 2, so the track turns on the second contradicting frame
    true_psi = 0.5
    psis = _standing_pedestrian([true_psi + np.pi] + [true_psi] * 4)
    assert _heading_err(psis[1], true_psi) > np.pi - 0.2  # one contradiction: a tie, kept
    assert _heading_err(psis[2], true_psi) < 0.2  # two: turned


def test_track_backed_by_many_headings_needs_the_full_run_of_flips():
    # six agreeing headings, then two flipped ones (a detector glitch): the track keeps its
    # heading; a third flipped heading in a row (votes = 3) turns it
    true_psi = 0.5
    psis = _standing_pedestrian([true_psi] * 6 + [true_psi + np.pi] * 3)
    assert _heading_err(psis[7], true_psi) < 0.2
    assert _heading_err(psis[8], true_psi) > np.pi - 0.2


def _standing_pedestrian_with_std(headings: list[float], psi_std: list[float],
                                   config: TrackerConfig | None = None) -> list[float]:
    """As :func:`_standing_pedestrian`, each heading with its own std [rad]."""
    tracker = Tracker(config)
    out = []
    for k, (psi, std) in enumerate(zip(headings, psi_std, strict=True)):
        cov = np.diag([0.2**2, 0.2**2, std**2])
        tracker.step(0.1 * k, EGO0, lidar=[LidarMeasurement(8.0, 3.0)],
                     camera=[CameraMeasurement(8.0, 3.0, psi, "pedestrian", 0.9, covariance=cov)])
        out.append(float(tracker.tracks[0].state[2]))
    return out


def test_vague_headings_do_not_vote_the_track_around():
    # born from a precise heading, then two flipped headings with a 1.5 rad std (a detector
    # that cannot tell front from back): by the rule above two contradictions would turn the
    # track, but such headings do not vote; two precise flipped ones still do
    import dataclasses

    true_psi = 0.5
    headings = [true_psi] + [true_psi + np.pi] * 2
    psis = _standing_pedestrian_with_std(headings, [0.1, 1.5, 1.5])
    assert _heading_err(psis[-1], true_psi) < 0.2
    psis = _standing_pedestrian_with_std(headings, [0.1, 0.3, 0.3])
    assert _heading_err(psis[-1], true_psi) > np.pi - 0.2
    base = TrackerConfig()  # every heading votes
    ped = dataclasses.replace(base.per_class["pedestrian"], heading_vote_max_std=np.inf)
    everyone = base.replace(per_class={**base.per_class, "pedestrian": ped})
    psis = _standing_pedestrian_with_std(headings, [0.1, 1.5, 1.5], everyone)
    assert _heading_err(psis[-1], true_psi) > np.pi - 0.2
    for bad in (0.0, -1.0, float("nan"), "wide"):
        with pytest.raises(ValueError, match="heading_vote_max_std"):
            dataclasses.replace(base.per_class["pedestrian"], heading_vote_max_std=bad)


def test_track_born_from_a_vague_heading_turns_on_one_precise_contradiction():
    # the birth heading (std 1.5 rad) does not count for itself: the first precise heading
    # that contradicts it turns the track
    true_psi = 0.5
    psis = _standing_pedestrian_with_std([true_psi + np.pi, true_psi], [1.5, 0.2])
    assert _heading_err(psis[1], true_psi) < 0.2
    psis = _standing_pedestrian_with_std([true_psi + np.pi, true_psi], [0.2, 0.2])
    assert _heading_err(psis[1], true_psi) > np.pi - 0.2  # a tie: kept


def test_lidar_mode_surface_correction_is_opt_in():
    """Face-hit LiDAR, lidar-only mode: the car's bias goes once the correction is opted in."""
    import dataclasses

    from test_tracking_scenario import rmse, run  # same folder

    base = TrackerConfig(mode="lidar")
    on = base.replace(lidar_mode_surface_correction=True)
    got_off = rmse([e for s in (0, 1) for e in run(base, s, lidar_surface=True).errors["car"]])
    got_on = rmse([e for s in (0, 1) for e in run(on, s, lidar_surface=True).errors["car"]])
    assert got_on["pos"] < 0.5 * got_off["pos"], (got_on, got_off)
    with pytest.raises(ValueError, match="lidar_mode_surface_correction"):
        dataclasses.replace(base, lidar_mode_surface_correction="yes")


def test_frame_report_maps_association_indices_to_ids():
    tracker = Tracker()
    _static_frames(tracker, 3)
    rep = tracker.last_report
    assert rep.track_ids == [1]
    assert rep.association.groups == [(0, 0, 0)]
    assert rep.births == [] and rep.deleted == [] and rep.dt == pytest.approx(0.1)


@pytest.mark.parametrize("mode", ["fused", "camera", "lidar"])
def test_random_frames_never_crash_or_go_non_finite(mode):
    """Fuzz: random counts (0..12), positions, classes, dims, covariances and time steps."""
    rng = np.random.default_rng({"fused": 0, "camera": 1, "lidar": 2}[mode])
    tracker = Tracker(TrackerConfig(mode=mode, class_aware_association=mode == "fused"))
    classes = tracker.config.classes
    t = 0.0
    for _ in range(300):
        t += float(rng.choice([0.05, 0.1, 0.1, 0.5, 3.0]))
        lidar = []
        for _ in range(rng.integers(0, 12)):
            cov = None
            if rng.random() < 0.2:
                a = rng.normal(size=(2, 2))
                cov = a @ a.T + 0.01 * np.eye(2)
            lidar.append(LidarMeasurement(*rng.uniform([-5, -20], [60, 20]), covariance=cov))
        camera = []
        for _ in range(rng.integers(0, 12)):
            cov = None
            if rng.random() < 0.2:
                a = rng.normal(size=(3, 3))
                cov = a @ a.T + 0.01 * np.eye(3)
            dims = tuple(rng.uniform(0.3, 5.0, 3)) if rng.random() < 0.7 else None
            camera.append(CameraMeasurement(
                *rng.uniform([-5, -20], [60, 20]), float(rng.uniform(-10, 10)),
                str(rng.choice(classes)), float(rng.random()), dims=dims, covariance=cov))
        # repeat some measurements next to each other so tracks do form
        if lidar and camera and rng.random() < 0.5:
            lidar.append(LidarMeasurement(camera[0].x + 0.1, camera[0].y))
        ego = EgoMotion(float(rng.uniform(-2, 20)), float(rng.uniform(-0.5, 0.5)),
                        float(rng.uniform(-0.5, 0.5)))
        out = tracker.step(t, ego, lidar=lidar, camera=camera, include_tentative=True)
        for trk in out:
            assert np.all(np.isfinite(trk.state)) and np.all(np.isfinite(trk.covariance))
            assert -np.pi < trk.state[2] <= np.pi
            assert abs(trk.state[4]) <= tracker.config.per_class[trk.cls].max_yaw_rate + 1e-12
            assert np.linalg.eigvalsh(trk.covariance).min() > 0
        ids = [trk.id for trk in tracker.tracks]
        assert ids == sorted(set(ids))


@pytest.mark.parametrize("cap", [0.0, 5.0])
def test_camera_max_distance_refuses_far_detections_whatever_their_covariance(cap):
    """A detection 8 m from a car track, with a 20 m depth std (a far, hedged CNN detection):
    the Mahalanobis gate alone admits it and it counts as a hit; a 5 m cap refuses it, while
    a detection 1 m off still updates the track."""
    car = ClassParams(camera_max_distance=cap)
    tracker = Tracker(TrackerConfig(per_class={**TrackerConfig().per_class, "car": car}))
    for k in range(3):  # a confirmed car parked at (20, 0), its rear face 2.25 m nearer
        tracks = tracker.step(0.1 * k, EgoMotion(0.0, 0.0), lidar=[LidarMeasurement(17.8, 0.0)],
                              camera=[CameraMeasurement(20.0, 0.0, 0.0, "car", 0.9)])
    assert len(tracks) == 1
    far = CameraMeasurement(28.0, 0.0, 0.0, "car", 0.9, covariance=np.diag([400.0, 1.0, 0.1]))
    (trk,) = tracker.step(0.3, EgoMotion(0.0, 0.0), camera=[far])
    assert trk.last_update == ("none" if cap > 0 else "camera")
    near = CameraMeasurement(21.0, 0.0, 0.0, "car", 0.9, covariance=np.diag([1.0, 0.1, 0.1]))
    (trk,) = tracker.step(0.4, EgoMotion(0.0, 0.0), camera=[near])
    assert trk.last_update == "camera"


def test_camera_max_distance_must_not_be_negative():
    with pytest.raises(ValueError, match="ClassParams.camera_max_distance"):
        ClassParams(camera_max_distance=-1.0)
