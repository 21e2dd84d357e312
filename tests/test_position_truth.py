"""Truth from positions: lane changes, bounces, excursions and straight driving, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.roads.lane_map import Lane, LaneMap
from behavior_id.core.roads.reference_path import ReferencePath
from behavior_id.core.truth.position_truth import PositionTruthRule, position_truth

DT = 0.1
WIDTH = 3.6
LANES = LaneMap.straight([0.0, WIDTH, 2 * WIDTH], WIDTH)


def ramp(n: int, start: int, steps: int, size: float) -> np.ndarray:
    """Lateral position: 0 until ``start``, then a linear move of ``size`` over ``steps``."""
    k = np.arange(n)
    return size * np.clip((k - start) / steps, 0.0, 1.0)


def truth_of(y, track=0, lanes=LANES, s=None, rule=None):
    n = len(y)
    s = 25.0 * DT * np.arange(n) if s is None else s
    return position_truth(np.full(n, track), np.arange(n), s, np.asarray(y, float), lanes, DT,
                          rule)


def test_lane_keeping_has_no_event_and_is_straight_after_the_warmup():
    y = 0.2 * np.sin(np.arange(200) * 0.05)  # wander within the lane
    truth = truth_of(y)
    assert len(truth.events["onset"]) == 0
    np.testing.assert_array_equal(truth.straight, np.arange(200) >= 10)


def test_a_lane_change_by_hand():
    """0 -> 3.6 m at 0.72 m/s from step 50 to 100: the centre crosses 1.8 m at step 75."""
    y = ramp(200, 50, 50, WIDTH)
    truth = truth_of(y)
    events = truth.events
    assert list(events["label"]) == ["lane_change"]
    # the first sample after which it moves; the first one in the new lane; the first one
    # within 0.1 lane widths of the new centre (3.24 m, step 95)
    assert (events["onset"][0], events["crossing"][0], events["end"][0]) == (50, 76, 95)
    assert events["direction"][0] == 1
    # straight again 2 s after the end
    np.testing.assert_array_equal(truth.straight, (np.arange(200) >= 10)
                                  & ((np.arange(200) < 50) | (np.arange(200) > 115)))


def test_a_right_lane_change_and_a_chained_one():
    y = ramp(300, 40, 40, -WIDTH) - ramp(300, 80, 40, WIDTH) + 2 * WIDTH
    events = truth_of(y).events
    assert list(events["label"]) == ["lane_change", "lane_change"]
    assert list(events["direction"]) == [-1, -1]
    # the first one runs on into the second: it ends where the second crosses
    assert events["end"][0] < events["crossing"][1] <= events["end"][1]


def test_in_and_out_across_a_line_within_two_seconds_is_a_bounce():
    k = np.arange(200)
    y = 2.0 * np.exp(-((k - 100) / 8.0) ** 2)  # up to 2.0 m, over the 1.8 m line and back
    events = truth_of(y).events
    assert list(events["label"]) == ["bounce"]
    assert events["onset"][0] < events["crossing"][0] < events["end"][0]


def test_a_move_towards_the_line_that_turns_back_is_an_aborted_excursion():
    k = np.arange(200)
    y = 1.5 * np.exp(-((k - 100) / 10.0) ** 2)  # 1.5 m off the centre, short of the line
    truth = truth_of(y)
    assert list(truth.events["label"]) == ["excursion"]
    assert truth.events["crossing"][0] == -1
    assert not truth.straight[90:110].any()


def test_short_tracks_early_onsets_and_unfinished_lane_changes_are_labelled():
    assert list(truth_of(np.zeros(20)).too_short) == [0]
    early = truth_of(ramp(100, 3, 20, WIDTH)).events
    assert list(early["label"]) == ["early"]
    unfinished = truth_of(ramp(80, 50, 50, WIDTH)).events
    assert list(unfinished["label"]) == ["unfinished"]


def test_gaps_are_samples_not_recorded():
    y = ramp(200, 50, 50, WIDTH)
    y[60:70] = np.nan
    truth = truth_of(y)
    assert list(truth.events["label"]) == ["lane_change"]
    assert not truth.straight[60:70].any()


def test_following_a_bending_lane_is_lane_keeping():
    """A ramp whose centre rises by 3 m over 100 m: a vehicle on its centre has no event."""
    s = np.linspace(0.0, 400.0, 801)
    centre = -8.0 + 3.0 * np.clip((s - 100) / 100, 0, 1)
    lanes = LaneMap(ReferencePath(np.array([[0.0, 0.0], [1e3, 0.0]])),
                    [Lane(0, s, centre, np.full(len(s), WIDTH)), Lane(1, np.zeros(1),
                                                                       np.zeros(1),
                                                                       np.full(1, WIDTH))])
    pos = 25.0 * DT * np.arange(150)
    y = np.interp(pos, s, centre)
    truth = truth_of(y, lanes=lanes, s=pos)
    assert len(truth.events["onset"]) == 0 and truth.straight[10:].all()


def test_bad_settings_are_rejected():
    with pytest.raises(ValueError, match=r"settle_fraction must be in \(0, 0\.5\); got 0\.7"):
        PositionTruthRule(settle_fraction=0.7)
    with pytest.raises(ValueError, match="speed_window must be a finite number > 0"):
        PositionTruthRule(speed_window=0.0)
