"""Scenario ground truth: determinism, consistency with the motion models, YAML validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionmot.sim.scenario import (
    AgentConfig,
    Keyframe,
    Scenario,
    ScenarioConfig,
    integrate_path,
)


@pytest.fixture(scope="module")
def urban() -> Scenario:
    return Scenario.load("urban")


def test_urban_has_the_papers_agents(urban: Scenario) -> None:
    classes = sorted(urban.agent_classes.values())
    assert classes == ["car"] * 3 + ["cyclist"] + ["pedestrian"] * 3
    assert len(urban) == 201
    kinds = {k for k, *_ in urban.static_objects()}
    assert {"car", "pole", "vegetation", "wall", "building"} <= kinds


def test_scenario_is_deterministic_and_seeded(urban: Scenario) -> None:
    again = Scenario.load("urban")
    f1, f2 = urban.frame(57), again.frame(57)
    assert f1.truth == f2.truth
    assert f1.world.objects == f2.world.objects
    other = Scenario.load("urban", seed=5)
    assert other.frame(57).truth == f1.truth  # the seed moves clutter only
    assert other.static_objects() != urban.static_objects()


def _ctrv_ego_frame(
    x: np.ndarray, v_e: float, w_e: float, T: float, vy_e: float = 0.0
) -> np.ndarray:
    """The paper's ego-frame CTRV f(x) (Sec. II-D), written out independently here."""
    px, py, psi, v, w = x
    f1 = px + T * v * math.cos(psi) - T * v_e
    f2 = py + T * v * math.sin(psi) - T * vy_e
    c, s = math.cos(w_e * T), math.sin(w_e * T)
    return np.array([f1 * c + f2 * s, -f1 * s + f2 * c, psi + T * (w - w_e), v, w])


def _has_kink(profile, t0: float, t1: float) -> bool:
    return any(t0 < k.t < t1 for k in profile)


def test_truth_integrates_to_the_next_frame(urban: Scenario) -> None:
    """Frame k's truth, pushed through the paper's ego-frame CTRV, gives frame k + 1.

    The ego input is ``Frame.ego``, the ego's motion over the interval, which makes the ego
    part exact. The agents' speeds are averaged over the interval (they are linear in time
    between keyframes), so the check is exact to O(T^3) except across a keyframe kink of an
    agent; those intervals are skipped here and bounded loosely below.
    """
    T = 0.1
    cfg = urban.config
    profiles = {a.name: a.profile for a in cfg.agents}
    worst_pos, worst_psi, worst_kink, checked = 0.0, 0.0, 0.0, 0
    prev = urban.frame(0)
    for k in range(1, len(urban)):
        cur = urban.frame(k)
        v_e, vy_e, w_e = cur.ego.v, cur.ego.vy, cur.ego.omega
        now = cur.truth_by_name()
        for a in prev.truth:
            b = now[a.name]
            x = a.state.copy()
            x[3], x[4] = 0.5 * (a.v + b.v), 0.5 * (a.omega + b.omega)
            # midpoint heading for the direction of the displacement
            x_mid = x.copy()
            x_mid[2] = a.psi + 0.5 * T * x[4]
            pred = _ctrv_ego_frame(x_mid, v_e, w_e, T, vy_e)
            pred[2] = a.psi + T * (x[4] - w_e)
            err_pos = math.hypot(pred[0] - b.x, pred[1] - b.y)
            err_psi = abs(math.remainder(pred[2] - b.psi, 2 * math.pi))
            if _has_kink(profiles[a.name], prev.t, cur.t):
                worst_kink = max(worst_kink, err_pos)
                continue
            checked += 1
            worst_pos = max(worst_pos, err_pos)
            worst_psi = max(worst_psi, err_psi)
        prev = cur
    assert checked > 1000
    # 0.3 mm and 1.5 mm on the urban scene (with the instantaneous ego speeds averaged over
    # the interval, 6 mm: the paper's model then misses the ego's sideways chord offset)
    assert worst_pos < 0.001
    assert worst_psi < 1e-4  # bicycle: omega = v tan(delta)/L is quadratic in t
    assert worst_kink < 0.005


