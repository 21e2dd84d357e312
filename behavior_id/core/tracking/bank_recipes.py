"""The testbed's bank variants, as declared recipes: motion models x estimator x lane rule.

Every variant of a traffic run is one row of :data:`RECIPES`:

* **motion models**: ``sinusoid`` (straight at constant velocity, the paper's sinusoidal lane
  changes left and right, :mod:`behavior_id.core.models.lane_change`) or ``lane_target`` (keep the
  lane, steer to the left or right neighbour, onset-free,
  :mod:`behavior_id.core.models.lane_target`);
* **estimator**: ``mmae`` (the paper's classic MMAE), ``mmae_floor`` (MMAE with the weight
  floor, our lock-out fix) or ``imm`` (an IMM filter, :mod:`behavior_id.core.filters.imm`);
* **lane rule**: ``birth`` (the lane changes anchored at the track's birth, as in the paper),
  ``reanchor`` (:mod:`.lane_anchoring`, our first attempt at unknown onsets) or
  ``origin_lane`` (:mod:`.lane_reference` on the road's lane map).

:data:`MAIN` names the main variant, the one the online observer runs by default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from behavior_id.core.filters.imm import transition_matrix
from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange
from behavior_id.core.models.lane_target import TARGETS, LaneTarget
from behavior_id.core.models.motion_model import MotionModel
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.lane_anchoring import LaneAnchoring
from behavior_id.core.tracking.lane_reference import LaneReference
from behavior_id.core.tracking.tracked_bank import TrackedBank

if TYPE_CHECKING:
    from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig

MOTION_MODELS = ("sinusoid", "lane_target")
ESTIMATORS = ("mmae", "mmae_floor", "imm")
LANE_RULES = ("birth", "reanchor", "origin_lane")


@dataclass(frozen=True)
class Recipe:
    """One bank variant.

    Attributes:
        models: One of :data:`MOTION_MODELS`.
        estimator: One of :data:`ESTIMATORS`.
        lane_rule: One of :data:`LANE_RULES`; ``origin_lane`` takes the lane-target models,
            the other two the sinusoids.
    """

    models: str
    estimator: str
    lane_rule: str

    def __post_init__(self) -> None:
        for name, allowed in (("models", MOTION_MODELS), ("estimator", ESTIMATORS),
                              ("lane_rule", LANE_RULES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}; got {getattr(self, name)!r}")
        if (self.lane_rule == "origin_lane") != (self.models == "lane_target"):
            raise ValueError(f"lane_rule {self.lane_rule!r} does not go with models "
                             f"{self.models!r} (origin_lane takes lane_target, the others "
                             f"sinusoid)")


#: The variants, by name, in the order the tables list them.
RECIPES: dict[str, Recipe] = {
    "paper": Recipe("sinusoid", "mmae", "birth"),
    "floor": Recipe("sinusoid", "mmae_floor", "birth"),
    "imm": Recipe("sinusoid", "imm", "birth"),
    "reanchored": Recipe("sinusoid", "mmae_floor", "reanchor"),
    "lane_target_imm": Recipe("lane_target", "imm", "origin_lane"),
    "lane_target": Recipe("lane_target", "mmae_floor", "origin_lane"),
}
#: The main variant.
MAIN = "lane_target"


def lane_target_models(lane_width: float, stiffness: float, damping: float,
                       keep: tuple[float, float] | None = None) -> list[MotionModel]:
    """The three lane-target models in weight-column order: straight, left, right.

    ``keep`` gives the lane-keeping (straight) model its own ``(k_y, k_v)``.
    """
    keep_y, keep_v = keep if keep is not None else (stiffness, damping)
    return [LaneTarget("straight", lane_width, keep_y, keep_v),
            *(LaneTarget(target, lane_width, stiffness, damping) for target in TARGETS[1:])]


def maneuver_models(lane_width: float, length: float, jacobian_form: str = "exact",
                    start: float = 0.0) -> list[MotionModel]:
    """The three maneuver models in weight-column order: straight, left, right.

    The lane changes run over ``length`` [m] from ``start`` [m].
    """
    return [ConstantVelocity(),
            *(SinusoidalLaneChange(side, lane_width, length, start=start,
                                   jacobian_form=jacobian_form) for side in ("left", "right"))]


def measurement_variance(config: ManeuverBankConfig, white_std: float) -> float:
    """The banks' per-axis measurement variance [m^2].

    The config's ``R``, else the white noise's variance, at least 1e-4 (1 cm^2).
    """
    return config.R if config.R is not None else max(white_std ** 2, 1e-4)


def build(name: str, config: ManeuverBankConfig, dt: float, lane_map: LaneMap,
          shape: LaneChangeShape, white_std: float) -> TrackedBank:
    """A tracked bank of the variant ``name``.

    Process noise is given per second in ``config`` and enters per step as ``Q dt``, so one
    parameter set serves every sampling time; the IMM's mode-transition matrix keeps a mode
    with probability ``1 - dt / imm_sojourn``.

    Args:
        name: A key of :data:`RECIPES`.
        config: The bank settings.
        dt: Sampling time [s].
        lane_map: The road's lanes (the sinusoids take its typical lane width).
        shape: The traffic's lane-change shape (``config``'s own values win).
        white_std: Measurement noise level [m], for the default R.

    Returns:
        The bank.

    Raises:
        ValueError: On an unknown variant name.
    """
    if name not in RECIPES:
        raise ValueError(f"variant must be one of {tuple(RECIPES)}; got {name!r}")
    recipe = RECIPES[name]
    shape = config.shape(shape)
    r = measurement_variance(config, white_std)
    floor = config.weight_floor if recipe.estimator == "mmae_floor" else 0.0
    if recipe.models == "lane_target" and floor and config.lane_weight_floor is not None:
        floor = config.lane_weight_floor
    stay = 1.0 - dt / config.imm_sojourn
    straight, lane_change = config.process_noise(dt, recipe.models, shape)
    Q = np.stack([straight, lane_change, lane_change])
    P0 = config.initial_covariance()
    width = lane_map.typical_width
    if recipe.models == "lane_target":  # the rule's settings are checked there
        models = lane_target_models(width, shape.stiffness, shape.damping,
                                    config.keep_gains(shape))
        if config.has_drift:  # lane keeping, drifting: a second straight
            keep_y, keep_v = config.keep_gains(shape)
            models.insert(1, LaneTarget("straight", width,
                                        config.drift_stiffness or keep_y,
                                        config.drift_damping or keep_v))
            Q = np.stack([straight, config.drift_noise(dt, shape), lane_change, lane_change])
        transition = (transition_matrix(len(models), stay) if recipe.estimator == "imm"
                      else None)
        return TrackedBank(models, dt, Q,
                           r * np.eye(2), P0, config.initial_speed, weight_floor=floor,
                           anchoring=LaneReference(lane_map, config.settle_fraction,
                                                   noise_margin=config.noise_margin,
                                                   reversal=config.reversal,
                                                   bias_time=config.keep_bias_time,
                                                   bias_limit=config.keep_bias_limit,
                                                   dormant_weight=config.lane_dormant_weight,
                                                   curve_gain=(1.0 if shape.curve_gain is None
                                                               else shape.curve_gain)),
                           transition=transition)
    anchoring = (LaneAnchoring(width, config.dormant_weight, noise_margin=config.noise_margin)
                 if recipe.lane_rule == "reanchor" else None)
    transition = transition_matrix(3, stay) if recipe.estimator == "imm" else None
    return TrackedBank(maneuver_models(width, shape.length), dt, Q, r * np.eye(2), P0,
                       config.initial_speed, weight_floor=floor, anchoring=anchoring,
                       transition=transition)


def constant_velocity_filter(config: ManeuverBankConfig, dt: float, white_std: float
                             ) -> TrackedBank:
    """A stand-alone constant-velocity Kalman filter per track: no maneuver models at all.

    The planner's stricter no-behavior baseline (``RiskSettings.prediction =
    "constant_velocity_filter"``). One :class:`~behavior_id.core.models.constant_velocity.
    ConstantVelocity` model, ``x_{k+1} = F x_k + w``, with the sinusoid lane changes' process
    noise ``Q_lane_change_per_s`` (both velocities free to follow a maneuver), the bank's R, P0
    and initial speed; its one weight is 1, every track straight.
    """
    _, free = config.process_noise(dt, "sinusoid")
    return TrackedBank([ConstantVelocity()], dt, free[None],
                       measurement_variance(config, white_std) * np.eye(2),
                       config.initial_covariance(), config.initial_speed)
