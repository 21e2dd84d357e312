"""Crash traces: every cause is reachable by its rule, and a traced episode reads back right."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.studies.crash_trace import CAUSES, TRACE_COLUMNS, CrashRecorder, cause


def row(**values: object) -> dict[str, object]:
    base: dict[str, object] = dict.fromkeys(TRACE_COLUMNS, np.nan)
    base.update(ego_changed_lane=False, other_changed_lane=False, dx_m=8.0,
                lowest_target_speed_mps=20.0, target_speed_mps_1s=25.0, horizon_3s="near_term",
                horizon_1s="near_term",
                p_other_maneuver_1s=0.9)
    base.update(values)
    return base


@pytest.mark.parametrize("values, braking, faster, expected", [
    ({"ego_changed_lane": True, "dx_m": -6.0}, True, True, "ego_lane_change"),
    ({"dx_m": -6.0}, True, False, "rear_ended_while_braking"),
    ({"dx_m": -6.0}, False, True, "rear_ended"),
    ({"other_changed_lane": True, "p_other_maneuver_1s": 0.2}, False, True,
     "cut_in_not_predicted"),
    ({"other_changed_lane": True}, False, True, "cut_in_not_avoided"),
    ({}, False, True, "faster_into_closing_gap"),
    ({"target_speed_mps_1s": 20.0}, False, False, "speed_floor"),
    ({"horizon_3s": "none", "horizon_1s": "none"}, False, False, "conflict_not_seen"),
    ({"horizon_3s": "none", "horizon_1s": "long_horizon"}, False, False, "horizon_too_short"),
    ({}, False, False, "other"),
    ({"dx_m": np.nan}, False, True, "other"),  # no vehicle hit was found
])
def test_each_cause_has_its_rule(values, braking, faster, expected):
    assert cause(row(**values), braking=braking, faster=faster) == expected
    assert expected in CAUSES


class Vehicle:
    def __init__(self, speed: float, target: float) -> None:
        self.speed, self.target_speed = speed, target
        self.target_speeds = np.array([20.0, 25.0, 30.0])


def test_a_recorded_crash_reads_back_the_steps_one_and_three_seconds_before():
    recorder = CrashRecorder(0.1, 4.0)
    risk = {"p_collision": np.full(5, 0.0), "time_to_conflict": np.full(5, 5.0),
            "horizon": np.full(5, 2)}
    for k in range(40):  # 4 s: a vehicle in the left lane cuts in ahead of the ego
        t = 0.1 * k
        ego = np.array([25.0 * t, 25.0, 0.0, 0.0])
        y = max(4.0 - 2.0 * max(t - 2.0, 0.0), 0.0)
        tracks = {"vehicle_id": np.array([7]), "x": np.array([25.0 * t + 6.0]),
                  "y": np.array([y]), "p_straight": np.array([1 - 0.3 * (t > 2.5)]),
                  "p_left": np.array([0.0]), "p_right": np.array([0.3 * (t > 2.5)]),
                  "time_to_react_s": np.array([2.0 - 0.1 * k])}
        recorder.record(t, 3, Vehicle(25.0, 30.0), ego, {**risk, "p_collision":
                        np.full(5, 0.01 * k)}, tracks)
    out = recorder.trace("mmae", 4, 4.0, 7, None, Vehicle(25.0, 30.0),
                         np.array([100.0, 25.0, 0.0, 0.0]), np.array([106.0, 0.2]))
    assert out["action_1s"] == out["action_3s"] == "FASTER"
    assert out["p_collision_1s"] == pytest.approx(0.01 * 30)  # the step at t = 3.0 s
    assert out["p_collision_3s"] == pytest.approx(0.01 * 10)  # at t = 1.0 s
    assert out["other_dy_m_3s"] == pytest.approx(4.0)      # in the left lane at 1.0 s
    assert out["p_other_maneuver_1s"] == pytest.approx(0.3)  # its right lane change
    assert out["other_changed_lane"] and not out["ego_changed_lane"]
    assert out["cause"] == "cut_in_not_predicted"
