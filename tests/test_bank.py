"""MMAEBank: weights, missing measurements, lock-out, argument checks, batching over tracks."""

from __future__ import annotations

import helpers
import numpy as np
import pytest

import behavior_id.core.filters.mmae_bank as mmae_bank
from behavior_id.core.filters import kalman
from behavior_id.core.filters.mixture import update_log_weights
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.truth.synthetic_truth import measure, simulate


@pytest.fixture(autouse=True, params=["unfused", "soa"])
def kernel(request, monkeypatch):
    """Every test of this module on the default kernel and on soa (fused: test_bank_kernels)."""
    monkeypatch.setattr(mmae_bank, "KERNEL", request.param)
    return request.param


SEEDS = range(5)
DT = 0.1
WIDTH = 3.7
LENGTH = 150.0


def three_models(start: float = 0.0):
    return helpers.three_models(WIDTH, LENGTH, start)


def random_tracks(rng, n: int, steps: int, models):
    """Per-track x0 (n, 4), P0 (n, 4, 4) and measurements (steps, n, 2) of random true models."""
    R = helpers.random_spd(rng, 2, 0.1)
    x_true = np.array([0.0, 10.0, 0.0, 0.0]) + rng.normal(0.0, [0.5, 0.5, 0.1, 0.05], (n, 4))
    params = np.stack([models[rng.integers(len(models))].params for _ in range(n)])
    truth = simulate(params, x_true, steps, DT)[:, 1:]  # (n, steps, 4)
    z = measure(truth, rng.multivariate_normal(np.zeros(2), R, size=(n, steps)))
    x0 = x_true + rng.normal(0.0, [0.5, 0.5, 0.2, 0.1], (n, 4))
    P0 = np.stack([helpers.random_spd(rng, 4, 1.0) for _ in range(n)])
    return R, x0, P0, np.swapaxes(z, 0, 1)


def snapshot(bank: MMAEBank) -> dict[str, np.ndarray]:
    keys = ("weights", "log_weights", "x", "P", "model_x", "model_P", "log_likelihood", "nis")
    return {key: np.array(getattr(bank, key)) for key in keys}


# -- weights -------------------------------------------------------------------------------------


