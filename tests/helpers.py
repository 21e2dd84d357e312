"""Helpers shared by the test files."""

import numpy as np

from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange


def three_models(width: float, length: float, start: float = 0.0):
    """Straight, left and right, in the bank's order."""
    return [ConstantVelocity(), SinusoidalLaneChange("left", width, length, start),
            SinusoidalLaneChange("right", width, length, start)]


def random_spd(rng, d: int, scale: float) -> np.ndarray:
    """A random symmetric positive definite matrix."""
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T / d + 0.1 * np.eye(d))
