"""Prediction over a horizon: filterpy's predict loop, closed forms, and the mixture moments."""

from __future__ import annotations

import helpers
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.filters.prediction import (
    predict_bank,
    predict_constant_velocity,
    propagate,
    substeps_of,
)
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.tracking.bank_recipes import lane_target_models

SEEDS = range(5)
DT = 0.1


def cv_matrix(dt):
    return np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1.0]])


def filterpy_ekf_predictions(model, x, P, Q, dt, steps):
    """filterpy's KalmanFilter, its predict replaced by the model's EKF predict."""
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x, kf.P, kf.Q = x.copy(), P.copy(), Q.copy()
    out = []
    for _ in range(steps):
        kf.F = model.jacobian(kf.x, dt)
        kf.x = model.transition(kf.x, dt)
        kf.P = kf.F @ kf.P @ kf.F.T + kf.Q  # filterpy's P = FPF' + Q with F at the prior
        out.append((kf.x.copy(), kf.P.copy()))
    return out


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["sinusoid", "lane_target"])
def test_propagation_equals_filterpy_predict_steps(seed, kind):
    rng = np.random.default_rng(seed)
    model = (SinusoidalLaneChange("left", 3.7, 100.0, start=-20.0) if kind == "sinusoid"
             else lane_target_models(4.0, 0.3, 1.0)[2])
    x = np.array([0.0, 25.0, 0.0, 0.0]) + rng.normal(0, [1, 1, 0.2, 0.1])
    P, Q = helpers.random_spd(rng, 4, 0.5), helpers.random_spd(rng, 4, 1e-2)
    means, covs = propagate(x, P, model.params, Q, DT, 50)
    for t, (xr, Pr) in enumerate(filterpy_ekf_predictions(model, x, P, Q, DT, 50)):
        np.testing.assert_allclose(means[t], xr, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(covs[t], Pr, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_constant_velocity_prediction_closed_form_with_a_coarser_step(seed):
    """Each step of 0.5 s is five predicts of dt: P <- F_dt P F_dt' + Q, five times."""
    rng = np.random.default_rng(seed)
    from behavior_id.core.models.constant_velocity import ConstantVelocity

    x0 = rng.normal(0, 1, (1, 4)) + np.array([0, 25, 0, 0])
    P0, Q = helpers.random_spd(rng, 4, 0.5), helpers.random_spd(rng, 4, 1e-3)
    bank = MMAEBank([ConstantVelocity()], DT, Q, 0.01 * np.eye(2), x0, P0)
    pred = predict_bank(bank, horizon=2.0, step=0.5)
    np.testing.assert_allclose(pred.times, [0.5, 1.0, 1.5, 2.0])
    F = cv_matrix(DT)
    x, P = x0[0], P0
    for t in range(4):
        for _ in range(5):
            x, P = F @ x, F @ P @ F.T + Q
        np.testing.assert_allclose(pred.means[0, 0, t], x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pred.covs[0, 0, t], P, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("step", "substeps"), [(0.1, 1), (0.25, 3), (0.3, 3), (0.30000000001, 3),
                                                (0.05, 1), (0.5, 5)])
def test_substeps_are_the_fewest_no_longer_than_the_sample_time(step, substeps):
    assert substeps_of(step, DT) == substeps


@pytest.mark.parametrize("seed", SEEDS)
def test_a_coarse_prediction_is_the_sample_time_prediction_at_every_kth_time(seed):
    """Lane-target models (nonlinear in a bending lane too): step 3 dt = every third dt."""
    bank = stepped_bank(seed)
    fine = predict_bank(bank, horizon=3.0)
    coarse = predict_bank(bank, horizon=3.0, step=3 * DT)
    np.testing.assert_allclose(coarse.means, fine.means[:, :, 2::3], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(coarse.covs, fine.covs[:, :, 2::3], rtol=1e-10, atol=1e-10)


def test_a_stiff_lane_change_settles_at_a_step_its_euler_step_diverges_at():
    """merge's calibrated shape (k_y = 18.1 / s^2, k_v = 11.9 / s) predicted at 0.25 s.

    One Euler step of 0.25 s has a pole of modulus 1.54; the bank's 0.1 s step settles. The
    prediction (sub-steps of 1/12 s) must approach the target lane 4 m to the right without
    overshoot (the continuous model's poles are real: -1.7 and -10.2 / s) and end in it, as
    the 0.1 s prediction does.
    """
    from behavior_id.core.models.lane_target import LaneTarget

    model = LaneTarget("right", 4.0, 18.14105051, 11.9470221)
    bank = MMAEBank([model], DT, 1e-4 * np.eye(4), 0.01 * np.eye(2),
                    np.array([[0.0, 25.0, 0.0, 0.0]]), 0.01 * np.eye(4))
    pred = predict_bank(bank, horizon=5.0, step=0.25)
    y = pred.means[0, 0, :, 2]
    assert np.all(np.diff(np.abs(y + 4.0)) <= 0.0)  # towards the target, no overshoot
    assert abs(y[-1] + 4.0) < 1e-3
    fine = predict_bank(bank, horizon=5.0)
    assert abs(fine.means[0, 0, -1, 2] + 4.0) < 1e-3
    one_step, _ = propagate(bank.model_x[0, 0], bank.model_P[0, 0], model.params,
                            bank.Q[0] * 2.5, 0.25, 20)
    assert abs(one_step[-1, 2]) > 100.0  # the single Euler step this replaced


def stepped_bank(seed: int) -> MMAEBank:
    """Three lane-target tracks after four noisy measurements."""
    rng = np.random.default_rng(seed)
    models = lane_target_models(4.0, 0.3, 1.0)
    x0 = rng.normal(0, 1, (3, 4)) + np.array([0, 25, 0, 0])
    bank = MMAEBank(models, DT, 1e-3 * np.eye(4), 0.01 * np.eye(2), x0,
                    helpers.random_spd(rng, 4, 0.5), n_tracks=3)
    for k in range(4):
        bank.step(rng.normal(0, 0.3, (3, 2)) + np.array([2.5 * k, 0]))
    return bank


@pytest.mark.parametrize("seed", SEEDS)
def test_constant_velocity_baseline_propagates_the_combined_estimate(seed):
    """Behaviors off: the bank's combined estimate (eqs (4)-(5)) at constant velocity."""
    bank = stepped_bank(seed)
    pred = predict_constant_velocity(bank, horizon=1.0, step=0.25, tracks=np.array([2, 0]))
    assert pred.means.shape == (2, 1, 4, 4)
    np.testing.assert_array_equal(pred.weights, np.ones((2, 1)))
    F, Qs = cv_matrix(0.25 / 3), bank.Q[0] * 2.5 / 3  # three sub-steps of 1/12 s per step
    for row, track in enumerate([2, 0]):
        x, P = bank.x[track], bank.P[track]
        for t in range(4):
            for _ in range(3):
                x, P = F @ x, F @ P @ F.T + Qs
            np.testing.assert_allclose(pred.means[row, 0, t], x, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(pred.covs[row, 0, t], P, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_bank_prediction_and_mixture_moments_eqs_4_5(seed):
    bank = stepped_bank(seed)
    pred = predict_bank(bank, horizon=1.0)
    assert pred.means.shape == (3, 3, 10, 4) and pred.covs.shape == (3, 3, 10, 4, 4)
    for i, j in np.ndindex(3, 3):
        means, covs = propagate(bank.model_x[i, j], bank.model_P[i, j],
                                bank.model_params[i, j], bank.Q[j], DT, 10)
        np.testing.assert_allclose(pred.means[i, j], means, atol=1e-12)
        np.testing.assert_allclose(pred.covs[i, j], covs, atol=1e-12)
    x_mix, P_mix = pred.mixture()
    w = bank.weights
    for i, t in np.ndindex(3, 10):
        x = sum(w[i, j] * pred.means[i, j, t] for j in range(3))
        P = sum(w[i, j] * (np.outer(pred.means[i, j, t] - x, pred.means[i, j, t] - x)
                           + pred.covs[i, j, t]) for j in range(3))
        np.testing.assert_allclose(x_mix[i, t], x, atol=1e-10)
        np.testing.assert_allclose(P_mix[i, t], P, atol=1e-10)
    pos, pos_cov = pred.positions()
    np.testing.assert_array_equal(pos, pred.means[..., [0, 2]])
    np.testing.assert_array_equal(pos_cov[..., 1, 1], pred.covs[..., 2, 2])
    np.testing.assert_array_equal(pos_cov[..., 0, 1], pred.covs[..., 0, 2])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"horizon": 0.0}, "horizon must be a finite number > 0; got 0.0"),
    ({"step": -0.1}, "step must be a finite number > 0; got -0.1"),
    ({"horizon": 1.0, "step": 2.0}, "step must not exceed the horizon"),
])
def test_bad_horizon_or_step(kwargs, message):
    bank = MMAEBank(lane_target_models(4.0, 0.3, 1.0), DT, 1e-3 * np.eye(4),
                    0.01 * np.eye(2), np.zeros(4), np.eye(4))
    with pytest.raises(ValueError, match=message):
        predict_bank(bank, **kwargs)
