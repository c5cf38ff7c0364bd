"""Anchoring the box on the faces a LiDAR cluster shows (``lidar_face_anchor``).

Clusters come from the simulator's ray caster (labelled points of one exact box), so the true
centre is known; the heading-based offset of ``visible_surface_offset`` is the reference the
anchoring must beat.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.geometry import Box3D
from fusionmot.sim.lidar import LidarSimulator
from fusionmot.sim.world import SceneObject, World
from fusionmot.tracking.config import ClassParams
from fusionmot.tracking.measurement import (
    anchored_surface_fit,
    anchored_surface_offset,
    cluster_axis,
    visible_surface_offset,
)

L, W = 4.7, 1.85
SENSOR = np.zeros(2)


def _scan(x: float, y: float, psi: float, sensor: str = "RS-M1x2") -> np.ndarray:
    """(K, 2) ground-plane points of one simulated car (no clutter, seeded noise)."""
    box = Box3D(x, y, 0.75, L, W, 1.45, psi)
    scan = LidarSimulator(sensor).scan(World(0.0, (SceneObject(1, "car", box, moving=True),)),
                                       rng=0)
    return scan.points[scan.labels == 1][:, :2].astype(float)


def _heading_based(x: float, y: float, psi: float) -> np.ndarray:
    return visible_surface_offset(np.array([[x, y]]), np.array([psi]), np.array([L]),
                                  np.array([W]))[0]


@pytest.mark.parametrize(
    ("x", "y", "psi"),
    [(40.0, 0.0, 0.0), (20.0, 5.0, 0.6), (15.0, -6.0, 1.57), (30.0, 3.0, math.pi)],
    ids=["from-behind", "oblique", "broadside", "head-on"],
)
@pytest.mark.parametrize("heading_error", [0.0, 0.05, -0.05, 0.1])
def test_anchored_centre_is_the_box_centre(x, y, psi, heading_error):
    pts = _scan(x, y, psi)
    cen = pts.mean(axis=0)
    est = psi + heading_error
    fallback = _heading_based(x, y, est)
    off, ok = anchored_surface_offset(pts, cen, est, 0.05, L, W, SENSOR, fallback)
    assert ok
    np.testing.assert_allclose(cen - off, [x, y], atol=0.03)


def test_heading_based_offset_is_biased_where_anchoring_is_not():
    """The kink: 3 degrees of heading error behind a car shrinks the rear-face offset."""
    pts = _scan(40.0, 0.0, 0.0)
    cen = pts.mean(axis=0)
    fallback = _heading_based(40.0, 0.0, 0.05)
    assert np.hypot(*(cen - fallback - [40.0, 0.0])) > 0.2
    off, ok = anchored_surface_offset(pts, cen, 0.05, 0.05, L, W, SENSOR, fallback)
    assert ok and np.hypot(*(cen - off - [40.0, 0.0])) < 0.03


@pytest.mark.parametrize(("x", "y", "psi"), [(20.0, 5.0, 0.6), (15.0, -6.0, 1.57)])
@pytest.mark.parametrize("heading_error", [1.2, -1.4, 1.57])
def test_a_visible_side_corrects_a_heading_off_by_about_90_degrees(x, y, psi, heading_error):
    """The "end face" the heading points to spans the car's length: it is the side."""
    pts = _scan(x, y, psi)
    cen = pts.mean(axis=0)
    off, ok = anchored_surface_offset(pts, cen, psi + heading_error, 0.3, L, W, SENSOR,
                                      np.zeros(2))
    assert ok
    np.testing.assert_allclose(cen - off, [x, y], atol=0.03)


@pytest.mark.parametrize(("x", "y", "psi"), [(20.0, 5.0, 0.6), (15.0, -6.0, 1.57)])
def test_a_visible_side_lengthens_a_short_box(x, y, psi):
    """Given 4.2 m for a 4.7 m car, the box still ends where the seen side ends."""
    pts = _scan(x, y, psi)
    cen = pts.mean(axis=0)
    off, ok = anchored_surface_offset(pts, cen, psi, 0.05, 4.2, W, SENSOR, np.zeros(2))
    assert ok
    np.testing.assert_allclose(cen - off, [x, y], atol=0.06)


