"""The testbed's maneuver bank settings: straight, left and right lane change.

:class:`ManeuverBankConfig` holds everything a bank over traffic needs, validated; the variants
it can build are the recipes of :mod:`behavior_id.core.bank_recipes` (``paper``, ``floor``,
``imm``, ``reanchored``, ``lane_target_imm`` and the main one, ``lane_target``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core import bank_recipes
from behavior_id.core.lane_anchoring import LaneAnchoring
from behavior_id.core.lane_map import LaneMap
from behavior_id.core.tracked_bank import TrackedBank

VARIANTS = tuple(bank_recipes.RECIPES)
#: The variants that are IMM filters.
IMM_VARIANTS = tuple(name for name, r in bank_recipes.RECIPES.items() if r.estimator == "imm")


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
        P0: Initial covariance of a new track: ``p`` or 4 diagonal entries.
        R: Measurement noise variance [m^2]; absent: the noise level's ``white_std^2``
            (at least 1e-4).
        length: Lane-change length L [m]; absent: calibrated (``behavior-id calibrate``).
        stiffness: Lane-target gain k_y [1/s^2] of the lane changes; absent: calibrated.
        damping: Lane-target gain k_v [1/s] of the lane changes; absent: calibrated.
        keep_stiffness: Gain k_y [1/s^2] of the lane-keeping (straight) lane-target model;
            absent: the lane changes' (drivers keep a lane more loosely than they change it).
        keep_damping: Gain k_v [1/s] of the lane-keeping model; absent: the lane changes'.
        initial_speed: Prior speed of a new track [m/s].
        weight_floor: Weight floor of the ``floor``, ``reanchored`` and ``lane_target``
            variants.
        dormant_weight: Re-anchoring threshold of the ``reanchored`` variant.
        noise_margin: Displacement the re-anchoring ignores, and lateral velocity the
            origin-lane rule ignores [standard deviations].
        settle_fraction: Distance from a new lane's centre at which the ``lane_target``
            bank's origin lane moves there [lane widths].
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
    P0: float | tuple[float, ...] = (0.01, 25.0, 0.01, 0.25)
    R: float | None = None
    length: float | None = None
    stiffness: float | None = None
    damping: float | None = None
    keep_stiffness: float | None = None
    keep_damping: float | None = None
    initial_speed: float = 25.0
    weight_floor: float = 1e-3
    dormant_weight: float = 0.1
    noise_margin: float = 2.0
    settle_fraction: float = 0.05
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

    def shape(self, calibrated: LaneChangeShape) -> LaneChangeShape:
        """The calibrated lane-change shape with this config's own values where set."""
        return LaneChangeShape(*(mine if mine is not None else theirs for mine, theirs in
                                 ((self.length, calibrated.length),
                                  (self.stiffness, calibrated.stiffness),
                                  (self.damping, calibrated.damping))))

    def keep_gains(self, shape: LaneChangeShape) -> tuple[float, float]:
        """The lane-keeping model's ``(k_y, k_v)``: its own where set, else the lane changes'."""
        return (self.keep_stiffness if self.keep_stiffness is not None else shape.stiffness,
                self.keep_damping if self.keep_damping is not None else shape.damping)

    def process_noise(self, dt: float, models: str) -> tuple[np.ndarray, np.ndarray]:
        """Per-step process noise ``Q dt`` ``(4, 4)`` of the straight and the lane-change models.

        Args:
            dt: Sampling time [s].
            models: ``sinusoid`` or ``lane_target`` (:mod:`.bank_recipes`).
        """
        lane_change = (self.Q_lane_target_per_s if models == "lane_target"
                       else self.Q_lane_change_per_s)
        return (diagonal("Q_straight_per_s", self.Q_straight_per_s, 4) * dt,
                diagonal("Q_lane_change_per_s", lane_change, 4) * dt)

    def drift_noise(self, dt: float) -> np.ndarray:
        """Per-step process noise ``Q dt`` ``(4, 4)`` of the drifting lane-keeping model.

        Raises:
            ValueError: If :attr:`Q_drift_per_s` is not set.
        """
        if self.Q_drift_per_s is None:
            raise ValueError("Q_drift_per_s is not set: the bank has no drift model")
        return diagonal("Q_drift_per_s", self.Q_drift_per_s, 4) * dt

    def initial_covariance(self) -> np.ndarray:
        """The initial covariance ``P0`` ``(4, 4)`` of a new track."""
        return diagonal("P0", self.P0, 4)

    def build(self, variant: str, dt: float, lane_map: LaneMap, calibrated: LaneChangeShape,
              white_std: float) -> TrackedBank:
        """A tracked bank of one variant (:func:`behavior_id.core.bank_recipes.build`)."""
        return bank_recipes.build(variant, self, dt, lane_map, calibrated, white_std)
