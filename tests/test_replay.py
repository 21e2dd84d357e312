"""``behavior-id replay`` as the user runs it: a process, the shipped samples, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from behavior_id.config.calibration_file import Calibration
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording
from behavior_id.studies.traffic.replay import full_grid, replay

DATA = Path(__file__).resolve().parent / "data"
I80 = DATA / "ngsim_i80" / "i80_dev_road_frame.csv.gz"
I80_LANES = DATA / "ngsim_i80" / "i80_dev_lanes.csv"
US101 = DATA / "commonroad" / "USA_US101-26_1_T-1.xml"
HIGHD = DATA / "highd" / "01_tracks.csv"


def behavior_id(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "behavior_id.cli", *map(str, args)],
                          capture_output=True, text=True, check=False)


def test_replay_of_the_commonroad_sample_scores_its_lane_changes(tmp_path):
    done = behavior_id("replay", US101, "--noise", "0.05", "--out", tmp_path / "cr",
                       "--no-progress")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "cr"
    tracks = pd.read_csv(out / "tracks.csv")
    assert list(tracks.columns) == ["road", "track_id", "t", "x", "vx", "y", "vy", "p_straight",
                                    "p_left", "p_right", "variant"]
    np.testing.assert_allclose(tracks[["p_straight", "p_left", "p_right"]].sum(axis=1), 1.0,
                               atol=1e-9)
    events = pd.read_csv(out / "events.csv")
    changes = events[events["label"] == "lane_change"]
    assert len(changes) >= 3 and {"left", "right"} >= set(changes["direction"])
    assert (changes["onset_s"] <= changes["crossing_s"]).all()
    assert (changes["crossing_s"] <= changes["end_s"]).all()
    # the source's own ids: CommonRoad obstacle ids, which are the NGSIM vehicle ids
    assert set(changes["track_id"]) <= set(tracks["track_id"])
    summary = pd.read_csv(out / "summary.csv")
    every = summary[summary["maneuver"] == "all"].iloc[0]
    assert every["events"] == len(changes) and every["variant"] == "lane_target"
    assert every["identified_pct"] >= 0 and every["straight_vehicle_min"] > 0
    assert "lane_target_identified_s" in events.columns
    assert (out / "lane_change_weights.png").read_bytes()[:4] == b"\x89PNG"
    assert "| USA_US101-26_1_T-1.xml | white_5cm | lane_target |" in done.stdout


def test_replay_is_deterministic_for_a_seed_and_the_noise_moves_it(tmp_path):
    runs = {}
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        done = behavior_id("replay", HIGHD, "--noise", "0.05", "--seed", seed, "--out",
                           tmp_path / name, "--no-progress")
        assert done.returncode == 0, done.stderr
        runs[name] = (tmp_path / name / "tracks.csv").read_bytes()
    assert runs["a"] == runs["b"] and runs["a"] != runs["c"]
    roads = set(pd.read_csv(tmp_path / "a" / "tracks.csv")["road"])
    assert len(roads) == 2  # highD's two driving directions
    # --no-tracks leaves out only tracks.csv: the rest is the same bytes
    done = behavior_id("replay", HIGHD, "--noise", "0.05", "--seed", "3", "--no-tracks",
                       "--out", tmp_path / "d", "--no-progress")
    assert done.returncode == 0, done.stderr
    assert not (tmp_path / "d" / "tracks.csv").exists()
    for name in ("events.csv", "summary.csv"):
        assert (tmp_path / "d" / name).read_bytes() == (tmp_path / "a" / name).read_bytes()


def test_replay_of_real_lane_keeping_counts_false_alarms_over_its_straight_minutes(tmp_path):
    done = behavior_id("replay", I80, "--lanes", I80_LANES, "--out", tmp_path / "i80",
                       "--no-progress")
    assert done.returncode == 0, done.stderr
    summary = pd.read_csv(tmp_path / "i80" / "summary.csv")
    every = summary[summary["maneuver"] == "all"].iloc[0]
    assert every["noise"] == "none"
    # 58 vehicle-minutes of lane keeping; what counts as straight after warm-ups and events
    assert 40 < every["straight_vehicle_min"] < 58
    assert np.isfinite(every["false_alarms_per_vehicle_min"])


def test_stepping_tracks_by_age_equals_stepping_them_in_recorded_time(tmp_path):
    """Two tracks recorded at different times: by age, side by side, each gets exactly the
    weights it gets alone, because no filter sees another's."""
    rng = np.random.default_rng(0)
    lanes = LaneMap.straight([0.0, 3.5], 3.5)
    n = 120
    t = np.concatenate([np.arange(n) * 0.1, 5.0 + np.arange(n) * 0.1])
    x = np.concatenate([20.0 * np.arange(n) * 0.1, 30.0 + 20.0 * np.arange(n) * 0.1])
    y = np.concatenate([np.clip((np.arange(n) - 40) / 40, 0, 1) * 3.5, np.zeros(n)])
    y += rng.normal(0, 0.02, 2 * n)
    both = Recording("two", np.repeat([0, 1], n), np.array([7, 9]), t,
                     np.column_stack([x, y]), lanes, 0.1)
    one = Recording("one", np.zeros(n, np.int64), np.array([7]), t[:n],
                    np.column_stack([x, y])[:n], lanes, 0.1)
    calibration = Calibration()
    a, b = tmp_path / "both", tmp_path / "one"
    summary_both = replay([both], calibration, a, progress=False)
    replay([one], calibration, b, progress=False)
    tracks_both = pd.read_csv(a / "tracks.csv")
    tracks_one = pd.read_csv(b / "tracks.csv")
    mine = tracks_both[tracks_both["track_id"] == 7].reset_index(drop=True)
    pd.testing.assert_frame_equal(mine.drop(columns="road"),
                                  tracks_one.drop(columns="road"))
    assert summary_both["events"].max() >= 1
    assert len(full_grid(both)[0]) == 2 * n