def test_flipped_heading_gives_the_same_box():
    pts = _scan(20.0, 5.0, 0.6)
    cen = pts.mean(axis=0)
    a, _ = anchored_surface_offset(pts, cen, 0.6, 0.05, L, W, SENSOR, np.zeros(2))
    b, _ = anchored_surface_offset(pts, cen, 0.6 + math.pi, 0.05, L, W, SENSOR, np.zeros(2))
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_far_end_occluded_still_anchors_on_the_near_faces():
    x, y, psi = 20.0, 5.0, 0.6
    pts = _scan(x, y, psi)
    u = (pts - [x, y]) @ np.array([math.cos(psi), math.sin(psi)])
    seen = pts[u < -0.5]  # the front 2.85 m hidden, e.g. behind a building corner
    cen = seen.mean(axis=0)
    fallback = _heading_based(x, y, psi)
    assert np.hypot(*(cen - fallback - [x, y])) > 0.5  # the centroid slid backwards
    off, ok = anchored_surface_offset(seen, cen, psi, 0.05, L, W, SENSOR, fallback)
    assert ok
    np.testing.assert_allclose(cen - off, [x, y], atol=0.05)


def test_fallbacks():
    pts = _scan(20.0, 5.0, 0.6)
    cen = pts.mean(axis=0)
    fb = np.array([0.3, -0.2])
    # heading unknown
    off, ok = anchored_surface_offset(pts, cen, 0.6, 0.7, L, W, SENSOR, fb)
    assert not ok and np.array_equal(off, fb)
    # a handful of points shows no face
    off, ok = anchored_surface_offset(pts[:2], pts[:2].mean(0), 0.6, 0.05, L, W, SENSOR, fb)
    assert not ok and np.array_equal(off, fb)
    # a single column of points (a pole, or one ring's hits on an edge) spans no face
    col = np.array([[20.0, 5.0]] * 10) + np.linspace(0, 0.02, 10)[:, None]
    off, ok = anchored_surface_offset(col, col.mean(0), 0.6, 0.05, L, W, SENSOR, fb)
    assert not ok
    # two cars nose to tail: a 9.7 m "side" is not one 4.7 m car
    two = np.concatenate([pts, pts + 5.0 * np.array([math.cos(0.6), math.sin(0.6)])])
    off, ok = anchored_surface_offset(two, two.mean(0), 0.6, 0.05, L, W, SENSOR, fb)
    assert not ok
    # anchoring would move the centre by more than max(l, w) / 2 from the fallback's
    far = np.array([3.0, 3.0])
    off, ok = anchored_surface_offset(pts, cen, 0.6, 0.05, L, W, SENSOR, far)
    assert not ok and np.array_equal(off, far)


@pytest.mark.parametrize(("x", "y", "psi"),
                         [(40.0, 0.0, 0.0), (20.0, 5.0, 0.6), (40.0, 12.0, 1.57),
                          (15.0, -6.0, 1.57), (30.0, 10.0, -0.8)],
                         ids=["from-behind", "oblique", "broadside-40m", "broadside-15m",
                              "oblique-right"])
def test_fit_axis_error_is_covered_by_variance_plus_floor(x, y, psi):
    """The faces' axis is the box's, modulo pi, to within the std the tracker gives it.

    Twelve scans with independent range noise: the axes' RMS error about the truth is below
    1 deg and below ``sqrt(axis_var + floor^2)`` with a floor (``lidar_axis_sigma``) of
    0.02 rad. The TLS variance alone is not enough: points of the other face near the corner
    bias an oblique view's axis by up to 0.7 deg.
    """
    sim = LidarSimulator("RS-M1x2")
    box = Box3D(x, y, 0.75, L, W, 1.45, psi)
    world = World(0.0, (SceneObject(1, "car", box, moving=True),))
    err, std = [], []
    for seed in range(12):
        scan = sim.scan(world, rng=seed)
        pts = scan.points[scan.labels == 1][:, :2].astype(float)
        est = psi + 0.05
        fit = anchored_surface_fit([pts], pts.mean(0)[None], np.array([est]),
                                   np.array([0.05]), np.array([L]), np.array([W]), SENSOR,
                                   _heading_based(x, y, est)[None])
        assert fit.anchored[0] and np.isfinite(fit.axis[0])
        err.append(math.remainder(fit.axis[0] - psi, math.pi))
        std.append(math.sqrt(fit.axis_var[0]))
    rms = float(np.sqrt(np.mean(np.square(err))))
    assert rms < math.radians(1.0)
    assert rms < math.sqrt(np.mean(np.square(std)) + 0.02**2)


