"""Observation of highway-env traffic: stable ids, world positions and lane truth.

:func:`observe` reads every vehicle within the sensor range of the ego vehicle once per step,
in the ISO 8855 world frame (:func:`~behavior_id.adapters.highway.lanes.world_iso`); it is
shared by the gymnasium observer (online) and :func:`record_episode` (offline, so that one
simulated episode can feed banks at every noise level and setting). Both project the positions
into the road frame with the road's lane map (:mod:`behavior_id.adapters.highway.lanes`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import highway_env  # noqa: F401 - registers the highway-env environments
import numpy as np

from behavior_id.adapters.highway.lanes import (
    direction,
    ego_velocity,
    lane_map,
    lane_truth,
    world_iso,
)
from behavior_id.adapters.highway.scripted_actors import place_actors, trigger_actors
from behavior_id.adapters.highway.vehicle_classes import IDMEgo, lane_change_vehicle
from behavior_id.config.scenario import LaneChangeSetting, Scenario
from behavior_id.core.roads.lane_map import LaneMap

TRUTH_FIELDS = ("lane", "target", "side", "target_offset", "speed", "crashed")


class VehicleIds:
    """Stable vehicle ids within an episode: 0, 1, ... in order of first sight.

    The vehicles are held weakly: one that highway-env removes from the road is forgotten
    (its id is never given again), so a long run with traffic coming and going keeps no dead
    vehicles alive.
    """

    def __init__(self) -> None:
        self._ids: weakref.WeakKeyDictionary[Any, int] = weakref.WeakKeyDictionary()
        self._next = 0

    def of(self, vehicle: Any) -> int:
        """The id of ``vehicle``, assigned on first sight."""
        vid = self._ids.get(vehicle)
        if vid is None:
            vid = self._ids[vehicle] = self._next
            self._next += 1
        return vid

    @property
    def issued(self) -> int:
        """How many ids were given so far."""
        return self._next

    def alive(self) -> np.ndarray:
        """The ids of the vehicles that still exist, ascending."""
        return np.sort(np.fromiter(self._ids.values(), dtype=np.int64, count=len(self._ids)))

    def __len__(self) -> int:
        return len(self._ids)


@dataclass(frozen=True)
class Snapshot:
    """The vehicles in range at one step (ego excluded).

    Attributes:
        ids: Stable ids ``(k,)``.
        world_xy: True ISO 8855 world positions ``(k, 2)`` [m] (highway-env's with ``y``
            flipped).
        truth: Lane truth per vehicle, arrays ``(k,)`` keyed by :data:`TRUTH_FIELDS`.
        direction: +1 where a vehicle's lane runs in the road's direction, -1 for oncoming
            lanes ``(k,)``: what the ego's map says, the prior sign of a new track's ``vx``.
    """

    ids: np.ndarray
    world_xy: np.ndarray
    truth: dict[str, np.ndarray]
    direction: np.ndarray


def observe(env: Any, ids: VehicleIds, sensor_range: float, truth: bool = True) -> Snapshot:
    """Read every vehicle within ``sensor_range`` [m] of the ego vehicle.

    Args:
        env: The unwrapped highway-env environment.
        ids: The episode's vehicle ids.
        sensor_range: Sensor range [m], Euclidean, around the ego vehicle.
        truth: Whether to read the lane truth too (for scoring; an online observer does not
            need it, and the snapshot's ``truth`` is then empty).

    Returns:
        The snapshot, vehicles in id order.
    """
    ego, network = env.vehicle, env.road.network
    ex, ey = float(ego.position[0]), float(ego.position[1])
    rows = []
    for vehicle in env.road.vehicles:  # gathers positions only; filtering is batched later
        if vehicle is ego or math.hypot(vehicle.position[0] - ex,
                                        vehicle.position[1] - ey) > sensor_range:
            continue
        row = (ids.of(vehicle), float(vehicle.position[0]), -float(vehicle.position[1]),
               direction(network, vehicle))
        if truth:
            row += (*lane_truth(network, vehicle), float(vehicle.speed),
                    float(vehicle.crashed))
        rows.append(row)
    rows.sort(key=lambda row: row[0])
    width = 4 + len(TRUTH_FIELDS) if truth else 4
    table = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    fields: dict[str, np.ndarray] = {}
    if truth:
        fields = {name: table[:, 4 + i] for i, name in enumerate(TRUTH_FIELDS)}
        for name in ("lane", "target", "side"):
            fields[name] = fields[name].astype(np.int64)
        fields["crashed"] = fields["crashed"].astype(bool)
    return Snapshot(ids=table[:, 0].astype(np.int64), world_xy=table[:, 1:3], truth=fields,
                    direction=table[:, 3].astype(np.int64))


def ego_row(env: Any, lanes: LaneMap, ids: VehicleIds) -> tuple[float, ...]:
    """The ego's own state, in the road frame and without noise (the ego knows itself).

    ``(id, x, y, vx, vy, lane, target, side, target_offset, speed, crashed)``.
    """
    ego = env.vehicle
    x, y = lanes.to_road(world_iso(ego.position)[None])[0]
    return (ids.of(ego), float(x), float(y), *ego_velocity(lanes, ego),
            *lane_truth(env.road.network, ego), float(ego.speed), float(ego.crashed))


def env_settings(scenario: Scenario, setting: LaneChangeSetting) -> dict[str, Any]:
    """The testbed's highway-env settings for one lane-change setting (besides env_config)."""
    return {"simulation_frequency": scenario.frequency,
            "policy_frequency": scenario.frequency, "duration": scenario.duration,
            "other_vehicles_type": lane_change_vehicle(setting.tau_lateral, setting.tau_heading)}


def make_env(env_id: str, config: dict[str, Any], settings: dict[str, Any] | None = None,
             render_mode: str | None = None) -> gym.Env:
    """Create a highway-env environment, rejecting ``config`` keys it does not know.

    The configuration takes effect at the next reset; the observation and action spaces are
    redefined from it at once. gymnasium's ``TimeLimit`` of the registration is left out
    (``two-way-v0`` registers 15 steps, which assumes highway-env's default policy frequency
    of 1 Hz): episodes end as highway-env's own ``duration`` says, or as the caller decides.

    Args:
        env_id: Environment id, e.g. ``highway-v0``.
        config: User configuration; every key must be one of the environment's.
        settings: The testbed's own settings (frequencies, vehicle class, duration), applied
            where the environment has such a key.
        render_mode: highway-env's render mode (``None`` or ``"rgb_array"``).

    Raises:
        ValueError: On an unknown environment id or config key.
    """
    if env_id not in gym.registry or not str(gym.registry[env_id].entry_point).startswith(
            "highway_env"):
        raise ValueError(f"env = {env_id!r} is not a registered highway-env environment")
    with warnings.catch_warnings():
        # merge-v0 is highway-env's merge; gymnasium only notes that a merge-v1 exists
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        spec = dataclasses.replace(gym.spec(env_id), max_episode_steps=None)
        env = gym.make(spec, render_mode=render_mode)
    known = type(env.unwrapped).default_config()
    unknown = sorted(set(config) - set(known))
    if unknown:
        env.close()
        raise ValueError(f"env_config: unknown highway-env key {unknown[0]!r} for {env_id} "
                         f"(known: {', '.join(sorted(known))})")
    env.unwrapped.configure({**config, **{k: v for k, v in (settings or {}).items()
                                         if k in known}})
    env.unwrapped.define_spaces()
    return env


def ego_drives_itself(env: Any, target_speed: float | None = None) -> None:
    """Replace the ego by an IDM/MOBIL copy of itself, so the sensor car drives like traffic.

    Args:
        env: The unwrapped highway-env environment, after its reset.
        target_speed: The copy's desired speed [m/s]; default the ego's target speed.
    """
    ego = env.vehicle
    driver = IDMEgo.create_from(ego)
    driver.route = getattr(ego, "route", None) or driver.route
    if getattr(ego, "target_speeds", None) is not None:
        driver.target_speeds = ego.target_speeds
    if target_speed is not None:
        driver.target_speed = float(target_speed)
    env.road.vehicles[env.road.vehicles.index(ego)] = driver
    env.controlled_vehicles = [driver]


def record_episode(env: gym.Env, seed: int, steps: int, sensor_range: float,
                   actors: Sequence[Any] = (), ego_drives: bool = True
                   ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], LaneMap]:
    """Run one episode and record what the ego's sensor sees, and the ego itself.

    The ego is only the sensor's carrier here. By default it drives itself with highway-env's
    IDM/MOBIL model like the other vehicles (an ego that only keeps its lane is hit by merging
    and cutting-in traffic within seconds, which ends the episode); with ``ego_drives=False``
    it takes highway-env's IDLE meta-action at every step (it keeps its lane and speed).

    Args:
        env: A highway-env environment (from :func:`make_env`).
        seed: Reset seed.
        steps: Steps to record after the reset (fewer if the episode ends).
        sensor_range: Sensor range [m].
        actors: Scripted actors (:mod:`.scripted_actors`) placed after the reset.
        ego_drives: Whether the ego drives itself (IDM/MOBIL) or idles.

    Returns:
        Long-format arrays: ``step``, ``vehicle``, ``x``, ``y`` (road frame), ``world_x``,
        ``world_y`` (ISO 8855 world frame), ``direction`` and the :data:`TRUTH_FIELDS`, one row
        per step and vehicle in range; the ego's own arrays, one row per step: ``step``,
        ``vehicle``, ``x``, ``y``, ``vx``, ``vy`` and the truth fields; and the road's lane map.
    """
    env.reset(seed=seed)
    unwrapped = env.unwrapped
    if ego_drives:
        ego_drives_itself(unwrapped)
    scripted = place_actors(unwrapped, actors)
    dt = 1.0 / float(unwrapped.config["policy_frequency"])
    lanes, ids = lane_map(unwrapped.road.network), VehicleIds()
    for vehicle in unwrapped.road.vehicles:
        ids.of(vehicle)
    snapshots = [observe(unwrapped, ids, sensor_range)]
    egos = [ego_row(unwrapped, lanes, ids)]
    for k in range(steps):
        trigger_actors(unwrapped, actors, scripted, k * dt)
        # the IDM ego acts on its own; the meta-action ego keeps its targets on None (IDLE)
        _, _, terminated, truncated, _ = env.step(None)
        snapshots.append(observe(unwrapped, ids, sensor_range))
        egos.append(ego_row(unwrapped, lanes, ids))
        if terminated or truncated:
            break
    world = np.concatenate([s.world_xy for s in snapshots])
    road = lanes.to_road(world)
    out = {"step": np.concatenate([np.full(len(s.ids), k) for k, s in enumerate(snapshots)]),
           "vehicle": np.concatenate([s.ids for s in snapshots]),
           "x": road[:, 0], "y": road[:, 1], "world_x": world[:, 0], "world_y": world[:, 1],
           "direction": np.concatenate([s.direction for s in snapshots])}
    for name in TRUTH_FIELDS:
        out[name] = np.concatenate([s.truth[name] for s in snapshots])
    ego = np.array(egos, dtype=np.float64)
    own = {"step": np.arange(len(egos)), "vehicle": ego[:, 0].astype(np.int64),
           "x": ego[:, 1], "y": ego[:, 2], "vx": ego[:, 3], "vy": ego[:, 4],
           **{name: ego[:, 5 + i] for i, name in enumerate(TRUTH_FIELDS)}}
    own["crashed"] = own["crashed"].astype(bool)
    return out, own, lanes
