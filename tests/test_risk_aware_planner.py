"""The rule-based planner on the risk map."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.risk.risk_aware_planner import choose_action
from behavior_id.core.risk.risk_map import ACTIONS

NONE, LONG, NEAR = 2, 1, 0  # indices in HORIZONS
ALL = np.ones(5, dtype=np.int8)


def action(name: str) -> int:
    return ACTIONS.index(name)


def test_free_road_goes_faster():
    assert choose_action(np.zeros(5), np.full(5, NONE), ALL) == action("FASTER")


def test_least_severe_class_first_then_probability_then_progress():
    p = np.array([0.0, 0.3, 0.0, 0.6, 0.1])
    h = np.array([NONE, LONG, NONE, NEAR, LONG])
    assert choose_action(p, h, ALL) == action("LANE_LEFT")  # ties with LANE_RIGHT: left first
    # a near-term conflict on every lane move leaves braking
    h = np.array([NEAR, NEAR, NEAR, NEAR, LONG])
    assert choose_action(np.array([0.2, 0.5, 0.2, 0.9, 0.4]), h, ALL) == action("SLOWER")
    # probabilities within the tie count as equal: progress decides
    p = np.array([0.105, 0.1, 0.2, 0.104, 0.3])
    assert choose_action(p, np.full(5, LONG), ALL) == action("FASTER")
    assert choose_action(p, np.full(5, LONG), ALL, tie=0.001) == action("IDLE")


def test_without_a_conflict_progress_alone_decides():
    # IDLE's p below p_min is no conflict: it is not traded for a lane change's smaller p
    p = np.array([0.0, 0.04, 0.0, 0.3, 0.0])
    h = np.array([NONE, NONE, NONE, LONG, NONE])
    assert choose_action(p, h, ALL) == action("IDLE")
    assert choose_action(p, np.full(5, NONE), ALL) == action("FASTER")
    # the planner before its crash traces took the least probable of them
    assert choose_action(p, h, ALL, free_by_progress=False) == action("LANE_LEFT")


def test_a_lane_change_under_way_is_finished_unless_going_on_is_near_term():
    p = np.array([0.2, 0.1, 0.0, 0.5, 0.3])
    h = np.array([LONG, LONG, NONE, LONG, LONG])
    assert choose_action(p, h, ALL) == action("LANE_RIGHT")  # no commitment: the safe side
    # changing to the left: aborting (LANE_RIGHT) is not taken; the least p of the rest
    assert choose_action(p, h, ALL, changing=1) == action("IDLE")
    # ... unless going on has a near-term conflict
    h[ACTIONS.index("IDLE")] = NEAR
    assert choose_action(p, h, ALL, changing=1) == action("LANE_RIGHT")
    with pytest.raises(ValueError, match="changing"):
        choose_action(p, h, ALL, changing=2)


def test_one_lane_change_at_a_time():
    # highway_dense seed 13, 4.8 s: changing to the right, a second LANE_RIGHT the only action
    # without a conflict; the planner before this rule chained it across three lanes
    p = np.array([0.036, 0.561, 0.036, 0.881, 0.561])
    h = np.array([NONE, LONG, NONE, LONG, LONG])
    assert choose_action(p, h, ALL) == action("LANE_LEFT")  # no commitment: the first free one
    assert choose_action(p, h, ALL, changing=-1) == action("IDLE")  # neither lane change
    # going on near-term: the reversal comes back, the second lane change does not
    h[ACTIONS.index("IDLE")] = NEAR
    assert choose_action(p, h, ALL, changing=-1) == action("LANE_LEFT")
    # mirrored, changing to the left: LANE_RIGHT is the reversal; without it, not LANE_LEFT
    assert choose_action(p, h, ALL, changing=1) == action("LANE_RIGHT")
    mask = np.array([1, 1, 0, 1, 1])
    assert choose_action(p, h, mask, changing=1) == action("SLOWER")
    # a lane change as the only available action is still taken
    only = np.array([0, 0, 1, 0, 0])
    assert choose_action(p, h, only, changing=-1) == action("LANE_RIGHT")


def test_only_available_actions_are_chosen():
    mask = np.array([0, 1, 1, 0, 1])
    assert choose_action(np.zeros(5), np.full(5, NONE), mask) == action("IDLE")


@pytest.mark.parametrize(("args", "match"), [
    ((np.zeros(4), np.full(5, 2), ALL), "must have shape \\(5,\\)"),
    ((np.full(5, 1.5), np.full(5, 2), ALL), "p_collision must lie in \\[0, 1\\]"),
    ((np.zeros(5), np.full(5, 2), np.zeros(5)), "some action be available"),
])
def test_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        choose_action(*args)
