"""Constant-velocity model of straight driving (paper eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.models.motion_model import CARRY, MotionModel


@dataclass(frozen=True)
class ConstantVelocity(MotionModel):
    """Straight driving at constant velocity.

    ``x_{k+1} = F x_k`` with ``F = [[1, T, 0, 0], [0, 1, 0, 0], [0, 0, 1, T], [0, 0, 0, 1]]``.
    """

    @property
    def name(self) -> str:  # type: ignore[override]
        """``"straight"``."""
        return "straight"

    @property
    def params(self) -> np.ndarray:
        """Packed parameters ``(CARRY, 0, 1, 0, 0, 0, 0, 0, 0)``; the others are unused."""
        return np.array([CARRY, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
