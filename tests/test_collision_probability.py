"""The rectangle probability against scipy's bivariate normal CDF and against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from behavior_id.core.risk.collision_probability import rectangle_probability

SEEDS = range(8)


def random_case(rng, correlated: bool):
    mean = rng.normal(0, 3, 2)
    A = rng.normal(size=(2, 2))
    cov = A @ A.T * rng.uniform(0.01, 5.0) + 0.01 * np.eye(2)
    if correlated:  # near-degenerate, the hard case for the quadrature
        r = rng.uniform(0.9, 0.999) * rng.choice([-1, 1])
        s = np.sqrt(np.diag(cov))
        cov[0, 1] = cov[1, 0] = r * s[0] * s[1]
    return mean, cov, rng.uniform(0.5, 5.0, 2)


def scipy_rectangle(mean, cov, half):
    dist = multivariate_normal(mean, cov, abseps=1e-12, releps=1e-12, maxpts=10**7)
    return dist.cdf(half, lower_limit=-half)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("correlated", [False, True])
def test_matches_scipy_bivariate_normal_cdf(seed, correlated):
    rng = np.random.default_rng(seed)
    cases = [random_case(rng, correlated) for _ in range(20)]
    ours = rectangle_probability(np.stack([c[0] for c in cases]),
                                 np.stack([c[1] for c in cases]),
                                 np.stack([c[2] for c in cases]))
    theirs = np.array([scipy_rectangle(*c) for c in cases])
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_agrees_with_monte_carlo_within_three_standard_errors(seed):
    rng = np.random.default_rng(100 + seed)
    mean = np.array([rng.uniform(-4, 4), rng.uniform(-1.5, 1.5)])
    cov = np.array([[4.0, 0.6], [0.6, 0.5]]) * rng.uniform(0.5, 2.0)
    half = np.array([4.6, 1.9])  # two cars: (4.6 + 4.6) / 2 by (1.9 + 1.9) / 2
    p = float(rectangle_probability(mean, cov, half))
    n = 10**5
    d = rng.multivariate_normal(mean, cov, size=n)
    hits = np.mean(np.all(np.abs(d) <= half, axis=1))
    se = np.sqrt(max(p * (1 - p), 1e-12) / n)
    assert abs(hits - p) <= 3 * se
    assert 0.01 < p < 0.99  # the case is not trivial


def test_far_apart_is_zero_and_on_top_with_tiny_spread_is_one():
    half = np.array([2.5, 1.0])
    p = rectangle_probability(np.array([[50.0, 0.0], [0.0, 0.0]]),
                              np.broadcast_to(np.eye(2) * 1e-4, (2, 2, 2)), half)
    np.testing.assert_allclose(p, [0.0, 1.0], atol=1e-12)


def test_broadcasts_over_leading_axes():
    rng = np.random.default_rng(0)
    mean = rng.normal(0, 2, (3, 5, 2))
    p = rectangle_probability(mean, np.eye(2), np.array([2.0, 1.0]))
    assert p.shape == (3, 5)
    assert np.all((p >= 0) & (p <= 1))
    np.testing.assert_allclose(p[1, 2], rectangle_probability(mean[1, 2], np.eye(2), [2.0, 1.0]))


@pytest.mark.parametrize(("args", "message"), [
    ((np.zeros(3), np.eye(2), [1.0, 1.0]), "mean must be \\(..., 2\\)"),
    ((np.zeros(2), np.eye(2), [1.0, 0.0]), "half_size must be > 0"),
    ((np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]), [1.0, 1.0]),
     "cov must be positive definite"),
    ((np.array([np.nan, 0.0]), np.eye(2), [1.0, 1.0]), "mean must be finite"),
])
def test_bad_input_names_the_argument(args, message):
    with pytest.raises(ValueError, match=message):
        rectangle_probability(*args)


@pytest.mark.parametrize("seed", SEEDS)
def test_uncoupled_product_form_equals_the_quadrature(seed):
    """S_xy = 0 takes the product of 1-D probabilities; a coupling of 1e-9 the quadrature."""
    rng = np.random.default_rng(seed)
    mean, half = rng.normal(0, 3, (30, 2)), rng.uniform(0.5, 5.0, (30, 2))
    var = rng.uniform(0.01, 5.0, (30, 2))
    free = np.zeros((30, 2, 2))
    free[:, 0, 0], free[:, 1, 1] = var[:, 0], var[:, 1]
    coupled = free.copy()
    coupled[:, 0, 1] = coupled[:, 1, 0] = 1e-9 * np.sqrt(var[:, 0] * var[:, 1])
    np.testing.assert_allclose(rectangle_probability(mean, free, half),
                               rectangle_probability(mean, coupled, half), rtol=0, atol=1e-8)
    np.testing.assert_allclose(rectangle_probability(mean, free, half),
                               [scipy_rectangle(m, c, h) for m, c, h in zip(mean, free, half,
                                                                            strict=True)],
                               rtol=0, atol=1e-7)
