"""Scoring one bank variant on one episode, and the summary over episodes.

Detection (:mod:`behavior_id.core.scoring.traffic_metrics`): a lane change is identified at its
lasting detection (:mod:`behavior_id.core.scoring.detection`), before the crossing or not; a false
alarm is a rising edge of a lane-change weight above the threshold during straight driving.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from behavior_id.config.scenario import Scenario
from behavior_id.core.scoring.traffic_metrics import (
    LABELS,
    confusion,
    event_detections,
    false_alarms,
    model_of_direction,
)
from behavior_id.core.truth.position_truth import PositionTruth

#: Columns of a lane-change event's detection row (before the run's tags).
DETECTION_COLUMNS = ["vehicle_id", "maneuver", "onset_s", "crossing_s", "end_s", "tracked_s",
                     "detected_s", "latency_s", "before_crossing", "lead_s", "predicted"]


def evaluate(scenario: Scenario, events: pd.DataFrame, estimates: pd.DataFrame,
             truth: pd.DataFrame, lane_width: float
             ) -> tuple[pd.DataFrame, dict[str, float], np.ndarray, pd.Series]:
    """Score one variant on one simulated episode, with the simulator's intent truth.

    Straight driving, where false alarms are counted, is every estimate row whose vehicle
    targets no other lane and is within 0.1 lane widths of its lane's centre (from the
    simulator), has not crashed and is not backing up, outside any lane-change event and its
    grace period, after the track's warm-up. Aborted events are not scored, but their windows
    are not straight driving either.

    Returns:
        As :func:`score`.
    """
    at = truth.set_index(["vehicle", "step"]).reindex(
        pd.MultiIndex.from_arrays([estimates["vehicle"].to_numpy(),
                                   estimates["step"].to_numpy()]))
    straight = ((at["side"].to_numpy() == 0)
                & (np.abs(at["target_offset"].to_numpy()) <= 0.1 * lane_width)
                & ~_crashed(at))
    return score(estimates, at[["x", "y"]].to_numpy(), events.assign(scored=~events["aborted"]),
                 straight, scenario.dt, round(scenario.warmup * scenario.frequency),
                 round(scenario.grace * scenario.frequency), scenario.threshold)


def evaluate_positions(scenario: Scenario, truth: PositionTruth, estimates: pd.DataFrame,
                       rows: pd.DataFrame
                       ) -> tuple[pd.DataFrame, dict[str, float], np.ndarray, pd.Series]:
    """Score one variant on one simulated episode, with the truth read from positions.

    The same truth as for recordings (:mod:`behavior_id.core.truth.position_truth`), so that every
    source is scored the same way; a vehicle that has crashed or backs up (the simulator says
    so) does not drive straight.

    Args:
        scenario: The scenario (its sampling time, warm-up, grace and threshold).
        truth: The episode's truth from positions, over its rows (``vehicle`` as track).
        estimates: The variant's estimate table.
        rows: The episode's rows (sorted by vehicle and step, as ``truth``).

    Returns:
        As :func:`score`.
    """
    index = pd.MultiIndex.from_arrays([rows["vehicle"].to_numpy(), rows["step"].to_numpy()])
    at = pd.MultiIndex.from_arrays([estimates["vehicle"].to_numpy(),
                                    estimates["step"].to_numpy()])
    straight = pd.Series(truth.straight & ~_crashed(rows), index=index).reindex(
        at, fill_value=False).to_numpy()
    true_xy = rows.set_index(["vehicle", "step"])[["x", "y"]].reindex(at).to_numpy()
    events = pd.DataFrame({"vehicle": truth.events["track"].astype(np.int64),
                           "onset": truth.events["onset"], "crossing": truth.events["crossing"],
                           "end": truth.events["end"], "direction": truth.events["direction"],
                           "scored": truth.events["label"] == "lane_change"})
    return score(estimates, true_xy, events, straight, scenario.dt,
                 round(scenario.warmup * scenario.frequency),
                 round(scenario.grace * scenario.frequency), scenario.threshold)


def _crashed(rows: pd.DataFrame) -> np.ndarray:
    """Rows of a vehicle not driving in its lane, so not driving straight.

    It has crashed (the simulator says so), or backs up (its speed below zero: highway-env's
    IDM lets a vehicle stopped at the end of an on-ramp roll back).
    """
    out = np.zeros(len(rows), dtype=bool)
    if "crashed" in rows.columns:
        out |= rows["crashed"].fillna(False).to_numpy(dtype=bool)
    if "speed" in rows.columns:
        out |= rows["speed"].to_numpy(dtype=np.float64) < 0
    return out


def score(estimates: pd.DataFrame, true_xy: np.ndarray, events: pd.DataFrame,
          straight: np.ndarray, dt: float, warmup: int, grace: int, threshold: float
          ) -> tuple[pd.DataFrame, dict[str, float], np.ndarray, pd.Series]:
    """Score one variant's estimates against truth events.

    Args:
        estimates: The variant's table (``step``, ``vehicle``, the weights and ``x_est``,
            ``y_est``), sorted by vehicle and step.
        true_xy: True road-frame positions ``(n, 2)`` of the estimate rows.
        events: Truth events: ``vehicle``, ``onset``, ``crossing`` (-1: none), ``end`` (steps),
            ``direction`` (+1 left, -1 right) and ``scored`` (lane changes to detect; the
            others only leave straight driving).
        straight: Mask ``(n,)`` of the estimate rows that may count as straight driving;
            every event's window from its onset to ``grace`` steps after its end, and each
            track's first ``warmup`` steps, are taken out of it here.
        dt: Sampling time [s].
        warmup, grace: In steps.
        threshold: Detection threshold.

    Returns:
        Per-event detections (:data:`DETECTION_COLUMNS`), false-alarm and error counts
        ``{"alarms", "straight_min", "position_sq_err", "position_n"}`` (the squared
        position error [m^2] summed over the estimate rows after each track's warm-up, and
        their number), the step-level confusion counts, and the true model index per
        estimate row.
    """
    weights_all = estimates[["p_straight", "p_left", "p_right"]].to_numpy()
    vehicles = estimates["vehicle"].to_numpy()
    steps = estimates["step"].to_numpy()
    true_model = np.zeros(len(estimates), dtype=np.int64)
    straight = np.array(straight, dtype=bool)
    rows = []
    starts = {v: i for i, v in reversed(list(enumerate(vehicles.tolist())))}
    ends = {v: i + 1 for i, v in enumerate(vehicles.tolist())}
    for event in events.itertuples():
        if event.vehicle not in starts:
            continue
        lo, hi = starts[event.vehicle], ends[event.vehicle]
        first = steps[lo]
        in_window = (steps[lo:hi] >= event.onset) & (steps[lo:hi] <= event.end + grace)
        straight[lo:hi] &= ~in_window
        if not event.scored:
            continue
        true_model[lo:hi][(steps[lo:hi] >= event.onset) & (steps[lo:hi] <= event.end)] = \
            model_of_direction(event.direction)
        tracked_for = event.onset - first
        latency, predicted = event_detections(weights_all[lo:hi], event.onset, event.end,
                                              first, dt, threshold)
        truth = int(model_of_direction(event.direction))
        detected = latency[truth]
        crossing = event.crossing * dt if event.crossing >= 0 else np.nan
        rows.append({
            "vehicle_id": event.vehicle, "maneuver": LABELS[truth],
            "onset_s": event.onset * dt, "crossing_s": crossing, "end_s": event.end * dt,
            "tracked_s": tracked_for * dt, "detected_s": event.onset * dt + detected,
            "latency_s": detected,
            "before_crossing": bool(np.isfinite(detected) and event.onset * dt + detected
                                    <= crossing + 1e-9),
            "lead_s": crossing - (event.onset * dt + detected),
            "predicted": LABELS[predicted] if predicted >= 0 else "none",
        })
    # alarms count after each track's warm-up
    age = steps - steps[[starts[v] for v in vehicles.tolist()]]
    straight &= age >= warmup
    alarms = 0
    for v in starts:
        lo, hi = starts[v], ends[v]
        alarms += false_alarms(weights_all[lo:hi], straight[lo:hi], threshold)
    counts = confusion(true_model[age >= warmup], weights_all[age >= warmup])
    # |p_est - p|^2 = (x_est - x)^2 + (y_est - y)^2 over the rows after the warm-up
    error = (estimates[["x_est", "y_est"]].to_numpy() - true_xy)[age >= warmup]
    return (pd.DataFrame(rows, columns=DETECTION_COLUMNS),
            {"alarms": alarms, "straight_min": straight.sum() * dt / 60,
             "position_sq_err": float(np.nansum(error ** 2)),
             "position_n": int(np.isfinite(error).all(axis=1).sum())}, counts,
            pd.Series(true_model, index=estimates.index))


def _quantile(values: pd.Series, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else np.nan


def summarize(events: pd.DataFrame, alarms: pd.DataFrame,
              keys: tuple[str, ...] = ("setting", "noise", "variant")) -> pd.DataFrame:
    """One row per cell of ``keys`` (lane-change setting, noise level, variant) and maneuver.

    Args:
        events: Detection rows (:data:`DETECTION_COLUMNS`) tagged with ``keys``.
        alarms: One row per scored episode and variant, tagged with ``keys``: ``alarms``,
            ``straight_min``, ``position_sq_err``, ``position_n`` (:func:`score`).
        keys: The columns that make a cell.

    Returns:
        Per cell and maneuver (``left``, ``right`` and ``all``): events, identified %, before
        the crossing %, latency median with p10 and p90, within 0.5 s and 1 s %, misclassified
        %, median lead before the crossing, false alarms per vehicle-minute of straight
        driving, straight vehicle-minutes and the position RMSE.
    """
    keys = list(keys)
    table = []
    for key, group in alarms.groupby(keys, sort=False):
        ev = events.merge(pd.DataFrame([dict(zip(keys, key, strict=True))]), on=keys)
        fa_rate = group["alarms"].sum() / max(group["straight_min"].sum(), 1e-12)
        for maneuver in ("left", "right", "all"):
            sel = ev if maneuver == "all" else ev[ev["maneuver"] == maneuver]
            lat = sel["latency_s"].dropna()
            table.append({
                **dict(zip(keys, key, strict=True)), "maneuver": maneuver, "events": len(sel),
                "identified_pct": 100 * sel["latency_s"].notna().mean() if len(sel) else np.nan,
                "before_crossing_pct": 100 * sel["before_crossing"].mean() if len(sel)
                else np.nan,
                "median_latency_s": _quantile(lat, 50), "p10_latency_s": _quantile(lat, 10),
                "p90_latency_s": _quantile(lat, 90),
                "within_0.5s_pct": 100 * (sel["latency_s"] <= 0.5).mean() if len(sel)
                else np.nan,
                "within_1s_pct": 100 * (sel["latency_s"] <= 1.0).mean() if len(sel) else np.nan,
                "misclassified_pct": 100 * ((sel["predicted"] != sel["maneuver"])
                                            & (sel["predicted"] != "none")).mean()
                if len(sel) else np.nan,
                "median_lead_s": _quantile(sel["lead_s"].dropna(), 50),
                "false_alarms_per_vehicle_min": fa_rate,
                "straight_vehicle_min": group["straight_min"].sum(),
                "position_rmse_m": float(np.sqrt(group["position_sq_err"].sum()
                                                 / max(group["position_n"].sum(), 1))),
            })
    return pd.DataFrame(table)