DATA = Path(__file__).parent / "data"


def test_fit_rejects_a_direction_that_contradicts_the_clusters_long_axis():
    """car_2 of the urban scene (CNN seed 4, t = 4.5 s), broadside 46 m away: 381 points on its
    side (a 4.6 m line along y, long axis -85 deg) plus 33 sparse ones up to 2 m behind it,
    while the track's heading is -52 +- 32 deg. The search within 3 std of that heading settled
    on -10.5 deg, 75 deg off the side, and fitted it to 1.7 deg, so the faces' axis turned the
    track. With the long-axis check (the heading is vague) the frame gives no fit (one frame
    later, from -55 deg, it gives -89.7)."""
    d = np.load(DATA / "broadside_car_46m.npz")
    assert abs(math.remainder(cluster_axis(d["points"], float(d["length"])) - math.pi / 2,
                              math.pi)) < math.radians(6.0)
    fit = anchored_surface_fit([d["points"].astype(float)], d["centroid"][None],
                               np.array([d["psi"]]), np.array([d["sigma_psi"]]),
                               np.array([d["length"]]), np.array([d["width"]]), d["sensor"],
                               d["fallback"][None])
    assert not fit.anchored[0] and np.isnan(fit.axis[0])


def test_long_axis_check_keeps_the_fit_of_a_partly_seen_car_with_a_known_heading():
    """Half of a car's side and its rear face, in equal numbers: the cluster's principal axis
    leans 34 deg off the box, past the check's 25 deg, but with a heading known to 6 deg the
    fit is right (1.1 deg, centre 2 cm) and is kept; applying the check to every fit threw it
    away (49 of 330 such fits in simulated, partly hidden scans)."""
    length, width, xc, yc = 4.5, 1.8, 15.0, 6.0
    rng = np.random.default_rng(0)
    x0, y0 = xc - length / 2, yc - width / 2  # the corner the sensor sees
    side = np.column_stack([x0 + np.linspace(0, 2.25, 40), np.full(40, y0)])
    rear = np.column_stack([np.full(40, x0), y0 + np.linspace(0, width, 40)])
    pts = np.vstack([side, rear]) + rng.normal(0.0, 0.02, (80, 2))
    cen = pts.mean(0)
    assert abs(math.degrees(cluster_axis(pts - cen, length))) > 30.0
    fit = anchored_surface_fit([pts], cen[None], np.array([0.0]), np.array([0.1]),
                               np.array([length]), np.array([width]), SENSOR,
                               (cen - [xc, yc] + [0.3, 0.2])[None])
    assert fit.anchored[0] and abs(math.degrees(fit.axis[0])) < 2.0
    assert np.hypot(*(cen - fit.offset[0] - [xc, yc])) < 0.05


@pytest.mark.parametrize("est_deg", [-52.0, -40.0, 130.0, 140.0])
def test_long_axis_check_keeps_right_fits_from_a_heading_far_off(est_deg):
    """The same broadside car, simulated cleanly: from headings 40-52 deg off (std 32 deg) the
    fit finds the side's direction in some scans and no fit in others, never a wrong one."""
    x, y, psi = 46.0, 12.0, math.pi / 2
    est, sig = math.radians(est_deg), math.radians(32.0)
    hits = 0
    for seed in range(4):
        box = Box3D(x, y, 0.75, L, W, 1.45, psi)
        scan = LidarSimulator("RS-M1x2").scan(
            World(0.0, (SceneObject(1, "car", box, moving=True),)), rng=seed)
        pts = scan.points[scan.labels == 1][:, :2].astype(float)
        fit = anchored_surface_fit([pts], pts.mean(0)[None], np.array([est]), np.array([sig]),
                                   np.array([L]), np.array([W]), SENSOR,
                                   _heading_based(x, y, est)[None])
        if np.isfinite(fit.axis[0]):
            hits += 1
            assert abs(math.remainder(fit.axis[0] - psi, math.pi)) < math.radians(3.0)
        if fit.anchored[0]:
            cen = pts.mean(0) - fit.offset[0]
            assert np.hypot(*(cen - [x, y])) < 0.3
    assert hits >= 1


