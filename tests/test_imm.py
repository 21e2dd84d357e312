"""The batched IMM against filterpy's IMMEstimator, and its identities."""

from __future__ import annotations

import helpers
import numpy as np
import pytest
from filterpy.kalman import IMMEstimator, KalmanFilter

import behavior_id.core.filters.mmae_bank as mmae_bank
from behavior_id.core.filters.imm import IMMBank, mix, transition_matrix
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.tracking.bank_recipes import maneuver_models


@pytest.fixture(autouse=True, params=["unfused", "soa"])
def kernel(request, monkeypatch):
    """Every test of this module on the default kernel and on soa (fused: test_bank_kernels)."""
    monkeypatch.setattr(mmae_bank, "KERNEL", request.param)
    return request.param


DT = 0.1
H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])


class ModelFilter(KalmanFilter):
    """filterpy's KalmanFilter with its predict replaced by a motion model's EKF predict."""

    def __init__(self, model, x, P, Q, R):
        super().__init__(dim_x=4, dim_z=2)
        self.model = model
        self.x, self.P, self.Q, self.R, self.H = x.copy(), P.copy(), Q.copy(), R.copy(), H

    def predict(self, u=None, B=None, F=None, Q=None):
        self.F = self.model.jacobian(self.x, DT)
        self.x = self.model.transition(self.x, DT)
        self.P = self.F @ self.P @ self.F.T + self.Q  # filterpy: P = FPF' + Q
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()


