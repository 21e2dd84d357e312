"""A gymnasium wrapper that identifies the maneuvers of every vehicle around the ego.

At every step the observer reads the vehicles within the sensor range, projects their positions
into the ISO 8855 road frame of the road's lane map (:mod:`behavior_id.adapters.highway.lanes`), and
takes the testbed's one step path
(:class:`~behavior_id.core.tracking.traffic_identifier.TrafficIdentifier`): measurement noise drawn
from its own generator (seeded from the reset seed, never ``env.np_random``, so the same seed gives
the same traffic at every noise level), then one batched maneuver bank for all tracked vehicles.
``info["tracks"]`` is a table with one row per tracked vehicle (:data:`TRACK_COLUMNS`): its
stable id, its estimate in the road frame and in highway-env's world coordinates, and its
maneuver probabilities. With ``risk`` settings, the observer also assesses the ego against every
track (:class:`~behavior_id.core.risk.pair_risk.RiskAssessor`): the table gains the pair's risk
(:data:`RISK_COLUMNS`) and ``info["risk_map"]`` has the ego's candidate maneuvers.

The tables are dicts of equal-length numpy columns (labels as object arrays):
``pandas.DataFrame(info["tracks"])`` makes a DataFrame of one. Plain arrays keep ``info``
comparable by gymnasium's checker (a DataFrame's truth value is ambiguous) and cost a tenth of
building DataFrames at every step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from behavior_id.adapters.highway.lanes import ego_velocity, lane_map, lane_truth, world_iso
from behavior_id.adapters.highway.traffic_recording import VehicleIds, observe
from behavior_id.core.argument_checks import positive_scalar
from behavior_id.core.risk.pair_risk import PairRisk, RiskAssessor, RiskSettings
from behavior_id.core.risk.risk_map import ACTIONS, action_of_side
from behavior_id.core.roads.lane_map import LaneMap
from behavior_id.core.tracking.bank_recipes import constant_velocity_filter
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import MeasurementNoise, NoiseModel
from behavior_id.core.tracking.tracked_bank import TrackedBank
from behavior_id.core.tracking.traffic_identifier import TrafficIdentifier

#: Columns of ``info["tracks"]``: road frame [m, m/s] (y left), world [m] (highway-env's, y right).
TRACK_COLUMNS = ["vehicle_id", "x", "vx", "y", "vy", "world_x", "world_y", "p_straight",
                 "p_left", "p_right"]
#: Columns ``info["tracks"]`` gains with risk settings: the pair's risk against the ego.
RISK_COLUMNS = ["p_collision", "time_to_conflict_s", "ttc_s", "time_to_react_s", "horizon",
                "expectation", "at_fault", "avoidability"]
#: Steps between two clean-ups of the state kept for vehicles that left the road.
FORGET_EVERY = 100
MAP_COLUMNS = ["action", "p_collision", "time_to_conflict_s", "horizon", "expectation"]


def candidate_target_speeds(vehicle: Any) -> np.ndarray | None:
    """Target speed [m/s] of each meta-action in :data:`ACTIONS` order for a meta-action ego.

    As highway-env's ``MDPVehicle.act`` sets them: ``FASTER`` and ``SLOWER`` the discrete target
    speed one up and one down from the index of the current speed (clipped to the list), the
    others the current target speed. ``None`` for an ego without discrete target speeds (an
    IDM/MOBIL ego), whose candidates then brake and accelerate at constant rates.
    """
    speeds = getattr(vehicle, "target_speeds", None)
    if speeds is None or not hasattr(vehicle, "speed_to_index"):
        return None
    index = int(vehicle.speed_to_index(vehicle.speed))
    top = len(speeds) - 1
    out = np.full(len(ACTIONS), float(vehicle.target_speed))
    out[ACTIONS.index("FASTER")] = speeds[min(index + 1, top)]
    out[ACTIONS.index("SLOWER")] = speeds[max(index - 1, 0)]
    return out


class ManeuverObserver(gym.Wrapper):
    """Maneuver identification for highway-env environments (highway-v0, merge-v0, ...).

    Args:
        env: A highway-env environment.
        noise: Measurement noise added to the road-frame positions.
        sensor_range: Sensor range around the ego vehicle [m].
        shape: Lane-change shape of the traffic (length, lateral gains; see ``behavior-id
            calibrate``); the default is highway-env's default controller.
        bank: Bank settings; the observer runs its main variant.
        risk: Risk settings; ``None`` (the default) skips the risk assessment.

    Raises:
        ValueError: If ``env`` is not a highway-env environment or an argument is invalid; the
            message names the argument and its value.
    """

    def __init__(self, env: gym.Env, *, noise: NoiseModel | None = None,
                 sensor_range: float = 200.0, shape: LaneChangeShape | None = None,
                 bank: ManeuverBankConfig | None = None,
                 risk: RiskSettings | None = None) -> None:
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
        if risk is not None and not isinstance(risk, RiskSettings):
            raise ValueError(f"risk must be a RiskSettings; got {risk!r}")
        self.bank_config = bank if bank is not None else ManeuverBankConfig()
        self.risk_settings = risk
        self.tracks: TrackedBank | None = None
        #: The road's lane map (made at every reset).
        self.lane_map: LaneMap | None = None
        self._identifier: TrafficIdentifier | None = None
        self.assessor: RiskAssessor | None = None
        #: The ego's road-frame state ``(x, vx, y, vy)`` at the latest step.
        self.ego_state = np.zeros(4)
        #: The latest :class:`~behavior_id.core.risk.pair_risk.PairRisk` (with risk settings).
        self.risk: PairRisk | None = None
        self._seeds = np.random.SeedSequence()  # until a reset brings a seed
        #: Called after highway-env's reset and before the first observation, if set.
        self.before_observing: Callable[[], None] | None = None

    def vehicle_id(self, vehicle: Any) -> int:
        """The stable id of a highway-env vehicle in this episode (as in ``info["tracks"]``)."""
        return self._ids.of(vehicle)

    def kept(self) -> dict[str, int]:
        """What the observer holds per vehicle: tracks, vehicle ids, noise walks.

        Bounded by the vehicles on the road, however long the run: see :data:`FORGET_EVERY`.
        """
        return {"tracks": 0 if self.tracks is None else self.tracks.bank.n_tracks,
                "vehicles_known": len(self._ids), "vehicles_seen": self._ids.issued,
                "noise_walks": len(self._noise)}

    @property
    def dt(self) -> float:
        """Observation period [s]: one policy step."""
        return 1.0 / float(self.env.unwrapped.config["policy_frequency"])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment, the tracks and the noise generator.

        The noise generator is seeded from ``seed``; without one, from the next child of the
        last seed's ``SeedSequence``, so that ``reset(seed=s)`` then ``reset()`` repeats.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        if self.before_observing is not None:
            self.before_observing()  # e.g. place scripted vehicles before the first look
            obs = self.env.unwrapped.observation_type.observe()  # highway-env's, with them
        road = self.env.unwrapped.road
        self.lane_map, self._ids = lane_map(road.network), VehicleIds()
        for vehicle in road.vehicles:
            self._ids.of(vehicle)
        if seed is not None:
            self._seeds = np.random.SeedSequence(seed)
            rng = np.random.default_rng(seed)
        else:  # an unseeded reset continues from the last seed, as highway-env's traffic does
            rng = np.random.default_rng(self._seeds.spawn(1)[0])
        self._noise = MeasurementNoise(self.noise_model, rng)
        self._steps = 0
        self._identifier = TrafficIdentifier(self.bank_config, self.lane_map, self.dt,
                                             self.shape, self._noise,
                                             [self.bank_config.main_variant])
        self.tracks = self._identifier.main
        #: The tracks the risk assessment predicts: the main bank's, or a stand-alone
        #: constant-velocity filter's on the same measurements.
        self.risk_tracks = self.tracks
        if self.risk_settings is not None and (
                self.risk_settings.prediction == "constant_velocity_filter"):
            self.risk_tracks = constant_velocity_filter(self.bank_config, self.dt,
                                                        self.noise_model.white_std)
            self._identifier.banks["constant_velocity_filter"] = self.risk_tracks
        if self.risk_settings is not None:
            shape = self.bank_config.shape(self.shape)
            self.assessor = RiskAssessor(self.risk_settings, self.lane_map.typical_width,
                                         self.lane_map.travel_centres(0.0), shape.stiffness,
                                         shape.damping)
        info.update(self._observe())
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the environment, then observe and identify."""
        if self.tracks is None:
            raise RuntimeError("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info.update(self._observe())
        return obs, reward, terminated, truncated, info

    def _observe(self) -> dict[str, Any]:
        env = self.env.unwrapped
        self._steps += 1
        if self._steps % FORGET_EVERY == 0:  # vehicles removed from the road: drop their state
            self._noise.forget(self._ids.alive())
        snapshot = observe(env, self._ids, self.sensor_range, truth=False)
        self._identifier.step(snapshot.ids, self.lane_map.to_road(snapshot.world_xy),
                              snapshot.direction)
        bank = self.tracks.bank
        ids = self.tracks.ids
        world = self.lane_map.to_world(bank.x[:, [0, 2]])  # ISO; highway-env's y points right
        # copies: the bank's arrays change in place at the next step
        columns = [ids.copy(), *bank.x.T.copy(), world[:, 0], -world[:, 1],
                   *bank.maneuver_weights.T.copy()]
        table = dict(zip(TRACK_COLUMNS, columns, strict=True))
        out: dict[str, Any] = {}
        ego = env.vehicle
        x, y = self.lane_map.to_road(world_iso(ego.position)[None])[0]
        vx, vy = ego_velocity(self.lane_map, ego)
        self.ego_state = np.array([x, vx, y, vy])
        if self.assessor is not None:
            _, _, side, offset = lane_truth(env.road.network, ego)
            targets = (candidate_target_speeds(ego) if self.risk_settings.ego_controller
                       else None)
            if targets is None:  # an IDM/MOBIL ego: its maneuver, from its nearest lane
                action, steer_to = action_of_side(side), None
            else:  # a meta-action ego: IDLE keeps steering to its target lane
                action, steer_to = ACTIONS.index("IDLE"), float(y - offset)
            self.assessor.lane_centres = self.lane_map.travel_centres(x)
            predicted = self.risk_tracks
            if predicted is not self.tracks and not np.array_equal(predicted.ids, ids):
                raise RuntimeError("the constant-velocity filter's tracks left the bank's")
            # the ego's own candidates take the main bank's lane-keeping noise whichever bank
            # predicts the others
            risk = self.risk = self.assessor.step(ids, predicted.bank, self.ego_state, action,
                                                  targets, steer_to, bank.Q[0])
            table.update(zip(RISK_COLUMNS, (
                risk.p_collision, risk.time_to_conflict, risk.ttc, risk.time_to_react,
                *(labels.astype(object) for labels in (risk.horizon, risk.expectation,
                                                       risk.at_fault, risk.avoidability))),
                             strict=True))
            out["risk_map"] = dict(zip(MAP_COLUMNS, (
                np.array(ACTIONS, dtype=object), risk.map_p_collision,
                risk.map_time_to_conflict, risk.map_horizon.astype(object),
                risk.map_expectation.astype(object)), strict=True))
        out["tracks"] = table
        return out

