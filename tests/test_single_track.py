"""Truth from commonroad-vehicle-models' single-track model, and the paper's second stage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from vehiclemodels.init_ks import init_ks
from vehiclemodels.vehicle_dynamics_ks import vehicle_dynamics_ks

from behavior_id.config.loading import load_toml
from behavior_id.core.models import single_track
from behavior_id.studies.synthetic import paper_stage2, study_loop

ROOT = Path(__file__).resolve().parents[1]


def test_straight_driving_keeps_its_lane_at_constant_speed():
    truth = single_track.simulate("straight", 10.0, 10.0, 3.7, 5.0, 0.1)
    np.testing.assert_allclose(truth[:, 0], 10.0 * 0.1 * np.arange(51), atol=1e-9)
    np.testing.assert_allclose(truth[:, 1:], np.tile([10.0, 0.0, 0.0], (51, 1)), atol=1e-12)


def test_lane_changes_end_one_lane_over_and_mirror_each_other():
    left = single_track.simulate("left", 10.0, 10.0, 3.7, 15.0, 0.1)
    right = single_track.simulate("right", 10.0, 10.0, 3.7, 15.0, 0.1)
    assert left[100, 2] == pytest.approx(3.7, abs=1e-8)  # t = P: the steering ends
    np.testing.assert_allclose(right[:, [0, 1]], left[:, [0, 1]], atol=1e-9)
    np.testing.assert_allclose(right[:, [2, 3]], -left[:, [2, 3]], atol=1e-9)
    # heading back along the lane after the steering period: straight on, one lane over
    np.testing.assert_allclose(left[100:, 2], 3.7, atol=5e-3)
    # the paper: "the resulting maneuver length for the lane changes was about 60 meters"
    y = left[:, 2]
    length = left[np.argmax(y > 0.95 * 3.7), 0] - left[np.argmax(y > 0.05 * 3.7), 0]
    assert length == pytest.approx(60.0, abs=1.5)


def test_single_track_agrees_with_the_kinematic_model_at_low_lateral_acceleration():
    """At 10 m/s and 0.3 degrees of steering the tyres barely slip: commonroad's kinematic
    single-track model (same package, wheelbase l_f + l_r) must give nearly the same path."""
    p = single_track.vehicle()
    amplitude = single_track.lane_change_amplitude(10.0, 10.0, 3.7)
    omega = 2 * math.pi / 10.0

    def rhs(t, x):
        return vehicle_dynamics_ks(x, [amplitude * omega * math.cos(omega * t), 0.0], p)

    times = np.linspace(0, 10, 101)
    ks = solve_ivp(rhs, (0, 10), init_ks([0, 0, 0, 10.0, 0]), t_eval=times, rtol=1e-10,
                   atol=1e-12, max_step=0.05).y
    st = single_track.simulate("left", 10.0, 10.0, 3.7, 10.0, 0.1)
    # kinematic reference point is the rear axle; compare lateral offsets of the paths
    assert np.max(np.abs(ks[1] - st[:, 2])) < 0.05  # [m]; measured 0.037 m


def test_bad_maneuver_and_arguments():
    with pytest.raises(ValueError, match="maneuver must be one of"):
        single_track.simulate("u_turn", 10.0, 10.0, 3.7, 5.0, 0.1)
    with pytest.raises(ValueError, match=r"speed must be a finite number > 0; got -1\.0"):
        single_track.simulate("left", -1.0, 10.0, 3.7, 5.0, 0.1)


def test_stage2_writes_the_stage1_columns_deterministically(tmp_path):
    path = ROOT / "experiments" / "paper_stage2.toml"
    study = paper_stage2.load(path, load_toml(path))
    a = paper_stage2.run(study, tmp_path / "a", seeds=3, progress=False)
    paper_stage2.run(study, tmp_path / "b", seeds=3, progress=False)
    assert list(a.columns) == study_loop.SUMMARY_COLUMNS
    assert (tmp_path / "a" / "summary.csv").read_bytes() == (
        tmp_path / "b" / "summary.csv").read_bytes()
    runs = pd.read_csv(tmp_path / "a" / "detection_times.csv")
    assert len(runs) == 3 * 3 * len(study.cases)
    for case in ("case1", "case6"):
        for maneuver in ("straight", "left", "right"):
            assert (tmp_path / "a" / f"weights_{case}_{maneuver}.png").is_file()


@pytest.mark.parametrize(("edit", "match"), [
    ({"noise": "pink"}, "noise must be one of \\('white', 'brownian'\\); got 'pink'"),
    ({"R": 0.0}, "R must be > 0"),
])
def test_stage2_case_errors(edit, match):
    with pytest.raises(ValueError, match=match):
        paper_stage2.Stage2Case(**{"name": "c", "Q": 0.01, "R": 0.0025, **edit})