@pytest.mark.parametrize("m", [1, 2, 3])
def test_initial_weights_are_uniform(m):
    rng = np.random.default_rng(m)
    x0 = rng.normal(size=(4, 4))
    P0 = np.stack([helpers.random_spd(rng, 4, 1.0) for _ in range(4)])
    bank = MMAEBank(three_models()[:m], DT, 0.01 * np.eye(4), 0.1 * np.eye(2), x0, P0)
    np.testing.assert_allclose(bank.weights, np.full((4, m), 1.0 / m), rtol=1e-15)
    np.testing.assert_allclose(bank.log_weights, np.full((4, m), -np.log(m)), rtol=1e-15)
    # every model starts from x0, P0, so the mixture is x0, P0
    np.testing.assert_allclose(bank.x, x0, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(bank.P, P0, rtol=1e-14, atol=1e-14)
    assert bank.model_x.shape == (4, m, 4)
    assert bank.model_P.shape == (4, m, 4, 4)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("floor", [0.0, 1e-3])
def test_weights_are_a_distribution(seed, floor):
    rng = np.random.default_rng(seed)
    models = three_models()
    R, x0, P0, zs = random_tracks(rng, 5, 40, models)
    bank = MMAEBank(models, DT, helpers.random_spd(rng, 4, 1e-2), R, x0, P0, weight_floor=floor)
    history = []
    for z in zs:
        bank.step(z)
        history.append(bank.weights)
    history = np.array(history)
    np.testing.assert_allclose(history.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    assert np.all(history >= floor - 1e-15)
    assert np.all(history <= 1.0)
    np.testing.assert_allclose(np.exp(bank.log_weights), bank.weights, rtol=1e-15)
    assert np.abs(history[-1] - 1.0 / 3.0).max() > 0.1  # the weights moved


# -- missing measurements ------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("floor", [0.0, 1e-3])
def test_nan_row_predicts_only(seed, floor):
    rng = np.random.default_rng(seed)
    models = three_models()
    R, x0, P0, zs = random_tracks(rng, 3, 30, models)
    Q = np.stack([helpers.random_spd(rng, 4, 1e-2) for _ in models])
    bank = MMAEBank(models, DT, Q, R, x0, P0, weight_floor=floor)
    others = MMAEBank(models, DT, Q, R, x0[[0, 2]], P0[[0, 2]], weight_floor=floor)
    gaps = {10, 11, 20}
    for k, z in enumerate(zs):
        before = snapshot(bank)
        if k in gaps:
            z = z.copy()
            z[1] = np.nan
        bank.step(z)
        others.step(z[[0, 2]])
        after = snapshot(bank)
        if k in gaps:
            np.testing.assert_array_equal(after["log_weights"][1], before["log_weights"][1])
            np.testing.assert_array_equal(after["weights"][1], before["weights"][1])
            for j, model in enumerate(models):
                x_pred, P_pred = kalman.predict(before["model_x"][1, j], before["model_P"][1, j],
                                                model.params, Q[j], DT)
                np.testing.assert_allclose(after["model_x"][1, j], x_pred, rtol=1e-14,
                                           atol=1e-14)
                np.testing.assert_allclose(after["model_P"][1, j], P_pred, rtol=1e-14,
                                           atol=1e-14)
            assert np.all(np.isnan(after["log_likelihood"][1]))  # documented: NaN if none
            assert np.all(np.isnan(after["nis"][1]))
        else:
            assert np.all(np.isfinite(after["nis"]))
        rest = snapshot(others)
        for key, value in rest.items():
            np.testing.assert_allclose(after[key][[0, 2]], value, rtol=1e-14, atol=1e-14,
                                       err_msg=key)


def test_all_rows_nan_keeps_every_weight():
    rng = np.random.default_rng(7)
    models = three_models()
    R, x0, P0, zs = random_tracks(rng, 4, 12, models)
    bank = MMAEBank(models, DT, 1e-2 * np.eye(4), R, x0, P0)
    for z in zs[:10]:
        bank.step(z)
    log_w = np.array(bank.log_weights)
    bank.step(np.full((4, 2), np.nan))
    np.testing.assert_array_equal(bank.log_weights, log_w)
    np.testing.assert_allclose(bank.x, np.einsum("nm,nmi->ni", bank.weights, bank.model_x),
                               rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("floor", [0.0, 0.05])
def test_update_log_weights_closed_form_and_all_nan(floor):
    prior = np.log([0.2, 0.3, 0.5])
    log_lik = np.array([-1.0, -4.0, -0.5])
    w = np.exp(prior + log_lik) / np.exp(prior + log_lik).sum()
    w = floor + (1.0 - 3.0 * floor) * w
    np.testing.assert_allclose(update_log_weights(prior, log_lik, floor), np.log(w), rtol=1e-13)
    # no measurement (every log-likelihood NaN): the prior is kept
    np.testing.assert_array_equal(update_log_weights(prior, np.full(3, np.nan), floor), prior)


@pytest.mark.parametrize("log_lik", [[np.nan, -1.0, -2.0], [-1.0, np.nan, -2.0]])
def test_update_log_weights_one_nan_likelihood_keeps_prior(log_lik):
    prior = np.log([0.2, 0.3, 0.5])
    np.testing.assert_allclose(update_log_weights(prior, np.array(log_lik)), prior, rtol=1e-15)


# -- lock-out and recovery -----------------------------------------------------------------------


def lockout_truth():
    """A left lane change over [0, L], then a right lane change over [L, 2L], at 10 m/s."""
    left = SinusoidalLaneChange("left", WIDTH, LENGTH, 0.0)
    right = SinusoidalLaneChange("right", WIDTH, LENGTH, LENGTH)
    k = round(LENGTH / (10.0 * DT))
    first = simulate(left.params, np.array([0.0, 10.0, 0.0, 0.0]), k, DT)
    second = simulate(right.params, first[-1], k, DT)
    return [ConstantVelocity(), left, right], np.concatenate([first[1:], second[1:]]), k


@pytest.mark.parametrize("seed", range(3))
def test_lock_out_stays_finite_and_floor_recovers(seed):
    models, truth, k = lockout_truth()
    rng = np.random.default_rng(seed)
    R = 1e-6 * np.eye(2)  # a millimetre of measurement noise
    zs = measure(truth, rng.normal(0.0, 1e-3, (len(truth), 2)))[:, None, :]
    x0 = np.array([0.0, 10.0, 0.0, 0.0])
    classic = MMAEBank(models, DT, 1e-5 * np.eye(4), R, x0, 1e-2 * np.eye(4))
    floored = MMAEBank(models, DT, 1e-5 * np.eye(4), R, x0, 1e-2 * np.eye(4), weight_floor=1e-3)
    log_w, w_floor = [], []
    for z in zs:
        classic.step(z)
        floored.step(z)
        log_w.append(np.array(classic.log_weights[0]))
        w_floor.append(floored.weights[0])
    log_w, w_floor = np.array(log_w), np.array(w_floor)
    # the scenario locks the right model out of the classic bank during the left lane change
    assert log_w[k - 1, 2] < np.log(1e-300)
    assert np.all(np.isfinite(log_w))
    np.testing.assert_allclose(np.exp(log_w).sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.logaddexp.reduce(log_w, axis=-1), 0.0, rtol=0, atol=1e-12)
    # with the floor no weight ever drops below it, and the right model recovers quickly once
    # the right lane change begins, while in the classic bank it is still locked out
    assert np.all(w_floor >= 1e-3 - 1e-15)
    np.testing.assert_allclose(w_floor.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    assert w_floor[k - 1, 1] > 0.9
    assert w_floor[k + 30, 2] > 0.9
    assert log_w[k + 30, 2] < np.log(1e-300)


# -- bad arguments -------------------------------------------------------------------------------


def good_arguments() -> dict:
    return {"models": three_models(), "dt": DT, "Q": 0.01 * np.eye(4), "R": 0.1 * np.eye(2),
            "x0": np.array([0.0, 10.0, 0.0, 0.0]), "P0": np.eye(4)}


def bad_q_eigenvalue() -> np.ndarray:
    Q = 0.01 * np.eye(4)
    Q[3, 3] = -1.0
    return Q


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"Q": 0.01 * np.eye(4) + np.triu(np.full((4, 4), 0.5), 1)}, r"^Q must be symmetric"),
        ({"Q": np.where(np.eye(4) > 0, np.nan, 0.0)}, r"^Q must be finite"),
        ({"Q": bad_q_eigenvalue()}, r"^Q must be positive semi-definite"),
        ({"Q": np.eye(3)}, r"^Q must have shape"),
        ({"R": np.ones((2, 2))}, r"^R must be positive definite"),
        ({"R": np.zeros((2, 2))}, r"^R must be positive definite"),
        ({"P0": np.eye(3)}, r"^P0 must have shape"),
        ({"P0": -np.eye(4)}, r"^P0 must be positive semi-definite"),
        ({"x0": np.zeros(5)}, r"^x0 must have shape"),
        ({"x0": np.array([0.0, np.inf, 0.0, 0.0])}, r"^x0 must be finite"),
        ({"models": []}, r"^models must be"),
        ({"models": [ConstantVelocity(), "left"]}, r"^models must be"),
        ({"weight_floor": 0.5}, r"^weight_floor must be"),
        ({"weight_floor": 1.0 / 3.0}, r"^weight_floor must be"),
        ({"weight_floor": -0.1}, r"^weight_floor must be"),
        ({"weight_floor": float("nan")}, r"^weight_floor must be"),
        ({"dt": 0.0}, r"^dt must be"),
        ({"dt": float("nan")}, r"^dt must be"),
        ({"x0": np.zeros((3, 4)), "P0": np.stack([np.eye(4)] * 2)}, r"^x0, P0"),
        ({"x0": np.zeros((3, 4)), "n_tracks": 2}, r"^x0, P0 and n_tracks disagree"),
        ({"n_tracks": -1}, r"^n_tracks must be"),
    ],
)
def test_bad_constructor_arguments(change, match):
    with pytest.raises(ValueError, match=match):
        MMAEBank(**(good_arguments() | change))


