"""The EKF steps and the MMAE bank against a textbook reference built on filterpy 2.0."""

from __future__ import annotations

import helpers
import numpy as np
import pytest
from filterpy.kalman import KalmanFilter, MMAEFilterBank

import behavior_id.core.filters.mmae_bank as mmae_bank
from behavior_id.core.filters import kalman
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.truth.synthetic_truth import measure, simulate


@pytest.fixture(autouse=True, params=["unfused", "soa"])
def kernel(request, monkeypatch):
    """Every test of this module on the default kernel and on soa (fused: test_bank_kernels)."""
    monkeypatch.setattr(mmae_bank, "KERNEL", request.param)
    return request.param


SEEDS = range(6)
DT = 0.1
WIDTH = 3.7
LENGTH = 150.0
STEPS = 60
H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
MODELS = {
    "cv": ConstantVelocity(),
    "left": SinusoidalLaneChange("left", WIDTH, LENGTH),
    "right": SinusoidalLaneChange("right", WIDTH, LENGTH),
}


def cv_matrix(dt: float) -> np.ndarray:
    return np.array([[1.0, dt, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [0.0, 0.0, 1.0, dt],
                     [0.0, 0.0, 0.0, 1.0]])


# -- the textbook reference ----------------------------------------------------------------------


class ModelEKF(KalmanFilter):
    """filterpy's KalmanFilter with the EKF predict of a (nonlinear) motion model."""

    def __init__(self, model, dt: float) -> None:
        super().__init__(dim_x=4, dim_z=2)
        self.model = model
        self.dt = dt

    def predict(self, u=None, B=None, F=None, Q=None):
        F = self.model.jacobian(self.x, self.dt)
        self.x = self.model.transition(self.x, self.dt)
        self.P = F @ self.P @ F.T + self.Q
        self.x_prior = self.x.copy()
        self.P_prior = self.P.copy()


def reference_filter(model, dt, Q, R, x0, P0) -> KalmanFilter:
    """A filterpy filter with a 1-D state; CV uses filterpy's own linear predict."""
    if isinstance(model, ConstantVelocity):
        kf = KalmanFilter(dim_x=4, dim_z=2)
        kf.F = cv_matrix(dt)
    else:
        kf = ModelEKF(model, dt)
    kf.x = np.array(x0, dtype=float).copy()
    kf.P = np.array(P0, dtype=float).copy()
    kf.Q = np.array(Q, dtype=float).copy()
    kf.R = np.array(R, dtype=float).copy()
    kf.H = H.copy()
    return kf


def linear_filter(F, Q, R, x0, P0) -> KalmanFilter:
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.F = F.copy()
    kf.x = np.array(x0, dtype=float).copy()
    kf.P, kf.Q, kf.R, kf.H = P0.copy(), Q.copy(), R.copy(), H.copy()
    return kf


def eq5(weights, means, covs):
    """Mixture covariance P = sum_j w_j [(x_j - x)(x_j - x)' + P_j], mean x = sum_j w_j x_j."""
    x = sum(w * m for w, m in zip(weights, means, strict=True))
    P = sum(w * (np.outer(m - x, m - x) + C) for w, m, C in zip(weights, means, covs, strict=True))
    return x, P


# -- seeded inputs -------------------------------------------------------------------------------


def random_problem(rng, true_model, steps: int = STEPS):
    """Random Q, R, P0, x0 and measurements of the true model's trajectory plus noise."""
    Q = helpers.random_spd(rng, 4, 1e-2)
    R = helpers.random_spd(rng, 2, 0.1)
    P0 = helpers.random_spd(rng, 4, 1.0)
    x_true = np.array([0.0, 10.0, 0.0, 0.0]) + rng.normal(0.0, [0.5, 0.5, 0.1, 0.05])
    truth = simulate(true_model.params, x_true, steps, DT)[1:]
    z = measure(truth, rng.multivariate_normal(np.zeros(2), R, size=steps))
    x0 = x_true + rng.normal(0.0, [0.5, 0.5, 0.2, 0.1])
    return Q, R, P0, x0, z


def close(actual, desired, rtol=1e-9, atol=1e-9):
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=atol)