def test_fit_gives_no_axis_where_it_does_not_anchor():
    pts = _scan(20.0, 5.0, 0.6)
    fit = anchored_surface_fit([pts[:2]], pts[:2].mean(0)[None], np.array([0.6]),
                               np.array([0.05]), np.array([L]), np.array([W]), SENSOR,
                               np.zeros((1, 2)))
    assert not fit.anchored[0] and np.isnan(fit.axis[0]) and np.isnan(fit.axis_var[0])


# ---------------------------------------------------------------- in the tracker


def _follow(anchor: bool, split: bool = False, frames: int = 12) -> tuple[np.ndarray, Tracker]:
    """A car parked 40 m ahead of the stopped ego; camera headings 3 degrees off, exact dims.

    Returns the tracked position error of the last frame and the tracker.
    """
    car = ClassParams(lidar_face_anchor=anchor, camera_sigma_psi=0.05, lidar_surface_sigma=0.05)
    cfg = TrackerConfig(per_class={**TrackerConfig().per_class, "car": car})
    tracker = Tracker(cfg)
    pts = _scan(40.0, 0.0, 0.0)
    for k in range(frames):
        if split:  # the clusterer cut the rear face in two
            left, right = pts[pts[:, 1] >= 0.0], pts[pts[:, 1] < 0.0]
            lidar = [LidarMeasurement(*part.mean(axis=0), points_xy=part) for part in (left, right)]
        else:
            lidar = [LidarMeasurement(*pts.mean(axis=0), points_xy=pts)]
        cam = [CameraMeasurement(40.0, 0.0, 0.05, "car", 0.9, dims=(L, W, 1.45))]
        tracks = tracker.step(0.1 * k, EgoMotion(0.0, 0.0), lidar=lidar, camera=cam)
    (trk,) = tracks
    return trk.position - [40.0, 0.0], tracker


def test_tracker_anchoring_removes_the_square_on_bias():
    err_off, _ = _follow(anchor=False)
    err_on, tracker = _follow(anchor=True)
    assert err_off[0] < -0.15  # the heading-based offset leaves the track short
    assert np.hypot(*err_on) < 0.05
    assert tracker.last_report.anchored == 1


def test_tracker_gathers_the_fragments_of_a_split_cluster():
    err, tracker = _follow(anchor=True, split=True)
    assert np.hypot(*err) < 0.05
    assert tracker.last_report.anchored == 1


@pytest.mark.parametrize("axis_sigma", [0.0, 0.02])
def test_tracker_takes_the_faces_axis_as_heading(axis_sigma):
    """A car broadside at 40 m, camera headings 8 deg off (std 0.15 rad), exact dims.

    Without the axis measurement the track keeps the camera's bias; with it, the birth and
    every update take the seen side's direction and the heading is right to within 1 deg.
    A flipped camera heading stays flipped (the axis fixes the heading modulo pi only).
    """
    car = ClassParams(camera_sigma_psi=0.15, lidar_surface_sigma=0.05,
                      lidar_axis_sigma=axis_sigma)
    psi = 1.57
    pts = _scan(40.0, 12.0, psi)
    for cam_psi, expect in ((psi + 0.14, psi), (psi + 0.14 + math.pi, psi + math.pi)):
        tracker = Tracker(TrackerConfig(per_class={**TrackerConfig().per_class, "car": car}))
        for k in range(6):
            lidar = [LidarMeasurement(*pts.mean(axis=0), points_xy=pts)]
            cam = [CameraMeasurement(40.0, 12.0, cam_psi, "car", 0.9, dims=(L, W, 1.45))]
            (trk,) = tracker.step(0.1 * k, EgoMotion(0.0, 0.0), lidar=lidar, camera=cam,
                                  include_tentative=True)
            if k == 0 and axis_sigma > 0:  # the birth already takes the axis
                assert abs(math.remainder(trk.state[2] - expect, 2 * math.pi)) < 0.02
        err = abs(math.remainder(trk.state[2] - expect, 2 * math.pi))
        if axis_sigma > 0:
            assert err < math.radians(1.0)
        else:
            assert err > math.radians(4.0)


