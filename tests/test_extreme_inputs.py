"""Property tests (hypothesis): the bank and the collision probability under extreme inputs."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.risk.collision_probability import rectangle_probability
from behavior_id.core.risk.pair_risk import RiskAssessor, RiskSettings
from behavior_id.core.risk.risk_metrics import (
    distance_to_collision,
    time_to_collision,
    time_to_react,
)
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.bank_recipes import lane_target_models, maneuver_models
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
row = st.one_of(st.tuples(finite, finite), st.just((np.nan, np.nan)))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(rows=st.lists(row, min_size=1, max_size=60), kind=st.sampled_from(["paper", "target"]),
       dt=st.sampled_from([1e-4, 0.1, 10.0]))
def test_bank_invariants_under_extreme_measurements(rows, kind, dt):
    """Jumps up to 1e6 m, dropouts (NaN rows), dt from 1e-4 to 10 s: weights finite, >= 0 and
    summing to one; the combined covariance finite, symmetric and PSD."""
    models = maneuver_models(3.7, 150.0) if kind == "paper" else lane_target_models(3.7, 0.3, 1.0)
    bank = MMAEBank(models, dt, 1e-3 * np.eye(4), 2.5e-3 * np.eye(2), [0, 10, 0, 0], np.eye(4))
    for z in rows:
        bank.step(np.array([z], dtype=float))
        w = bank.weights
        assert np.all(np.isfinite(w)) and np.all(w >= 0), w
        assert abs(w.sum() - 1) < 1e-9
        P = bank.P[0]
        assert np.all(np.isfinite(P)), P
        assert np.allclose(P, P.T, atol=1e-9 * max(1, np.abs(P).max()))
        scale = max(1.0, np.abs(P).max())
        assert np.linalg.eigvalsh(P).min() >= -1e-9 * scale, np.linalg.eigvalsh(P)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(mx=finite, my=finite, sx=st.floats(1e-6, 1e6), sy=st.floats(1e-6, 1e6),
       rho=st.floats(-0.999, 0.999), a=st.floats(0.1, 50), b=st.floats(0.1, 50))
def test_probability_in_unit_interval(mx, my, sx, sy, rho, a, b):
    """Means up to 1e6 m, spreads from 1e-6 to 1e6 m, correlations up to 0.999."""
    cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    p = rectangle_probability(np.array([mx, my]), cov, np.array([a, b]))
    assert 0.0 <= float(p) <= 1.0


def test_a_kilometre_jump_leaves_the_weights_summing_to_one():
    """Found by the property test: one 5.8 km innovation made the weights sum to 1 - 1.2e-9
    (logsumexp formed as top + log(total) rounds the log term away at |top| ~ 1e13)."""
    bank = MMAEBank(maneuver_models(3.7, 150.0), 1e-4, 1e-3 * np.eye(4), 2.5e-3 * np.eye(2),
                    [0, 10, 0, 0], np.eye(4))
    bank.step(np.array([[0.0, 5803.0]]))
    assert abs(bank.weights.sum() - 1.0) < 1e-12


def assert_bank_invariants(bank: MMAEBank) -> None:
    w = bank.weights
    assert np.all(np.isfinite(w)) and np.all(w >= 0), w
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, rtol=0, atol=1e-9)
    for P in bank.P:
        assert np.all(np.isfinite(P)), P
        scale = max(1.0, np.abs(P).max())
        assert np.allclose(P, P.T, atol=1e-9 * scale)
        assert np.linalg.eigvalsh(P).min() >= -1e-9 * scale


@settings(max_examples=15, deadline=None, derandomize=True)
@given(gap=st.sampled_from([(1, 0.1), (3, 0.1), (30, 1.0)]), jump=st.floats(0, 1e6),
       kind=st.sampled_from(["paper", "target"]))
def test_dropouts_lasting_minutes_then_a_jump_keep_the_invariants(gap, jump, kind):
    """Minutes without a measurement (only predictions), then one far off: still valid."""
    gap_min, dt = gap
    models = maneuver_models(3.7, 150.0) if kind == "paper" else lane_target_models(3.7, 0.3, 1.0)
    bank = MMAEBank(models, dt, 1e-3 * np.eye(4), 2.5e-3 * np.eye(2), [0, 25, 0, 0], np.eye(4),
                    weight_floor=1e-3 if kind == "target" else 0.0)
    bank.step(np.array([[2.5, 0.0]]))
    for _ in range(round(60 * gap_min / dt)):
        bank.step(np.array([[np.nan, np.nan]]))
    assert_bank_invariants(bank)
    bank.step(np.array([[25 * 60 * gap_min + jump, jump / 10]]))
    assert_bank_invariants(bank)


@pytest.mark.parametrize("bad", [np.inf, -np.inf])
def test_an_infinite_measurement_is_the_documented_error_and_leaves_the_bank_as_it_was(bad):
    bank = MMAEBank(maneuver_models(3.7, 150.0), 0.1, 1e-3 * np.eye(4), 2.5e-3 * np.eye(2),
                    [0, 10, 0, 0], np.eye(4), n_tracks=2)
    before = bank.x.copy()
    with pytest.raises(ValueError, match=r"z row 1 must be finite or all NaN \(no measurement\)"):
        bank.step(np.array([[1.0, 0.0], [bad, 0.0]]))
    np.testing.assert_array_equal(bank.x, before)


@pytest.mark.parametrize("dt", [0.0, -0.1, np.nan, np.inf])
def test_a_zero_negative_or_non_finite_dt_is_the_documented_error(dt):
    with pytest.raises(ValueError, match="dt"):
        MMAEBank(maneuver_models(3.7, 150.0), dt, 1e-3 * np.eye(4), 2.5e-3 * np.eye(2),
                 [0, 10, 0, 0], np.eye(4))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(steps=st.lists(st.lists(st.tuples(st.integers(0, 12), finite, finite), max_size=8),
                      min_size=1, max_size=25),
       variant=st.sampled_from(["paper", "floor", "imm", "lane_target", "lane_target_imm"]))
def test_tracked_banks_with_vehicles_coming_and_going_keep_the_invariants(steps, variant):
    """Arbitrary ids appearing and vanishing, at arbitrary positions, for every variant; the
    pair risk on top keeps its probabilities in [0, 1]."""
    tracked = ManeuverBankConfig().build(variant, 0.1, LaneMap.straight([0.0], 3.7),
                                         LaneChangeShape(), 0.05)
    assessor = RiskAssessor(RiskSettings(), 3.7, -3.7 * np.arange(3), 1.7, 2.3)
    for seen in steps:
        by_id = {vid: (x, y) for vid, x, y in seen}  # one measurement per id
        ids = np.array(sorted(by_id), dtype=np.int64)
        z = np.array([by_id[v] for v in ids.tolist()], dtype=float).reshape(len(ids), 2)
        tracked.update(ids, z)
        assert set(tracked.ids.tolist()) <= set(ids.tolist())
        if tracked.bank.n_tracks:
            assert_bank_invariants(tracked.bank)
        risk = assessor.step(tracked.ids, tracked.bank, np.array([0.0, 25.0, 0.0, 0.0]), 1)
        for p in (risk.p_collision, risk.map_p_collision):
            assert np.all((p >= 0) & (p <= 1)), p


state = st.tuples(finite, st.floats(-100, 100), finite, st.floats(-100, 100))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(ego=state, other=state)
def test_risk_metrics_are_non_negative_or_infinite_and_never_nan(ego, other):
    """TTC, distance to collision and time to react for any pair of states up to 1e6 m."""
    ego, other = np.array(ego), np.array(other)
    size = np.array([5.0, 2.0])
    ttc = time_to_collision(ego, other, size, size)
    react = time_to_react(ego, other, size, size, 6.0, 3.0, True)
    dtc = distance_to_collision(ego, other, size, size)
    for value in (ttc, react, dtc):
        assert not np.isnan(value)
    assert ttc >= 0
    if np.isinf(ttc):
        assert react == np.inf  # off a collision course
    else:
        assert react <= ttc + 1e-9 * max(1.0, abs(float(ttc)))  # no later than the collision
