"""The first-stage study: its tables, its determinism, and the behaviour the paper reports."""

from pathlib import Path

import pandas as pd
import pytest

from behavior_id.cli import main
from behavior_id.studies.synthetic.study_loop import SUMMARY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
STAGE1 = ROOT / "experiments" / "paper_stage1.toml"


@pytest.fixture(scope="module")
def stage1(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stage1")
    assert main(["run", str(STAGE1), "--out", str(out), "--seeds", "12", "--no-progress"]) == 0
    return out


def test_outputs_and_columns(stage1):
    summary = pd.read_csv(stage1 / "summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS
    runs = pd.read_csv(stage1 / "detection_times.csv")
    assert len(runs) == 12 * len(summary)
    assert (summary["runs"] == 12).all()
    for maneuver in ("straight", "left", "right"):
        png = stage1 / f"weights_baseline_{maneuver}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(stage1.glob("*.tmp")) and not list(stage1.glob(".*.tmp"))


def test_same_seed_gives_byte_identical_csv(stage1, tmp_path):
    assert main(["run", str(STAGE1), "--out", str(tmp_path), "--seeds", "12",
                 "--no-progress"]) == 0
    for name in ("summary.csv", "detection_times.csv"):
        assert (tmp_path / name).read_bytes() == (stage1 / name).read_bytes()


def test_baseline_identifies_every_maneuver(stage1):
    summary = pd.read_csv(stage1 / "summary.csv").set_index(["case", "maneuver"])
    for maneuver in ("straight", "left", "right"):
        row = summary.loc[("baseline", maneuver)]
        assert row["identified_pct"] == 100.0
        assert 0.0 < row["median_s"] < 15.0
        assert row["p10_s"] <= row["median_s"] <= row["p90_s"]


def test_raising_q_stops_lane_changes_being_identified(stage1):
    """The paper: past some Q the bank no longer settles (it says straight; see README)."""
    summary = pd.read_csv(stage1 / "summary.csv").set_index(["case", "maneuver"])
    low = summary.loc[("q0.001_r0.0025", "left"), "identified_pct"]
    high = summary.loc[("q1_r0.0025", "left"), "identified_pct"]
    assert low > 80.0
    assert high < low


def test_detection_rows_are_consistent(stage1):
    runs = pd.read_csv(stage1 / "detection_times.csv")
    detected = runs[runs["detected"]]
    assert (detected["detection_s"] >= 0).all()
    # a lasting detection at 0.9 cannot come before the lasting majority (threshold 0.5)
    assert (detected["majority_s"] <= detected["detection_s"] + 1e-9).all()
    assert runs.loc[~runs["detected"], "detection_s"].isna().all()
