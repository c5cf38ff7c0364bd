"""The tracker's pieces on their own: the class table, the vectorised M/N rules (against the
per-track reference functions), the track snapshots and the association stages."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusionmot import TrackStatus
from fusionmot.tracking import TrackerConfig
from fusionmot.tracking.association import (
    pair_stage,
    three_stage_association,
    track_stages,
)
from fusionmot.tracking.classtable import ClassTable
from fusionmot.tracking.config import ClassParams
from fusionmot.tracking.management import next_status, next_status_codes
from fusionmot.tracking.trackset import STATUSES, TrackSet


def test_class_table_has_every_class_params_field_as_a_column():
    cfg = TrackerConfig()
    table = ClassTable(cfg)
    for f in dataclasses.fields(ClassParams):
        col = getattr(table, f.name)
        want = np.array([getattr(cfg.params(c), f.name) for c in cfg.classes])
        np.testing.assert_array_equal(col, want)
        assert col.shape[0] == len(cfg.classes)
    assert table.heading_flip.dtype == bool and table.confirm_hits.dtype.kind == "i"
    assert table.default_dims.shape == (3, 3)
    with pytest.raises(AttributeError, match="no column 'nope'"):
        table.nope  # noqa: B018


@settings(max_examples=150, deadline=None)
@given(
    data=st.data(),
    m_c=st.integers(1, 4),
    extra_c=st.integers(0, 3),
    m_e=st.integers(1, 5),
    extra_e=st.integers(0, 6),
)
def test_vectorised_status_equals_the_reference_rules(data, m_c, extra_c, m_e, extra_e):
    """next_status_codes on right-aligned (N, H) histories against next_status on lists."""
    n_c, n_e = m_c + extra_c, m_e + extra_e
    cfg = TrackerConfig(
        classes=("car",),
        per_class={"car": ClassParams(confirm_hits=m_c, confirm_window=n_c,
                                      delete_hits=m_e, delete_window=n_e)},
    )
    table = ClassTable(cfg)
    h = table.history_length
    ages = data.draw(st.lists(st.integers(0, 3 * h), min_size=1, max_size=8))
    rows, statuses, want = [], [], []
    for age in ages:
        full = data.draw(st.lists(st.booleans(), min_size=age + 1, max_size=age + 1))
        full[0] = True  # the birth frame is a hit
        status = data.draw(st.sampled_from([0, 1]))
        kept = full[-h:]
        row = np.zeros(h, dtype=bool)
        row[h - len(kept):] = kept
        rows.append(row)
        statuses.append(status)
        want.append(next_status(STATUSES[status], kept, m_c, n_c, m_e, n_e))
    got = next_status_codes(
        np.array(statuses), np.array(rows), np.array(ages), np.zeros(len(ages), int), table
    )
    assert [STATUSES[c] for c in got] == want


def test_snapshot_is_frozen_and_copies_nothing_it_could_share_mutably():
    ts = TrackSet.empty(3, 2)
    one = TrackSet(
        ids=np.array([7]), cls=np.array([1]), X=np.arange(5.0)[None], P=np.eye(5)[None],
        status=np.array([1]), age=np.array([1]), hits=np.array([2]),
        history=np.array([[False, True, True]]), dims=np.full((1, 3), np.nan),
        z=np.array([0.8]), score=np.array([0.5]), box2d=np.full((1, 4), np.nan),
        votes=np.array([[0.0, 1.5]]), flip_streak=np.array([0]), heading_agree=np.array([2]),
        last_update=np.array([3]), lidar_index=np.array([4]), camera_index=np.array([-1]),
        cycle_hit=np.array([False]), fresh=np.array([False]), heading_unknown=np.array([False]),
        velocity=np.zeros((1, 2)), velocity_cov=np.eye(2)[None], velocity_cross=np.zeros((1, 2, 2)),
    )
    both = ts.concat(one).freeze()
    trk = both.snapshot(0, ("car", "pedestrian"))
    assert (trk.id, trk.cls, trk.status, trk.age, trk.hits) == (7, "pedestrian",
                                                               TrackStatus.CONFIRMED, 1, 2)
    assert trk.history == [True, True]  # age 1: two valid entries
    assert trk.dims is None and trk.z == 0.8 and trk.box2d is None
    assert trk.class_votes == {"pedestrian": 1.5}
    assert (trk.last_update, trk.lidar_index, trk.camera_index) == ("fused", 4, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        trk.cls = "car"
    with pytest.raises(ValueError, match="read-only"):
        trk.state[0] = 1.0


def test_stages_compose_to_the_three_stage_association():
    rng = np.random.default_rng(3)
    for _ in range(50):
        m, w, n = rng.integers(0, 5, size=3)
        d_lt, d_ct, d_lc = rng.random((m, n)) * 3, rng.random((w, n)) * 3, rng.random((m, w)) * 3
        ref = three_stage_association(d_lt, 1.0, d_ct, 1.5, d_lc, 2.0)
        stages = track_stages(d_lt, 1.0, d_ct, 1.5)
        sub = d_lc[np.ix_(stages.free_lidar, stages.free_camera)]
        got = pair_stage(stages, sub, 2.0)
        assert got == ref
        used_l = {i for i, _ in ref.lidar_track} | {i for i, _, _ in ref.groups}
        assert set(stages.free_lidar.tolist()) == set(range(m)) - used_l
