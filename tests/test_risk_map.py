"""The risk map: candidates, the mixture of rectangle probabilities, and a constructed case."""

from __future__ import annotations

import numpy as np
import pytest

from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.filters.prediction import predict_bank
from behavior_id.core.risk.collision_probability import rectangle_probability
from behavior_id.core.risk.risk_map import (
    ACTIONS,
    EgoLimits,
    candidate_models,
    collision_probability,
    predict_candidates,
    time_to_conflict,
)
from behavior_id.core.tracking.bank_recipes import lane_target_models

DT, WIDTH, K_Y, K_V = 0.1, 4.0, 0.33, 1.0
Q = np.diag([1e-3, 0.1, 1e-4, 1e-3])


def others_bank(states, weights, q=Q):
    bank = MMAEBank(lane_target_models(WIDTH, K_Y, K_V), DT, q, 0.0025 * np.eye(2),
                    np.asarray(states, float), np.diag([0.01, 0.1, 0.01, 0.01]),
                    n_tracks=len(states))
    bank.set_log_weights(np.log(np.asarray(weights, float)))
    return bank


def test_candidates_follow_the_meta_action_order():
    models = candidate_models(EgoLimits(acceleration=2.0, braking=3.0), WIDTH, -4.0, K_Y, K_V)
    assert [m.target for m in models] == ["left", "straight", "right", "straight", "straight"]
    assert [m.acceleration for m in models] == [0.0, 0.0, 0.0, 2.0, -3.0]
    assert all(m.centre == -4.0 for m in models)
    assert ACTIONS == ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")


def test_probability_is_the_weighted_mixture_of_rectangle_probabilities():
    rng = np.random.default_rng(0)
    bank = others_bank(rng.normal(0, 1, (2, 4)) + np.array([[30, 20, 0, 0], [-20, 28, -4, 0]]),
                       [[0.6, 0.3, 0.1], [0.2, 0.2, 0.6]])
    pred = predict_bank(bank, horizon=1.0, step=0.25)
    models = candidate_models(EgoLimits(), WIDTH, 0.0, K_Y, K_V)
    em, ec = predict_candidates(np.array([0, 25, 0, 0.0]), 0.01 * np.eye(4), models, Q * 2.5,
                                0.25, 4)
    p = collision_probability(em, ec, pred, np.array([5.0, 2.0]))
    assert p.shape == (5, 2, 4)
    pos, cov = pred.positions()
    for c, i, t in np.ndindex(5, 2, 4):
        want = sum(pred.weights[i, j] * rectangle_probability(
            pos[i, j, t] - em[c, t, [0, 2]],
            cov[i, j, t] + ec[c, t][np.ix_([0, 2], [0, 2])], [5.0, 2.0]) for j in range(3))
        assert p[c, i, t] == pytest.approx(want, abs=1e-12)


def test_stopped_vehicle_ahead_is_a_conflict_for_keeping_the_lane_not_for_leaving_it():
    bank = others_bank([[120.0, 0.0, 0.0, 0.0]], [[0.98, 0.01, 0.01]], q=Q / 100)
    pred = predict_bank(bank, horizon=5.0, step=0.1)
    models = candidate_models(EgoLimits(), WIDTH, 0.0, K_Y, K_V)
    em, ec = predict_candidates(np.array([0, 25, 0, 0.0]), 1e-4 * np.eye(4), models, Q / 100,
                                0.1, 50)
    p = collision_probability(em, ec, pred, np.array([5.0, 2.0]))[:, 0]  # (C, H)
    worst = p.max(axis=-1)
    idle, left, slower = ACTIONS.index("IDLE"), ACTIONS.index("LANE_LEFT"), ACTIONS.index(
        "SLOWER")
    assert worst[idle] > 0.8
    assert worst[left] < 0.05
    ttc = time_to_conflict(p, pred.times, 0.05)
    # keeping the lane at 25 m/s: bumpers meet after (120 - 5) / 25 = 4.6 s, by when a lane
    # change to the left has moved the ego more than the 2 m of overlap aside
    assert ttc[idle] == pytest.approx(4.6, abs=0.25)
    assert ttc[slower] > ttc[idle]  # braking at 3 m/s^2 delays the conflict


def test_time_to_conflict():
    p = np.array([[0.0, 0.02, 0.2, 0.1], [0.0, 0.0, 0.0, 0.01]])
    np.testing.assert_array_equal(time_to_conflict(p, np.array([0.5, 1, 1.5, 2]), 0.05),
                                  [1.5, np.inf])
    with pytest.raises(ValueError, match="p_min must be in \\(0, 1\\); got 0"):
        time_to_conflict(p, np.arange(4), 0)


def test_limits_reject_bad_values():
    with pytest.raises(ValueError, match=r"braking must be a finite number > 0; got -3\.0"):
        EgoLimits(braking=-3.0)


def test_action_of_side():
    from behavior_id.core.risk.risk_map import action_of_side

    assert [ACTIONS[action_of_side(s)] for s in (1, 0, -1)] == ["LANE_LEFT", "IDLE",
                                                                 "LANE_RIGHT"]


@pytest.mark.parametrize("action, target", [("FASTER", 30.0), ("SLOWER", 20.0), (None, 25.0)])
def test_candidates_follow_highway_envs_speed_controller(action, target):
    """The closed form of track_speed against highway-env's own MDPVehicle, stepped at 10 Hz."""
    from highway_env.road.road import Road, RoadNetwork
    from highway_env.vehicle.controller import MDPVehicle

    from behavior_id.core.risk.risk_map import track_speed

    network = RoadNetwork.straight_road_network(lanes=1, length=10_000)
    road = Road(network, np_random=np.random.default_rng(0))
    ego = MDPVehicle(road, network.get_lane(("0", "1", 0)).position(0, 0), speed=25.0)
    road.vehicles = [ego]
    ego.act(action)
    xs, vs = [], []
    for _ in range(50):
        ego.act()
        ego.step(0.1)
        xs.append(ego.position[0])
        vs.append(ego.speed)
    assert ego.target_speed == target
    times = 0.1 * np.arange(1, 51)
    means = track_speed(np.zeros((1, 50, 4)), times, 0.0, 25.0, np.array([target]),
                        EgoLimits().speed_time_constant)
    # highway-env integrates with Euler steps of 0.1 s; the closed form is exact
    np.testing.assert_allclose(means[0, :, 0], xs, atol=0.15)
    np.testing.assert_allclose(means[0, :, 1], vs, atol=0.2)
    assert np.all(means[0, :, [2, 3]] == 0.0)  # lateral columns kept
