"""Pair risk and the risk map on constructed cases: each taxonomy class from its situation."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.filters.prediction import predict_bank
from behavior_id.core.risk.pair_risk import RiskSettings, assess
from behavior_id.core.risk.risk_map import ACTIONS, EgoLimits, candidate_models, predict_candidates
from behavior_id.core.tracking.bank_recipes import lane_target_models

DT, WIDTH, K_Y, K_V = 0.1, 4.0, 0.33, 1.0
Q = np.diag([1e-5, 1e-3, 1e-6, 1e-5])
LANES = np.array([0.0, -4.0, -8.0])  # three lanes; the ego drives in the middle one
SETTINGS = RiskSettings(step=0.1)
IDLE = ACTIONS.index("IDLE")


def situation(others, weights, nis=1.0, ego=(0.0, 25.0, -4.0, 0.0)):
    others = np.asarray(others, float)
    bank = MMAEBank(lane_target_models(WIDTH, K_Y, K_V), DT, Q, 0.0025 * np.eye(2), others,
                    np.diag([0.01, 0.01, 0.001, 0.001]), n_tracks=len(others))
    starts = np.repeat(WIDTH * np.round(others[:, 2:3] / WIDTH), 3, axis=1)
    bank.set_starts(starts)
    bank.set_log_weights(np.log(np.asarray(weights, float)))
    pred = predict_bank(bank, SETTINGS.horizon, SETTINGS.step)
    ego = np.asarray(ego, float)
    models = candidate_models(EgoLimits(), WIDTH, WIDTH * np.round(ego[2] / WIDTH), K_Y, K_V)
    cand = predict_candidates(ego, 1e-4 * np.eye(4), models, Q, SETTINGS.step,
                              len(pred.times))
    history = np.full((len(others), SETTINGS.nis_window, 3), nis)
    return assess(pred, others, history, ego, IDLE, cand, WIDTH, LANES, SETTINGS)


def test_broken_down_vehicle_ahead_is_long_horizon_unexpected_other_at_fault():
    risk = situation([[130.0, 0.0, -4.0, 0.0]], [[0.98, 0.01, 0.01]])
    assert risk.horizon[0] == "long_horizon"
    assert risk.expectation[0] == "unexpected"  # stopped in a travel lane
    assert risk.at_fault[0] == "other"  # unexpected behavior puts the fault on the other
    assert risk.time_to_conflict[0] == pytest.approx((130 - 5) / 25, abs=0.3)


def test_vehicle_parked_on_the_shoulder_is_expected_and_no_conflict_for_keeping_the_lane():
    risk = situation([[130.0, 0.0, -12.0, 0.0]], [[0.98, 0.01, 0.01]])  # beyond lane -8
    assert risk.expectation[0] == "expected"
    assert risk.horizon[0] == "none"
    assert risk.p_collision[0] < 0.01


def test_close_cut_in_is_near_term_with_the_other_at_fault():
    # ahead by 12 m, halfway over from the lane to the left, 8 m/s slower, steering in
    risk = situation([[12.0, 17.0, -1.6, -1.0]], [[0.01, 0.01, 0.98]])
    assert risk.horizon[0] == "near_term"
    assert risk.at_fault[0] == "other"
    assert risk.avoidability[0] in ("avoidable", "inevitable")


def test_an_unexplained_vehicle_is_unexpected():
    risk = situation([[60.0, 25.0, 0.0, 0.0]], [[0.98, 0.01, 0.01]], nis=50.0)
    assert risk.expectation[0] == "unexpected"


def test_far_vehicles_are_gated_out_and_the_map_covers_every_candidate():
    risk = situation([[400.0, 0.0, -4.0, 0.0], [130.0, 0.0, -4.0, 0.0]],
                     [[0.98, 0.01, 0.01]] * 2)
    assert risk.p_collision[0] == 0.0 and risk.time_to_conflict[0] == np.inf
    assert risk.map_p_collision.shape == (len(ACTIONS),)
    # keeping the lane meets the broken-down vehicle; changing lanes avoids it
    assert risk.map_p_collision[IDLE] > 0.3
    assert risk.map_p_collision[ACTIONS.index("LANE_LEFT")] < 0.05
    assert risk.map_horizon[IDLE] == "long_horizon"
    assert risk.map_expectation[IDLE] == "unexpected"


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"p_min": 1.0}, "p_min must be in \\(0, 1\\); got 1.0"),
    ({"step": 6.0}, "step must not exceed the horizon"),
    ({"nis_window": 0}, "nis_window must be an integer >= 1; got 0"),
    ({"prediction": "cv"}, "prediction must be one of \\('behaviors', 'constant_velocity', "
                           "'constant_velocity_filter'\\); "
                           "got 'cv'"),
])
def test_settings_reject_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RiskSettings(**kwargs)


def test_nis_windows_follow_tracks_by_id_as_they_come_and_go():
    from behavior_id.core.risk.pair_risk import RiskAssessor
    from behavior_id.core.roads.lane_map import LaneMap
    from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig

    settings = RiskSettings(step=0.5, nis_window=3)
    tracked = ManeuverBankConfig().build("lane_target", DT, LaneMap.straight([0.0], WIDTH),
                                         LaneChangeShape(), 0.05)
    assessor = RiskAssessor(settings, WIDTH, LANES, K_Y, K_V)
    rng = np.random.default_rng(0)
    seen = {}  # id -> list of NIS rows, the reference
    plan = [[1, 2], [1, 2, 3], [2, 3], [2, 3, 4], [3, 4], [1, 3, 4]]
    for k, ids in enumerate(plan):
        ids = np.array(ids)
        z = np.column_stack([10.0 * ids + 2.5 * k, rng.normal(-4.0, 0.05, len(ids))])
        tracked.update(ids, z)
        assessor.step(tracked.ids, tracked.bank, np.array([0.0, 25.0, -4.0, 0.0]), 1)
        for i, vid in enumerate(tracked.ids.tolist()):
            seen[vid] = ([*seen.get(vid, []), tracked.bank.nis[i]] if vid in
                         assessor._history_ids.tolist() else [tracked.bank.nis[i]])
        for gone in set(seen) - set(tracked.ids.tolist()):
            del seen[gone]
        for i, vid in enumerate(tracked.ids.tolist()):
            want = np.full((3, 3), np.nan)
            rows = np.array(seen[vid][-3:])
            want[3 - len(rows):] = rows
            np.testing.assert_array_equal(assessor._history[i], want)


def test_a_gated_prediction_gives_the_same_risk_as_a_full_one():
    from behavior_id.core.risk.pair_risk import gated

    others = np.array([[400.0, 0.0, -4.0, 0.0], [130.0, 0.0, -4.0, 0.0],
                       [12.0, 17.0, -1.6, -1.0]])
    weights = np.array([[0.98, 0.01, 0.01], [0.98, 0.01, 0.01], [0.01, 0.01, 0.98]])
    bank = MMAEBank(lane_target_models(WIDTH, K_Y, K_V), DT, Q, 0.0025 * np.eye(2), others,
                    np.diag([0.01, 0.01, 0.001, 0.001]), n_tracks=3)
    bank.set_starts(np.repeat(WIDTH * np.round(others[:, 2:3] / WIDTH), 3, axis=1))
    bank.set_log_weights(np.log(weights))
    ego = np.array([0.0, 25.0, -4.0, 0.0])
    near = gated(others, ego, SETTINGS.gate, SETTINGS.horizon)
    assert near.tolist() == [1, 2]
    # oncoming at 20 m/s, 240 m ahead: within 150 + 5 * 20 m; behind the ego it is not
    oncoming = np.array([[240.0, -20.0, 0.0, 0.0], [-240.0, -20.0, 0.0, 0.0],
                         [240.0, 20.0, 0.0, 0.0]])
    assert gated(oncoming, ego, SETTINGS.gate, SETTINGS.horizon).tolist() == [0]
    models = candidate_models(EgoLimits(), WIDTH, -4.0, K_Y, K_V)
    full = predict_bank(bank, SETTINGS.horizon, SETTINGS.step)
    cand = predict_candidates(ego, 1e-4 * np.eye(4), models, Q, SETTINGS.step, len(full.times))
    history = np.ones((3, SETTINGS.nis_window, 3))
    a = assess(full, others, history, ego, IDLE, cand, WIDTH, LANES, SETTINGS)
    b = assess(predict_bank(bank, SETTINGS.horizon, SETTINGS.step, near), others, history, ego,
               IDLE, cand, WIDTH, LANES, SETTINGS, weights=bank.weights)
    for field in ("p_collision", "time_to_conflict", "time_to_react", "map_p_collision"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    for field in ("horizon", "expectation", "at_fault", "avoidability", "map_horizon"):
        assert getattr(a, field).tolist() == getattr(b, field).tolist()
    with pytest.raises(ValueError, match="weights must have one row per vehicle"):
        assess(predict_bank(bank, SETTINGS.horizon, SETTINGS.step, near), others, history, ego,
               IDLE, cand, WIDTH, LANES, SETTINGS)


def test_a_stiff_lane_change_under_way_sees_the_slower_vehicle_in_its_target_lane():
    """``merge`` seed 74: the ego changing lanes towards a vehicle 24 m ahead, 5 m/s slower.

    With merge's calibrated lane-change shape (k_y = 18.1 / s^2, k_v = 11.9 / s) the ego's
    candidates were one Euler step of 0.25 s each, whose lateral position diverged (by 5600
    over the horizon): the map showed no conflict for any action while the gap closed.
    Going on (IDLE) and FASTER must conflict with it; braking to 20 m/s must not, and going
    back to the origin lane must not either.
    """
    from behavior_id.core.risk.pair_risk import RiskAssessor
    from behavior_id.core.roads.lane_map import LaneMap
    from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig

    k_y, k_v = 18.14105051, 11.9470221
    tracked = ManeuverBankConfig().build("lane_target", DT, LaneMap.straight([0.0, -4.0], WIDTH),
                                         LaneChangeShape(stiffness=k_y, damping=k_v), 0.05)
    assessor = RiskAssessor(RiskSettings(), WIDTH, np.array([0.0, -4.0]), k_y, k_v)
    for k in range(20):  # the other keeps lane -4 at 21 m/s, 24 m ahead of the ego at the end
        tracked.update(np.array([7]), np.array([[24.0 - 21.0 * DT * (19 - k), -4.0]]))
    ego = np.array([0.0, 26.0, -0.8, -3.0])  # under way to the right, towards y = -4
    targets = np.array([25.0, 25.0, 25.0, 30.0, 20.0])
    risk = assessor.step(tracked.ids, tracked.bank, ego, IDLE, targets, -4.0)
    conflict = risk.map_horizon != "none"
    assert conflict[IDLE] and conflict[ACTIONS.index("FASTER")], risk.map_p_collision
    assert not conflict[ACTIONS.index("LANE_LEFT")], risk.map_p_collision
    assert not conflict[ACTIONS.index("SLOWER")], risk.map_p_collision
