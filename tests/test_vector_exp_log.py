"""The soa step's vectorisable exp and log against numpy's (libm), ulp by ulp."""

import numpy as np
import pytest

from behavior_id.core.filters import soa_step, vector_exp_log

RNG = np.random.default_rng(17)


def ulps(got, want):
    return np.abs(got - want) / np.spacing(np.abs(want))


def test_exp_is_within_one_ulp_of_libm_on_its_domain():
    x = np.concatenate([np.linspace(-708.0, 709.0, 2_000_001), RNG.uniform(-1.0, 1.0, 10**6),
                        -np.logspace(-300, 2.8, 10**5), [0.0, -0.0, soa_step.UNDERFLOW]])
    assert ulps(vector_exp_log.exp_array(x), np.exp(x)).max() <= 1.0


def test_exp_rounds_k_both_ways_at_the_half_points():
    k = np.arange(-1000, 1000)
    half = (k + 0.5) * np.log(2.0)
    x = np.concatenate([np.nextafter(half, -np.inf), half, np.nextafter(half, np.inf)])
    assert ulps(vector_exp_log.exp_array(x), np.exp(x)).max() <= 1.0


def test_log_is_within_three_ulps_of_libm_on_the_normal_floats():
    x = np.concatenate([
        np.exp(RNG.uniform(-708.0, 709.0, 2 * 10**6)),
        np.linspace(0.5, 2.0, 10**6),                      # near 1, where log is small
        np.ldexp(1.0, np.arange(-1022, 1024)),             # exact powers of two: log is e ln 2
        [np.sqrt(2.0), np.nextafter(np.sqrt(2.0), 0.0), np.nextafter(np.sqrt(2.0), 2.0),
         vector_exp_log.MIN_NORMAL, np.finfo(float).max, 1.0]])
    got, want = vector_exp_log.log_array(x), np.log(x)
    assert got[x == 1.0].tolist() == [0.0] * int((x == 1.0).sum())
    assert ulps(got[x != 1.0], want[x != 1.0]).max() <= 3.0


def test_the_log_domain_is_the_positive_normal_finite_floats():
    inside = [vector_exp_log.MIN_NORMAL, 1.0, np.finfo(float).max]
    outside = [0.0, -0.0, -1.0, 1e-310, np.inf, -np.inf, np.nan]
    assert all(vector_exp_log.log_domain(v) for v in inside)
    assert not any(vector_exp_log.log_domain(v) for v in outside)


@pytest.mark.parametrize("odd", [0.0, -1.0, 1e-310, np.inf, np.nan])
def test_a_block_with_an_argument_outside_the_domain_takes_libm(odd):
    """One odd entry sends the whole block to libm: the odd one gets libm's value (NaN,
    -inf, the subnormal's log), the others their logs."""
    a = np.concatenate([np.exp(RNG.uniform(-50.0, 50.0, 30)), [odd]])
    want = a.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        want = np.log(want)
    got = a.copy()
    soa_step._log_in_place(got, len(got))
    np.testing.assert_array_equal(got, want)
    vector = a[:-1].copy()
    soa_step._log_in_place(vector, len(vector))  # the vectorised path, within 3 ulps
    assert ulps(vector, want[:-1]).max() <= 3.0
