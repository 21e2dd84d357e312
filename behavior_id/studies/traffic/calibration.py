"""Calibration of the lane-change shape of a scenario's traffic, and its cache.

``behavior-id calibrate FILE`` writes ``results/<scenario>/calibration.csv``; ``behavior-id
run`` reads it (and makes it first when it is missing or stale).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.config.loading import ConfigError
from behavior_id.config.scenario import Scenario
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape
from behavior_id.runtime.atomic_io import write_csv
from behavior_id.studies.traffic.simulation import CALIBRATION_SEED0, events_of, record

#: The calibrated columns of ``calibration.csv``, in the order of :class:`LaneChangeShape`.
CALIBRATED = ("length_m", "stiffness_per_s2", "damping_per_s", "keep_stiffness_per_s2",
              "keep_damping_per_s", "keep_noise_m2ps3", "change_noise_m2ps3", "curve_gain")
#: What each fitted bank value is called in ``calibration.csv``.
COLUMN_OF = {"stiffness": "stiffness_per_s2", "damping": "damping_per_s",
             "keep_stiffness": "keep_stiffness_per_s2", "keep_damping": "keep_damping_per_s",
             "keep_noise": "keep_noise_m2ps3", "change_noise": "change_noise_m2ps3",
             "curve_gain": "curve_gain"}


def calibrate(scenario: Scenario, progress: bool = True) -> pd.DataFrame:
    """Measure every setting's traffic: its lane changes' length, and the lateral models.

    ``calibration_seeds`` episodes are simulated per setting. Their completed (not aborted)
    lane changes, by the simulator's intent, are measured from onset to end: the median
    longitudinal distance is the sinusoidal banks' L. The lane-target models' gains and noises
    come from a maximum-likelihood fit (:mod:`behavior_id.studies.traffic.lateral_calibration`) of
    the lane-keeping and lane-change stretches that the positions show, as for any recording.

    Raises:
        ConfigError: If a setting's episodes hold too few lane changes to fit.
    """
    from behavior_id.studies.traffic.lateral_calibration import (
        MIN_LANE_CHANGES,
        fit_segments,
        segments_of,
    )

    seeds = [CALIBRATION_SEED0 + i for i in range(scenario.calibration_seeds)]
    table = []
    for setting in scenario.lane_change:
        lengths, durations, speeds, parts = [], [], [], []
        for episode in record(scenario, setting, seeds, progress):
            rows = episode.rows
            events = events_of(rows, episode.lanes.typical_width,
                               round(scenario.warmup * scenario.frequency))
            events = events[~events["aborted"] & (events["crossing"] >= 0)]
            by_key = rows.set_index(["vehicle", "step"])
            for event in events.itertuples():
                x0 = by_key.loc[(event.vehicle, event.onset), "x"]
                x1 = by_key.loc[(event.vehicle, event.end), "x"]
                lengths.append(x1 - x0)
                durations.append((event.end - event.onset) * scenario.dt)
                speeds.append(by_key.loc[(event.vehicle, event.onset), "speed"])
            parts.append(segments_of(rows["vehicle"].to_numpy(), rows["step"].to_numpy(),
                                     rows["x"].to_numpy(), rows["y"].to_numpy(), episode.lanes,
                                     scenario.dt, scenario.position_rule))
        values, reading = fit_segments(parts, scenario.dt)
        if not lengths or "stiffness" not in values or "keep_stiffness" not in values:
            raise ConfigError(f"scenario {scenario.scenario!r}, lane_change {setting.name!r}: "
                              f"too few lane changes (under {MIN_LANE_CHANGES}) or too little "
                              "lane keeping to calibrate on")
        values.setdefault("curve_gain", 1.0)  # straight lanes: the models follow them exactly
        table.append({"setting": setting.name, "events": len(lengths),
                      "length_m": float(np.median(lengths)),
                      "duration_s": float(np.median(durations)),
                      "speed_mps": float(np.median(speeds)),
                      **{COLUMN_OF[key]: value for key, value in values.items()},
                      **{key: value for key, value in reading.items()}})
    return pd.DataFrame(table)


def calibration_path(out_dir: Path) -> Path:
    """Where the calibration table of a scenario lives."""
    return out_dir / "calibration.csv"



def shapes(scenario: Scenario, out_dir: Path, progress: bool) -> dict[str, LaneChangeShape]:
    """Lane-change shape per setting.

    From the calibration table (made if missing or stale), with the scenario's own bank values
    where set.
    """
    bank = scenario.bank
    if None not in (bank.length, bank.stiffness, bank.damping):
        return {s.name: bank.shape(LaneChangeShape()) for s in scenario.lane_change}
    path = calibration_path(out_dir)
    table = pd.read_csv(path) if path.is_file() else None
    if (table is None or set(table["setting"]) != {s.name for s in scenario.lane_change}
            or not set(CALIBRATED) <= set(table.columns)):
        write_csv(calibrate(scenario, progress), path)
        table = pd.read_csv(path)  # the written (rounded) values, as every later run reads them
    return {row.setting: bank.shape(LaneChangeShape(*(float(getattr(row, c))
                                                      for c in CALIBRATED)))
            for row in table.itertuples()}