@pytest.mark.parametrize("seed", range(4))
def test_imm_matches_filterpy_imm_estimator(seed):
    rng = np.random.default_rng(seed)
    models = maneuver_models(3.7, 60.0)
    Q, R = 0.01 * np.eye(4), 0.0025 * np.eye(2)
    x0 = np.array([0.0, 10.0, 0.0, 0.0]) + rng.normal(0, 0.1, 4)
    P0 = helpers.random_spd(rng, 4, 1.0)
    pi = transition_matrix(3, 0.97) + np.diag([0.0, 0.01, -0.01]) @ np.ones((3, 3)) / 3
    pi /= pi.sum(axis=1, keepdims=True)
    filters = [ModelFilter(m, x0, P0, Q, R) for m in models]
    ref = IMMEstimator(filters, np.full(3, 1 / 3), pi)
    bank = IMMBank(models, DT, Q, R, x0, P0, transition=pi)
    truth = np.array([0.0, 10.0, 0.0, 0.0])
    for _ in range(60):
        truth = models[2].transition(truth, DT)
        z = truth[[0, 2]] + rng.normal(0, 0.05, 2)
        ref.predict()
        ref.update(z)
        bank.step(z[None])
        np.testing.assert_allclose(bank.weights[0], ref.mu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(bank.x[0], ref.x, rtol=1e-9, atol=1e-9)
        for j, f in enumerate(filters):
            np.testing.assert_allclose(bank.model_x[0, j], f.x, rtol=1e-9, atol=1e-9)


def test_identity_transition_is_classic_mmae():
    rng = np.random.default_rng(7)
    models = maneuver_models(3.7, 60.0)
    imm = IMMBank(models, DT, 0.01 * np.eye(4), 0.0025 * np.eye(2), [0, 10, 0, 0], np.eye(4),
                  transition=np.eye(3), n_tracks=5)
    mmae = MMAEBank(models, DT, 0.01 * np.eye(4), 0.0025 * np.eye(2), [0, 10, 0, 0], np.eye(4),
                    n_tracks=5)
    for k in range(40):
        z = rng.normal(0, 0.05, (5, 2)) + np.array([1.0 * (k + 1), 0.0])
        imm.step(z)
        mmae.step(z)
    np.testing.assert_allclose(imm.weights, mmae.weights, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(imm.model_x, mmae.model_x, rtol=1e-12, atol=1e-12)


def test_mixing_by_hand():
    rng = np.random.default_rng(3)
    mu = np.array([[0.7, 0.2, 0.1]])
    x = rng.normal(0, 1, (1, 3, 4))
    P = np.stack([helpers.random_spd(rng, 4, 1.0) for _ in range(3)])[None]
    pi = transition_matrix(3, 0.9)
    x0, P0, c = mix(mu, x, P, pi)
    for j in range(3):
        cj = sum(pi[i, j] * mu[0, i] for i in range(3))
        w = [pi[i, j] * mu[0, i] / cj for i in range(3)]
        xj = sum(w[i] * x[0, i] for i in range(3))
        Pj = sum(w[i] * (P[0, i] + np.outer(x[0, i] - xj, x[0, i] - xj)) for i in range(3))
        assert c[0, j] == pytest.approx(cj, rel=1e-14)
        np.testing.assert_allclose(x0[0, j], xj, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(P0[0, j], Pj, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize(("pi", "match"), [
    (np.full((3, 3), 0.5), "transition must be a stochastic matrix"),
    (np.eye(2), "transition must have shape"),
])
def test_bad_transition(pi, match):
    with pytest.raises(ValueError, match=match):
        IMMBank(maneuver_models(3.7, 60.0), DT, np.eye(4), np.eye(2), np.zeros(4), np.eye(4),
                transition=pi)


def test_comparison_study_runs_every_estimator_on_the_same_cells(tmp_path):
    from pathlib import Path

    from behavior_id.config.loading import load_toml
    from behavior_id.studies.synthetic import mmae_vs_imm

    path = Path(__file__).resolve().parents[1] / "experiments" / "mmae_vs_imm.toml"
    study = mmae_vs_imm.load(path, load_toml(path))
    table = mmae_vs_imm.run(study, tmp_path, seeds=2, progress=False)
    assert list(table.columns) == mmae_vs_imm.COLUMNS
    cells = len(study.stage1_cases) + len(study.stage2_cases)
    assert len(table) == cells * 3 * len(mmae_vs_imm.ESTIMATORS)
    # the same measurements: every estimator's RMSE is of the same order
    by_cell = table.groupby(["stage", "case", "maneuver"])["position_rmse_m"]
    assert (by_cell.max() / by_cell.min()).max() < 2.0


def test_the_traffic_comparison_sets_each_variant_in_its_column(tmp_path):
    import pandas as pd
    import pytest

    from behavior_id.config.loading import ConfigError
    from behavior_id.studies.synthetic import mmae_vs_imm

    rows = []
    for noise in ("white_5cm", "white_20cm"):
        for k, variant in enumerate(("paper", "floor", "imm", "reanchored", "lane_target_imm",
                                     "lane_target")):
            for maneuver in ("left", "all"):
                rows.append({"scenario": "s", "setting": "fast", "noise": noise,
                             "variant": variant, "maneuver": maneuver, "events": 10,
                             "identified_pct": 10.0 * k, "before_crossing_pct": 10.0 * k,
                             "median_latency_s": 0.1 * k if k else float("nan"),
                             "false_alarms_per_vehicle_min": 0.5 * k,
                             "position_rmse_m": 0.01 * k + (maneuver == "left")})
    path = tmp_path / "summary.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    table = mmae_vs_imm.traffic_table((str(path),))
    assert len(table) == 2 * 5
    assert list(table["variant"][:5]) == ["paper", "floor", "imm", "lane_target",
                                          "lane_target_imm"]
    assert list(table["estimator"][:5]) == ["mmae", "mmae_floor", "imm", "mmae_floor", "imm"]
    assert list(table["noise"]) == ["white_5cm"] * 5 + ["white_20cm"] * 5
    np.testing.assert_allclose(table["position_rmse_m"][:5], [0.0, 0.01, 0.02, 0.05, 0.04])
    lines = mmae_vs_imm.traffic_markdown(table).splitlines()
    assert lines[2] == ("| s | fast | white_5cm | 0 %, - s, 0.00/min, 0.000 m | "
                        "10 %, 0.1 s, 0.50/min, 0.010 m | 20 %, 0.2 s, 1.00/min, 0.020 m | "
                        "50 %, 0.5 s, 2.50/min, 0.050 m | 40 %, 0.4 s, 2.00/min, 0.040 m |")
    pd.DataFrame([r for r in rows if r["variant"] != "imm"]).to_csv(path, index=False)
    with pytest.raises(ConfigError, match="has no rows of variant 'imm'"):
        mmae_vs_imm.traffic_table((str(path),))
    with pytest.raises(ConfigError, match=r"missing\.csv: no such file"):
        mmae_vs_imm.traffic_table((str(tmp_path / "missing.csv"),))
