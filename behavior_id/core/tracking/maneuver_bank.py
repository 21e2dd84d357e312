"""The testbed's maneuver bank settings: straight, left and right lane change.

:class:`ManeuverBankConfig` holds everything a bank over traffic needs, validated; the variants
it can build are the recipes of :mod:`behavior_id.core.tracking.bank_recipes` (``paper``, ``floor``,
``imm``, ``reanchored``, ``lane_target_imm`` and the main one, ``lane_target``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking import bank_recipes
from behavior_id.core.tracking.lane_anchoring import LaneAnchoring
from behavior_id.core.tracking.tracked_bank import TrackedBank

VARIANTS = tuple(bank_recipes.RECIPES)
#: The variants that are IMM filters.
IMM_VARIANTS = tuple(name for name, r in bank_recipes.RECIPES.items() if r.estimator == "imm")


@dataclass(frozen=True)
class LaneChangeShape:
    """How the traffic moves laterally, as ``behavior-id calibrate`` measures it.

    The first three describe its lane changes (the defaults are highway-env's default
    controller on ``highway.toml``, setting ``fast``); the others, absent unless calibrated,
    its lane keeping and the noise of both (process noise of the lateral velocity per second,
    :mod:`behavior_id.core.calibration.lateral_fit`).

    Attributes:
        length: Longitudinal length L of a lane change [m] (sinusoidal models).
        stiffness: Lateral position gain k_y [1/s^2] of a lane change (lane-target models).
        damping: Lateral velocity gain k_v [1/s] of a lane change (lane-target models).
        keep_stiffness: k_y [1/s^2] of lane keeping.
        keep_damping: k_v [1/s] of lane keeping.
        keep_noise: Lateral-velocity process noise of lane keeping [m^2/s^3].
        change_noise: Lateral-velocity process noise of a lane change [m^2/s^3].
        curve_gain: The share of a bending lane's lateral acceleration the drivers anticipate
            (:mod:`behavior_id.core.calibration.lateral_fit`; 1: they follow the lane exactly).
    """

    length: float = 21.1
    stiffness: float = 1.74
    damping: float = 2.25
    keep_stiffness: float | None = None
    keep_damping: float | None = None
    keep_noise: float | None = None
    change_noise: float | None = None
    curve_gain: float | None = None

    def __post_init__(self) -> None:
        if self.curve_gain is not None and not -1.0 <= self.curve_gain <= 2.0:
            raise ValueError(f"curve_gain must be in [-1, 2]; got {self.curve_gain!r}")
        for name in ("length", "stiffness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        if not self.damping >= 0:
            raise ValueError(f"damping must be >= 0; got {self.damping!r}")
        for name in ("keep_stiffness", "keep_damping", "keep_noise", "change_noise"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0; got {value!r}")


#: The fields of :class:`LaneChangeShape`, in order.
SHAPE_FIELDS = ("length", "stiffness", "damping", "keep_stiffness", "keep_damping",
                "keep_noise", "change_noise", "curve_gain")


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

    Process noise is given **per second**: the variance a state entry gains over one second
    of random-walk drift ([m^2/s] for a position, [m^2/s^3] for a velocity). A step of ``dt``
    adds ``Q dt``, so one parameter set serves data sampled at any rate.

    Attributes:
        variants: Bank variants to run (:data:`VARIANTS`).
        main: The main variant, the one the observer runs and the figures show; absent:
            ``lane_target`` where it is among ``variants``, otherwise the last of them.
        Q_straight_per_s: Process noise of the straight model: ``q`` for ``q I`` or its 4
            diagonal entries for ``(x, vx, y, vy)``. Straight driving is stiff laterally.
        Q_lane_change_per_s: Process noise of the sinusoidal lane-change models; their
            lateral velocity is forced by the sinusoid, so its entry is the allowed deviation
            from its shape.
        Q_lane_target_per_s: Process noise of the lane-target models' lane changes (their
            lane keeping uses ``Q_straight_per_s``).
        Q_drift_per_s: Set, the lane-target banks gain a fourth model: lane keeping (the
            straight model's target and gains) with this process noise, a vehicle drifting
            and weaving within its lane more than the calm lane-keeping model allows. Its
            weight counts as straight driving (:attr:`MMAEBank.maneuver_weights`).
        drift_stiffness: Gain k_y [1/s^2] of the drift model; absent: the lane keeping's.
        drift_damping: Gain k_v [1/s] of the drift model; absent: the lane keeping's.
        P0: Initial covariance of a new track: ``p`` or 4 diagonal entries.
        R: Measurement noise variance [m^2]; absent: the noise level's ``white_std^2``
            (at least 1e-4).
        length: Lane-change length L [m]; absent: calibrated (``behavior-id calibrate``).
        stiffness: Lane-target gain k_y [1/s^2] of the lane changes; absent: calibrated.
        damping: Lane-target gain k_v [1/s] of the lane changes; absent: calibrated.
        keep_stiffness: Gain k_y [1/s^2] of the lane-keeping (straight) lane-target model;
            absent: calibrated, else the lane changes' (drivers keep a lane more loosely
            than they change it).
        keep_damping: Gain k_v [1/s] of the lane-keeping model; absent: calibrated, else the
            lane changes'.
        keep_noise: Lateral-velocity process noise of the lane-keeping model [m^2/s^3];
            absent: calibrated, else ``Q_straight_per_s``'s.
        change_noise: Lateral-velocity process noise of the lane-target lane changes
            [m^2/s^3]; absent: calibrated, else ``Q_lane_target_per_s``'s.
        curve_gain: The share of a bending lane's lateral acceleration the lane-target models
            expect the vehicle to follow; absent: calibrated, else 1 (exactly).
        drift_ratio: Set (and ``Q_drift_per_s`` absent), the drift model's lateral-velocity
            noise is this multiple of the lane keeping's, its other entries the lane
            keeping's: a drift model for any calibration.
        initial_speed: Prior speed of a new track [m/s].
        weight_floor: Weight floor of the ``floor`` and ``reanchored`` variants, and of
            ``lane_target`` unless ``lane_weight_floor`` is set.
        lane_weight_floor: Weight floor of the ``lane_target`` variant; absent:
            ``weight_floor``. The floor bounds how long a lane-change hypothesis takes to
            come back (the log-likelihood ratio it must gain is about ``log(0.9 / floor)``).
        dormant_weight: Re-anchoring threshold of the ``reanchored`` variant.
        noise_margin: Displacement the re-anchoring ignores, and lateral velocity the
            origin-lane rule ignores [standard deviations].
        settle_fraction: Distance from a new lane's centre at which the ``lane_target``
            bank's origin lane moves there [lane widths].
        reversal: The origin-lane rule reads a turn back after the crossing as a lane change
            back (:class:`~behavior_id.core.tracking.lane_reference.LaneReference`).
        keep_bias_time: Time constant [s] of each track's own offset in its lane, which the
            lane-keeping model steers to (0: the lane's centre; ``LaneReference.bias_time``).
        keep_bias_limit: Largest such offset [lane widths].
        lane_dormant_weight: The ``lane_target`` banks' filters below this weight restart
            from the combined estimate every step (0: never; ``LaneReference``).
        imm_sojourn: The IMM variants' mean time in a mode [s]: a step of ``dt`` keeps the
            mode with probability ``1 - dt / imm_sojourn`` (the rest is shared evenly by the
            other modes).
    """

    variants: tuple[str, ...] = VARIANTS
    main: str | None = None
    Q_straight_per_s: float | tuple[float, ...] = (1e-2, 1.0, 1e-4, 1e-3)
    Q_lane_change_per_s: float | tuple[float, ...] = (1e-2, 1.0, 1e-2, 1.0)
    Q_lane_target_per_s: float | tuple[float, ...] = (1e-2, 1.0, 1e-3, 1e-2)
    Q_drift_per_s: float | tuple[float, ...] | None = None
    drift_stiffness: float | None = None
    drift_damping: float | None = None
    P0: float | tuple[float, ...] = (0.01, 25.0, 0.01, 0.25)
    R: float | None = None
    length: float | None = None
    stiffness: float | None = None
    damping: float | None = None
    keep_stiffness: float | None = None
    keep_damping: float | None = None
    keep_noise: float | None = None
    change_noise: float | None = None
    curve_gain: float | None = None
    drift_ratio: float | None = None
    initial_speed: float = 25.0
    weight_floor: float = 1e-3
    lane_weight_floor: float | None = None
    dormant_weight: float = 0.1
    noise_margin: float = 2.0
    settle_fraction: float = 0.05
    reversal: bool = False
    keep_bias_time: float = 0.0
    keep_bias_limit: float = 0.25
    lane_dormant_weight: float = 0.0
    imm_sojourn: float = 10.0

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("variants must name at least one variant")
        for variant in self.variants:
            if variant not in VARIANTS:
                raise ValueError(f"variants: unknown variant {variant!r} "
                                 f"(known: {', '.join(VARIANTS)})")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants must not repeat; got {list(self.variants)}")
        if self.main is not None and self.main not in self.variants:
            raise ValueError(f"main = {self.main!r} must be one of variants "
                             f"{list(self.variants)}")
        for name in ("Q_straight_per_s", "Q_lane_change_per_s", "Q_lane_target_per_s", "P0"):
            diagonal(name, getattr(self, name), 4)
        if self.Q_drift_per_s is not None:
            diagonal("Q_drift_per_s", self.Q_drift_per_s, 4)
        if self.R is not None and not self.R > 0:
            raise ValueError(f"R must be > 0; got {self.R!r}")
        LaneChangeShape(*(1.0 if v is None else v
                          for v in (self.length, self.stiffness, self.damping)))  # validates
        if not 0 <= self.weight_floor < 1 / 3:
            raise ValueError(f"weight_floor must be in [0, 1/3); got {self.weight_floor!r}")
        if self.lane_weight_floor is not None and not 0 <= self.lane_weight_floor < 0.25:
            raise ValueError(f"lane_weight_floor must be in [0, 1/4); got "
                             f"{self.lane_weight_floor!r}")
        for name in ("drift_stiffness", "drift_damping"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        for name in ("keep_noise", "change_noise", "drift_ratio"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0; got {getattr(self, name)!r}")
        if self.drift_ratio is not None and self.Q_drift_per_s is not None:
            raise ValueError("set either Q_drift_per_s or drift_ratio, not both")
        if self.keep_stiffness is not None and not self.keep_stiffness > 0:
            raise ValueError(f"keep_stiffness must be > 0; got {self.keep_stiffness!r}")
        if self.keep_damping is not None and not self.keep_damping >= 0:
            raise ValueError(f"keep_damping must be >= 0; got {self.keep_damping!r}")
        if not self.initial_speed >= 0:
            raise ValueError(f"initial_speed must be >= 0; got {self.initial_speed!r}")
        LaneAnchoring(4.0, self.dormant_weight, noise_margin=self.noise_margin)  # validates
        if not 0.0 < self.settle_fraction < 0.5:
            raise ValueError(f"settle_fraction must be in (0, 0.5); got "
                             f"{self.settle_fraction!r}")
        if not self.imm_sojourn > 0:
            raise ValueError(f"imm_sojourn must be > 0; got {self.imm_sojourn!r}")

    @property
    def main_variant(self) -> str:
        """The main variant (see :attr:`main`)."""
        if self.main is not None:
            return self.main
        return bank_recipes.MAIN if bank_recipes.MAIN in self.variants else self.variants[-1]

    @property
    def has_drift(self) -> bool:
        """Whether the lane-target banks hold the drift model."""
        return self.Q_drift_per_s is not None or self.drift_ratio is not None

    def shape(self, calibrated: LaneChangeShape) -> LaneChangeShape:
        """The calibrated shape with this config's own values where set."""
        return LaneChangeShape(*(mine if mine is not None else getattr(calibrated, name)
                                 for name, mine in ((name, getattr(self, name))
                                                    for name in SHAPE_FIELDS)))

    def keep_gains(self, shape: LaneChangeShape) -> tuple[float, float]:
        """The lane-keeping model's ``(k_y, k_v)``: the (merged) shape's, else its lane changes'.

        Args:
            shape: The shape with this config's values merged in (:meth:`shape`).
        """
        return (shape.keep_stiffness if shape.keep_stiffness is not None else shape.stiffness,
                shape.keep_damping if shape.keep_damping is not None else shape.damping)

    def process_noise(self, dt: float, models: str, shape: LaneChangeShape | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Per-step process noise ``Q dt`` ``(4, 4)`` of the straight and the lane-change models.

        Args:
            dt: Sampling time [s].
            models: ``sinusoid`` or ``lane_target`` (:mod:`.bank_recipes`).
            shape: The merged shape (:meth:`shape`): its lateral-velocity noises, where set,
                replace those entries of ``Q_straight_per_s`` and ``Q_lane_target_per_s``.
        """
        straight = diagonal("Q_straight_per_s", self.Q_straight_per_s, 4)
        if models == "lane_target":
            lane_change = diagonal("Q_lane_target_per_s", self.Q_lane_target_per_s, 4)
            if shape is not None and shape.keep_noise is not None:
                straight[3, 3] = shape.keep_noise
            if shape is not None and shape.change_noise is not None:
                lane_change[3, 3] = shape.change_noise
        else:
            lane_change = diagonal("Q_lane_change_per_s", self.Q_lane_change_per_s, 4)
        return straight * dt, lane_change * dt

    def drift_noise(self, dt: float, shape: LaneChangeShape | None = None) -> np.ndarray:
        """Per-step process noise ``Q dt`` ``(4, 4)`` of the drifting lane-keeping model.

        Raises:
            ValueError: If the bank has no drift model.
        """
        if self.Q_drift_per_s is not None:
            return diagonal("Q_drift_per_s", self.Q_drift_per_s, 4) * dt
        if self.drift_ratio is None:
            raise ValueError("Q_drift_per_s or drift_ratio must be set for a drift model")
        straight = self.process_noise(1.0, "lane_target", shape)[0]
        straight[3, 3] *= self.drift_ratio
        return straight * dt

    def initial_covariance(self) -> np.ndarray:
        """The initial covariance ``P0`` ``(4, 4)`` of a new track."""
        return diagonal("P0", self.P0, 4)

    def build(self, variant: str, dt: float, lane_map: LaneMap, calibrated: LaneChangeShape,
              white_std: float) -> TrackedBank:
        """A tracked bank of one variant (:func:`behavior_id.core.tracking.bank_recipes.build`)."""
        return bank_recipes.build(variant, self, dt, lane_map, calibrated, white_std)
