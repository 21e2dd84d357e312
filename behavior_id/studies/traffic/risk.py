"""Risk labels in traffic runs: the ego against every tracked vehicle, at every step.

The main bank variant of :func:`behavior_id.studies.traffic.identify` calls a
:class:`RiskRecorder` after each step. It predicts every track over the horizon
(:mod:`behavior_id.core.filters.prediction`), predicts the ego's candidate maneuvers with the same
lane-target models, and assesses each (ego, other) pair (:mod:`behavior_id.core.risk.pair_risk`).
The ego's current maneuver is read from the simulator: ``LANE_LEFT`` or ``LANE_RIGHT`` while
it targets another lane, ``IDLE`` otherwise.

A **risk event** is a contiguous run of steps in which a pair carries a horizon label other
than ``none``. It is ``near_term`` if any of its steps is, ``unexpected`` if any step is, its
fault is the most frequent one, ``inevitable`` if any near-term step is; its outcome is
``collision`` when the true rectangles of the two vehicles overlap during it, or when
highway-env reports both crashed while they are within touching distance (the centre distance
below the rectangle's diagonal: at an angle, axis-aligned rectangles miss some crashes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from behavior_id.core.risk.pair_risk import PairRisk, RiskAssessor, RiskSettings
from behavior_id.core.risk.risk_map import ACTIONS, action_of_side
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape
from behavior_id.core.tracking.tracked_bank import TrackedBank

EVENT_COLUMNS = ["ego_id", "other_id", "start_s", "end_s", "min_ttc_s", "max_p_collision",
                 "min_time_to_react_s", "horizon", "expectation", "at_fault", "avoidability",
                 "outcome"]


def risk_map_row(risk: PairRisk) -> dict[str, float | str]:
    """The risk map as flat columns.

    Per action: ``p_<ACTION>``, ``conflict_s_<ACTION>``, ``horizon_<ACTION>`` and
    ``expectation_<ACTION>``.
    """
    return {**{f"p_{a}": float(p) for a, p in zip(ACTIONS, risk.map_p_collision, strict=True)},
            **{f"conflict_s_{a}": float(t) for a, t in zip(ACTIONS, risk.map_time_to_conflict,
                                                           strict=True)},
            **{f"horizon_{a}": str(h) for a, h in zip(ACTIONS, risk.map_horizon,
                                                      strict=True)},
            **{f"expectation_{a}": str(e) for a, e in zip(ACTIONS, risk.map_expectation,
                                                          strict=True)}}


class RiskRecorder:
    """Collects pair risks and the risk map of one episode, step by step.

    Args:
        ego: The ego's recorded rows (``step``, ``vehicle``, ``x``, ``vx``, ``y``, ``vy``,
            ``side``).
        truth: The other vehicles' recorded rows (for collision outcomes).
        lanes: The road's lane map: its typical width, and the centres of the lanes at the
            ego's station at each step (the travel lanes of the expectation rules).
        shape: Calibrated lane-change shape (the ego's candidates use its gains).
        settings: Risk settings.
        dt: Sampling time [s].
    """

    def __init__(self, ego: pd.DataFrame, truth: pd.DataFrame, lanes: LaneMap,
                 shape: LaneChangeShape, settings: RiskSettings, dt: float) -> None:
        self.ego = ego.set_index("step")
        self.truth = truth
        self.lanes = lanes
        self.settings, self.dt = settings, dt
        self.assessor = RiskAssessor(settings, lanes.typical_width, lanes.travel_centres(0.0),
                                     shape.stiffness, shape.damping)
        self.pairs: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self.risk_map: list[dict] = []

    def __call__(self, step: int, tracked: TrackedBank) -> None:
        """Assess the ego against every track after the bank's step ``step``."""
        if step not in self.ego.index:
            return
        row = self.ego.loc[step]
        ego = np.array([row["x"], row["vx"], row["y"], row["vy"]], dtype=np.float64)
        action = action_of_side(int(row["side"]))
        self.assessor.lane_centres = self.lanes.travel_centres(ego[0])
        risk = self.assessor.step(tracked.ids, tracked.bank, ego, action)
        n = tracked.bank.n_tracks
        self.pairs.append(np.column_stack([np.full(n, step), tracked.ids, risk.p_collision,
                                           risk.time_to_conflict, risk.ttc,
                                           risk.time_to_react]))
        self.labels.append(np.column_stack([risk.horizon, risk.expectation, risk.at_fault,
                                            risk.avoidability]).reshape(n, 4))
        self.risk_map.append({"step": step, "ego_action": ACTIONS[action],
                              **risk_map_row(risk)})

    def pair_table(self) -> pd.DataFrame:
        """One row per step and track."""
        columns = ["step", "other_id", "p_collision", "time_to_conflict_s", "ttc_s",
                   "time_to_react_s"]
        if not self.pairs:
            return pd.DataFrame(columns=[*columns, "horizon", "expectation", "at_fault",
                                         "avoidability"])
        table = pd.DataFrame(np.concatenate(self.pairs), columns=columns)
        table[["step", "other_id"]] = table[["step", "other_id"]].astype(np.int64)
        labels = np.concatenate(self.labels)
        for i, name in enumerate(("horizon", "expectation", "at_fault", "avoidability")):
            table[name] = labels[:, i]
        return table

    def events(self) -> pd.DataFrame:
        """Risk events (module docstring), one row each, sorted by other id and start."""
        pairs = self.pair_table()
        pairs = pairs[pairs["horizon"] != "none"].sort_values(["other_id", "step"],
                                                              kind="stable")
        if pairs.empty:
            return pd.DataFrame(columns=EVENT_COLUMNS)
        run = ((pairs["other_id"].diff() != 0) | (pairs["step"].diff() != 1)).cumsum()
        ego_id = int(self.ego["vehicle"].iloc[0])
        rows = []
        for _, group in pairs.groupby(run, sort=False):
            near = group["horizon"] == "near_term"
            start, end = int(group["step"].iloc[0]), int(group["step"].iloc[-1])
            other = int(group["other_id"].iloc[0])
            rows.append({
                "ego_id": ego_id, "other_id": other, "start_s": start * self.dt,
                "end_s": end * self.dt, "min_ttc_s": float(group["ttc_s"].min()),
                "max_p_collision": float(group["p_collision"].max()),
                "min_time_to_react_s": float(group["time_to_react_s"].min()),
                "horizon": "near_term" if near.any() else "long_horizon",
                "expectation": ("unexpected" if (group["expectation"] == "unexpected").any()
                                else "expected"),
                "at_fault": group["at_fault"].mode().iloc[0],
                "avoidability": ("" if not near.any() else "inevitable"
                                 if (group.loc[near, "avoidability"] == "inevitable").any()
                                 else "avoidable"),
                "outcome": self._outcome(other, start, end),
            })
        return pd.DataFrame(rows, columns=EVENT_COLUMNS)

    def _outcome(self, other: int, start: int, end: int) -> str:
        limits = self.settings.limits
        them = self.truth[(self.truth["vehicle"] == other) & (self.truth["step"] >= start)
                          & (self.truth["step"] <= end + 1)].set_index("step")
        us = self.ego.reindex(them.index)
        dx, dy = (them["x"] - us["x"]).abs(), (them["y"] - us["y"]).abs()
        overlap = (dx < limits.length) & (dy < limits.width)
        # highway-env's own crash of both, within touching distance of their rotated shapes
        crashed = them["crashed"] & us["crashed"].astype(bool) & (
            np.hypot(dx, dy) < np.hypot(limits.length, limits.width))
        return "collision" if bool((overlap | crashed).any()) else "no_collision"


def summarize_risk(events: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Counts of risk events per taxonomy class (and per ``keys``, e.g. setting and noise)."""
    classes = ["horizon", "expectation", "at_fault", "avoidability"]
    if events.empty:
        return pd.DataFrame(columns=[*keys, *classes, "events", "collisions"])
    table = (events.assign(collision=events["outcome"] == "collision")
             .groupby([*keys, *classes], sort=True)
             .agg(events=("other_id", "size"), collisions=("collision", "sum"))
             .reset_index())
    table["collisions"] = table["collisions"].astype(np.int64)
    return table
