"""The maximum-likelihood fit of the lateral model: its likelihood against a textbook Kalman
filter, and parameter recovery from data drawn with known values."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from behavior_id.core.calibration.lateral_fit import (
    PRIOR_SPEED_STD,
    fit_lateral,
    lateral_log_likelihood,
    simulate_lateral,
)


def test_the_log_likelihood_is_filterpys_prediction_error_decomposition():
    rng = np.random.default_rng(0)
    dt, k_y, k_v, q, r = 0.1, 0.4, 1.5, 0.05, 0.003
    segments = simulate_lateral(rng, [60, 45], dt, k_y, k_v, q, r, offset_std=0.3)
    segments[1][10:13] = np.nan  # missing samples are predicted through
    want = 0.0
    for z in segments:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.F = np.array([[1.0, dt], [-dt * k_y, 1.0 - dt * k_v]])
        kf.H = np.array([[1.0, 0.0]])
        kf.Q = np.diag([0.0, q * dt])
        kf.R = np.array([[r]])
        kf.x = np.array([z[0], 0.0])
        kf.P = np.diag([r, PRIOR_SPEED_STD ** 2])
        for value in z[1:]:
            kf.predict()
            if np.isfinite(value):
                kf.update(np.array([value]))
                want += kf.log_likelihood
    z = np.concatenate(segments)
    starts = np.array([0, 60, 105])
    got, count = lateral_log_likelihood(z, starts, dt, k_y, k_v, q, r)
    assert count == 59 + 44 - 3
    assert got == pytest.approx(want, rel=1e-10)


@pytest.mark.parametrize(("k_y", "k_v", "q", "r"), [
    (0.3, 2.0, 0.17, 0.0025),   # real lane keeping's scale (NGSIM I-80), 5 cm of noise
    (1.5, 1.2, 0.02, 1e-4),     # a stiffer, quieter driver
])
def test_the_fit_recovers_the_parameters_of_data_drawn_with_them(k_y, k_v, q, r):
    rng = np.random.default_rng(7)
    segments = simulate_lateral(rng, [600] * 150, 0.1, k_y, k_v, q, r, offset_std=0.3)
    fit = fit_lateral(segments, 0.1)
    assert fit.stiffness == pytest.approx(k_y, rel=0.15)
    assert fit.damping == pytest.approx(k_v, rel=0.1)
    assert fit.q == pytest.approx(q, rel=0.1)
    assert fit.r == pytest.approx(r, rel=0.1)
    # the physical reading: stationary spreads and the velocity's time constant
    assert fit.offset_std == pytest.approx(np.sqrt(q / (2 * k_y * k_v)), rel=0.1)
    assert fit.time_constant == pytest.approx(1 / k_v, rel=0.1)
    known = fit_lateral(segments, 0.1, r=r)
    assert known.r == r and known.q == pytest.approx(q, rel=0.1)


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="need at least 20 samples to fit"):
        fit_lateral([np.zeros(5)], 0.1)
    with pytest.raises(ValueError, match="dt must be > 0"):
        fit_lateral([np.zeros(50)], 0.0)
    with pytest.raises(ValueError, match="r must be > 0"):
        fit_lateral([np.zeros(50)], 0.1, r=-1.0)


def test_the_curve_gain_is_recovered_where_the_lanes_bend_and_left_alone_where_not():
    """On a lane whose centre swings laterally (an S-curve's c'' vx^2), a driver who follows
    half of its acceleration (highway-env's controller, curve gain 0.5) is told from one
    who follows it all; on straight lanes the gain is not fitted."""
    rng = np.random.default_rng(3)
    lengths = [400] * 80
    inputs = [3.0 * np.sin(0.08 * np.arange(n) + rng.uniform(0, 6)) for n in lengths]
    for gain in (0.5, 1.0):
        segments = simulate_lateral(rng, lengths, 0.1, 0.5, 1.5, 0.05, 0.0025, 0.2,
                                    inputs=inputs, curve_gain=gain)
        fit = fit_lateral(segments, 0.1, inputs=inputs)
        assert fit.curve_gain == pytest.approx(gain, abs=0.05)
        assert fit.stiffness == pytest.approx(0.5, rel=0.15)
    straight = fit_lateral(segments, 0.1, inputs=[np.zeros(n) for n in lengths])
    assert straight.curve_gain == 1.0


def test_bounds_keep_a_ramp_lane_change_a_steer_towards_the_new_lane():
    """SUMO LC2013's lane change: constant lateral speed 0.7 m/s over 5 s, no pull to the
    centre. Unbounded, the fit reads it as almost no stiffness; the lane-change bounds keep
    the model one that turns towards the new lane within a lane change's time."""
    from behavior_id.studies.traffic.lateral_calibration import CHANGE_BOUNDS

    rng = np.random.default_rng(3)
    dt, width, duration = 0.1, 3.5, 5.0
    t = np.arange(0.0, duration + dt / 2, dt)
    segments = [-width + width * t / duration + rng.normal(0.0, 0.02, t.size)
                for _ in range(40)]
    free = fit_lateral(segments, dt)
    bounded = fit_lateral(segments, dt, bounds=CHANGE_BOUNDS)
    assert free.stiffness < CHANGE_BOUNDS["stiffness"][0]  # what the bounds are for
    assert bounded.stiffness >= CHANGE_BOUNDS["stiffness"][0] * (1 - 1e-9)
    assert bounded.damping >= CHANGE_BOUNDS["damping"][0] * (1 - 1e-9)
    assert bounded.log_likelihood <= free.log_likelihood + 1e-6


def test_unknown_bounds_are_rejected():
    segments = [np.zeros(50)]
    with pytest.raises(ValueError, match=r"bounds name unknown parameters \['gain'\]"):
        fit_lateral(segments, 0.1, bounds={"gain": (0.0, 1.0)})
