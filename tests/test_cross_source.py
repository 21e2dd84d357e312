"""The cross-source table: one row per source, its own calibration and the transfer, from the
summaries of runs; bad files are one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd

SUMMARY = ("scenario,setting,noise,truth,variant,maneuver,events,identified_pct,"
           "before_crossing_pct,median_latency_s,p10_latency_s,p90_latency_s,within_0.5s_pct,"
           "within_1s_pct,misclassified_pct,median_lead_s,false_alarms_per_vehicle_min,"
           "straight_vehicle_min,position_rmse_m\n")


def summary(before: float, fa: float) -> str:
    rows = []
    for truth in ("intent", "positions"):
        for variant in ("paper", "lane_target"):
            for maneuver in ("left", "all"):
                b = before if (variant, maneuver, truth) == ("lane_target", "all", "intent") else 1
                rows.append(f"s,realistic,white_5cm,{truth},{variant},{maneuver},40,99,{b},0.6,"
                            f"0.4,1.8,44,81,1,0.5,{fa},300,0.04\n")
    return SUMMARY + "".join(rows)


STUDY = """study = "cross_source"
[[sources]]
name = "sim"
setting = "realistic"
own = "own.csv"
own_calibration = "its own"
transfer = "transfer.csv"
transfer_calibration = "elsewhere"
evaluated_on = "seeds 0-39"
"""


def cli(*args: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "behavior_id.cli", *map(str, args)],
                          capture_output=True, text=True)


def test_the_table_takes_the_main_variants_row_of_each_summary(tmp_path):
    (tmp_path / "own.csv").write_text(summary(97, 0.02))
    (tmp_path / "transfer.csv").write_text(summary(88, 0.5))
    (tmp_path / "cross.toml").write_text(STUDY)
    done = cli("run", tmp_path / "cross.toml", "--out", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    table = pd.read_csv(tmp_path / "out" / "cross_source.csv")
    assert table.loc[0, "before_crossing_pct"] == 97
    assert table.loc[0, "false_alarms_per_vehicle_min"] == 0.02
    assert table.loc[0, "transfer_before_crossing_pct"] == 88
    assert table.loc[0, "transfer_false_alarms_per_vehicle_min"] == 0.5
    text = (tmp_path / "out" / "cross_source.md").read_text()
    assert "| sim | seeds 0-39 | intent | its own | 40 | 97 | 0.6 [0.4, 1.8] | 44 / 81 |" in text


def test_a_missing_summary_or_an_ambiguous_row_is_one_line_exit_2(tmp_path):
    (tmp_path / "own.csv").write_text(summary(97, 0.02))
    (tmp_path / "cross.toml").write_text(STUDY)
    done = cli("run", tmp_path / "cross.toml", "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "transfer.csv: no such file" in done.stderr and len(done.stderr.splitlines()) == 1
    (tmp_path / "transfer.csv").write_text(summary(88, 0.5))
    (tmp_path / "cross.toml").write_text(STUDY.replace('"realistic"', '"x"'))
    done = cli("run", tmp_path / "cross.toml", "--out", tmp_path / "out")
    assert done.returncode == 2
    assert "0 rows for variant='lane_target'" in done.stderr
    assert not (tmp_path / "out").exists()