# -- single filter -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("truth", ["cv", "left", "right"])
def test_single_filter_matches_filterpy(seed, name, truth):
    rng = np.random.default_rng(seed)
    model = MODELS[name]
    Q, R, P0, x0, zs = random_problem(rng, MODELS[truth])
    kf = reference_filter(model, DT, Q, R, x0, P0)
    x, P = x0.copy(), P0.copy()
    ours, theirs = [], []  # per step: prior x, prior P, posterior x, posterior P, log_lik, nis
    for z in zs:
        x, P = kalman.predict(x, P, model.params, Q, DT)
        kf.predict()
        prior, ref_prior = (x, P), (kf.x.copy(), kf.P.copy())
        x, P, log_lik, nis = kalman.update(x, P, z, R)
        kf.update(z)
        ours.append((*prior, x, P, log_lik, nis))
        theirs.append((*ref_prior, kf.x.copy(), kf.P.copy(), kf.log_likelihood,
                       kf.mahalanobis ** 2))
    for a, b in zip(zip(*ours, strict=True), zip(*theirs, strict=True), strict=True):
        close(np.stack(a), np.stack(b))
    assert np.all(np.isfinite(P))


def test_single_filter_missing_measurement_keeps_prior():
    rng = np.random.default_rng(0)
    Q, R, P0, x0, _ = random_problem(rng, MODELS["left"])
    x, P = kalman.predict(x0, P0, MODELS["left"].params, Q, DT)
    x1, P1, log_lik, nis = kalman.update(x, P, np.array([np.nan, np.nan]), R)
    np.testing.assert_array_equal(x1, x)
    np.testing.assert_array_equal(P1, P)
    assert np.isnan(log_lik)  # documented: NaN when there is no measurement
    assert np.isnan(nis)


# -- bank ----------------------------------------------------------------------------------------


def run_bank_against_filterpy(seed, names, q_per_model, n_tracks=4):
    rng = np.random.default_rng(seed)
    models = [MODELS[name] for name in names]
    m = len(models)
    truths = ["cv", "left", "right"]
    problems = [random_problem(rng, MODELS[truths[(seed + i) % 3]]) for i in range(n_tracks)]
    R = problems[0][1]  # the bank has one R for every track
    Q = np.stack([helpers.random_spd(rng, 4, 1e-2) for _ in range(m)]) if q_per_model \
        else problems[0][0]
    x0 = np.stack([p[3] for p in problems])
    P0 = np.stack([p[2] for p in problems])
    zs = np.stack([p[4] for p in problems], axis=1)  # (steps, n, 2)

    bank = MMAEBank(models, DT, Q, R, x0, P0)
    Qs = Q if q_per_model else [Q] * m
    refs = [MMAEFilterBank([reference_filter(mod, DT, Qs[j], R, x0[i], P0[i])
                            for j, mod in enumerate(models)],
                           p=np.full(m, 1.0 / m), dim_x=4, H=H)
            for i in range(n_tracks)]
    close(bank.weights, np.full((n_tracks, m), 1.0 / m))
    keys = ("weights", "x", "P", "model_x", "model_P", "log_likelihood", "nis")
    ours = {key: [] for key in keys}
    theirs = {key: [] for key in keys}
    mixture = {"x": [], "P": []}
    for z in zs:
        bank.step(z)
        for key in keys:
            ours[key].append(np.array(getattr(bank, key)))
        rows = {key: [] for key in (*keys, "mix_x", "mix_P")}
        for i, ref in enumerate(refs):
            ref.predict()
            ref.update(z[i].copy())
            filters = ref.filters
            rows["weights"].append(ref.p.copy())
            rows["x"].append(ref.x.copy())
            rows["model_x"].append([f.x for f in filters])
            rows["model_P"].append([f.P for f in filters])
            rows["log_likelihood"].append([f.log_likelihood for f in filters])
            rows["nis"].append([f.mahalanobis ** 2 for f in filters])
            # filterpy's MMAEFilterBank.P is wrong; eq (5) from its per-filter x, P and weights
            x_mix, P_mix = eq5(ref.p, [f.x for f in filters], [f.P for f in filters])
            rows["mix_x"].append(x_mix)
            rows["mix_P"].append(P_mix)
        for key in keys:
            if key != "P":
                theirs[key].append(np.array(rows[key]))
        mixture["x"].append(np.array(rows["mix_x"]))
        mixture["P"].append(np.array(rows["mix_P"]))
    for key in ("weights", "x", "model_x", "model_P", "log_likelihood", "nis"):
        close(np.stack(ours[key]), np.stack(theirs[key]))  # (steps, n, ...): every step
    close(np.stack(ours["x"]), np.stack(mixture["x"]))
    close(np.stack(ours["P"]), np.stack(mixture["P"]), rtol=1e-9, atol=1e-12)
    return bank


