"""State-estimation metrics on hand-made tracks with known errors."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from fusionmot.eval.state import (
    StateEvaluator,
    TrackSnapshot,
    beats_paper,
    table2_markdown,
    table3_markdown,
    tracking_markdown,
)


@dataclass
class GT:
    name: str
    cls: str
    state: np.ndarray


def _truth(k: int) -> list[GT]:
    return [
        GT("car_1", "car", np.array([10.0 + k, 0.0, 0.1, 8.0, 0.02])),
        GT("pedestrian_1", "pedestrian", np.array([5.0, 4.0 - 0.1 * k, -1.5, 1.2, 0.0])),
    ]


def test_constant_offsets_give_exact_statistics() -> None:
    ev = StateEvaluator(gate=2.0)
    for k in range(10):
        car, ped = _truth(k)
        trk = TrackSnapshot(7, "car", car.state + [0.3, 0.4, math.radians(10), -0.2, 0.05])
        # pedestrian: position error alternates 0.1 / 0.3 m along x
        off = 0.1 if k % 2 == 0 else 0.3
        trk2 = TrackSnapshot(9, "pedestrian", ped.state + [off, 0.0, 0.0, 0.0, 0.0])
        ev.add_frame(0.1 * k, [car, ped], [trk, trk2])
    res = ev.result()
    car = res.agents["car_1"].stats
    assert car["pos"].rmse == pytest.approx(0.5)
    assert car["pos"].maae == pytest.approx(0.5)
    assert car["psi_deg"].rmse == pytest.approx(10.0)
    assert car["v"].mae == pytest.approx(0.2)
    assert car["omega_deg"].rmse == pytest.approx(math.degrees(0.05))
    ped = res.agents["pedestrian_1"].stats["pos"]
    assert ped.rmse == pytest.approx(math.sqrt((0.01 + 0.09) / 2))
    assert ped.mae == pytest.approx(0.2)
    assert ped.maae == pytest.approx(0.3)
    # pooled: 10 samples of 0.5, 5 of 0.1, 5 of 0.3
    expect = math.sqrt((10 * 0.25 + 5 * 0.01 + 5 * 0.09) / 20)
    assert res.pooled["pos"].rmse == pytest.approx(expect)
    assert res.agents["car_1"].coverage == 1.0
    assert res.agents["car_1"].id_switches == 0


def test_heading_error_wraps() -> None:
    ev = StateEvaluator()
    gt = GT("car_1", "car", np.array([10.0, 0.0, -math.pi + 0.05, 5.0, 0.0]))
    trk = TrackSnapshot(1, "car", np.array([10.0, 0.0, math.pi - 0.05, 5.0, 0.0]))
    ev.add_frame(0.0, [gt], [trk])
    assert ev.result().agents["car_1"].stats["psi_deg"].rmse == pytest.approx(math.degrees(0.1))


def test_id_switch_fragmentation_coverage_time_to_confirm() -> None:
    ev = StateEvaluator(gate=2.0)
    for k in range(10):
        car, ped = _truth(k)
        tracks = []
        if k >= 2:  # car track appears at frame 2 (t = 0.2), id changes at frame 6
            tracks.append(TrackSnapshot(1 if k < 6 else 2, "car", car.state.copy()))
        if k not in (3, 4):  # pedestrian lost for two frames while visible
            tracks.append(TrackSnapshot(5, "pedestrian", ped.state.copy()))
        # tentative tracks never count
        tracks.append(TrackSnapshot(99, "car", car.state.copy(), confirmed=False))
        ev.add_frame(0.1 * k, [car, ped], tracks)
    res = ev.result()
    car, ped = res.agents["car_1"], res.agents["pedestrian_1"]
    assert car.id_switches == 1
    assert car.track_ids == [1, 2]
    assert car.time_to_confirm == pytest.approx(0.2)
    assert car.coverage == pytest.approx(0.8)
    assert car.fragmentations == 0
    assert ped.fragmentations == 1
    assert ped.coverage == pytest.approx(0.8)
    assert ped.id_switches == 0
    assert ped.time_to_confirm == 0.0


def test_previous_match_is_kept_inside_the_gate() -> None:
    ev = StateEvaluator(gate=2.0)
    gt = GT("car_1", "car", np.array([10.0, 0.0, 0.0, 5.0, 0.0]))
    ev.add_frame(0.0, [gt], [TrackSnapshot(1, "car", np.array([10.5, 0.0, 0.0, 5.0, 0.0]))])
    # a closer track appears: the old one is still in the gate, so no switch
    out = ev.add_frame(
        0.1,
        [gt],
        [
            TrackSnapshot(1, "car", np.array([11.0, 0.0, 0.0, 5.0, 0.0])),
            TrackSnapshot(2, "car", np.array([10.1, 0.0, 0.0, 5.0, 0.0])),
        ],
    )
    assert out == {"car_1": 1}
    # outside the gate nothing is matched
    out = ev.add_frame(0.2, [gt], [TrackSnapshot(1, "car", np.array([13.0, 0.0, 0.0, 5.0, 0.0]))])
    assert out == {}
    assert ev.result().agents["car_1"].id_switches == 0


def test_visibility_limits_coverage_and_ttc() -> None:
    ev = StateEvaluator()
    for k in range(6):
        car, _ = _truth(k)
        tracks = [TrackSnapshot(3, "car", car.state.copy())] if k >= 4 else []
        ev.add_frame(0.1 * k, [car], tracks, visible={"car_1"} if k >= 3 else set())
    a = ev.result().agents["car_1"]
    assert a.frames_visible == 3
    assert a.coverage == pytest.approx(2 / 3)
    assert a.time_to_confirm == pytest.approx(0.1)


def test_tables_json_and_bad_input() -> None:
    ev = StateEvaluator()
    car, ped = _truth(0)
    ev.add_frame(0.0, [car, ped], [TrackSnapshot(1, "car", car.state + [0.1, 0, 0, 0, 0])])
    res = ev.result()
    md = table2_markdown(res)
    assert "car_1" in md and "0.100" in md
    assert "| RMSE | pos [m] | 0.1000 |" in table3_markdown({"fused": res})
    assert "car_1" in tracking_markdown({"fused": res})
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["agents"]["pedestrian_1"]["rmse"]["pos"] is None
    assert d["agents"]["car_1"]["class"] == "car"
    assert beats_paper(res)["car_1"]["pos"] is True
    with pytest.raises(ValueError, match="increase"):
        ev.add_frame(0.0, [car], [])
    with pytest.raises(ValueError, match="gate"):
        StateEvaluator(gate=-1.0)
    with pytest.raises(ValueError, match="finite"):
        ev.add_frame(1.0, [GT("x", "car", np.array([np.nan, 0, 0, 0, 0]))], [])


def test_errors_are_scored_only_where_visible_unless_asked() -> None:
    for score_invisible, expect in ((False, 0.1), (True, math.sqrt((0.01 + 4 * 1.0) / 5))):
        ev = StateEvaluator(score_invisible=score_invisible)
        for k in range(5):
            car, _ = _truth(k)
            off = 0.1 if k == 0 else 1.0  # the coasting track drifts while unseen
            trk = TrackSnapshot(1, "car", car.state + [off, 0, 0, 0, 0])
            ev.add_frame(0.1 * k, [car], [trk], visible={"car_1"} if k == 0 else set())
        a = ev.result().agents["car_1"]
        assert a.stats["pos"].rmse == pytest.approx(expect)
        assert a.frames_matched == 5 and a.coverage == 1.0
