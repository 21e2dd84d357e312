"""Risk of every (ego, other) pair at one step, and the risk map over the ego's candidates.

This puts :mod:`behavior_id.core.filters.prediction`, :mod:`.risk_map`, :mod:`.risk_metrics` and
:mod:`.risk_taxonomy` together for one time step: arrays in, arrays out.

* Other vehicles farther than ``gate`` [m] along the road from the ego are skipped (their
  probability of collision is 0 and their time to conflict ``inf``); at highway speeds they
  cannot reach the ego within the horizon. Oncoming vehicles close at the sum of the speeds, so
  their gate grows by the distance they drive in the horizon (:func:`gated`).
* The pair's risk is that of the ego's current maneuver (the candidate ``ego_action``):
  probability of collision over the horizon, time to conflict and its horizon label, and the
  constant-velocity TTC and time to react from the current estimates.
* Expectation rules use the road's lanes (``lane_centres``): a vehicle is in a travel lane when
  its estimate is within half a lane width of one of them; a lane change's target lane is the
  origin lane (nearest centre) plus or minus one lane width, towards the model with the
  largest weight; its follower is the nearest vehicle behind in that lane (the ego included).
* The ego has a free lane beside it when such a lane exists and no vehicle overlaps the ego
  longitudinally there.
* The time to react is the constant-velocity one where constant velocity sees a collision
  course, else the one at the predicted time to conflict
  (:func:`~behavior_id.core.risk.risk_metrics.time_to_react_at`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.filters.prediction import (
    Prediction,
    predict_bank,
    predict_constant_velocity,
    substeps_of,
)
from behavior_id.core.risk.risk_map import (
    EgoLimits,
    candidate_models,
    collision_probability,
    predict_candidates,
    time_to_conflict,
    track_speed,
)
from behavior_id.core.risk.risk_metrics import time_to_collision, time_to_react, time_to_react_at
from behavior_id.core.risk.risk_taxonomy import (
    avoidability_label,
    crossed_divider,
    expectation_label,
    fault_label,
    forces_hard_braking,
    horizon_label,
    stopped_in_travel_lane,
    unexplained,
)

#: Predictors of the other vehicles (:attr:`RiskSettings.prediction`).
PREDICTIONS = ("behaviors", "constant_velocity", "constant_velocity_filter")


@dataclass(frozen=True)
class RiskSettings:
    """Settings of the risk assessment.

    Attributes:
        horizon: Prediction horizon [s].
        step: Prediction step [s].
        p_min: Probability of collision that makes a conflict.
        response_time: Human response time [s]: conflicts sooner are near-term.
        nis_window: Steps of the NIS average of the "no model explains" test.
        gate: Longitudinal distance beyond which a vehicle is not assessed [m].
        stop_speed: Speed below which a vehicle counts as stopped [m/s].
        safe_braking: Deceleration a lane change may force on its follower [m/s^2].
        divider_y: Lateral position of the divider to the oncoming side [m] (ISO y), or
            ``None`` for a one-way road.
        prediction: ``behaviors`` (every model of the bank, weighted by its weights) or
            ``constant_velocity`` (behavior identification switched off: each track's combined
            estimate at constant velocity, and no lane-change target for the rules) or
            ``constant_velocity_filter`` (no maneuver models at all: the caller passes a
            stand-alone constant-velocity filter's bank,
            :func:`~behavior_id.core.tracking.bank_recipes.constant_velocity_filter`, whose one
            model predicts, every track straight).
        limits: The ego's candidate maneuvers and limits.
        ego_controller: Whether a meta-action ego's candidates follow its own controller
            (its target speeds and target lane, :func:`~.risk_map.track_speed`; a lane change
            towards no lane keeps the lane) where the caller knows it, or brake and accelerate
            at ``limits``' constant rates from the nearest lane (the risk map before the
            planner's crash traces).
    """

    horizon: float = 5.0
    step: float = 0.25
    p_min: float = 0.05
    response_time: float = 1.5
    nis_window: int = 10
    gate: float = 150.0
    stop_speed: float = 1.0
    safe_braking: float = 3.0
    divider_y: float | None = None
    prediction: str = "behaviors"
    limits: EgoLimits = field(default_factory=EgoLimits)
    ego_controller: bool = True

    def __post_init__(self) -> None:
        for name in ("horizon", "step", "response_time", "gate", "stop_speed",
                     "safe_braking"):
            positive_scalar(name, getattr(self, name))
        if self.step > self.horizon:
            raise ValueError(f"step must not exceed the horizon ({self.horizon!r}); "
                             f"got {self.step!r}")
        if self.response_time > self.horizon:
            raise ValueError(f"response_time must not exceed the horizon ({self.horizon!r}); "
                             f"got {self.response_time!r}")
        if not 0 < self.p_min < 1:
            raise ValueError(f"p_min must be in (0, 1); got {self.p_min!r}")
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}; got {self.prediction!r}")
        if not isinstance(self.ego_controller, bool):
            raise ValueError(f"ego_controller must be true or false; got {self.ego_controller!r}")
        if not isinstance(self.nis_window, int) or self.nis_window < 1:
            raise ValueError(f"nis_window must be an integer >= 1; got {self.nis_window!r}")


@dataclass(frozen=True)
class PairRisk:
    """Risk of each of ``n`` other vehicles against the ego, and the risk map.

    Attributes:
        p_collision: ``(n,)`` for the ego's current maneuver, over the horizon.
        time_to_conflict: ``(n,)`` [s].
        ttc: Constant-velocity time to collision ``(n,)`` [s].
        time_to_react: ``(n,)`` [s].
        horizon: ``near_term``, ``long_horizon`` or ``none`` ``(n,)``.
        expectation: ``expected`` or ``unexpected`` ``(n,)``.
        at_fault: ``other`` or ``ego`` ``(n,)``.
        avoidability: ``avoidable``, ``inevitable`` or empty ``(n,)``.
        map_p_collision: Worst probability over the others per candidate ``(C,)``.
        map_time_to_conflict: Earliest time to conflict per candidate ``(C,)`` [s].
        map_horizon: Horizon label per candidate ``(C,)``.
        map_expectation: Expectation of the worst other per candidate ``(C,)``.
    """

    p_collision: np.ndarray
    time_to_conflict: np.ndarray
    ttc: np.ndarray
    time_to_react: np.ndarray
    horizon: np.ndarray
    expectation: np.ndarray
    at_fault: np.ndarray
    avoidability: np.ndarray
    map_p_collision: np.ndarray
    map_time_to_conflict: np.ndarray
    map_horizon: np.ndarray
    map_expectation: np.ndarray


def assess(prediction: Prediction, others: np.ndarray, nis: np.ndarray, ego: np.ndarray,
           ego_action: int, candidates: tuple[np.ndarray, np.ndarray], lane_width: float,
           lane_centres: np.ndarray, settings: RiskSettings,
           weights: np.ndarray | None = None) -> PairRisk:
    """Assess every pair and the risk map at one step.

    Args:
        prediction: Predictions of the ``n`` others (at ``settings.step``), or of the gated
            ones only (:func:`gated`), in their order.
        others: Their combined state estimates ``(n, 4)``.
        nis: Their NIS history ``(n, W, M)`` (NaN where not measured).
        ego: The ego's state ``(4,)``.
        ego_action: Index of the ego's current maneuver among the candidates.
        candidates: The candidates' predicted means ``(C, H, 4)`` and covariances
            ``(C, H, 4, 4)`` at the prediction's times.
        lane_width: Lane width [m].
        lane_centres: Lateral positions of the travel lanes' centres ``(K,)`` [m].
        settings: The settings.
        weights: Maneuver weights of all ``n`` others ``(n, 3)`` (straight, left, right;
            :attr:`~behavior_id.core.filters.mmae_bank.MMAEBank.maneuver_weights`); needed when the
            prediction covers the gated ones only, and when the bank has more models than
            maneuvers.

    Returns:
        The pair risks and the risk map.
    """
    others = np.asarray(others, dtype=np.float64).reshape(-1, 4)
    n, limits = len(others), settings.limits
    ego = np.asarray(ego, dtype=np.float64)
    size = np.array([limits.length, limits.width])
    means, covs = candidates
    c = means.shape[0]
    p = np.zeros((c, n, len(prediction.times)))
    near = gated(others, ego, settings.gate, settings.horizon)
    full_weights = prediction.weights if weights is None else np.asarray(weights, np.float64)
    if len(full_weights) != n:
        raise ValueError(f"weights must have one row per vehicle ({n}); got "
                         f"{len(full_weights)} (pass weights with a gated prediction)")
    if len(prediction.weights) == n:  # a prediction of every track: keep the gated ones
        prediction = Prediction(prediction.times, prediction.weights[near],
                                prediction.means[near], prediction.covs[near])
    if near.size:
        p[:, near] = collision_probability(means, covs, prediction, size)
    conflict = time_to_conflict(p, prediction.times, settings.p_min)  # (C, n)
    p_max = p.max(axis=-1, initial=0.0)
    # constant-velocity metrics of the current estimates
    ttc = time_to_collision(ego, others, size, size)
    free = _free_lane(ego, others, lane_width, lane_centres, limits.length)
    ttr = time_to_react(ego, others, size, size, limits.max_braking, limits.max_lateral_accel,
                        free)
    # conflicts that constant velocity does not see: react before the predicted conflict
    ttr = np.where(np.isfinite(ttr), ttr, time_to_react_at(
        conflict[ego_action], ego, others, size, size, limits.max_braking,
        limits.max_lateral_accel, free))
    # expectation
    rules = stopped_in_travel_lane(np.hypot(others[:, 1], others[:, 3]),
                                   _in_travel_lane(others[:, 2], lane_width, lane_centres),
                                   settings.stop_speed)
    target = _target_lane(others, full_weights, lane_width)
    rules |= _forces_follower(others, ego, target, lane_width, settings.safe_braking,
                              limits.length)
    if settings.divider_y is not None:
        rules |= crossed_divider(others[:, 2], others[:, 1], limits.width,
                                 settings.divider_y)
    expectation = expectation_label(unexplained(nis) if n else np.zeros(0, bool), rules)
    ego_centre = lane_width * np.round(ego[2] / lane_width)
    cuts_in = np.isfinite(target) & (np.abs(target - ego_centre) < 0.5 * lane_width)
    from_behind = (others[:, 0] < ego[0]) & (others[:, 1] > ego[1])
    horizon = horizon_label(conflict[ego_action], settings.response_time, settings.horizon)
    worst = np.argmax(p_max, axis=1) if n else np.zeros(c, dtype=int)
    map_conflict = conflict.min(axis=1, initial=np.inf)
    return PairRisk(
        p_collision=p_max[ego_action], time_to_conflict=conflict[ego_action], ttc=ttc,
        time_to_react=ttr, horizon=horizon, expectation=expectation,
        at_fault=fault_label(expectation, cuts_in, from_behind),
        avoidability=avoidability_label(horizon, ttr),
        map_p_collision=p_max.max(axis=1, initial=0.0), map_time_to_conflict=map_conflict,
        map_horizon=horizon_label(map_conflict, settings.response_time, settings.horizon),
        map_expectation=(expectation[worst] if n else np.full(c, "expected")))


def gated(others: np.ndarray, ego: np.ndarray, gate: float, horizon: float) -> np.ndarray:
    """Indices of the vehicles within reach of the ego along the road.

    Within ``gate`` [m]; oncoming vehicles (``vx < 0``) ahead of the ego also within what they
    drive towards it over the ``horizon`` [s]: ``gate + horizon * |vx|``.
    """
    others = np.asarray(others)
    dx = others[:, 0] - ego[0]
    reach = gate + horizon * np.where((others[:, 1] < 0) & (dx > 0), -others[:, 1], 0.0)
    return np.flatnonzero(np.abs(dx) <= reach)


def _in_travel_lane(y: np.ndarray, lane_width: float, centres: np.ndarray) -> np.ndarray:
    centres = np.asarray(centres, dtype=np.float64)
    return np.any(np.abs(y[:, None] - centres[None]) <= 0.5 * lane_width, axis=1)


def _target_lane(others: np.ndarray, weights: np.ndarray, lane_width: float) -> np.ndarray:
    """Target lane centre of a vehicle whose likeliest model is a lane change, else NaN."""
    origin = lane_width * np.round(others[:, 2] / lane_width)
    best = np.argmax(weights, axis=1) if len(weights) else np.zeros(0, dtype=int)
    step = np.select([best == 1, best == 2], [lane_width, -lane_width], np.nan)
    return origin + step


def _forces_follower(others: np.ndarray, ego: np.ndarray, target: np.ndarray,
                     lane_width: float, safe_braking: float, length: float) -> np.ndarray:
    """Rule: the lane change of each other vehicle forces its new follower to brake hard."""
    everyone = np.vstack([others, ego[None]])
    lane = lane_width * np.round(everyone[:, 2] / lane_width)
    out = np.zeros(len(others), dtype=bool)
    for i in np.flatnonzero(np.isfinite(target)):  # the few vehicles changing lanes
        behind = (np.abs(lane - target[i]) < 0.5 * lane_width) & (everyone[:, 0] < others[i, 0])
        behind[i] = False
        if behind.any():
            j = np.flatnonzero(behind)[np.argmax(everyone[behind, 0])]
            gap = others[i, 0] - everyone[j, 0] - length
            out[i] = bool(forces_hard_braking(gap, everyone[j, 1] - others[i, 1], safe_braking))
    return out


def _free_lane(ego: np.ndarray, others: np.ndarray, lane_width: float, centres: np.ndarray,
               length: float) -> bool:
    """Whether a travel lane beside the ego has no vehicle alongside it."""
    centres = np.asarray(centres, dtype=np.float64)
    ego_centre = lane_width * np.round(ego[2] / lane_width)
    for side in (lane_width, -lane_width):
        if not np.any(np.abs(centres - (ego_centre + side)) < 0.5 * lane_width):
            continue
        there = np.abs(others[:, 2] - (ego_centre + side)) < 0.5 * lane_width
        alongside = np.abs(others[:, 0] - ego[0]) < 2 * length
        if not np.any(there & alongside):
            return True
    return False


class RiskAssessor:
    """Risk of the ego against every track of a :class:`TrackedBank`, step after step.

    It keeps each track's NIS history for the "no model explains" test (tracks keyed by id,
    forgotten when they leave), predicts the tracks and the ego's candidates, and calls
    :func:`assess`.

    Args:
        settings: Risk settings.
        lane_width: Lane width [m].
        lane_centres: Travel lanes' centres [m] in the road frame.
        stiffness: Lane-target gain k_y of the ego's candidates [1/s^2].
        damping: Lane-target gain k_v of the ego's candidates [1/s].
    """

    def __init__(self, settings: RiskSettings, lane_width: float, lane_centres: np.ndarray,
                 stiffness: float, damping: float) -> None:
        self.settings = settings
        self.lane_width = positive_scalar("lane_width", lane_width)
        self.lane_centres = np.asarray(lane_centres, dtype=np.float64)
        self.stiffness, self.damping = stiffness, damping
        self.reset()

    def reset(self) -> None:
        """Forget every track's history."""
        self._history_ids = np.empty(0, dtype=np.int64)
        self._history = np.empty((0, self.settings.nis_window, 0))
        self._candidates: dict[tuple[float, bool, bool], list] = {}

    def step(self, ids: np.ndarray, bank: MMAEBank, ego: np.ndarray, ego_action: int,
             ego_targets: np.ndarray | None = None, ego_lane: float | None = None,
             ego_Q: np.ndarray | None = None) -> PairRisk:
        """Assess after the bank's latest step.

        Args:
            ids: Track ids ``(n,)`` in the bank's row order.
            bank: The bank.
            ego: The ego's state ``(4,)``.
            ego_action: Index in :data:`~behavior_id.core.risk.risk_map.ACTIONS` of its maneuver.
            ego_targets: Target speed of each candidate ``(C,)`` [m/s] when the ego's speed
                controller is known (:func:`~behavior_id.core.risk.risk_map.track_speed`);
                ``None`` predicts ``FASTER`` and ``SLOWER`` at constant rates.
            ego_lane: Centre [m] of the lane the ego's controller steers to (its target lane,
                mid-way through a lane change), from which its candidates keep or change lanes
                as a meta-action ego's do; ``None`` takes the lane centre nearest the ego.
            ego_Q: Process noise per step of the bank's sample time ``(4, 4)`` for the ego's
                candidates; ``None`` takes ``bank``'s lane-keeping model's, ``bank.Q[0]``. A
                caller predicting the others with another bank (a constant-velocity filter)
                passes the main bank's, so that only the others' predictions differ.

        Returns:
            The pair risks and the risk map.
        """
        s, window = self.settings, self.settings.nis_window
        ids = np.asarray(ids, dtype=np.int64)
        # shift every track's NIS window by one step, matching tracks by id
        nis = np.full((len(ids), window, bank.n_models), np.nan)
        if self._history_ids.size:
            order = np.argsort(self._history_ids)
            pos = np.searchsorted(self._history_ids, ids, sorter=order)
            pos = order[np.minimum(pos, len(order) - 1)]
            known = self._history_ids[pos] == ids
            nis[known, :-1] = self._history[pos[known], 1:]
        nis[:, -1] = bank.nis
        self._history_ids, self._history = ids.copy(), nis
        ego = np.asarray(ego, dtype=np.float64)
        centre = (self.lane_width * np.round(ego[2] / self.lane_width) if ego_lane is None
                  else round(float(ego_lane), 6))
        # a meta-action ego's lane change towards no lane keeps its lane (highway-env clips
        # the target); without its controller, both candidates change lanes as before
        sides = (True, True) if ego_lane is None else tuple(
            bool(np.any(np.abs(self.lane_centres - (centre + side)) < 0.5 * self.lane_width))
            for side in (self.lane_width, -self.lane_width))
        key = (float(centre), *sides)
        models = self._candidates.get(key)
        if models is None:  # one set per lane
            models = candidate_models(s.limits, self.lane_width, centre, self.stiffness,
                                      self.damping, sides)
            self._candidates[key] = models
        near = gated(bank.x, ego, s.gate, s.horizon)
        if s.prediction == "behaviors":
            prediction = predict_bank(bank, s.horizon, s.step, near)
            weights = bank.maneuver_weights
        else:  # no behaviors: constant velocity, every track straight for the rules
            prediction = predict_constant_velocity(bank, s.horizon, s.step, near)
            weights = np.zeros((bank.n_tracks, 3))
            weights[:, 0] = 1.0
        # the ego knows its state; its candidates get the lane-keeping model's noise
        own_Q = bank.Q[0] if ego_Q is None else np.asarray(ego_Q, dtype=np.float64)
        k = substeps_of(s.step, bank.dt)  # as the others' predictions: no step beyond dt
        candidates = predict_candidates(ego, 1e-4 * np.eye(4), models,
                                        own_Q * (s.step / k / bank.dt), s.step,
                                        len(prediction.times), k)
        if ego_targets is not None:
            candidates = (track_speed(candidates[0], prediction.times, ego[0], ego[1],
                                      ego_targets, s.limits.speed_time_constant),
                          candidates[1])
        return assess(prediction, bank.x, nis, ego, ego_action, candidates, self.lane_width,
                      self.lane_centres, s, weights=weights)
