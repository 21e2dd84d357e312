"""Every bank variant on one recorded episode at one noise level.

The episode's rows go through
:class:`~behavior_id.core.tracking.traffic_identifier.TrafficIdentifier` one sample time after
another, exactly as the online observer's do: each noise level draws its measurements from
``numpy.random.default_rng([seed, noise index])``, so the traffic is the same at every noise level
and every variant sees the same measurements.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.tracking.tracked_bank import TrackedBank
from behavior_id.core.tracking.traffic_identifier import TrafficIdentifier

#: Columns of a variant's estimate table.
ESTIMATE_COLUMNS = ["step", "vehicle", "p_straight", "p_left", "p_right", "x_est", "vx_est",
                    "y_est", "vy_est"]


def identify(bank: ManeuverBankConfig, rows: pd.DataFrame, lanes: LaneMap, dt: float,
             noise: NoiseModel, rng: np.random.Generator, shape: LaneChangeShape,
             observer: Callable[[int, TrackedBank], None] | None = None
             ) -> dict[str, pd.DataFrame]:
    """Run every bank variant on one episode at one noise level.

    Args:
        bank: The bank settings (its variants are run).
        rows: The episode: ``step``, ``vehicle``, road-frame ``x``, ``y`` and ``direction``
            per row; a NaN position is a sample at which the vehicle was not measured.
        lanes: The road's lane map.
        dt: Sampling time [s].
        noise: The noise level.
        rng: The noise's generator.
        shape: Calibrated lane-change shape.
        observer: Called as ``observer(step, tracked)`` after every step of the main variant.

    Returns:
        Per variant, a long table of the bank's weights and estimates per step and vehicle
        (:data:`ESTIMATE_COLUMNS`), sorted by vehicle and step.
    """
    identifier = TrafficIdentifier(bank, lanes, dt, shape, MeasurementNoise(noise, rng))
    by_step = rows.sort_values(["step", "vehicle"], kind="stable")
    steps = by_step["step"].to_numpy()
    all_ids, all_xy = by_step["vehicle"].to_numpy(), by_step[["x", "y"]].to_numpy()
    all_direction = by_step["direction"].to_numpy()
    cuts = np.flatnonzero(np.diff(steps)) + 1
    chunks: dict[str, list[np.ndarray]] = {name: [] for name in identifier.banks}
    step = 0

    def collect(name: str, tracked: TrackedBank) -> None:
        if observer is not None and name == identifier.main_variant:
            observer(step, tracked)
        b = tracked.bank
        chunks[name].append(np.column_stack([np.full(b.n_tracks, step), tracked.ids,
                                             b.maneuver_weights, b.x]))

    for part in np.split(np.arange(len(steps)), cuts):
        if not part.size:
            continue
        step = int(steps[part[0]])
        identifier.step(all_ids[part], all_xy[part], all_direction[part], after=collect)
    out = {}
    for name, parts in chunks.items():
        table = np.concatenate(parts) if parts else np.empty((0, len(ESTIMATE_COLUMNS)))
        frame = pd.DataFrame(table, columns=ESTIMATE_COLUMNS)
        frame[["step", "vehicle"]] = frame[["step", "vehicle"]].astype(np.int64)
        out[name] = frame.sort_values(["vehicle", "step"], kind="stable")
    return out
