"""Surrogate safety metrics against closed forms on constructed cases."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.risk.risk_metrics import (
    distance_to_collision,
    time_headway,
    time_to_collision,
    time_to_react,
    time_to_react_at,
)

CAR = np.array([5.0, 2.0])  # length, width [m]


def state(x, vx, y=0.0, vy=0.0):
    return np.array([x, vx, y, vy])


@pytest.mark.parametrize(("ego", "other", "ttc"), [
    (state(0, 30), state(55, 20), (55 - 5) / 10),          # closing on a leader
    (state(0, 20), state(-35, 30), (35 - 5) / 10),         # a follower closing in
    (state(0, 20), state(55, 30), np.inf),                 # the leader pulls away
    (state(0, 30), state(55, 20, y=2.5), np.inf),          # no lateral overlap (2.5 > 2)
    (state(0, 30), state(55, 20, y=1.9), 5.0),             # overlap by 0.1 m
    (state(0, 30), state(4.0, 20), 0.0),                   # already touching
])
def test_ttc_closed_form(ego, other, ttc):
    assert time_to_collision(ego, other, CAR, CAR) == pytest.approx(ttc)


def test_headway_and_distance_to_collision():
    ego, leader = state(0, 25), state(55, 25)
    assert time_headway(ego, leader, CAR, CAR) == pytest.approx(50 / 25)
    assert distance_to_collision(ego, leader, CAR, CAR) == np.inf  # same speed: no course
    assert distance_to_collision(ego, state(55, 20), CAR, CAR) == pytest.approx(50.0)
    assert time_headway(ego, state(-30, 25), CAR, CAR) == np.inf  # a follower is no leader


def test_batched_over_pairs():
    ego = np.broadcast_to(state(0, 30), (3, 4))
    others = np.stack([state(55, 20), state(55, 40), state(105, 20)])
    np.testing.assert_allclose(time_to_collision(ego, others, CAR, CAR), [5.0, np.inf, 10.0])


def test_time_to_react_by_braking_closed_form():
    # gap 50 m, closing 10 m/s, b = 5 m/s^2: needs 10 m, so (50 - 10) / 10 = 4 s
    ttr = time_to_react(state(0, 30), state(55, 20), CAR, CAR, 5.0, 3.0, free_lane=False)
    assert ttr == pytest.approx(4.0)


def test_time_to_react_by_steering_when_braking_is_too_late():
    # gap 5 m, closing 20 m/s: braking needs 40 m; steering 2 m at 4 m/s^2 takes 1 s
    ego, other = state(0, 30), state(10, 10)
    brake_only = time_to_react(ego, other, CAR, CAR, 5.0, 4.0, free_lane=False)
    assert brake_only == pytest.approx((5 - 400 / 10) / 20)
    with_lane = time_to_react(ego, other, CAR, CAR, 5.0, 4.0, free_lane=True)
    assert with_lane == pytest.approx(0.25 - 1.0)  # TTC 0.25 s - 1 s: inevitable
    far = time_to_react(state(0, 30), state(105, 10), CAR, CAR, 5.0, 4.0, free_lane=True)
    assert far == pytest.approx(max((100 - 40) / 20, 5.0 - 1.0))


def test_time_to_react_off_course_is_infinite_and_follower_needs_a_lane():
    assert time_to_react(state(0, 20), state(55, 30), CAR, CAR, 5, 3, False) == np.inf
    follower = time_to_react(state(0, 20), state(-35, 30), CAR, CAR, 5, 3, False)
    assert follower == -np.inf  # braking does not help against a follower


def test_braking_is_no_way_out_from_oncoming_traffic():
    # oncoming at 20 m/s, gap 95 m, closing 50 m/s: TTC 1.9 s; steering 2 m at 4 m/s^2 takes 1 s
    ego, oncoming = state(0, 30), state(100, -20)
    assert time_to_react(ego, oncoming, CAR, CAR, 5.0, 4.0, free_lane=False) == -np.inf
    assert time_to_react(ego, oncoming, CAR, CAR, 5.0, 4.0, free_lane=True) == pytest.approx(
        1.9 - 1.0)
    assert time_to_react_at(1.5, ego, oncoming, CAR, CAR, 5.0, 4.0, False) == -np.inf
    # a stopped vehicle whose estimate drifts slightly backwards is still braked for
    assert time_to_react(ego, state(100, -0.5), CAR, CAR, 5.0, 4.0, False) == pytest.approx(
        (95 - 30.5 ** 2 / 10) / 30.5)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"ego": np.zeros(3)}, "ego must have shape \\(..., 4\\)"),
    ({"other_size": np.array([5.0, np.nan])}, "other_size must be finite"),
])
def test_bad_input_names_the_argument(kwargs, message):
    args = {"ego": state(0, 30), "other": state(55, 20), "ego_size": CAR,
            "other_size": CAR} | kwargs
    with pytest.raises(ValueError, match=message):
        time_to_collision(**args)


def test_bad_limits():
    with pytest.raises(ValueError, match="max_braking must be a finite number > 0; got 0"):
        time_to_react(state(0, 30), state(55, 20), CAR, CAR, 0, 3.0, False)


def test_time_to_react_at_the_ttc_equals_the_constant_velocity_formula():
    ego, other = state(0, 30), state(55, 20)
    ttc = time_to_collision(ego, other, CAR, CAR)
    for free in (False, True):
        cv = time_to_react(ego, other, CAR, CAR, 5.0, 4.0, free_lane=free)
        at = time_to_react_at(ttc, ego, other, CAR, CAR, 5.0, 4.0, free_lane=free)
        if not free:  # steering: CV needs the current overlap (2 m), here the full clearance
            assert at == pytest.approx(cv)
    # a predicted conflict in 1 s, closing at 15 m/s: braking needs 1.5 s, steering 1 s
    late = time_to_react_at(1.0, state(0, 25), state(12, 10, y=3.0), CAR, CAR, 5.0, 4.0, True)
    assert late == pytest.approx(max(1.0 - 15 / 10, 1.0 - 1.0))
    assert time_to_react_at(np.inf, ego, other, CAR, CAR, 5.0, 4.0, True) == np.inf


def test_a_rounding_error_of_closing_speed_is_no_collision_course():
    """Vehicles at equal speed read a closing speed of one float unit (25 - nextafter(25, 0)
    = 3.6e-15 m/s): before, a TTC and a time to react of 1.4e16 s; now inf, as for exactly
    equal speeds. Closing at 2e-6 m/s, above the tolerance of 1e-6, still closes."""
    from behavior_id.core.risk.risk_metrics import CLOSING_TOLERANCE

    ego = state(0, 25.0)
    rounded = state(55, np.nextafter(25.0, 0.0))
    args = (CAR, CAR, 6.0, 4.0, True)
    assert 0 < ego[1] - rounded[1] < CLOSING_TOLERANCE == 1e-6
    assert time_to_collision(ego, rounded, CAR, CAR) == np.inf
    assert time_to_react(ego, rounded, *args) == np.inf
    assert distance_to_collision(ego, rounded, CAR, CAR) == np.inf
    behind = state(-55, np.nextafter(25.0, 30.0))  # a follower a float unit faster
    assert time_to_collision(ego, behind, CAR, CAR) == np.inf
    slow = state(55, 25.0 - 2e-6)
    assert time_to_collision(ego, slow, CAR, CAR) == pytest.approx(50 / 2e-6)
