"""M/N track management: truth tables of the pure status functions, and inside the Tracker."""

from __future__ import annotations

import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.tracking.config import ClassParams
from fusionmot.tracking.management import (
    confirmation_failed,
    next_status,
    should_confirm,
    should_delete,
)
from fusionmot.types import TrackStatus

T, F = True, False
TEN, CON, DEL = TrackStatus.TENTATIVE, TrackStatus.CONFIRMED, TrackStatus.DELETED


# (history, M_c, N_c, confirm?, failed?)
CONFIRM_TABLE = [
    ([T], 1, 1, True, False),
    ([T], 2, 3, False, False),
    ([T, T], 2, 3, True, False),
    ([T, F], 2, 3, False, False),
    ([T, F, T], 2, 3, True, False),
    ([T, F, F], 2, 3, False, True),
    ([T, T], 3, 3, False, False),
    ([T, F], 3, 3, False, True),
    ([T, T, T], 3, 3, True, False),
    ([T, F, T, F], 3, 5, False, False),
    ([T, F, T, F, F], 3, 5, False, True),
    ([T, F, T, F, T], 3, 5, True, False),
    ([T, F, F, T, T, T], 3, 4, False, True),  # hits after the window do not count
]


@pytest.mark.parametrize(("history", "m", "n", "confirm", "failed"), CONFIRM_TABLE)
def test_confirmation_truth_table(history, m, n, confirm, failed):
    assert should_confirm(history, m, n) is confirm
    assert confirmation_failed(history, m, n) is failed


# (history, M_e, N_e, delete?)
DELETE_TABLE = [
    ([T, T, T], 2, 5, False),  # young: missing frames count as hits
    ([T, T, F, F, F], 2, 5, False),
    ([T, F, F, F, F], 2, 5, True),
    ([T, T, T, T, T, F, F, F, F], 2, 5, True),  # last five: T F F F F -> 1 hit
    ([T, T, T, T, T, T, F, F, F], 2, 5, False),  # last five: T T F F F -> 2 hits
    ([T, F], 1, 1, True),
    ([F, T], 1, 1, False),
    ([T, T, F, F], 3, 4, True),
    ([T, T, T, F], 3, 4, False),
]


@pytest.mark.parametrize(("history", "m", "n", "delete"), DELETE_TABLE)
def test_deletion_truth_table(history, m, n, delete):
    assert should_delete(history, m, n) is delete


# (status, history, expected) with M_c=2, N_c=3, M_e=2, N_e=4
STATUS_TABLE = [
    (TEN, [T], TEN),
    (TEN, [T, T], CON),
    (TEN, [T, F], TEN),
    (TEN, [T, F, T], CON),
    (TEN, [T, F, F], DEL),
    (CON, [T, T, T, T], CON),
    (CON, [T, T, F, F], CON),
    (CON, [T, T, T, F, F, F], DEL),
    (CON, [T, F, F, F], DEL),
    (DEL, [T, T, T], DEL),
]


@pytest.mark.parametrize(("status", "history", "expected"), STATUS_TABLE)
def test_next_status_truth_table(status, history, expected):
    assert next_status(status, history, 2, 3, 2, 4) is expected


def _run(tracker: Tracker, pattern: list[bool]) -> list[TrackStatus | None]:
    """Feed one static object; pattern says whether it is measured each frame."""
    statuses = []
    for k, seen in enumerate(pattern):
        lidar = [LidarMeasurement(10.0, 2.0)] if seen else []
        camera = [CameraMeasurement(10.0, 2.0, 0.0, "car", 0.9)] if seen else []
        tracker.step(0.1 * k, EgoMotion(0.0, 0.0), lidar=lidar, camera=camera)
        live = [trk for trk in tracker.tracks if trk.id == 1]
        statuses.append(live[0].status if live else None)
    return statuses


def test_tracker_applies_m_of_n_from_config():
    params = ClassParams(confirm_hits=3, confirm_window=4, delete_hits=2, delete_window=3)
    cfg = TrackerConfig(per_class={**TrackerConfig().per_class, "car": params})
    got = _run(Tracker(cfg), [T, F, T, T, T, F, F, F])
    # birth; miss; hit; 3rd hit within the first 4 frames -> confirmed at frame 3;
    # frame 5: last 3 = T T F (2 hits) kept; frame 6: last 3 = T F F (1 hit) -> deleted
    assert got == [TEN, TEN, TEN, CON, CON, CON, None, None]
    # failed confirmation: two misses in the first 4 frames make 3 hits impossible
    got = _run(Tracker(cfg), [T, F, F, T])
    assert got == [TEN, TEN, None, None]
