"""The soa step's vectorisable exp and log against libm's, ulp by ulp.

The reference is glibc's libm through numba's ``math`` (not numpy's, which on AVX-512
machines has SIMD exp and log of its own).
"""

import math

import numpy as np
import pytest
from numba import njit

from behavior_id.core.filters import soa_step, vector_exp_log

RNG = np.random.default_rng(17)


@njit
def elementwise(f, x):
    """``f`` of each entry of ``x``, compiled (``f`` inlined as in the soa step's loops)."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = f(x[i])
    return out


@njit
def _libm_exp(x):
    return math.exp(x)


@njit
def _libm_log(x):
    return math.log(x)


def libm_exp(x):
    return elementwise(_libm_exp, x)


def libm_log(x):
    return elementwise(_libm_log, x)


def vector_exp(x):
    return elementwise(vector_exp_log.exp, x)


def vector_log(x):
    return elementwise(vector_exp_log.log, x)


def ulps(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))


def test_exp_is_within_two_ulps_of_libm_on_its_domain():
    x = np.concatenate([np.linspace(-708.0, 709.0, 2_000_001), RNG.uniform(-1.0, 1.0, 10**6),
                        -np.logspace(-300, 2.8, 10**5), [0.0, -0.0, soa_step.UNDERFLOW]])
    assert ulps(vector_exp(x), libm_exp(x)).max() <= 2.0


def test_exp_rounds_k_both_ways_at_the_half_points():
    k = np.arange(-1000, 1000)
    half = (k + 0.5) * np.log(2.0)
    x = np.concatenate([np.nextafter(half, -np.inf), half, np.nextafter(half, np.inf)])
    assert ulps(vector_exp(x), libm_exp(x)).max() <= 2.0


def test_exp_is_zero_below_its_domain_and_nan_stays_nan():
    x = np.array([-708.5, -745.0, -1e6, -np.inf, np.nan])
    np.testing.assert_array_equal(vector_exp(x), [0.0, 0.0, 0.0, 0.0, np.nan])


def test_log_is_within_four_ulps_of_libm_on_the_normal_floats():
    x = np.concatenate([
        np.exp(RNG.uniform(-708.0, 709.0, 2 * 10**6)),
        np.linspace(0.5, 2.0, 10**6),                      # near 1, where log is small
        np.ldexp(1.0, np.arange(-1022, 1024)),             # exact powers of two: log is e ln 2
        [np.sqrt(2.0), np.nextafter(np.sqrt(2.0), 0.0), np.nextafter(np.sqrt(2.0), 2.0),
         vector_exp_log.MIN_NORMAL, np.finfo(float).max, 1.0]])
    got, want = vector_log(x), libm_log(x)
    assert got[x == 1.0].tolist() == [0.0] * int((x == 1.0).sum())
    assert ulps(got[x != 1.0], want[x != 1.0]).max() <= 4.0


def test_the_log_domain_is_the_positive_normal_finite_floats():
    inside = [vector_exp_log.MIN_NORMAL, 1.0, np.finfo(float).max]
    outside = [0.0, -0.0, -1.0, 1e-310, np.inf, -np.inf, np.nan]
    assert all(vector_exp_log.log_domain(v) for v in inside)
    assert not any(vector_exp_log.log_domain(v) for v in outside)


@pytest.mark.parametrize("odd", [0.0, -1.0, 1e-310, np.inf, np.nan])
def test_an_argument_outside_the_domain_takes_libm_and_leaves_the_others_alone(odd):
    """The odd entry gets libm's value (NaN, -inf, the subnormal's log); every other entry
    keeps the value it has without the odd one beside it, within 4 ulps of libm."""
    good = np.exp(RNG.uniform(-50.0, 50.0, 30))
    alone = np.empty(30)
    soa_step._log_of(good, alone, 30)
    mixed = np.empty(31)
    soa_step._log_of(np.concatenate([good[:10], [odd], good[10:]]), mixed, 31)
    np.testing.assert_array_equal(mixed[10], libm_log(np.array([odd]))[0])
    np.testing.assert_array_equal(np.delete(mixed, 10), alone)
    assert ulps(alone, libm_log(good)).max() <= 4.0
