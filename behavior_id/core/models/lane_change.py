"""Sinusoidal lane-change model (paper eqs 7-13), ending at the maneuver's end."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import real_number
from behavior_id.core.models.motion_model import (
    SINUSOID,
    SINUSOID_PRINTED,
    SINUSOID_PRINTED_UNSHIFTED,
    MotionModel,
)

DIRECTIONS = ("left", "right")
JACOBIANS = ("exact", "printed", "printed_unshifted")


@dataclass(frozen=True)
class SinusoidalLaneChange(MotionModel):
    """A lane change along the sinusoidal path ``y(dx) = +-(w/2) cos(pi dx / L)``.

    In the ISO 8855 road frame (y to the left) a right lane change moves towards -y:

        vy_{k+1} = -+ (w pi vx_k / (2 L)) sin(pi (x_{k+1} - start) / L)  for 0 <= x_{k+1}-start <= L

    (minus for right, plus for left) and ``vy_{k+1} = 0`` outside that window.

    Attributes:
        direction: ``"left"`` (towards +y) or ``"right"`` (towards -y).
        lane_width: Lateral displacement of the maneuver, w [m], >= 0.
        length: Longitudinal length of the maneuver, L [m], > 0.
        start: Longitudinal position at which the maneuver begins [m].
        jacobian_form: ``"exact"`` derivative, the paper's ``"printed"`` entries (eqs 12-13),
            or ``"printed_unshifted"``: the right model's printed entries for both directions.
    """

    direction: str
    lane_width: float
    length: float
    start: float = 0.0
    jacobian_form: str = "exact"

    def __post_init__(self) -> None:
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}; got {self.direction!r}")
        if self.jacobian_form not in JACOBIANS:
            raise ValueError(f"jacobian_form must be one of {JACOBIANS}; "
                             f"got {self.jacobian_form!r}")
        width = real_number("lane_width", self.lane_width)
        if width < 0.0:
            raise ValueError(f"lane_width must be >= 0; got {self.lane_width!r}")
        if real_number("length", self.length) <= 0.0:
            raise ValueError(f"length must be > 0; got {self.length!r}")
        real_number("start", self.start)

    @property
    def name(self) -> str:  # type: ignore[override]
        """``"left"`` or ``"right"``."""
        return self.direction

    @property
    def params(self) -> np.ndarray:
        """Packed parameters ``(mode, A, L, start, 0, 0, 0, 0, 0)``, amplitude ``A = +-w``."""
        mode = {"exact": SINUSOID, "printed": SINUSOID_PRINTED,
                "printed_unshifted": SINUSOID_PRINTED_UNSHIFTED}[self.jacobian_form]
        amplitude = self.lane_width if self.direction == "left" else -self.lane_width
        return np.array([mode, float(amplitude), float(self.length), float(self.start),
                         0.0, 0.0, 0.0, 0.0, 0.0])