def test_a_merged_cluster_is_not_anchored():
    """Two cars nose to tail in one cluster: a 9.7 m side is not one 4.7 m car."""
    a, b = _scan(20.0, 5.0, 0.0), _scan(25.0, 5.0, 0.0)
    pts = np.concatenate([a, b])
    tracker = Tracker()
    for k in range(4):
        cam = [CameraMeasurement(20.0, 5.0, 0.0, "car", 0.9, dims=(L, W, 1.45))]
        lidar = [LidarMeasurement(*pts.mean(axis=0), points_xy=pts)]
        tracks = tracker.step(0.1 * k, EgoMotion(0.0, 0.0), lidar=lidar, camera=cam,
                              include_tentative=True)
    (trk,) = tracks
    assert tracker.last_report.anchored == 0
    assert trk.last_update == "fused"  # the cluster did update it, with the heading-based offset


def test_points_xy_validation_names_the_field():
    with pytest.raises(ValueError, match=r"LidarMeasurement.points_xy\[1\] must be finite"):
        LidarMeasurement(1.0, 2.0, points_xy=[[1.0, 2.0], [np.nan, 2.0]])
    with pytest.raises(ValueError, match=r"points_xy must have shape \(K, 2\)"):
        LidarMeasurement(1.0, 2.0, points_xy=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"points_xy must have shape \(K, 2\)"):
        LidarMeasurement(1.0, 2.0, points_xy=np.zeros((0, 2)))
    z = LidarMeasurement(1.0, 2.0, points_xy=[[1.0, 2.0]])
    assert not z.points_xy.flags.writeable
    # the tracker checks again (arrays can be swapped in behind the dataclass's back)
    object.__setattr__(z, "points_xy", np.array([[np.inf, 0.0]]))
    tracker = Tracker()
    with pytest.raises(ValueError, match=r"lidar\[0\].points_xy\[0\] must be finite"):
        tracker.step(0.0, EgoMotion(0.0, 0.0), lidar=[z])
    assert tracker.tracks == []


def test_lidar_face_anchor_must_be_a_bool():
    with pytest.raises(ValueError, match="lidar_face_anchor must be a bool"):
        ClassParams(lidar_face_anchor=1)


# ---------------------------------------------------------------- birth heading from the axis


@pytest.mark.parametrize(
    ("x", "y", "psi", "tol_deg"),
    [(30.0, 0.0, 1.57, 0.5), (40.0, 12.0, 1.57, 8.0), (15.0, -6.0, 1.57, 8.0),
     (20.0, 5.0, 0.6, 20.0)],
    ids=["broadside", "side-and-a-bit-of-end", "near-side-and-end", "oblique"],
)
def test_cluster_axis_is_the_box_axis_modulo_pi(x, y, psi, tol_deg):
    """A side alone gives the axis exactly; an end face in view leans it towards the diagonal
    (measured: 5.4 deg with the end 17 deg into view, 17 deg for an oblique L-shape)."""
    axis = cluster_axis(_scan(x, y, psi), L)
    assert -math.pi / 2 < axis <= math.pi / 2
    assert abs(math.remainder(axis - psi, math.pi)) < math.radians(tol_deg)


def test_cluster_axis_rejects_clusters_that_show_no_length():
    """From behind only the rear face shows: its line lies across the axis, so no axis."""
    assert math.isnan(cluster_axis(_scan(40.0, 0.0, 0.0), L))
    rng = np.random.default_rng(0)
    assert math.isnan(cluster_axis(rng.normal(size=(50, 2)) * 0.2, 0.6))  # a round blob
    assert math.isnan(cluster_axis(np.array([[0.0, 0.0], [1.0, 0.0]]), L))  # too few points
    assert math.isnan(cluster_axis(np.zeros((0, 2)), L))  # none


