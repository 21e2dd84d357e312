"""The testbed's maneuver bank: straight, left and right lane change, and its settings.

:class:`ManeuverBankConfig` holds everything a bank over traffic needs, validated, and builds a
:class:`~behavior_id.core.tracked_bank.TrackedBank` in one of four variants:

* ``paper``: the paper's classic MMAE, lane-change models anchored at the track's birth, no floor;
* ``floor``: the same with the weight floor;
* ``reanchored``: the weight floor plus :class:`~behavior_id.core.lane_anchoring.LaneAnchoring`;
* ``lane_target``: onset-free :class:`~behavior_id.core.lane_target.LaneTarget` models (keep the
  lane, steer to the left or right neighbour) with the weight floor and the origin-lane rule of
  :class:`~behavior_id.core.lane_reference.LaneReference`;
* ``imm`` and ``lane_target_imm``: the models of ``paper`` and of ``lane_target`` in an IMM
  filter (:mod:`behavior_id.core.imm`) instead of classic MMAE, without a weight floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.constant_velocity import ConstantVelocity
from behavior_id.core.imm import transition_matrix
from behavior_id.core.lane_anchoring import LaneAnchoring
from behavior_id.core.lane_change import SinusoidalLaneChange
from behavior_id.core.lane_reference import LaneReference
from behavior_id.core.lane_target import TARGETS, LaneTarget
from behavior_id.core.motion_model import MotionModel
from behavior_id.core.tracked_bank import TrackedBank

VARIANTS = ("paper", "floor", "imm", "reanchored", "lane_target_imm", "lane_target")
#: The variants that are IMM filters.
IMM_VARIANTS = ("imm", "lane_target_imm")


@dataclass(frozen=True)
class LaneChangeShape:
    """How the traffic's lane changes look, as ``behavior-id calibrate`` measures them.

    The defaults are highway-env's default controller on ``highway.toml`` (setting ``fast``).

    Attributes:
        length: Longitudinal length L of a lane change [m] (sinusoidal models).
        stiffness: Lateral position gain k_y [1/s^2] (lane-target models).
        damping: Lateral velocity gain k_v [1/s] (lane-target models).
    """

    length: float = 21.1
    stiffness: float = 1.74
    damping: float = 2.25

    def __post_init__(self) -> None:
        for name in ("length", "stiffness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        if not self.damping >= 0:
            raise ValueError(f"damping must be >= 0; got {self.damping!r}")


def lane_target_models(lane_width: float, stiffness: float, damping: float
                       ) -> list[MotionModel]:
    """The three lane-target models in weight-column order: straight, left, right."""
    return [LaneTarget(target, lane_width, stiffness, damping) for target in TARGETS]


def maneuver_models(lane_width: float, length: float, jacobian_form: str = "exact",
                    start: float = 0.0) -> list[MotionModel]:
    """The three maneuver models in weight-column order: straight, left, right.

    The lane changes run over ``length`` [m] from ``start`` [m].
    """
    return [ConstantVelocity(),
            *(SinusoidalLaneChange(side, lane_width, length, start=start,
                                   jacobian_form=jacobian_form) for side in ("left", "right"))]


def diagonal(name: str, value: float | tuple[float, ...], size: int) -> np.ndarray:
    """``value I`` for a number, ``diag(value)`` for a list of ``size`` numbers >= 0.

    Raises:
        ValueError: If the value is negative, not finite or of the wrong length.
    """
    entries = np.full(size, value) if isinstance(value, float | int) else np.asarray(value)
    if entries.shape != (size,) or not np.all(np.isfinite(entries)) or np.any(entries < 0):
        raise ValueError(f"{name} must be a number >= 0 or a list of {size} such numbers "
                         f"(the diagonal); got {value!r}")
    return np.diag(entries.astype(np.float64))


@dataclass(frozen=True)
class ManeuverBankConfig:
    """Settings of a maneuver bank over traffic.

    Attributes:
        variants: Bank variants to run (:data:`VARIANTS`); the observer uses the last one.
        Q_straight: Process noise per step of the straight model: ``q`` for ``q I`` or its 4
            diagonal entries ([m^2], [m^2/s^2], [m^2], [m^2/s^2]). Straight driving is stiff
            laterally.
        Q_lane_change: Process noise of the sinusoidal lane-change models; their lateral
            velocity is forced by the sinusoid, so its entry is the allowed deviation from its
            shape.
        Q_lane_target: Process noise of the lane-target models' lane changes (their
            lane keeping uses ``Q_straight``).
        P0: Initial covariance of a new track: ``p`` or 4 diagonal entries.
        R: Measurement noise variance [m^2]; absent: the noise level's ``white_std^2``
            (at least 1e-4).
        length: Lane-change length L [m]; absent: calibrated (``behavior-id calibrate``).
        stiffness: Lane-target gain k_y [1/s^2]; absent: calibrated.
        damping: Lane-target gain k_v [1/s]; absent: calibrated.
        initial_speed: Prior speed of a new track [m/s].
        weight_floor: Weight floor of the ``floor`` and ``reanchored`` variants.
        dormant_weight: Re-anchoring threshold of the ``reanchored`` variant.
        noise_margin: Displacement the re-anchoring ignores, and lateral velocity the
            origin-lane rule ignores [standard deviations].
        settle_fraction: Distance from a new lane's centre at which the ``lane_target``
            bank's origin lane moves there [lane widths].
        imm_stay: The IMM variants' probability of keeping the mode from one step to the next
            (the rest is shared evenly by the other modes).
    """

    variants: tuple[str, ...] = VARIANTS
    Q_straight: float | tuple[float, ...] = (1e-3, 0.1, 1e-5, 1e-4)
    Q_lane_change: float | tuple[float, ...] = (1e-3, 0.1, 1e-3, 0.1)
    Q_lane_target: float | tuple[float, ...] = (1e-3, 0.1, 1e-4, 1e-3)
    P0: float | tuple[float, ...] = (0.01, 25.0, 0.01, 0.25)
    R: float | None = None
    length: float | None = None
    stiffness: float | None = None
    damping: float | None = None
    initial_speed: float = 25.0
    weight_floor: float = 1e-3
    dormant_weight: float = 0.1
    noise_margin: float = 2.0
    settle_fraction: float = 0.05
    imm_stay: float = 0.99

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("variants must name at least one variant")
        for variant in self.variants:
            if variant not in VARIANTS:
                raise ValueError(f"variants: unknown variant {variant!r} "
                                 f"(known: {', '.join(VARIANTS)})")
        diagonal("Q_straight", self.Q_straight, 4)
        diagonal("Q_lane_change", self.Q_lane_change, 4)
        diagonal("Q_lane_target", self.Q_lane_target, 4)
        diagonal("P0", self.P0, 4)
        if self.R is not None and not self.R > 0:
            raise ValueError(f"R must be > 0; got {self.R!r}")
        LaneChangeShape(*(1.0 if v is None else v
                          for v in (self.length, self.stiffness, self.damping)))  # validates
        if not 0 <= self.weight_floor < 1 / 3:
            raise ValueError(f"weight_floor must be in [0, 1/3); got {self.weight_floor!r}")
        LaneAnchoring(4.0, self.dormant_weight, noise_margin=self.noise_margin)  # validates
        LaneReference(4.0, self.settle_fraction, noise_margin=self.noise_margin)
        transition_matrix(3, self.imm_stay)  # validates

    def shape(self, calibrated: LaneChangeShape) -> LaneChangeShape:
        """The calibrated lane-change shape with this config's own values where set."""
        return LaneChangeShape(*(mine if mine is not None else theirs for mine, theirs in
                                 ((self.length, calibrated.length),
                                  (self.stiffness, calibrated.stiffness),
                                  (self.damping, calibrated.damping))))

    def build(self, variant: str, dt: float, lane_width: float, calibrated: LaneChangeShape,
              white_std: float) -> TrackedBank:
        """A tracked bank of one variant.

        Args:
            variant: One of :data:`VARIANTS`.
            dt: Sampling time [s].
            lane_width: Lane width w [m].
            calibrated: The traffic's lane-change shape (this config's own values win).
            white_std: Measurement noise level [m], for the default R.

        Returns:
            The bank.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}; got {variant!r}")
        shape = self.shape(calibrated)
        r = self.R if self.R is not None else max(white_std ** 2, 1e-4)
        floor = 0.0 if variant in ("paper", *IMM_VARIANTS) else self.weight_floor
        transition = transition_matrix(3, self.imm_stay) if variant in IMM_VARIANTS else None
        if variant in ("lane_target", "lane_target_imm"):
            Q = np.stack([diagonal("Q_straight", self.Q_straight, 4),
                          *[diagonal("Q_lane_target", self.Q_lane_target, 4)] * 2])
            return TrackedBank(lane_target_models(lane_width, shape.stiffness, shape.damping),
                               dt, Q, r * np.eye(2), diagonal("P0", self.P0, 4),
                               self.initial_speed, weight_floor=floor,
                               anchoring=LaneReference(lane_width, self.settle_fraction,
                                                       noise_margin=self.noise_margin),
                               transition=transition)
        Q = np.stack([diagonal("Q_straight", self.Q_straight, 4),
                      *[diagonal("Q_lane_change", self.Q_lane_change, 4)] * 2])
        anchoring = (LaneAnchoring(lane_width, self.dormant_weight,
                                   noise_margin=self.noise_margin)
                     if variant == "reanchored" else None)
        return TrackedBank(maneuver_models(lane_width, shape.length), dt, Q, r * np.eye(2),
                           diagonal("P0", self.P0, 4), self.initial_speed,
                           weight_floor=floor, anchoring=anchoring, transition=transition)
