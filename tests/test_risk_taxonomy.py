"""Taxonomy labels: thresholds, the chi-square test's false-alarm rate by Monte Carlo, rules."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from behavior_id.core.risk.risk_taxonomy import (
    avoidability_label,
    crossed_divider,
    expectation_label,
    fault_label,
    forces_hard_braking,
    horizon_label,
    nis_bound,
    stopped_in_travel_lane,
    unexplained,
)


def test_horizon_labels_at_the_boundaries():
    labels = horizon_label(np.array([0.0, 1.5, 1.51, 5.0, 5.01, np.inf]), 1.5, 5.0)
    assert labels.tolist() == ["near_term", "near_term", "long_horizon", "long_horizon",
                               "none", "none"]


def test_nis_bound_is_the_chi_square_quantile():
    assert nis_bound(1) == pytest.approx(chi2.ppf(0.99, 2))
    assert nis_bound(10) == pytest.approx(chi2.ppf(0.99, 20) / 10)


@pytest.mark.parametrize("window", [1, 5, 20])
def test_a_fitting_model_is_flagged_at_the_test_level_by_monte_carlo(window):
    """Under a model that fits, NIS ~ chi2(2): the flag rate is 1 % within 3 SE."""
    rng = np.random.default_rng(window)
    n = 200_000
    nis = rng.chisquare(2, size=(n, window, 1))
    rate = unexplained(nis).mean()
    se = np.sqrt(0.01 * 0.99 / n)
    assert abs(rate - 0.01) <= 3 * se


def test_only_when_every_model_fails_and_nan_steps_are_left_out():
    good, bad = np.full(5, 1.0), np.full(5, 30.0)
    assert not unexplained(np.stack([bad, good], axis=-1))
    assert unexplained(np.stack([bad, bad], axis=-1))
    with_gap = np.stack([bad, bad], axis=-1)
    with_gap[:4] = np.nan  # one measured step left: its bound is chi2.ppf(.99, 2) = 9.21
    assert not unexplained(with_gap)  # a new track: not judged before a full window
    assert unexplained(with_gap, min_steps=1)
    assert not unexplained(np.full((5, 2), np.nan), min_steps=1)  # nothing measured


def test_rules():
    assert stopped_in_travel_lane(np.array([0.5, 0.5, 20.0]),
                                  np.array([True, False, True])).tolist() == [True, False, False]
    # follower 20 m behind closing at 15 m/s needs 225 / 40 = 5.6 m/s^2 > 3
    assert forces_hard_braking(np.array([20.0, 60.0, 20.0]), np.array([15.0, 15.0, -2.0]),
                               3.0).tolist() == [True, False, False]
    # with the road (vx > 0) the divider is crossed from below, oncoming (vx < 0) from above
    y = np.array([1.2, 0.8, 2.8, 3.2])
    vx = np.array([20.0, 20.0, -20.0, -20.0])
    assert crossed_divider(y, vx, np.array([2.0] * 4), 2.0).tolist() == [
        True, False, True, False]


def test_expectation_fault_and_avoidability():
    exp = expectation_label(np.array([False, True, False]), np.array([False, False, True]))
    assert exp.tolist() == ["expected", "unexpected", "unexpected"]
    fault = fault_label(np.array(["expected"] * 4), np.array([True, False, False, False]),
                        np.array([False, True, False, False]))
    assert fault.tolist() == ["other", "other", "ego", "ego"]
    assert fault_label(np.array(["unexpected"]), [False], [False]).tolist() == ["other"]
    av = avoidability_label(np.array(["near_term", "near_term", "long_horizon"]),
                            np.array([0.3, -0.1, -5.0]))
    assert av.tolist() == ["avoidable", "inevitable", ""]


@pytest.mark.parametrize(("call", "message"), [
    (lambda: horizon_label(1.0, 6.0, 5.0), "response_time must not exceed the horizon"),
    (lambda: nis_bound(0), "window must be an integer >= 1; got 0"),
    (lambda: unexplained(np.ones(3)), "nis must have shape \\(..., W, M\\)"),
])
def test_bad_arguments(call, message):
    with pytest.raises(ValueError, match=message):
        call()