def test_frame_ego_compensates_static_objects_exactly(urban: Scenario) -> None:
    """``Frame.ego`` through the paper's ego model moves a parked object exactly.

    A static object's ego-frame position in frame k, predicted with zero speed and
    ``frame(k).ego``, lands on its position in frame k to rounding. The instantaneous
    ``ego_instant`` does not: at 30 m and more it is centimetres off while the ego's speed or
    yaw rate changes (this error once read as 0.5 m/s of sideways speed on pedestrians).
    """
    statics = [o for o in urban.frame(0).world.objects if not o.moving]
    worst, worst_instant = 0.0, 0.0
    prev = urban.frame(0)
    for k in range(1, len(urban)):
        cur = urban.frame(k)
        T = cur.t - prev.t
        now = {o.id: o.box for o in cur.world.objects}
        for o in statics:
            a = {p.id: p.box for p in prev.world.objects}[o.id]
            b = now[o.id]
            if math.hypot(a.x, a.y) < 30.0:
                continue
            x = np.array([a.x, a.y, a.psi, 0.0, 0.0])
            e = cur.ego
            p = _ctrv_ego_frame(x, e.v, e.omega, T, e.vy)
            worst = max(worst, math.hypot(p[0] - b.x, p[1] - b.y))
            i = cur.ego_instant
            q = _ctrv_ego_frame(x, i.v, i.omega, T, i.vy)
            worst_instant = max(worst_instant, math.hypot(q[0] - b.x, q[1] - b.y))
        prev = cur
    assert urban.frame(0).ego == urban.frame(0).ego_instant
    assert worst < 1e-9
    assert worst_instant > 0.05  # 0.13 m on the urban scene


def test_map_truth_matches_finite_differences(urban: Scenario) -> None:
    for name in urban.agent_names:
        p = urban.agent_path(name)
        T = 0.1
        step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])) / T
        np.testing.assert_allclose(step, 0.5 * (p[1:, 3] + p[:-1, 3]), atol=0.02)
        dpsi = np.diff(p[:, 2]) / T
        np.testing.assert_allclose(dpsi, 0.5 * (p[1:, 4] + p[:-1, 4]), atol=0.02)


def test_world_objects_match_truth_and_sit_on_the_ground() -> None:
    scen = Scenario.load("slope")
    for k in (0, 60, 140):
        f = scen.frame(k)
        by_id = {o.id: o for o in f.world.objects}
        for a in f.truth:
            box = by_id[a.id].box
            assert (box.x, box.y, box.psi) == pytest.approx((a.x, a.y, a.psi))
            assert by_id[a.id].moving and by_id[a.id].name == a.name
        for o in f.world.objects:
            bottom = o.box.z - o.box.h / 2
            assert bottom == pytest.approx(float(f.world.ground.height(o.box.x, o.box.y)))
    # ego frame ground: flat under the ego at the start, 6 % grade ahead after x = 20 m
    g0 = scen.frame(0).world.ground
    assert float(g0.height(0.0, 0.0)) == 0.0
    assert float(g0.height(30.0, 0.0)) == pytest.approx(0.06 * 10.0)
    assert float(g0.height(0.0, 1.0)) == pytest.approx(0.02)


def test_bicycle_turn_radius() -> None:
    # v tan(delta) / L = omega; a full circle returns to the start with radius L / tan(delta)
    L, delta, v = 2.5, math.radians(10.0), 5.0
    omega = v * math.tan(delta) / L
    T = 2 * math.pi / omega
    prof = (Keyframe(t=0.0, v=v, steer_deg=10.0),)
    times = np.array([0.0, T / 2, T])
    path = integrate_path((0.0, 0.0), 0.0, prof, times, "bicycle", L, substep=0.001)
    R = L / math.tan(delta)
    # half-way round, the car is 2 R to the left of the start
    assert path[1, 1] == pytest.approx(2 * R, abs=0.05)
    assert path[2, :2] == pytest.approx([0.0, 0.0], abs=0.05)
    assert path[0, 4] == pytest.approx(omega)


def test_bad_configs_raise() -> None:
    with pytest.raises(ValueError, match="kind"):
        AgentConfig(name="x", kind="truck", start=(0, 0), heading_deg=0,
                    profile=(Keyframe(t=0, v=1),))
    with pytest.raises(ValueError, match="increasing"):
        AgentConfig(name="x", kind="car", start=(0, 0), heading_deg=0,
                    profile=(Keyframe(t=1, v=1), Keyframe(t=0, v=1)))
    with pytest.raises(ValueError, match="v"):
        Keyframe(t=0.0, v=-1.0)
    with pytest.raises(ValueError, match="unknown scenario"):
        Scenario.load("moon")
    with pytest.raises(ValueError, match="unknown key"):
        Scenario.from_mapping({"scenario": {"name": "a", "speed_of_light": 1}})
    with pytest.raises(ValueError, match="frame index"):
        Scenario(ScenarioConfig(duration=1.0)).frame(99)
