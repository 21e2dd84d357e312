"""Calibration of the lane-change shape of a scenario's traffic, and its cache.

``behavior-id calibrate FILE`` writes ``results/<scenario>/calibration.csv``; ``behavior-id
run`` reads it (and makes it first when it is missing or stale).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from behavior_id.atomic_io import write_csv
from behavior_id.config_loading import ConfigError
from behavior_id.core.maneuver_bank import LaneChangeShape
from behavior_id.studies.traffic.scenario import Scenario
from behavior_id.studies.traffic.simulation import CALIBRATION_SEED0, events_of, record

#: The calibrated columns of ``calibration.csv``, in the order of :class:`LaneChangeShape`.
CALIBRATED = ("length_m", "stiffness_per_s2", "damping_per_s")


def calibrate(scenario: Scenario, progress: bool = True) -> pd.DataFrame:
    """Measure the lane-change length and duration of every setting at the scenario's speeds.

    Completed (not aborted) lane changes of ``calibration_seeds`` episodes are measured from
    onset to end: the median longitudinal distance is the sinusoidal banks' L, and a least-squares
    fit of the lateral acceleration gives the lane-target banks' gains
    (:func:`~behavior_id.core.lane_target.fit_gains`).
    """
    from behavior_id.core.lane_target import fit_gains

    seeds = [CALIBRATION_SEED0 + i for i in range(scenario.calibration_seeds)]
    table = []
    for setting in scenario.lane_change:
        lengths, durations, speeds, offsets, ys = [], [], [], [], []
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
                span = by_key.loc[event.vehicle].loc[event.onset:event.end]
                offsets.append(span["target_offset"].to_numpy())
                ys.append(span["y"].to_numpy())
        if not lengths:
            raise ConfigError(f"scenario {scenario.scenario!r}, lane_change {setting.name!r}: "
                              "no completed lane change to calibrate on")
        stiffness, damping, residual = fit_gains(offsets, ys, scenario.dt)
        table.append({"setting": setting.name, "events": len(lengths),
                      "length_m": float(np.median(lengths)),
                      "duration_s": float(np.median(durations)),
                      "speed_mps": float(np.median(speeds)),
                      "stiffness_per_s2": stiffness, "damping_per_s": damping,
                      "accel_residual_mps2": residual})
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
    return {row.setting: bank.shape(LaneChangeShape(*(getattr(row, c) for c in CALIBRATED)))
            for row in table.itertuples()}


