"""lane_change_events: onset, crossing, end, direction and abort from hand-built lane truth."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.truth.lane_change_events import EVENT_FIELDS, lane_change_events

WIDTH = 3.7
NEAR = 0.36  # within 0.1 lane widths (0.37 m) of the target's centre
FAR = 0.38  # just outside


def vehicle(vid, lane, target, side, offset, first_step=0, steps=None):
    """Rows of one vehicle: (vehicle, step, lane, target, side, target_offset)."""
    n = len(lane)
    assert len(target) == len(side) == len(offset) == n
    step = np.arange(first_step, first_step + n) if steps is None else np.asarray(steps)
    return (np.full(n, vid), step, np.asarray(lane), np.asarray(target), np.asarray(side),
            np.asarray(offset, dtype=float))


def events_of(*vehicles, **kwargs):
    columns = [np.concatenate(parts) for parts in zip(*vehicles, strict=True)]
    return lane_change_events(*columns, WIDTH, **kwargs)


def as_rows(events) -> list[tuple]:
    return list(zip(*(events[name].tolist() for name in EVENT_FIELDS), strict=True))


def clean(vid=1, side=1, first_step=0):
    """A lane change from lane 1 to 1 + side: onset at step 3, crossing at 5, end at 7."""
    to = 1 + side
    return vehicle(vid,
                   lane=[1, 1, 1, 1, 1, to, to, to, to, to],
                   target=[1, 1, 1, to, to, to, to, to, to, to],
                   side=[0, 0, 0, side, side, 0, 0, 0, 0, 0],
                   offset=[0, 0, 0, 3.7, 2.8, 1.5, FAR, NEAR, 0.1, 0.0],
                   first_step=first_step)


@pytest.mark.parametrize("side", [1, -1])
def test_a_clean_lane_change(side):
    events = events_of(clean(side=side))
    assert as_rows(events) == [(1, 3, 5, 7, side, False)]
    assert set(events) == set(EVENT_FIELDS)
    assert events["aborted"].dtype == bool
    for name in ("vehicle", "onset", "crossing", "end", "direction"):
        assert events[name].dtype == np.int64


def test_end_fraction_sets_the_end():
    # 0.2 lane widths = 0.74 m: the step-6 offset of 0.38 m already counts
    assert as_rows(events_of(clean(), end_fraction=0.2)) == [(1, 3, 5, 6, 1, False)]
    # 0.01 lane widths = 0.037 m: only the step-9 offset of 0 counts
    assert as_rows(events_of(clean(), end_fraction=0.01)) == [(1, 3, 5, 9, 1, False)]


def test_steps_are_reported_not_row_indices():
    assert as_rows(events_of(clean(vid=7, first_step=100))) == [(7, 103, 105, 107, 1, False)]


def test_an_aborted_lane_change():
    # the target reverts to the current lane before the vehicle crosses
    rows = vehicle(1,
                   lane=[1, 1, 1, 1, 1, 1, 1, 1],
                   target=[1, 1, 2, 2, 2, 1, 1, 1],
                   side=[0, 0, 1, 1, 1, 0, 0, 0],
                   offset=[0, 0, 3.7, 3.2, 2.9, 0.5, 0.1, 0.0])
    assert as_rows(events_of(rows)) == [(1, 2, -1, 5, 1, True)]


def test_an_abort_into_the_other_direction_starts_a_new_lane_change():
    rows = vehicle(1,
                   lane=[1, 1, 1, 1, 1, 1, 1, 0, 0, 0],
                   target=[1, 1, 2, 2, 2, 0, 0, 0, 0, 0],
                   side=[0, 0, 1, 1, 1, -1, -1, 0, 0, 0],
                   offset=[0, 0, 3.7, 3.5, 3.3, 3.9, 2.5, 1.0, NEAR, 0.0])
    assert as_rows(events_of(rows)) == [(1, 2, -1, 5, 1, True), (1, 5, 7, 8, -1, False)]


def test_a_chained_lane_change():
    # crosses into lane 2 at step 3, then targets lane 3 at step 4 before settling in lane 2
    rows = vehicle(1,
                   lane=[1, 1, 1, 2, 2, 3, 3, 3],
                   target=[1, 2, 2, 2, 3, 3, 3, 3],
                   side=[0, 1, 1, 0, 1, 0, 0, 0],
                   offset=[0, 3.7, 2.0, 1.5, 3.5, 1.7, 0.6, 0.2])
    assert as_rows(events_of(rows)) == [(1, 1, 3, 4, 1, False), (1, 4, 5, 7, 1, False)]


@pytest.mark.parametrize(("warmup", "found"), [(0, True), (3, True), (4, False), (10, False)])
def test_warmup_skips_onsets_too_soon_after_first_sight(warmup, found):
    # onset 3 steps after the vehicle is first seen (at step 50)
    events = events_of(clean(first_step=50), warmup=warmup)
    assert as_rows(events) == ([(1, 53, 55, 57, 1, False)] if found else [])


def test_warmup_counts_from_each_vehicles_first_step():
    events = events_of(clean(vid=1, first_step=0), clean(vid=2, first_step=5), warmup=3)
    assert as_rows(events) == [(1, 3, 5, 7, 1, False), (2, 8, 10, 12, 1, False)]


def test_an_event_still_open_when_the_vehicle_leaves_view_is_not_reported():
    columns = clean(vid=1)
    truncated = tuple(column[:7] for column in columns)  # last seen at step 6, before its end
    # another vehicle follows in the arrays: its rows must not close vehicle 1's event
    assert as_rows(events_of(truncated)) == []
    assert as_rows(events_of(truncated, clean(vid=2))) == [(2, 3, 5, 7, 1, False)]


def test_a_gap_in_the_steps_starts_a_new_segment():
    lane_change, settled = clean(), vehicle(1, [2] * 5, [2] * 5, [0] * 5, [0.0] * 5)
    # steps 0-4 (onset at 3, still open), out of view, then steps 10-14 settled in the target
    rows = tuple(np.concatenate([a[:5], b]) for a, b in zip(lane_change, settled, strict=True))
    rows[1][5:] = np.arange(10, 15)
    assert as_rows(events_of(rows)) == []
    # without the gap, the same rows make one lane change that ends at step 5
    contiguous = tuple(column.copy() for column in rows)
    contiguous[1][:] = np.arange(10)
    assert as_rows(events_of(contiguous)) == [(1, 3, 5, 5, 1, False)]


def test_warmup_restarts_after_a_gap():
    first = vehicle(1, [1] * 5, [1] * 5, [0] * 5, [0.0] * 5)
    second = clean(first_step=20)  # back in view at step 20, onset at 23
    rows = tuple(np.concatenate(parts) for parts in zip(first, second, strict=True))
    assert as_rows(events_of(rows, warmup=3)) == [(1, 23, 25, 27, 1, False)]
    assert as_rows(events_of(rows, warmup=4)) == []


def test_an_onset_on_the_first_row_after_a_gap_is_skipped():
    first = vehicle(1, [1] * 5, [1] * 5, [0] * 5, [0.0] * 5)
    rows = tuple(np.concatenate([a, b[3:]]) for a, b in zip(first, clean(first_step=20),
                                                             strict=True))
    assert rows[1][5] == 23  # the new segment begins with the onset row
    assert as_rows(events_of(rows)) == []


def test_side_zero_never_starts_an_event():
    # the target changes to a lane on another road segment (route following): side stays 0
    rows = vehicle(1,
                   lane=[1, 1, 1, 1, 5, 5, 5],
                   target=[1, 1, 5, 5, 5, 5, 5],
                   side=[0, 0, 0, 0, 0, 0, 0],
                   offset=[0, 0, 3.7, 2.0, 1.0, 0.1, 0.0])
    assert as_rows(events_of(rows)) == []


def test_an_onset_at_the_very_first_tracked_row_is_skipped():
    rows = vehicle(1,
                   lane=[1, 1, 2, 2, 2],
                   target=[2, 2, 2, 2, 2],
                   side=[1, 1, 0, 0, 0],
                   offset=[2.5, 2.0, 1.0, 0.2, 0.0])
    assert as_rows(events_of(rows)) == []
    # the same maneuver seen one step earlier is reported
    earlier = vehicle(1,
                      lane=[1, 1, 1, 2, 2, 2],
                      target=[1, 2, 2, 2, 2, 2],
                      side=[0, 1, 1, 0, 0, 0],
                      offset=[0.0, 2.5, 2.0, 1.0, 0.2, 0.0])
    assert as_rows(events_of(earlier)) == [(1, 1, 3, 4, 1, False)]


def test_several_vehicles_and_no_events():
    events = events_of(vehicle(3, [0] * 4, [0] * 4, [0] * 4, [0.0] * 4),
                       clean(vid=4, side=-1), clean(vid=9, side=1, first_step=2))
    assert as_rows(events) == [(4, 3, 5, 7, -1, False), (9, 5, 7, 9, 1, False)]
    empty = events_of(vehicle(3, [0] * 4, [0] * 4, [0] * 4, [0.0] * 4))
    assert all(empty[name].shape == (0,) for name in EVENT_FIELDS)