@pytest.mark.parametrize(("text", "problem"), [
    ("track_id,t,x\n1,0.0,1.0\n", "missing"),
    ("track_id,t,x,y\n1,0.0,1.0,0.0\n1,0.1,nan,0.0\n1,0.2,3.0,0.0\n", "not finite"),
    ("track_id,t,x,y\n1,0.0,1.0,0.0\n1,0.1,2.0,0.0\n1,0.1,3.0,0.0\n", "repeats time"),
    ("track_id,t,x,y\n1,0.0,1.0,0.0\n1,0.2,2.0,0.0\n1,0.1,3.0,0.0\n", "time order"),
    ("track_id,t,x,y\n1,0.0,1.0,0.0\n1,0.1,2.0,30.0\n1,0.2,3.0,0.0\n", "does not cover"),
    ("track_id,t,x,y\n1,0.0,1.0\n\x00\x01\n", ""),
])
def test_a_bad_recording_is_one_line_exit_2_and_nothing_written(tmp_path, text, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    lanes = tmp_path / "lanes.csv"
    lanes.write_text("lane,centre,width\n0,0.0,3.5\n1,3.5,3.5\n")
    done = behavior_id("replay", path, "--lanes", lanes, "--out", tmp_path / "out",
                       "--no-progress")
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "bad.csv" in done.stderr and problem in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("args", "problem"), [
    (["--format", "fits"], "fits"),
    (["--noise", "-1"], "expected a finite number >= 0"),
    (["--calibration", "nowhere.toml"], "nowhere.toml: no such file"),
    (["--out", "README.md"], "is a file, not a folder"),
])
def test_bad_options_are_one_line_exit_2_before_any_work(tmp_path, args, problem):
    done = behavior_id("replay", HIGHD, *args, "--no-progress")
    assert done.returncode == 2
    # argparse shows the usage above its one-line error
    assert problem in done.stderr.splitlines()[-1]


def test_calibrate_on_recordings_writes_a_calibration_that_replay_reads(tmp_path):
    path = tmp_path / "i80.toml"
    done = behavior_id("calibrate", DATA / "ngsim_i80" / "i80_dev_A.csv.gz", "--lanes",
                       I80_LANES, "--out", path)
    assert done.returncode == 0, done.stderr
    from behavior_id.config import calibration_file

    calibration = calibration_file.load(path)
    # real lane keeping: a wander of a few tenths of a metre, a loose lane-keeping model
    assert 0.2 < calibration.fitted["keep_offset_std_m"] < 0.6
    assert calibration.bank.keep_noise > 0.05 and calibration.bank.keep_stiffness > 0
    assert calibration.fitted["lane_changes"] < 10  # too few: the lane changes stay default
    assert calibration.bank.change_noise is None
    done = behavior_id("replay", DATA / "ngsim_i80" / "i80_dev_B.csv.gz", "--lanes", I80_LANES,
                       "--calibration", path, "--noise", "0.05", "--out", tmp_path / "b",
                       "--no-progress")
    assert done.returncode == 0, done.stderr


def test_the_built_in_lateral_models_are_the_shipped_ngsim_calibration():
    from behavior_id.config import calibration_file
    from behavior_id.core.tracking.maneuver_bank import SHAPE_FIELDS

    shipped = calibration_file.load(Path(__file__).resolve().parents[1] / "results"
                                    / "calibration" / "ngsim_dev_A.toml")
    for name in SHAPE_FIELDS[1:7]:
        assert getattr(calibration_file.DEFAULT_SHAPE, name) == pytest.approx(
            getattr(shipped.bank, name), rel=5e-3), name
