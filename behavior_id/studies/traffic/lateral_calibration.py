"""Calibration of the lane-target models from trajectories, by maximum likelihood.

Any source (a recording, or a simulator's episodes) is read the same way: its truth from
positions (:mod:`behavior_id.core.truth.position_truth`) cuts its tracks into lane-keeping and
lane-change stretches (:mod:`behavior_id.core.calibration.lateral_segments`), and
:func:`~behavior_id.core.calibration.lateral_fit.fit_lateral` fits the lateral model to each kind:

* lane keeping: the straight model's ``keep_stiffness``, ``keep_damping`` and
  ``keep_noise``, and where the lanes bend enough, the ``curve_gain``;
* lane changes (at least :data:`MIN_LANE_CHANGES` of them): the lane-change models'
  ``stiffness``, ``damping`` and ``change_noise``.

The fit is made on the positions as recorded (the sensor's noise enters the bank as ``R``),
and the physical reading of each fit is reported beside it: the lateral wander's spread [m]
and speed [m/s], the lateral velocity's time constant [s].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from behavior_id.config.calibration_file import Calibration
from behavior_id.core.calibration.lateral_fit import fit_lateral
from behavior_id.core.calibration.lateral_segments import LateralSegments, lateral_segments
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.recording import Recording
from behavior_id.core.truth.position_truth import PositionTruthRule, position_truth

#: Fewer lane changes than this leave the lane-change models uncalibrated (a lane-keeping
#: recording's few drifts over a line are no sample of lane changes).
MIN_LANE_CHANGES = 10
#: Less lane keeping than this [samples] leaves the lane-keeping model uncalibrated.
MIN_KEEPING_SAMPLES = 200
#: The smallest process noise a calibration gives a model [m^2/s^3]: a simulator's
#: deterministic controller fits to none, which would leave the filter no room at all.
NOISE_FLOOR = 1e-6
#: Bounds of the lane-change fit. A lane change is a steer of a few seconds, so its natural
#: period stays under 30 s (``k_y >= (2 pi / 30 s)^2``) and its lateral speed decays within
#: 10 s (``k_v >= 0.1 /s``). Without them a simulator's ramp-shaped lane change (SUMO's
#: LC2013: constant lateral speed, no pull to the centre) fits to ``k_y`` near 1e-3, a model
#: that never turns towards the new lane and so identifies almost nothing before the crossing.
CHANGE_BOUNDS = {"stiffness": ((2 * np.pi / 30.0) ** 2, 1e3), "damping": (0.1, 1e3)}


def within_change_bounds(stiffness: float, damping: float) -> bool:
    """Whether a lane-change fit lies inside :data:`CHANGE_BOUNDS`.

    The fit is made free first and refitted in the bounds only when it leaves them: a box
    changes L-BFGS-B's path, so even a fit well inside it would move in its fourth digit, and
    every calibration made before the bounds would no longer reproduce.
    """
    return (CHANGE_BOUNDS["stiffness"][0] <= stiffness <= CHANGE_BOUNDS["stiffness"][1]
            and CHANGE_BOUNDS["damping"][0] <= damping <= CHANGE_BOUNDS["damping"][1])


def segments_of(track: np.ndarray, step: np.ndarray, s: np.ndarray, d: np.ndarray,
                lanes: LaneMap, dt: float, rule: PositionTruthRule) -> LateralSegments:
    """The lane-keeping and lane-change stretches of one road's tracks (grid rows)."""
    truth = position_truth(track, step, s, d, lanes, dt, rule)
    return lateral_segments(track, step, s, d, lanes, truth.straight, truth.events, dt)


def recording_segments(recording: Recording, rule: PositionTruthRule) -> LateralSegments:
    """The stretches of a recording, on its whole sample grid."""
    from behavior_id.studies.traffic.replay import full_grid

    track, step, source, _ = full_grid(recording)
    road = np.full((len(track), 2), np.nan)
    road[source >= 0] = recording.lanes.to_road(recording.xy)[source[source >= 0]]
    return segments_of(track, step, road[:, 0], road[:, 1], recording.lanes, recording.dt, rule)


def fit_segments(parts: Sequence[LateralSegments], dt: float
                 ) -> tuple[dict[str, float], dict[str, float]]:
    """Fit the lane-keeping and lane-change models to pooled stretches.

    Returns:
        The bank values (keys of
        :class:`~behavior_id.core.tracking.maneuver_bank.ManeuverBankConfig`) and the physical
        reading of the fits (numbers, for the calibration's ``fitted``).
    """
    keeping = [k for p in parts for k in p.keeping]
    changing = [c for p in parts for c in p.changing]
    values: dict[str, float] = {}
    reading: dict[str, float] = {"lane_changes": float(len(changing)),
                                 "keeping_samples": float(sum(np.isfinite(k).sum()
                                                              for k in keeping))}
    if reading["keeping_samples"] >= MIN_KEEPING_SAMPLES:
        keep = fit_lateral(keeping, dt, inputs=[u for p in parts for u in p.keeping_input])
        values.update(keep_stiffness=keep.stiffness, keep_damping=keep.damping,
                      keep_noise=max(keep.q, NOISE_FLOOR))
        if keep.curve_gain != 1.0:  # fitted: the lanes bend
            values["curve_gain"] = keep.curve_gain
        reading.update(keep_offset_std_m=keep.offset_std, keep_speed_std_mps=keep.speed_std,
                       keep_time_constant_s=keep.time_constant,
                       keep_measurement_std_m=float(np.sqrt(keep.r)))
    if len(changing) >= MIN_LANE_CHANGES:
        change = fit_lateral(changing, dt)
        if not within_change_bounds(change.stiffness, change.damping):
            change = fit_lateral(changing, dt, bounds=CHANGE_BOUNDS)
        values.update(stiffness=change.stiffness, damping=change.damping,
                      change_noise=max(change.q, NOISE_FLOOR))
        reading.update(change_time_constant_s=change.time_constant,
                       change_period_s=change.period,
                       change_duration_s=float(np.median([len(c) for c in changing]) * dt))
    return values, reading


def calibrate_recordings(recordings: Sequence[Recording], rule: PositionTruthRule
                         ) -> tuple[dict[str, float], dict[str, float]]:
    """Bank values and their reading from recordings (all at one sampling time).

    Raises:
        ValueError: If the recordings' sampling times differ.
    """
    dts = {round(r.dt, 9) for r in recordings}
    if len(dts) != 1:
        raise ValueError(f"recordings of one calibration must share a sampling time; got "
                         f"{sorted(dts)} s")
    return fit_segments([recording_segments(r, rule) for r in recordings], recordings[0].dt)


def calibration_of(recordings: Sequence[Recording], source: str,
                   base: Calibration | None = None) -> Calibration:
    """A calibration file's contents for recordings: the fitted bank values on ``base``'s.

    The values not fitted (the lane changes' without enough of them) stay ``base``'s; the
    reading goes to ``fitted``.
    """
    base = base or Calibration()
    values, reading = calibrate_recordings(recordings, base.truth)
    return dataclasses.replace(base, source=source,
                               bank=dataclasses.replace(base.bank, **values),
                               fitted={**reading, "sampling_time_s": recordings[0].dt})
