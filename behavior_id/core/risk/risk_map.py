"""The risk map: for each candidate maneuver of the ego, its risk against every other vehicle.

This is the paper's step "analyze the possible risk of every possible behavior of the ego
vehicle, against the possible predicted behaviors of the traffic participants". The ego's
candidates are highway-env's meta-actions, predicted with the same motion models as everyone
else (:mod:`behavior_id.core.models.lane_target`): keep the lane (``IDLE``), change to the left or
right lane (``LANE_LEFT``, ``LANE_RIGHT``), accelerate (``FASTER``) and brake (``SLOWER``).

For candidate ``c`` and other vehicle ``i`` with model weights ``w_ij``, the probability of
collision at horizon time ``t`` is the mixture of rectangle probabilities
(:mod:`.collision_probability`)

    p_ci(t) = sum_j w_ij P(|d_x| <= a, |d_y| <= b),  d ~ N(mu_ij(t) - mu_c(t), S_ij(t) + S_c(t)),

the probability over the horizon is ``max_t p_ci(t)`` (the largest overlap probability at one
instant, a lower bound on that of any overlap within the horizon), and the time to conflict is
the first ``t`` with ``p_ci(t) >= p_min`` (``inf`` if none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.filters.prediction import Prediction, propagate
from behavior_id.core.models.lane_target import LaneTarget
from behavior_id.core.risk.collision_probability import mixture_kernel

#: highway-env's DiscreteMetaAction order.
ACTIONS = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")


def action_of_side(side: int) -> int:
    """Index in :data:`ACTIONS` of a vehicle's current maneuver from its target lane's side.

    ``+1`` (target lane to the left) is ``LANE_LEFT``, ``-1`` is ``LANE_RIGHT``, else ``IDLE``.
    """
    return {1: ACTIONS.index("LANE_LEFT"), -1: ACTIONS.index("LANE_RIGHT")}.get(
        int(side), ACTIONS.index("IDLE"))


@dataclass(frozen=True)
class EgoLimits:
    """The ego's candidate maneuvers and limits.

    Attributes:
        acceleration: Acceleration of ``FASTER`` [m/s^2].
        braking: Deceleration of ``SLOWER`` [m/s^2] (> 0).
        max_braking: Braking limit for the time to react [m/s^2].
        max_lateral_accel: Lateral acceleration limit for the time to react [m/s^2].
        length: Vehicle length [m] (highway-env's 5 m).
        width: Vehicle width [m] (highway-env's 2 m).
        speed_time_constant: Time constant ``tau`` of the ego's speed controller [s]
            (highway-env's ``TAU_ACC``), when the candidates follow target speeds.
    """

    acceleration: float = 2.0
    braking: float = 3.0
    max_braking: float = 6.0
    max_lateral_accel: float = 4.0
    length: float = 5.0
    width: float = 2.0
    speed_time_constant: float = 0.6

    def __post_init__(self) -> None:
        for name in ("acceleration", "braking", "max_braking", "max_lateral_accel", "length",
                     "width", "speed_time_constant"):
            positive_scalar(name, getattr(self, name))


def candidate_models(limits: EgoLimits, lane_width: float, centre: float, stiffness: float,
                     damping: float, sides: tuple[bool, bool] = (True, True)
                     ) -> list[LaneTarget]:
    """The ego's candidate maneuvers in :data:`ACTIONS` order, from its lane's centre [m].

    ``sides`` says whether a lane exists to the left and to the right of that lane; a lane
    change towards none keeps the lane, as highway-env's controller does (it clips the target
    lane to the road).
    """
    def model(target: str, acceleration: float = 0.0) -> LaneTarget:
        return LaneTarget(target, lane_width, stiffness, damping, centre, acceleration)

    left, right = sides
    return [model("left" if left else "straight"), model("straight"),
            model("right" if right else "straight"),
            model("straight", limits.acceleration), model("straight", -limits.braking)]


def predict_candidates(ego: np.ndarray, ego_cov: np.ndarray, models: list[LaneTarget],
                       Q: np.ndarray, step: float, steps: int, substeps: int = 1
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Means ``(C, H, 4)`` and covariances ``(C, H, 4, 4)`` of the ego under each candidate.

    ``Q`` is the process noise per sub-step, ``substeps`` the predicts per ``step``
    (:func:`~behavior_id.core.filters.prediction.propagate`).
    """
    params = np.stack([m.params for m in models])
    x = np.broadcast_to(np.asarray(ego, np.float64), (len(models), 4))
    P = np.broadcast_to(np.asarray(ego_cov, np.float64), (len(models), 4, 4))
    return propagate(x, P, params, Q, step, steps, substeps)


def track_speed(means: np.ndarray, times: np.ndarray, x0: float, v0: float,
                targets: np.ndarray, tau: float) -> np.ndarray:
    """Candidates' means ``(C, H, 4)`` with ``x`` and ``vx`` following their target speeds.

    The first-order speed controller of the module doc, from ``x_0`` and ``v_0`` at time 0:

        v(t) = v_T + (v_0 - v_T) e^{-t / tau},
        x(t) = x_0 + v_T t + (v_0 - v_T) tau (1 - e^{-t / tau}).

    The lateral columns are kept.

    Args:
        means: Candidates' means ``(C, H, 4)`` at ``times``.
        times: Horizon times ``(H,)`` [s].
        x0: The ego's position along the road now [m].
        v0: Its speed along the road now [m/s].
        targets: Target speed of each candidate ``(C,)`` [m/s].
        tau: Time constant [s] > 0.
    """
    tau = positive_scalar("tau", tau)
    means = np.array(means, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64).reshape(-1, 1)
    if targets.shape[0] != means.shape[0] or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets must be {means.shape[0]} finite speeds; got "
                         f"{targets.ravel().tolist()}")
    decay = np.exp(-times / tau)[None]
    means[..., 1] = targets + (v0 - targets) * decay                     # v(t)
    means[..., 0] = x0 + targets * times + (v0 - targets) * tau * (1.0 - decay)  # x(t)
    return means


def collision_probability(ego_means: np.ndarray, ego_covs: np.ndarray, others: Prediction,
                          half_size: np.ndarray) -> np.ndarray:
    """``p_ci(t)`` ``(C, n, H)`` of each candidate against each other vehicle (module doc).

    Args:
        ego_means, ego_covs: Candidate predictions ``(C, H, 4)``, ``(C, H, 4, 4)``.
        others: Predictions of ``n`` vehicles with ``M`` models at the same ``H`` times.
        half_size: Half-sums ``(a, b)`` [m] of the lengths and widths, ``(2,)``.
    """
    pos, pos_cov = others.positions()  # (n, M, H, 2), (n, M, H, 2, 2)
    e_pos = np.ascontiguousarray(ego_means[..., [0, 2]])
    e_cov = np.ascontiguousarray(ego_covs[..., [0, 2], :][..., [0, 2]])
    a, b = (float(v) for v in np.asarray(half_size, np.float64).reshape(2))
    for name, value in (("ego_means", e_pos), ("ego_covs", e_cov), ("others", pos),
                        ("others' covariances", pos_cov)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be finite")
    out = np.empty((e_pos.shape[0], pos.shape[0], pos.shape[2]))
    mixture_kernel(e_pos, e_cov, np.ascontiguousarray(pos), np.ascontiguousarray(pos_cov),
                   np.ascontiguousarray(others.weights), a, b, out)
    return out


def time_to_conflict(p: np.ndarray, times: np.ndarray, p_min: float) -> np.ndarray:
    """First time [s] ``(...)`` at which ``p (..., H)`` reaches ``p_min``; ``inf`` if never."""
    if not 0.0 < p_min < 1.0:
        raise ValueError(f"p_min must be in (0, 1); got {p_min!r}")
    hit = np.asarray(p) >= p_min
    first = np.argmax(hit, axis=-1)
    return np.where(hit.any(axis=-1), np.asarray(times)[first], np.inf)