@pytest.mark.parametrize("seed", SEEDS)
def test_cv_only_bank_matches_filterpy(seed):
    bank = run_bank_against_filterpy(seed, ["cv"], q_per_model=False)
    np.testing.assert_array_equal(bank.weights, 1.0)
    close(bank.x, bank.model_x[:, 0], rtol=0, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("q_per_model", [False, True])
def test_three_model_bank_matches_filterpy(seed, q_per_model):
    bank = run_bank_against_filterpy(seed, ["cv", "left", "right"], q_per_model)
    # the comparison is not vacuous: the weights have moved away from uniform
    assert np.abs(bank.weights - 1.0 / 3.0).max() > 0.1


# -- zero amplitude: the lane-change EKF is a linear filter ---------------------------------------


def zero_vy_matrix(dt: float) -> np.ndarray:
    F = cv_matrix(dt)
    F[3] = 0.0  # vy_{k+1} = 0
    return F


def block_diagonal(rng, scale: float) -> np.ndarray:
    M = np.zeros((4, 4))
    M[:2, :2] = helpers.random_spd(rng, 2, scale)
    M[2:, 2:] = helpers.random_spd(rng, 2, scale)
    return M


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
def test_zero_amplitude_lane_change_is_linear(seed, direction):
    rng = np.random.default_rng(seed)
    model = SinusoidalLaneChange(direction, 0.0, LENGTH)
    Q, R, P0, x0, zs = random_problem(rng, MODELS["cv"])
    kf = linear_filter(zero_vy_matrix(DT), Q, R, x0, P0)
    bank = MMAEBank([model], DT, Q, R, x0, P0)
    x, P = x0.copy(), P0.copy()
    for z in zs:
        x, P = kalman.predict(x, P, model.params, Q, DT)
        kf.predict()
        close(x, kf.x, rtol=1e-12, atol=1e-12)
        close(P, kf.P, rtol=1e-12, atol=1e-12)
        x, P, log_lik, _ = kalman.update(x, P, z, R)
        kf.update(z)
        bank.step(z[None])
        close(x, kf.x, rtol=1e-12, atol=1e-12)
        close(P, kf.P, rtol=1e-12, atol=1e-12)
        close(log_lik, kf.log_likelihood, rtol=1e-12, atol=1e-12)
        close(bank.x[0], kf.x, rtol=1e-12, atol=1e-12)
        close(bank.P[0], kf.P, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("direction", ["left", "right"])
def test_zero_amplitude_longitudinal_block_equals_cv(seed, direction):
    # Not literally the CV filter: the lane-change model sets vy_{k+1} = 0 instead of carrying vy.
    rng = np.random.default_rng(seed)
    lane = SinusoidalLaneChange(direction, 0.0, LENGTH).params
    cv = ConstantVelocity().params
    Q, P0 = block_diagonal(rng, 1e-2), block_diagonal(rng, 1.0)
    R = np.diag(rng.uniform(0.05, 0.5, 2))
    _, _, _, x0, zs = random_problem(rng, MODELS["left"])
    x_lane, P_lane = x0.copy(), P0.copy()
    x_cv, P_cv = x0.copy(), P0.copy()
    lateral_differs = False
    for z in zs:
        x_lane, P_lane = kalman.predict(x_lane, P_lane, lane, Q, DT)
        x_cv, P_cv = kalman.predict(x_cv, P_cv, cv, Q, DT)
        x_lane, P_lane, _, _ = kalman.update(x_lane, P_lane, z, R)
        x_cv, P_cv, _, _ = kalman.update(x_cv, P_cv, z, R)
        close(x_lane[:2], x_cv[:2], rtol=1e-12, atol=1e-12)
        close(P_lane[:2, :2], P_cv[:2, :2], rtol=1e-12, atol=1e-12)
        lateral_differs |= not np.allclose(x_lane[2:], x_cv[2:], rtol=1e-6, atol=1e-6)
    assert lateral_differs


@pytest.mark.parametrize("dt", [-0.1, 0.0, np.nan])
def test_predict_rejects_bad_dt(dt):
    with pytest.raises(ValueError, match="dt must be"):
        kalman.predict(np.zeros(4), np.eye(4), ConstantVelocity().params, np.eye(4), dt)


def test_update_rejects_indefinite_r():
    with pytest.raises(ValueError, match="R must be positive definite"):
        kalman.update(np.zeros(4), np.zeros((4, 4)), np.zeros(2), np.array([[1.0, 2.0],
                                                                           [2.0, 1.0]]))
