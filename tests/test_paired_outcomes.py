"""Paired crash outcomes: McNemar's exact test and Newcombe's interval, against oracles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from behavior_id.core.scoring.paired_outcomes import mcnemar_less, paired_difference


def pairs(a: int, b: int, c: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Outcomes with a both-crashed, b first-only, c second-only and d neither pairs."""
    first = np.r_[np.ones(a + b), np.zeros(c + d)].astype(bool)
    second = np.r_[np.ones(a), np.zeros(b), np.ones(c), np.zeros(d)].astype(bool)
    return first, second


def test_mcnemar_is_the_binomial_tail_of_the_discordant_pairs():
    # P(B <= 2), B ~ Binomial(11, 1/2), summed by hand
    assert mcnemar_less(2, 9) == pytest.approx(sum(math.comb(11, k) for k in range(3)) / 2 ** 11,
                                               rel=1e-12)
    assert mcnemar_less(0, 0) == 1.0
    assert mcnemar_less(5, 0) == 1.0


def test_newcombes_published_example():
    # Newcombe (1998), Stat. Med. 17:2635, Table II, example (a): 36, 12, 2, 0 pairs;
    # method 10 gives 0.0569 to 0.3404
    c = paired_difference(*pairs(36, 12, 2, 0))
    assert c.difference == pytest.approx(0.2)
    assert (c.low, c.high) == pytest.approx((0.0569, 0.3404), abs=5e-5)


def test_the_table_and_the_difference_are_read_from_the_pairs():
    c = paired_difference(*pairs(15, 5, 12, 68))
    assert (c.n, c.both, c.only_first, c.only_second) == (100, 15, 5, 12)
    assert c.difference == pytest.approx(0.20 - 0.27)
    assert c.low < c.difference < c.high
    assert c.p_first_less == pytest.approx(mcnemar_less(5, 12))


def test_swapping_the_policies_mirrors_the_interval():
    one = paired_difference(*pairs(3, 9, 2, 40))
    first, second = pairs(3, 9, 2, 40)
    two = paired_difference(second, first)
    assert (two.low, two.high) == pytest.approx((-one.high, -one.low), rel=1e-12)


def test_no_crash_at_all_still_gives_an_interval():
    c = paired_difference(np.zeros(30, bool), np.zeros(30, bool))
    assert c.difference == 0.0 and c.low < 0.0 < c.high
    # with no crash either way the interval is the Wilson upper bound of 0 of 30, z^2/(n+z^2)
    z2 = 1.959963984540054 ** 2
    assert c.high == pytest.approx(z2 / (30 + z2), rel=1e-9)


def test_the_interval_covers_the_true_difference_about_95_percent_of_the_time():
    # Monte Carlo: correlated pairs, crash rates 0.10 and 0.16, 200 seeds, 2000 replications
    rng = np.random.default_rng(7)
    probabilities = np.array([0.06, 0.04, 0.10, 0.80])  # a, b, c, d cells
    truth = (probabilities[0] + probabilities[1]) - (probabilities[0] + probabilities[2])
    covered = 0
    for _ in range(2000):
        cell = rng.choice(4, size=200, p=probabilities)
        first, second = np.isin(cell, (0, 1)), np.isin(cell, (0, 2))
        c = paired_difference(first, second)
        covered += c.low <= truth <= c.high
    assert 0.93 <= covered / 2000 <= 0.975


@pytest.mark.parametrize("first, second", [([0, 1, 2], [0, 1, 1]), ([0, 1], [0, 1, 1]),
                                           ([], [])])
def test_bad_outcomes_are_refused(first, second):
    with pytest.raises(ValueError, match=r"first|second"):
        paired_difference(np.array(first), np.array(second))