@pytest.mark.parametrize(
    ("z", "match"),
    [
        (np.zeros((2, 3)), r"^z must have shape"),
        (np.zeros((3, 2)), r"^z must have shape"),
        (np.zeros(2), r"^z must have shape"),
        (np.array([[0.0, 0.0], [np.inf, 0.0]]), r"^z row 1 must be finite"),
        (np.array([[-np.inf, 0.0], [0.0, 0.0]]), r"^z row 0 must be finite"),
        (np.array([[0.0, 0.0], [1.0, np.nan]]), r"^z row 1 must be finite or all NaN"),
    ],
)
def test_bad_measurements(z, match):
    bank = MMAEBank(**(good_arguments() | {"n_tracks": 2}))
    state = snapshot(bank)
    with pytest.raises(ValueError, match=match):
        bank.step(z)
    for key, value in snapshot(bank).items():  # a rejected step leaves the bank untouched
        np.testing.assert_array_equal(value, state[key], err_msg=key)


def test_track_count_from_arguments():
    args = good_arguments()
    assert MMAEBank(**args).n_tracks == 1
    assert MMAEBank(**(args | {"n_tracks": 7})).n_tracks == 7
    assert MMAEBank(**(args | {"x0": np.zeros((5, 4))})).n_tracks == 5
    assert MMAEBank(**(args | {"P0": np.stack([np.eye(4)] * 6)})).n_tracks == 6


