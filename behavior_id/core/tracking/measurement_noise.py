"""Measurement noise for tracked positions: white, Brownian (random walk), and dropouts.

The noise has its own ``numpy.random.Generator``, so the same seed gives the same noise draws
whatever the simulator does, and the same traffic at every noise level.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behavior_id.core.argument_checks import real_number


@dataclass(frozen=True)
class NoiseModel:
    """Noise added to measured road-frame positions ``(x, y)``.

    Attributes:
        white_std: Standard deviation of white Gaussian noise [m], each axis.
        brownian_std: Intensity of a per-vehicle random walk [m / sqrt(s)]: its increment over
            a step of ``dt`` has standard deviation ``brownian_std * sqrt(dt)``.
        dropout: Probability that a measurement is missing (reported as NaN).
    """

    white_std: float = 0.05
    brownian_std: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        for name in ("white_std", "brownian_std"):
            if real_number(name, getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0; got {getattr(self, name)!r}")
        if not 0.0 <= real_number("dropout", self.dropout) < 1.0:
            raise ValueError(f"dropout must be in [0, 1); got {self.dropout!r}")


class MeasurementNoise:
    """Stateful noise source: keeps each vehicle's random-walk offset.

    Args:
        model: The noise model.
        rng: The generator the noise is drawn from (seed it from the episode's seed).
    """

    def __init__(self, model: NoiseModel, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self._walk: dict[int, np.ndarray] = {}

    def measure(self, ids: np.ndarray, positions: np.ndarray, dt: float) -> np.ndarray:
        """Noisy measurements of the true positions of the vehicles ``ids``.

        Args:
            ids: Stable vehicle ids ``(k,)``.
            positions: True road-frame positions ``(k, 2)`` [m].
            dt: Time since the last measurement [s].

        Returns:
            Measurements ``(k, 2)``; a dropped measurement is a row of NaN.
        """
        k = len(ids)
        white = self.rng.standard_normal((k, 2)) * self.model.white_std
        steps = self.rng.standard_normal((k, 2)) * (self.model.brownian_std * np.sqrt(dt))
        dropped = self.rng.random(k) < self.model.dropout
        z = positions + white
        if self.model.brownian_std > 0:  # each vehicle's walk goes on from where it was
            walk = np.empty((k, 2))
            for i, vid in enumerate(ids.tolist()):  # per-vehicle state only, no filtering here
                walk[i] = self._walk.get(vid, 0.0) + steps[i]
                self._walk[vid] = walk[i]
            z = z + walk
        z[dropped] = np.nan
        return z

    def forget(self, keep: np.ndarray) -> None:
        """Drop the random-walk offsets of every vehicle not in ``keep`` (ids ``(k,)``).

        For long runs where vehicles leave for good; a forgotten vehicle seen again starts a
        new walk at 0.
        """
        keep_set = set(np.asarray(keep, dtype=np.int64).tolist())
        self._walk = {vid: walk for vid, walk in self._walk.items() if vid in keep_set}

    def __len__(self) -> int:
        """Number of vehicles whose random-walk offset is kept."""
        return len(self._walk)
