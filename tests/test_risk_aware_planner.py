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
