"""The one step path from observed road-frame positions to maneuver weights.

Every source of traffic (highway-env online under a planner or offline, SUMO, a recording)
goes through the same :meth:`TrafficIdentifier.step` at each sample time:

1. the vehicles' true road-frame positions (projected with the road's
   :class:`~behavior_id.core.roads.lane_map.LaneMap` by the caller; a NaN row is a vehicle not
   measured at this sample, a vehicle absent from ``ids`` has left);
2. the measurement noise (:class:`~behavior_id.core.tracking.measurement_noise.MeasurementNoise`);
3. every bank variant (:mod:`.bank_recipes`) on those same measurements, each a
   :class:`~behavior_id.core.tracking.tracked_bank.TrackedBank` on the same lane map.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import MeasurementNoise
from behavior_id.core.tracking.tracked_bank import TrackedBank


class TrafficIdentifier:
    """Noise, then every bank variant, at one sample time after another.

    Args:
        config: The bank settings.
        lane_map: The road's lanes.
        dt: Sampling time [s].
        shape: The traffic's lane-change shape.
        noise: The measurement noise source.
        variants: The variants to run (default the config's); the first of them that is the
            config's main variant is :attr:`main`.
    """

    def __init__(self, config: ManeuverBankConfig, lane_map: LaneMap, dt: float,
                 shape: LaneChangeShape, noise: MeasurementNoise,
                 variants: Sequence[str] | None = None) -> None:
        names = tuple(config.variants if variants is None else variants)
        self.lane_map = lane_map
        self.dt = float(dt)
        self.noise = noise
        self.banks: dict[str, TrackedBank] = {
            name: config.build(name, dt, lane_map, shape, noise.model.white_std)
            for name in names}
        self.main_variant = config.main_variant if config.main_variant in names else names[-1]

    @property
    def main(self) -> TrackedBank:
        """The main variant's tracked bank."""
        return self.banks[self.main_variant]

    def step(self, ids: np.ndarray, road_xy: np.ndarray, direction: np.ndarray | None = None,
             after: Callable[[str, TrackedBank], None] | None = None) -> np.ndarray:
        """Measure and identify the vehicles of one sample time.

        Args:
            ids: Stable ids ``(k,)`` of the vehicles in view, unique.
            road_xy: Their true road-frame positions ``(k, 2)`` [m]; NaN rows are not measured.
            direction: +1 or -1 per vehicle ``(k,)``: the prior sign of a new track's ``vx``.
            after: Called as ``after(variant, tracked)`` after each variant's step.

        Returns:
            The measurements ``(k, 2)`` every variant received.
        """
        z = self.noise.measure(np.asarray(ids, dtype=np.int64), road_xy, self.dt)
        for name, tracked in self.banks.items():
            tracked.update(ids, z, direction)
            if after is not None:
                after(name, tracked)
        return z
