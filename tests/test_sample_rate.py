"""Detection at any sample rate: the same traffic sampled at 10 Hz and at 25 Hz.

The process noise is specified per second (a step of ``dt`` adds ``Q dt``), so one parameter
set serves both rates; the truth is read from the positions at each rate.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from behavior_id.config.calibration_file import Calibration
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording, check
from behavior_id.studies.traffic.replay import replay

WIDTH = 3.6
LANES = LaneMap.straight([0.0, WIDTH, 2 * WIDTH], WIDTH)


def traffic(rate: float, vehicles: int = 60, seconds: float = 40.0) -> Recording:
    """One continuous-time traffic, sampled at ``rate`` [Hz]: smooth wander in the lane and,
    for two vehicles in three, a 4 s lane change (a cosine ramp) at a drawn time."""
    rng = np.random.default_rng(42)  # the same traffic at every rate
    lane = rng.integers(0, 3, vehicles)
    side = np.where(lane == 2, -1, np.where(lane == 0, 1, rng.choice([-1, 1], vehicles)))
    changes = rng.random(vehicles) < 2 / 3
    onset = rng.uniform(8.0, seconds - 10.0, vehicles)
    phase, period = rng.uniform(0, 2 * np.pi, (vehicles, 2)), rng.uniform(4.0, 9.0, (vehicles, 2))
    speed, x0 = rng.uniform(20.0, 30.0, vehicles), rng.uniform(0.0, 500.0, vehicles)
    t = np.arange(0.0, seconds, 1.0 / rate)
    rows = []
    for i in range(vehicles):
        wander = 0.12 * np.sin(2 * np.pi * t / period[i, 0] + phase[i, 0]) \
            + 0.06 * np.sin(2 * np.pi * t / period[i, 1] + phase[i, 1])
        move = np.clip((t - onset[i]) / 4.0, 0.0, 1.0)
        y = WIDTH * lane[i] + wander + (side[i] * WIDTH * (0.5 - 0.5 * np.cos(np.pi * move))
                                        if changes[i] else 0.0)
        rows.append(np.column_stack([np.full(len(t), i), t, x0[i] + speed[i] * t, y]))
    table = np.concatenate(rows)
    return check(Recording(f"{rate:g} Hz", table[:, 0].astype(np.int64), np.arange(vehicles),
                           table[:, 1], table[:, 2:], LANES, 1.0 / rate))


def test_detection_at_10_and_25_hz_agrees(tmp_path):
    summaries = {}
    for rate in (10.0, 25.0):
        summary = replay([traffic(rate)], Calibration(), tmp_path / f"{rate:g}", noise_std=0.05,
                         seed=1, progress=False)
        summaries[rate] = summary[summary["maneuver"] == "all"].iloc[0]
    ten, twenty_five = summaries[10.0], summaries[25.0]
    assert ten["events"] == twenty_five["events"] >= 30  # one truth, read at each rate
    # within 5 points identified before the crossing, 0.3 s of median latency
    assert abs(ten["before_crossing_pct"] - twenty_five["before_crossing_pct"]) <= 5.0
    assert abs(ten["median_latency_s"] - twenty_five["median_latency_s"]) <= 0.3
    assert ten["before_crossing_pct"] >= 90
    events = {rate: pd.read_csv(tmp_path / f"{rate:g}" / "events.csv") for rate in (10.0, 25.0)}
    onsets = np.abs(events[10.0]["onset_s"].to_numpy() - events[25.0]["onset_s"].to_numpy())
    # the truth's onsets agree to a 10 Hz sample, but for the odd one whose run towards the
    # line is cut differently by the coarser samples
    assert np.median(onsets) <= 0.05 and np.mean(onsets <= 0.1) >= 0.9