@pytest.mark.parametrize("birth_axis_sigma", [0.0, 0.5])
def test_an_unknown_camera_heading_is_born_from_the_cluster_axis(birth_axis_sigma):
    """Car at 40 m, 17 deg left, seen side-on; camera heading 40 deg off and uncertain (std 2
    rad).

    With ``birth_axis_sigma`` the birth takes the cluster's axis (5.4 deg off here: a strip of
    the rear face is in view), on the camera's side of it, and the faces then anchor the box;
    without it the track keeps the camera's value.
    """
    psi = 1.57
    pts = _scan(40.0, 12.0, psi)
    car = ClassParams(birth_axis_sigma=birth_axis_sigma)
    cfg = TrackerConfig(per_class={**TrackerConfig().per_class, "car": car})
    cov = np.diag([1.0, 0.1, 4.0])
    for cam_psi, expect in ((psi + 0.7, psi), (psi + math.pi - 0.7, psi + math.pi)):
        tracker = Tracker(cfg)
        cam = [CameraMeasurement(40.0, 12.0, cam_psi, "car", 0.9, dims=(L, W, 1.45),
                                 covariance=cov)]
        lidar = [LidarMeasurement(*pts.mean(axis=0), points_xy=pts)]
        (trk,) = tracker.step(0.0, EgoMotion(0.0, 0.0), lidar=lidar, camera=cam,
                              include_tentative=True)
        err = abs(math.remainder(trk.state[2] - expect, 2 * math.pi))
        if birth_axis_sigma > 0:
            assert err < math.radians(6.0)
            assert trk.covariance[2, 2] == pytest.approx(birth_axis_sigma**2)
            assert np.hypot(*(trk.position - [40.0, 12.0])) < 0.05  # anchored on the side
        else:
            assert err == pytest.approx(0.7, abs=1e-9)
            assert trk.covariance[2, 2] == pytest.approx(4.0)


def test_birth_axis_leaves_a_known_camera_heading_alone():
    psi = 1.57
    pts = _scan(40.0, 12.0, psi)
    car = ClassParams(birth_axis_sigma=0.5)
    tracker = Tracker(TrackerConfig(per_class={**TrackerConfig().per_class, "car": car}))
    cam = [CameraMeasurement(40.0, 12.0, psi + 0.3, "car", 0.9, dims=(L, W, 1.45),
                             covariance=np.diag([1.0, 0.1, 0.25]))]  # std 0.5 < 0.6 rad
    lidar = [LidarMeasurement(*pts.mean(axis=0), points_xy=pts)]
    (trk,) = tracker.step(0.0, EgoMotion(0.0, 0.0), lidar=lidar, camera=cam,
                          include_tentative=True)
    assert trk.state[2] == pytest.approx(psi + 0.3)
    assert trk.covariance[2, 2] == pytest.approx(0.25)


def test_birth_axis_sigma_must_not_be_negative():
    with pytest.raises(ValueError, match="ClassParams.birth_axis_sigma"):
        ClassParams(birth_axis_sigma=-0.1)


@pytest.mark.parametrize("birth_min_extent", [0.0, 0.3])
def test_a_car_detection_does_not_start_a_track_on_a_pedestrian_sized_cluster(
    birth_min_extent,
):
    """A far car detection, 1.5 m off in depth, pairs with a 0.4 m wide cluster on its ray
    (a pedestrian's): with ``birth_min_extent`` 0.3 (0.54 m of a 1.8 m wide car) no track
    starts there, while the car's own 4.7 m cluster still starts one."""
    car = ClassParams(birth_min_extent=birth_min_extent)
    cfg = TrackerConfig(per_class={**TrackerConfig().per_class, "car": car})
    rng = np.random.default_rng(0)
    blob = np.array([30.0, 0.0]) + rng.uniform(-0.2, 0.2, size=(40, 2))
    cam = [CameraMeasurement(31.5, 0.0, 0.0, "car", 0.9, dims=(L, W, 1.45))]
    tracker = Tracker(cfg)
    tracks = tracker.step(0.0, EgoMotion(0.0, 0.0), camera=cam, include_tentative=True,
                          lidar=[LidarMeasurement(*blob.mean(axis=0), points_xy=blob)])
    assert len(tracks) == (0 if birth_min_extent > 0 else 1)
    pts = _scan(30.0, 0.0, 1.57)  # the car itself, broadside
    tracker = Tracker(cfg)
    tracks = tracker.step(0.0, EgoMotion(0.0, 0.0), camera=cam, include_tentative=True,
                          lidar=[LidarMeasurement(*pts.mean(axis=0), points_xy=pts)])
    assert len(tracks) == 1


def test_birth_min_extent_must_not_be_negative():
    with pytest.raises(ValueError, match="ClassParams.birth_min_extent"):
        ClassParams(birth_min_extent=-0.1)
