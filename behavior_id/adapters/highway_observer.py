"""A gymnasium wrapper that identifies the maneuvers of every vehicle around the ego.

At every step the observer reads the vehicles within the sensor range, converts their positions
to the ISO 8855 road frame (:mod:`.road_frame`), adds measurement noise drawn from its own
generator (seeded from the reset seed, never ``env.np_random``, so the same seed gives the same
traffic at every noise level), and steps one batched maneuver bank for all tracked vehicles.
``info["tracks"]`` is a table with one row per tracked vehicle.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from behavior_id.adapters.road_frame import RoadFrame
from behavior_id.adapters.traffic_recording import VehicleIds, observe
from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.tracked_bank import TrackedBank

TRACK_COLUMNS = ["vehicle_id", "x", "vx", "y", "vy", "p_straight", "p_left", "p_right"]


class ManeuverObserver(gym.Wrapper):
    """Maneuver identification for highway-env environments (highway-v0, merge-v0, ...).

    Args:
        env: A highway-env environment.
        noise: Measurement noise added to the road-frame positions.
        sensor_range: Sensor range around the ego vehicle [m].
        shape: Lane-change shape of the traffic (length, lateral gains; see ``behavior-id
            calibrate``); the default is highway-env's default controller.
        bank: Bank settings; the observer runs its last variant.

    Raises:
        ValueError: If ``env`` is not a highway-env environment or an argument is invalid; the
            message names the argument and its value.
    """

    def __init__(self, env: gym.Env, *, noise: NoiseModel | None = None,
                 sensor_range: float = 200.0, shape: LaneChangeShape | None = None,
                 bank: ManeuverBankConfig | None = None) -> None:
        super().__init__(env)
        if not hasattr(env.unwrapped, "road") or not hasattr(env.unwrapped, "default_config"):
            raise ValueError(f"env must be a highway-env environment; got {env.unwrapped!r}")
        if noise is not None and not isinstance(noise, NoiseModel):
            raise ValueError(f"noise must be a NoiseModel; got {noise!r}")
        if bank is not None and not isinstance(bank, ManeuverBankConfig):
            raise ValueError(f"bank must be a ManeuverBankConfig; got {bank!r}")
        self.noise_model = noise if noise is not None else NoiseModel()
        self.sensor_range = positive_scalar("sensor_range", sensor_range)
        if shape is not None and not isinstance(shape, LaneChangeShape):
            raise ValueError(f"shape must be a LaneChangeShape; got {shape!r}")
        self.shape = shape if shape is not None else LaneChangeShape()
        self.bank_config = bank if bank is not None else ManeuverBankConfig()
        self.tracks: TrackedBank | None = None

    @property
    def dt(self) -> float:
        """Observation period [s]: one policy step."""
        return 1.0 / float(self.env.unwrapped.config["policy_frequency"])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment, the tracks and the noise generator (seeded from ``seed``)."""
        obs, info = self.env.reset(seed=seed, options=options)
        road = self.env.unwrapped.road
        self._frame, self._ids = RoadFrame(road.network), VehicleIds()
        for vehicle in road.vehicles:
            self._ids.of(vehicle)
        self._noise = MeasurementNoise(self.noise_model, np.random.default_rng(seed))
        lane_width = float(road.network.lanes_list()[0].width)
        self.tracks = self.bank_config.build(self.bank_config.variants[-1], self.dt, lane_width,
                                             self.shape, self.noise_model.white_std)
        info["tracks"] = self._observe()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the environment, then observe and identify."""
        if self.tracks is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["tracks"] = self._observe()
        return obs, reward, terminated, truncated, info

    def _observe(self) -> pd.DataFrame:
        snapshot = observe(self.env.unwrapped, self._frame, self._ids, self.sensor_range)
        z = self._noise.measure(snapshot.ids, snapshot.xy, self.dt)
        self.tracks.update(snapshot.ids, z)
        bank = self.tracks.bank
        return pd.DataFrame(np.column_stack([self.tracks.ids, bank.x, bank.weights]),
                            columns=TRACK_COLUMNS).astype({"vehicle_id": np.int64})