# -- batching over tracks ------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_fifty_tracks_equal_fifty_single_banks(seed):
    rng = np.random.default_rng(seed)
    models = three_models()
    n, steps = 50, 25
    R, x0, P0, zs = random_tracks(rng, n, steps, models)
    zs[rng.random((steps, n)) < 0.1] = np.nan  # some missing measurements
    Q = np.stack([helpers.random_spd(rng, 4, 1e-2) for _ in models])
    bank = MMAEBank(models, DT, Q, R, x0, P0, weight_floor=1e-4)
    singles = [MMAEBank(models, DT, Q, R, x0[i], P0[i], weight_floor=1e-4) for i in range(n)]
    for z in zs:
        bank.step(z)
        for i, single in enumerate(singles):
            single.step(z[i:i + 1])
    batched = snapshot(bank)
    for key in batched:
        alone = np.concatenate([np.array(getattr(single, key)) for single in singles])
        np.testing.assert_allclose(batched[key], alone, rtol=0, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("seed", SEEDS)
def test_permuting_tracks_permutes_results(seed):
    rng = np.random.default_rng(seed)
    models = three_models()
    n, steps = 8, 30
    R, x0, P0, zs = random_tracks(rng, n, steps, models)
    zs[rng.random((steps, n)) < 0.1] = np.nan
    perm = rng.permutation(n)
    assert np.any(perm != np.arange(n))
    bank = MMAEBank(models, DT, 1e-2 * np.eye(4), R, x0, P0)
    permuted = MMAEBank(models, DT, 1e-2 * np.eye(4), R, x0[perm], P0[perm])
    for z in zs:
        bank.step(z)
        permuted.step(z[perm])
        a, b = snapshot(bank), snapshot(permuted)
        for key in a:
            np.testing.assert_allclose(b[key], a[key][perm], rtol=0, atol=1e-12, err_msg=key)
    final = snapshot(bank)
    # not vacuous: the permutation changes the results
    assert not np.allclose(final["weights"][perm], final["weights"], rtol=0, atol=1e-3)
    assert not np.allclose(final["x"][perm], final["x"], rtol=0, atol=1e-3)


def test_numpy_float32_weight_floor_is_accepted():
    bank = MMAEBank(**(good_arguments() | {"weight_floor": np.float32(1e-3)}))
    np.testing.assert_allclose(bank.weight_floor, 1e-3, rtol=1e-6)


def test_float_n_tracks_is_rejected_even_when_it_agrees_with_x0():
    args = good_arguments() | {"x0": np.zeros((3, 4)), "n_tracks": 3.0}
    with pytest.raises(ValueError, match=r"n_tracks must be a non-negative integer; got 3\.0"):
        MMAEBank(**args)
