"""Every bad input is a ValueError naming the field, and leaves the tracker unchanged."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.tracking.config import ClassParams

EGO = EgoMotion(5.0, 0.1)


def _good_frame(k: int):
    x = 10.0 - 0.5 * k
    return (
        [LidarMeasurement(x, 1.0), LidarMeasurement(25.0, -4.0)],
        [CameraMeasurement(x + 0.1, 1.0, 0.0, "car", 0.9)],
    )


@pytest.fixture
def tracker() -> Tracker:
    trk = Tracker()
    for k in range(4):
        trk.step(0.1 * k, EGO, *_good_frame(k))
    return trk


def _snapshot(tracker: Tracker):
    return (
        tracker.time,
        [
            (t.id, t.status, t.state.copy(), t.covariance.copy(), list(t.history))
            for t in tracker.tracks
        ],
    )


def _assert_same(a, b):
    assert a[0] == b[0]
    assert len(a[1]) == len(b[1])
    for (i1, s1, x1, p1, h1), (i2, s2, x2, p2, h2) in zip(a[1], b[1], strict=True):
        assert i1 == i2 and s1 == s2 and h1 == h2
        np.testing.assert_array_equal(x1, x2)
        np.testing.assert_array_equal(p1, p2)


def _tampered(obj, **values):
    """Bypass the dataclass checks, as a buggy producer could."""
    for name, value in values.items():
        object.__setattr__(obj, name, value)
    return obj


def _bad_lidar_cov(cov):
    return _tampered(LidarMeasurement(9.0, 1.0), covariance=cov)


def _bad_cam(**values):
    return _tampered(CameraMeasurement(9.0, 1.0, 0.0, "car", 0.9), **values)


BAD_STEPS = [
    # (description, kwargs for step, regex the message must match)
    ("t nan", dict(t=math.nan), r"t must be finite"),
    ("t inf", dict(t=math.inf), r"t must be finite"),
    ("t str", dict(t="0.5"), r"t must be a real number"),
    ("t bool", dict(t=True), r"t must be a real number"),
    ("t None", dict(t=None), r"t must be a real number"),
    ("t equal", dict(t=0.3), r"t must be increasing.*0\.3"),
    ("t backwards", dict(t=0.1), r"t must be increasing"),
    ("ego tuple", dict(ego=(5.0, 0.1)), r"ego must be an EgoMotion"),
    ("ego nan", dict(ego=_tampered(EgoMotion(1.0, 0.0), v=math.nan)), r"ego\.v must be a finite"),
    ("ego omega inf", dict(ego=_tampered(EgoMotion(1.0, 0.0), omega=math.inf)), r"ego\.omega"),
    ("lidar single", dict(lidar=LidarMeasurement(1.0, 1.0)), r"lidar must be a sequence"),
    ("lidar str", dict(lidar="abc"), r"lidar must be a sequence"),
    ("lidar int", dict(lidar=3), r"lidar must be a sequence"),
    ("lidar tuple item", dict(lidar=[(1.0, 2.0)]), r"lidar\[0\] must be a LidarMeasurement"),
    (
        "lidar wrong kind",
        dict(lidar=[LidarMeasurement(1.0, 1.0), CameraMeasurement(1, 1, 0, "car")]),
        r"lidar\[1\] must be a LidarMeasurement",
    ),
    (
        "lidar nan",
        dict(lidar=[LidarMeasurement(1, 1), _tampered(LidarMeasurement(1, 1), y=math.nan)]),
        r"lidar\[1\] has a non-finite position",
    ),
    ("lidar cov shape", dict(lidar=[_bad_lidar_cov(np.eye(3))]), r"lidar\[0\]\.covariance.*shape"),
    (
        "lidar cov nan",
        dict(lidar=[_bad_lidar_cov(np.array([[1.0, 0], [0, np.nan]]))]),
        r"lidar\[0\]\.covariance must be finite",
    ),
    (
        "lidar cov asym",
        dict(lidar=[_bad_lidar_cov(np.array([[1.0, 0.5], [0.0, 1.0]]))]),
        r"symmetric",
    ),
    (
        "lidar cov not PD",
        dict(lidar=[_bad_lidar_cov(np.array([[1.0, 2.0], [2.0, 1.0]]))]),
        r"positive definite",
    ),
    ("lidar cov str", dict(lidar=[_bad_lidar_cov("big")]), r"lidar\[0\]\.covariance"),
    ("camera single", dict(camera=CameraMeasurement(1, 1, 0, "car")), r"camera must be a sequence"),
    ("camera dict item", dict(camera=[{"x": 1}]), r"camera\[0\] must be a CameraMeasurement"),
    (
        "camera unknown class",
        dict(camera=[CameraMeasurement(9.0, 1.0, 0.0, "truck")]),
        r"camera\[0\]\.cls 'truck' is not a configured class",
    ),
    ("camera psi nan", dict(camera=[_bad_cam(psi=math.nan)]), r"camera\[0\] has a non-finite"),
    ("camera x inf", dict(camera=[_bad_cam(x=math.inf)]), r"camera\[0\] has a non-finite"),
    ("camera score", dict(camera=[_bad_cam(score=1.5)]), r"camera\[0\]\.score must be in"),
    ("camera cls int", dict(camera=[_bad_cam(cls=3)]), r"camera\[0\]\.cls"),
    ("camera cov shape", dict(camera=[_bad_cam(covariance=np.eye(2))]), r"covariance.*\(3, 3\)"),
    ("camera dims", dict(camera=[_bad_cam(dims=(1.0, -1.0, 1.0))]), r"camera\[0\]\.dims"),
    ("camera dims len", dict(camera=[_bad_cam(dims=(1.0, 1.0))]), r"camera\[0\]\.dims"),
    (
        "camera cov not PD",
        dict(camera=[_bad_cam(covariance=-np.eye(3))]),
        r"camera\[0\]\.covariance must be positive definite",
    ),
    ("camera z nan", dict(camera=[_bad_cam(z=math.nan)]), r"camera\[0\]\.z must be a finite"),
    (
        "camera box2d nan",
        dict(camera=[_bad_cam(box2d=(0.0, 0.0, math.nan, 5.0))]),
        r"camera\[0\]\.box2d must be 4 finite",
    ),
    ("camera box2d len", dict(camera=[_bad_cam(box2d=(0.0, 1.0))]), r"camera\[0\]\.box2d"),
    # finite but absurd: would overflow R / Q and leave a track that breaks every later frame
    (
        "lidar far",
        dict(lidar=[LidarMeasurement(9.0, 1.0), LidarMeasurement(1e200, 0.0)]),
        r"lidar\[1\] position .* farther than MAX_POSITION",
    ),
    (
        "camera far",
        dict(camera=[CameraMeasurement(0.0, -2e5, 0.0, "car", 0.9)]),
        r"camera\[0\] position .* farther than MAX_POSITION",
    ),
    ("t overflow", dict(t=1e300), r"frame rejected: the track states overflow.*dt="),
    ("ego overflow", dict(ego=EgoMotion(1e305, 0.0)), r"frame rejected.*ego="),
]


@pytest.mark.parametrize(("desc", "kwargs", "match"), BAD_STEPS, ids=[b[0] for b in BAD_STEPS])
def test_bad_step_input_rejects_whole_frame(tracker, desc, kwargs, match):
    before = _snapshot(tracker)
    lidar, camera = _good_frame(4)
    args = dict(t=0.4, ego=EGO, lidar=lidar, camera=camera)
    args.update(kwargs)  # a bad measurement may sit among good ones: the whole frame is rejected
    with pytest.raises(ValueError, match=match):
        tracker.step(**args)
    _assert_same(before, _snapshot(tracker))
    # the tracker is still usable with the next good frame at the same t
    tracker.step(0.4, EGO, *_good_frame(4))
    assert all(np.all(np.isfinite(t.state)) for t in tracker.tracks)
    assert tracker.time == 0.4


def test_bad_measurement_types_checked_in_single_modality_modes():
    for mode in ("camera", "lidar"):
        trk = Tracker(TrackerConfig(mode=mode))
        with pytest.raises(ValueError, match="must be a"):
            trk.step(0.0, EGO, lidar=[(1, 2)], camera=[{"x": 1}])


def test_tracker_rejects_non_config():
    with pytest.raises(ValueError, match="config must be a TrackerConfig"):
        Tracker({"mode": "fused"})  # type: ignore[arg-type]


BAD_CONFIGS = [
    (dict(mode="radar"), r"mode must be one of"),
    (dict(classes=()), r"classes must be a non-empty"),
    (dict(classes=("Car",), per_class={"Car": ClassParams()}), r"lower-case"),
    (dict(default_class="truck"), r"default_class must be one of"),
    (dict(classes=("car", "van")), r"per_class must have exactly the classes.*missing \['van'\]"),
    (dict(ego_sigma_v=-1.0), r"ego_sigma_v must be >= 0"),
    (dict(ego_sigma_omega=math.nan), r"ego_sigma_omega must be finite"),
    (dict(attribute_smoothing=0.0), r"attribute_smoothing must be in \(0, 1\]"),
    (dict(ego_sigma_v=1e200), r"ego_sigma_v must be <= 10000"),
    (dict(per_class={1: ClassParams(), "car": ClassParams()}),
     r"per_class keys must be class names, got 1"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD_CONFIGS)
def test_bad_tracker_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackerConfig(**kwargs)


BAD_PARAMS = [
    (dict(sigma_accel=0.0), r"sigma_accel must be > 0"),
    (dict(sigma_yaw_accel=-1.0), r"sigma_yaw_accel must be > 0"),
    (dict(lidar_sigma="a"), r"lidar_sigma must be a real number"),
    (dict(camera_sigma_depth=(0.1,)), r"camera_sigma_depth must be a pair"),
    (dict(camera_sigma_lateral=(0.1, -0.1)), r"camera_sigma_lateral\[1\] must be >= 0"),
    (dict(lidar_gate_prob=1.0), r"lidar_gate_prob must be in \(0, 1\)"),
    (dict(camera_gate=0.0), r"camera_gate must be > 0"),
    (dict(confirm_hits=4, confirm_window=3), r"confirm_hits .* must be <= confirm_window"),
    (dict(delete_hits=0), r"delete_hits must be >= 1"),
    (dict(delete_window=2.5), r"delete_window must be an int"),
    (dict(birth_min_score=1.2), r"birth_min_score must be in \[0, 1\]"),
    (dict(heading_flip="yes"), r"heading_flip must be a bool"),
    (dict(heading_flip_threshold=4.0), r"heading_flip_threshold must be in \(0, pi\]"),
    # finite but overflowing when squared: a birth with an inf covariance made every later
    # frame fail with "the track states overflow"
    (dict(init_sigma_v=1e200), r"init_sigma_v must be <= 10000 .*got 1e\+200"),
    (dict(sigma_accel=1e200), r"sigma_accel must be <= 10000"),
    (dict(lidar_surface_sigma=1e200), r"lidar_surface_sigma must be <= 10000"),
    (dict(camera_sigma_depth=(1e200, 0.0)), r"camera_sigma_depth\[0\] must be <= 10000"),
    (dict(default_dims=(4.0, 2.0, 1e9)), r"default_dims\[2\] must be <= 10000"),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD_PARAMS)
def test_bad_class_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ClassParams(**kwargs)


def test_yaml_unknown_keys_and_bad_values(tmp_path):
    cases = {
        "tracker:\n  speed: 3\n": r"unknown key\(s\) \['speed'\]",
        "tracker:\n  per_class:\n    car: {sigma_acc: 1}\n": r"unknown key\(s\) \['sigma_acc'\]",
        "tracker:\n  per_class:\n    car: {sigma_accel: -1}\n": r"sigma_accel must be > 0",
        "tracker:\n  per_class:\n    truck: {}\n": r"per_class must have exactly the classes",
        "tracker: [1, 2]\n": r"must be a mapping",
        "tracker: 0\n": r"tracker config section must be a mapping, got 0",
        "tracker: false\n": r"tracker config section must be a mapping, got False",
        "tracker:\n  per_class: []\n": r"per_class must be a mapping, got \[\]",
        "tracker:\n  per_class: {car: 0}\n": r"per_class.car must be a mapping, got 0",
        "tracker:\n  mode: [\n": r"not valid YAML",
        "tracker:\n  per_class: {1: {}, truck: {}}\n": r"per_class keys must be class names",
    }
    for k, (text, match) in enumerate(cases.items()):
        path = tmp_path / f"c{k}.yaml"
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            TrackerConfig.from_yaml(path)
    with pytest.raises(ValueError, match="does not exist"):
        TrackerConfig.from_yaml(tmp_path / "missing.yaml")


@pytest.mark.parametrize("mode", ["camera", "lidar", "fused"])
def test_far_measurement_never_poisons_a_fresh_tracker(mode):
    """A finite but absurd position used to start a track with an inf covariance (camera mode)
    or one whose Q overflowed (lidar mode), after which every frame raised: now it is refused."""
    trk = Tracker(TrackerConfig(mode=mode))
    far_lidar = [LidarMeasurement(1e200, 0.0)]
    far_cam = [CameraMeasurement(1e200, 0, 0, "car", 0.9)]
    with pytest.raises(ValueError, match="MAX_POSITION"):
        trk.step(0.0, EGO, lidar=far_lidar, camera=far_cam)
    assert trk.tracks == [] and trk.time is None
    for k in range(4):
        trk.step(0.1 * k, EGO, *_good_frame(k))
    assert trk.tracks, "the tracker must still start tracks from good frames"
    for t in trk.tracks:
        assert np.all(np.isfinite(t.state)) and np.all(np.isfinite(t.covariance))


@pytest.mark.parametrize(("make", "field"), [
    (lambda: Tracker(TrackerConfig()).step(10**400, EGO), "t"),
    (lambda: EgoMotion(v=10**400, omega=0.0), "EgoMotion.v"),
    (lambda: LidarMeasurement(x=10**400, y=0.0), "LidarMeasurement.x"),
    (lambda: CameraMeasurement(x=0.0, y=0.0, psi=10**400, cls="car"), "CameraMeasurement.psi"),
])
def test_an_int_beyond_the_float_range_is_a_value_error(make, field):
    """float(10**400) raises OverflowError, which used to escape from the checks."""
    with pytest.raises(ValueError, match=rf"^{field} must be finite, got an int of 401 digits"):
        make()


@pytest.mark.parametrize("scale", [1e-200, 1e200])
def test_a_tiny_or_huge_but_valid_lidar_covariance_is_accepted(scale):
    """The 2x2 determinant test underflowed to 0 for 1e-200 I (refused as not positive
    definite, though the measurement's own check had accepted it) and overflowed for 1e200 I."""
    from fusionmot.tracking.inputs import _check_cov

    cov = np.array([[1.0, 0.3], [0.3, 2.0]]) * scale
    tracker = Tracker(TrackerConfig(mode="lidar"))
    tracker.step(0.0, EGO, lidar=[LidarMeasurement(x=20.0, y=1.0, covariance=cov)])
    assert len(tracker.tracks) == 1
    # the scale-free test still refuses an indefinite matrix at either scale (the
    # measurement's constructor refuses it before the tracker sees it)
    with pytest.raises(ValueError, match=r"z must be positive definite"):
        _check_cov("z", np.array([[1.0, 2.0], [2.0, 1.0]]) * scale, 2)


def test_returned_track_arrays_are_read_only():
    """A caller writing NaN into a returned track's state used to poison the tracker: every
    later frame was refused ("the track states overflow"). In-place writes are refused now;
    a reassigned attribute is refused by the next step (the test below)."""
    tracker = Tracker(TrackerConfig(mode="lidar"))
    (trk,) = tracker.step(0.0, EGO, lidar=[LidarMeasurement(x=20.0, y=1.0)],
                          include_tentative=True)
    with pytest.raises(ValueError, match="read-only"):
        trk.state[0] = math.nan
    with pytest.raises(ValueError, match="read-only"):
        trk.covariance[0, 0] = -1.0
    state = trk.state.copy()
    state[0] = 99.0  # a copy is the caller's own
    (trk,) = tracker.step(0.1, EGO, lidar=[LidarMeasurement(x=19.6, y=1.0)],
                          include_tentative=True)
    assert np.all(np.isfinite(trk.state)) and abs(trk.state[0] - 19.6) < 0.5


@pytest.mark.parametrize(
    ("name", "value"),
    [("cls", "truck"), ("state", np.full(5, np.nan)), ("covariance", None),
     ("status", "confirmed"), ("history", None), ("hits", -1), ("class_votes", None),
     ("dims", (1.0, 2.0)), ("z", math.inf), ("score", 2.0)],
)
def test_a_returned_track_is_a_frozen_snapshot(tracker: Tracker, name: str, value: object):
    """Rebinding an attribute of a returned track used to crash the next step deep inside
    numpy, or pass a NaN state to the filter. Returned tracks are frozen snapshots now: a
    rebinding is refused where it is made, and the tracker goes on exactly like one whose
    tracks nobody touched."""
    twin = copy.deepcopy(tracker)
    (trk,) = tracker.tracks
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(trk, name, value)
    if isinstance(getattr(trk, name), list):
        getattr(trk, name).clear()  # a snapshot's list is its own copy
    a = tracker.step(0.4, EGO, *_good_frame(4), include_tentative=True)
    b = twin.step(0.4, EGO, *_good_frame(4), include_tentative=True)
    assert [t.id for t in a] == [t.id for t in b]
    for s, t in zip(a, b, strict=True):
        np.testing.assert_array_equal(s.state, t.state)
        np.testing.assert_array_equal(s.covariance, t.covariance)
        assert s.history == t.history and s.status is t.status


def test_tracks_built_from_numpy_strings_and_numbers_are_not_taken_for_tampered_ones():
    """The read-back check must accept what the tracker itself stores: a class given as a
    numpy str, numpy floats for score and z."""
    tracker = Tracker()
    for k in range(6):
        lidar, _ = _good_frame(k)
        # born a car; then the cyclist votes (numpy str) outweigh it and become the class
        cls, score = ("car", 0.4) if k < 2 else (np.str_("cyclist"), np.float32(0.9))
        cam = [CameraMeasurement(10.1 - 0.5 * k, 1.0, 0.0, cls, score, dims=(1.8, 0.6, 1.7),
                                 z=np.float64(0.8))]  # fmt: skip
        out = tracker.step(0.1 * k, EGO, lidar, cam)
    assert len(out) == 1 and out[0].cls == "cyclist" and type(out[0].cls) is str


def test_numpy_numbers_are_accepted_in_class_params():
    params = ClassParams(confirm_hits=np.int64(2), heading_vote_max_std=np.float32(0.6))
    assert type(params.confirm_hits) is int and params.confirm_hits == 2
    assert params.heading_vote_max_std == pytest.approx(0.6)
    with pytest.raises(ValueError, match=r"heading_vote_max_std must be a real number"):
        ClassParams(heading_vote_max_std="0.6")
