"""Scoring stream outputs at truth stamps: the same numbers as the synchronous evaluator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fusionmot.eval.state import StateEvaluator, TrackSnapshot
from fusionmot.eval.stream import (
    AgentState,
    StreamEvaluator,
    TruthStamp,
    read_tracks_jsonl,
    read_truth_jsonl,
    score_stream,
    score_tracks_jsonl,
    visible_agents,
    write_truth_jsonl,
)
from fusionmot.io import TracksJsonlWriter
from fusionmot.types import Track, TrackStatus


def _truth(n: int = 6) -> list[TruthStamp]:
    out = []
    for k in range(n):
        t = 0.1 * k
        out.append(TruthStamp(t, (AgentState("car_1", "car", 10.0 + t, 1.0, 0.0, 1.0, 0.0),
                                  AgentState("ped_1", "pedestrian", 5.0, -2.0 - t, -1.5, 1.0,
                                             0.0)),
                              frozenset({"car_1", "ped_1"} if k else {"car_1"})))
    return out


def _track(id_: int, cls: str, state) -> Track:
    return Track(id=id_, cls=cls, state=np.array(state, float), covariance=np.eye(5) * 0.1,
                 status=TrackStatus.CONFIRMED)


def _outputs(truth: list[TruthStamp], skip: int = 2) -> dict[float, list[Track]]:
    """A car track 0.3 m ahead of the truth in every stamp, the pedestrian tracked from k = 2,
    and no output at all at stamp ``skip`` (e.g. a frame the tracker dropped)."""
    out = {}
    for k, st in enumerate(truth):
        if k == skip:
            continue
        car, ped = (a.state for a in st.agents)
        tracks = [_track(1, "car", car + [0.3, 0, 0, 0.5, 0])]
        if k >= 3:
            tracks.append(_track(2, "pedestrian", ped + [0, 0.1, 0.2, 0, 0]))
        out[st.t + 1e-12] = tracks  # through a bag's nanoseconds
    return out


def test_scores_like_the_synchronous_evaluator() -> None:
    truth, outputs = _truth(), _outputs(_truth())
    res = score_stream(truth, outputs)
    ref = StateEvaluator()
    for st in truth:
        tracks = next((v for t, v in outputs.items() if abs(t - st.t) < 1e-6), [])
        ref.add_frame(st.t, st.agents, tracks, st.visible)
    ref_res = ref.result()
    for name in ("car_1", "ped_1"):
        a, b = res.agents[name], ref_res.agents[name]
        assert a.stats == b.stats and a.frames_visible == b.frames_visible
    car = res.agents["car_1"]
    # matched in 5 of 6 stamps (none output at k = 2), 0.3 m and 0.5 m/s off in each
    assert car.frames_matched == 5 and car.fragmentations == 1
    assert car.stats["pos"].rmse == pytest.approx(0.3) and car.stats["v"].mae == pytest.approx(0.5)
    ped = res.agents["ped_1"]
    assert ped.frames_visible == 5 and ped.frames_matched == 3
    assert ped.stats["psi_deg"].rmse == pytest.approx(math.degrees(0.2))
    assert ped.time_to_confirm == pytest.approx(0.2)  # visible from 0.1 s, matched at 0.3 s


def test_outputs_away_from_the_truth_stamps() -> None:
    truth = _truth()
    ev = StreamEvaluator(tolerance=1e-6)
    for st in truth:
        ev.add_truth(st)
    ev.add_output(0.05, [_track(1, "car", [10.05, 1.0, 0.0, 1.0, 0.0])])  # between stamps
    ev.add_output(0.1, [_track(1, "car", [10.1, 1.0, 0.0, 1.0, 0.0])])
    res = ev.result()
    assert ev.unmatched_outputs == 1 and res.agents["car_1"].frames_matched == 1
    with pytest.raises(ValueError, match="none of the 1 output times"):
        score_stream(truth, {0.25: []})
    with pytest.raises(ValueError, match="no truth"):
        StreamEvaluator().result()
    with pytest.raises(ValueError, match="two outputs"):
        score_stream(truth, [(0.1, []), (0.1 + 1e-9, [])])
    with pytest.raises(ValueError, match="TruthStamp"):
        StreamEvaluator().add_truth((0.0, (), frozenset()))  # type: ignore[arg-type]


def test_visible_agents() -> None:
    agents = [AgentState("car_1", "car", 30.0, 0.0, 0, 0, 0),
              AgentState("car_2", "car", 60.0, 0.0, 0, 0, 0),
              AgentState("ped_1", "pedestrian", 10.0, 1.0, 0, 0, 0),
              AgentState("cyc_1", "cyclist", 5.0, 1.0, 0, 0, 0)]
    vis = visible_agents(agents, {"car_1": 12, "car_2": 500, "ped_1": 3},
                         {"ped_1": 0.35, "cyc_1": 0.1},
                         {"car": 50.0, "pedestrian": 40.0, "cyclist": 40.0})
    assert vis == {"car_1", "ped_1"}  # car_2 beyond 50 m; cyc_1 neither seen enough
    with pytest.raises(ValueError, match="cyclist"):
        visible_agents(agents, {}, {}, {"car": 50.0, "pedestrian": 40.0})


def test_truth_and_tracks_files_round_trip(tmp_path) -> None:
    truth = _truth()
    path = write_truth_jsonl(tmp_path / "truth.jsonl", truth, {"scenario": "test"},
                             extra={truth[0].t: {"car_1": {"lidar_points": 7}}})
    header, back = read_truth_jsonl(path)
    assert header == {"scenario": "test"}
    assert [(s.t, s.visible) for s in back] == [(s.t, s.visible) for s in truth]
    assert back[3].agents == truth[3].agents
    assert json.loads(path.read_text().splitlines()[1])["agents"][0]["lidar_points"] == 7
    outputs = _outputs(truth)
    with TracksJsonlWriter(tmp_path / "tracks.jsonl") as w:
        for t, tracks in outputs.items():
            w.write(t, tracks)
    read = read_tracks_jsonl(tmp_path / "tracks.jsonl")
    assert sorted(read) == sorted(outputs)
    assert all(isinstance(s, TrackSnapshot) and s.confirmed for v in read.values() for s in v)
    res = score_tracks_jsonl(tmp_path / "tracks.jsonl", path)
    assert res.agents["car_1"].stats == score_stream(truth, outputs).agents["car_1"].stats


def test_bad_files_are_named(tmp_path) -> None:
    p = tmp_path / "truth.jsonl"
    with pytest.raises(ValueError, match="does not exist"):
        read_truth_jsonl(p)
    p.write_text('{"header": {}}\n{"t": 0.0, "visible": [], "agents": [{"name": "a"}]}\n')
    with pytest.raises(ValueError, match="line 2"):
        read_truth_jsonl(p)
    p.write_text('{"t": 0.1, "visible": [], "agents": []}\n{"t": 0.1, "visible": [], '
                 '"agents": []}\n')
    with pytest.raises(ValueError, match="increase"):
        read_truth_jsonl(p)
    p.write_text("not json\n")
    with pytest.raises(ValueError, match="line 1 is not JSON"):
        read_tracks_jsonl(p)
    p.write_text('{"t": 0.1, "id": 3, "class": "car", "x": 1, "y": 2, "psi": 0, "v": 1}\n')
    with pytest.raises(ValueError, match="omega"):
        read_tracks_jsonl(p)
