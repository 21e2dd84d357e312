"""The testbed's maneuver bank: straight, left and right lane change, and its settings.

:class:`ManeuverBankConfig` holds everything a bank over traffic needs, validated, and builds a
:class:`~behavior_id.core.tracked_bank.TrackedBank` in one of three variants:

* ``paper``: the paper's classic MMAE, lane-change models anchored at the track's birth, no floor;
* ``floor``: the same with the weight floor;
* ``reanchored``: the weight floor plus :class:`~behavior_id.core.lane_anchoring.LaneAnchoring`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.constant_velocity import ConstantVelocity
from behavior_id.core.lane_anchoring import LaneAnchoring
from behavior_id.core.lane_change import SinusoidalLaneChange
from behavior_id.core.motion_model import MotionModel
from behavior_id.core.tracked_bank import TrackedBank

VARIANTS = ("paper", "floor", "reanchored")


def maneuver_models(lane_width: float, length: float, jacobian_form: str = "exact"
                    ) -> list[MotionModel]:
    """The three maneuver models in weight-column order: straight, left, right."""
    return [ConstantVelocity(),
            SinusoidalLaneChange("left", lane_width, length, jacobian_form=jacobian_form),
            SinusoidalLaneChange("right", lane_width, length, jacobian_form=jacobian_form)]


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
        variants: Bank variants to run (``paper``, ``floor``, ``reanchored``); the observer
            uses the last one.
        Q_straight: Process noise per step of the straight model: ``q`` for ``q I`` or its 4
            diagonal entries ([m^2], [m^2/s^2], [m^2], [m^2/s^2]). Straight driving is stiff
            laterally.
        Q_lane_change: Process noise of the lane-change models; their lateral velocity is
            forced by the sinusoid, so its entry is the allowed deviation from its shape.
        P0: Initial covariance of a new track: ``p`` or 4 diagonal entries.
        R: Measurement noise variance [m^2]; absent: the noise level's ``white_std^2``
            (at least 1e-4).
        length: Lane-change length L [m]; absent: calibrated (``behavior-id calibrate``).
        initial_speed: Prior speed of a new track [m/s].
        weight_floor: Weight floor of the ``floor`` and ``reanchored`` variants.
        dormant_weight: Re-anchoring threshold of the ``reanchored`` variant.
        noise_margin: Displacement the re-anchoring ignores [standard deviations].
    """

    variants: tuple[str, ...] = VARIANTS
    Q_straight: float | tuple[float, ...] = (1e-3, 0.1, 1e-5, 1e-4)
    Q_lane_change: float | tuple[float, ...] = (1e-3, 0.1, 1e-3, 0.1)
    P0: float | tuple[float, ...] = (0.01, 25.0, 0.01, 0.25)
    R: float | None = None
    length: float | None = None
    initial_speed: float = 25.0
    weight_floor: float = 1e-3
    dormant_weight: float = 0.1
    noise_margin: float = 2.0

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("variants must name at least one variant")
        for variant in self.variants:
            if variant not in VARIANTS:
                raise ValueError(f"variants: unknown variant {variant!r} "
                                 f"(known: {', '.join(VARIANTS)})")
        diagonal("Q_straight", self.Q_straight, 4)
        diagonal("Q_lane_change", self.Q_lane_change, 4)
        diagonal("P0", self.P0, 4)
        if self.R is not None and not self.R > 0:
            raise ValueError(f"R must be > 0; got {self.R!r}")
        if self.length is not None and not self.length > 0:
            raise ValueError(f"length must be > 0; got {self.length!r}")
        if not 0 <= self.weight_floor < 1 / 3:
            raise ValueError(f"weight_floor must be in [0, 1/3); got {self.weight_floor!r}")
        LaneAnchoring(4.0, self.dormant_weight, noise_margin=self.noise_margin)  # validates

    def build(self, variant: str, dt: float, lane_width: float, length: float,
              white_std: float) -> TrackedBank:
        """A tracked bank of one variant.

        Args:
            variant: ``paper``, ``floor`` or ``reanchored``.
            dt: Sampling time [s].
            lane_width: Lane width w [m].
            length: Lane-change length L [m] (``self.length`` wins when set).
            white_std: Measurement noise level [m], for the default R.

        Returns:
            The bank.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}; got {variant!r}")
        length = self.length if self.length is not None else length
        Q = np.stack([diagonal("Q_straight", self.Q_straight, 4),
                      *[diagonal("Q_lane_change", self.Q_lane_change, 4)] * 2])
        r = self.R if self.R is not None else max(white_std ** 2, 1e-4)
        anchoring = (LaneAnchoring(lane_width, self.dormant_weight,
                                   noise_margin=self.noise_margin)
                     if variant == "reanchored" else None)
        return TrackedBank(maneuver_models(lane_width, length), dt, Q, r * np.eye(2),
                           diagonal("P0", self.P0, 4), self.initial_speed,
                           weight_floor=0.0 if variant == "paper" else self.weight_floor,
                           anchoring=anchoring)
