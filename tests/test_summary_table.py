"""The Markdown summary table."""

import numpy as np
import pandas as pd

from behavior_id.reporting.summary_table import markdown, risk_markdown


def test_rows_numbers_and_missing_values():
    row = {"setting": "realistic", "noise": "white_5cm", "variant": "lane_target", "events": 87,
           "identified_pct": 98.85, "before_crossing_pct": 97.7, "median_latency_s": 0.5,
           "p10_latency_s": 0.25, "p90_latency_s": np.nan, "within_0.5s_pct": 60.0,
           "within_1s_pct": 80.44, "misclassified_pct": 0.0,
           "false_alarms_per_vehicle_min": 0.0412, "position_rmse_m": 0.09126}
    frame = pd.DataFrame([row | {"maneuver": "all"}, row | {"maneuver": "left"}])
    lines = markdown(frame).splitlines()
    assert len(lines) == 3
    assert lines[2] == ("| realistic | white_5cm | lane_target | 87 | 99 | 98 | "
                        "0.5 [0.25, \u2013] | 60 | 80 | 0 | 0.04 | 0.091 |")
    assert len(markdown(frame, "left").splitlines()) == 3


def test_risk_table_rows():
    frame = pd.DataFrame([{"setting": "fast", "noise": "white_5cm", "horizon": "near_term",
                           "expectation": "expected", "at_fault": "other",
                           "avoidability": "avoidable", "events": 3, "collisions": 1},
                          {"setting": "fast", "noise": "white_5cm", "horizon": "long_horizon",
                           "expectation": "expected", "at_fault": "ego",
                           "avoidability": np.nan, "events": 2, "collisions": 0}])
    lines = risk_markdown(frame).splitlines()
    assert lines[2] == "| fast | white_5cm | near_term | expected | other | avoidable | 3 | 1 |"
    assert lines[3] == "| fast | white_5cm | long_horizon | expected | ego |  | 2 | 0 |"
