"""Property tests (hypothesis): the bank and the collision probability under extreme inputs."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from behavior_id.core.collision_probability import rectangle_probability
from behavior_id.core.maneuver_bank import lane_target_models, maneuver_models
from behavior_id.core.mmae_bank import MMAEBank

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
